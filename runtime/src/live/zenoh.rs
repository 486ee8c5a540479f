//! `eima serve` over Zenoh: the control protocol as queryables, the events and
//! the telemetry as publications.
//!
//! For a robot named `panda` the node serves
//!
//! | key | what |
//! | --- | --- |
//! | `eima/panda/<cmd>` (queryable) | one request of the control protocol, `cmd` one of [`COMMANDS`]: the query's payload is the request (a JSON object, `"cmd"` taken from the key), the reply the handler's answer as JSON |
//! | `eima/panda/events` (publication) | [`ZenohNode::publish_event`]: one JSON object each |
//! | `eima/panda/state`, `eima/panda/sensor/<channel>`, `eima/panda/command/<actuator>` (publications) | [`ZenohNode::publish_telemetry`]: the topics of a recording, decimated |
//!
//! Everything is synchronous (zenoh's [`Wait`]): the session runs its own
//! threads, and the handler is called on one of them, once per query.
//!
//! ```no_run
//! use std::sync::Arc;
//! use eima_runtime::live::zenoh::ZenohNode;
//!
//! let node = ZenohNode::open(None, "panda", Arc::new(|request| serde_json::json!({"ok": true, "echo": request})))?;
//! node.publish_event(&serde_json::json!({"event": "state", "state": "idle"}));
//! # Ok::<(), eima_runtime::live::zenoh::ZenohError>(())
//! ```

use std::collections::HashMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

use serde_json::{Value, json};
use zenoh::bytes::Encoding;
use zenoh::key_expr::{KeyExpr, nonwild_keyexpr};
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh::query::{Query, Queryable};
use zenoh::{Session, Wait};

/// The commands of the control protocol served as queryables, `eima/<robot>/<cmd>`
/// (`subscribe` is not among them: over Zenoh one subscribes to `eima/<robot>/events`).
pub const COMMANDS: [&str; 6] = ["submit", "status", "abort", "set_attribute", "queue", "reset"];

/// The telemetry rate of a node that [`ZenohNode::with_max_rate_hz`] did not set.
pub const DEFAULT_MAX_RATE_HZ: f64 = 50.0;

/// The request handler: one request of the control protocol in (a JSON object
/// with `"cmd"`), its reply out (`{"ok":true,…}` or `{"ok":false,"error":…}`).
pub type Handler = Arc<dyn Fn(Value) -> Value + Send + Sync>;

/// What can go wrong opening a [`ZenohNode`].
#[derive(Debug, thiserror::Error)]
pub enum ZenohError {
    /// The `--zenoh-config` file could not be read or is not a zenoh configuration.
    #[error(
        "zenoh config {}: {message} (zenoh reads JSON5 (.json5/.json) or YAML (.yaml/.yml) in its own \
         schema; fix the file, or leave out --zenoh-config for zenoh's default configuration)",
        path.display()
    )]
    Config {
        /// The file given.
        path: PathBuf,
        /// Zenoh's message.
        message: String,
    },
    /// The robot's name cannot be a chunk of a key expression (`eima/<robot>/…`).
    #[error(
        "robot name {robot:?} cannot be used in the zenoh keys `eima/<robot>/…`: {reason} (use a non-empty name \
         without '/', '*', '$', '?' or '#', e.g. letters, digits, '-', '_' and '.')"
    )]
    Robot {
        /// The name given.
        robot: String,
        /// Why it is refused.
        reason: String,
    },
    /// The session could not be opened (e.g. a listen endpoint already in use, a connect endpoint unreachable).
    #[error("could not open the zenoh session: {message} (check the config's listen and connect endpoints)")]
    Open {
        /// Zenoh's message.
        message: String,
    },
    /// A queryable or publisher could not be declared.
    #[error("could not declare the zenoh {what} on {key}: {message}")]
    Declare {
        /// `queryable` or `publisher`.
        what: &'static str,
        /// The key expression.
        key: String,
        /// Zenoh's message.
        message: String,
    },
}

/// One telemetry topic's publisher and decimation state.
struct Topic {
    /// `None` for a topic that is no valid key expression: everything on it is dropped.
    publisher: Option<Publisher<'static>>,
    /// The log time of the last message published on it.
    last_ns: Option<u64>,
}

/// A zenoh session serving one robot's control protocol, events and telemetry.
///
/// Dropping it undeclares everything and closes the session.
pub struct ZenohNode {
    session: Session,
    robot: String,
    /// Kept to stay declared.
    _queryables: Vec<Queryable<()>>,
    events: Publisher<'static>,
    topics: Mutex<HashMap<String, Topic>>,
    /// The least log time between two published messages of one topic.
    min_interval_ns: u64,
    dropped: AtomicU64,
}

impl ZenohNode {
    /// Opens a zenoh session from the config file (`--zenoh-config F`, zenoh's
    /// JSON5 format; `None`: zenoh's default config) and serves
    /// `eima/<robot>/<cmd>` as queryables for each cmd of [`COMMANDS`]: each
    /// query's payload is a JSON object (an empty one stands for `{}`), whose
    /// `"cmd"` is set from the key's last segment; the reply is
    /// `handler(request)` serialised as JSON. A payload that is not a JSON
    /// object is answered `{"ok":false,"error":…}` without calling the handler,
    /// and a handler that panics is answered likewise.
    pub fn open(config: Option<&Path>, robot: &str, handler: Handler) -> Result<ZenohNode, ZenohError> {
        check_robot(robot)?;
        let config = match config {
            Some(path) => zenoh::Config::from_file(path)
                .map_err(|e| ZenohError::Config { path: path.to_path_buf(), message: e.to_string() })?,
            None => zenoh::Config::default(),
        };
        let session = zenoh::open(config).wait().map_err(|e| ZenohError::Open { message: e.to_string() })?;
        let mut queryables = Vec::with_capacity(COMMANDS.len());
        for cmd in COMMANDS {
            let key = format!("eima/{robot}/{cmd}");
            let handler = handler.clone();
            let queryable = session
                .declare_queryable(key.clone())
                .callback(move |query| answer(&query, cmd, &handler))
                .wait()
                .map_err(|e| ZenohError::Declare { what: "queryable", key: key.clone(), message: e.to_string() })?;
            queryables.push(queryable);
        }
        let key = format!("eima/{robot}/events");
        // Events are few and each matters (an outcome ends a client's wait):
        // block rather than drop them when a link is congested.
        let events = session
            .declare_publisher(key.clone())
            .encoding(Encoding::APPLICATION_JSON)
            .congestion_control(CongestionControl::Block)
            .wait()
            .map_err(|e| ZenohError::Declare { what: "publisher", key, message: e.to_string() })?;
        Ok(ZenohNode {
            session,
            robot: robot.to_owned(),
            _queryables: queryables,
            events,
            topics: Mutex::new(HashMap::new()),
            min_interval_ns: interval_ns(DEFAULT_MAX_RATE_HZ),
            dropped: AtomicU64::new(0),
        })
    }

    /// Sets the telemetry rate: at most `max_rate_hz` messages a second of log
    /// time per topic (default [`DEFAULT_MAX_RATE_HZ`]); zero, a negative or a
    /// non-finite rate publishes no telemetry at all.
    pub fn with_max_rate_hz(mut self, max_rate_hz: f64) -> ZenohNode {
        self.min_interval_ns = interval_ns(max_rate_hz);
        self
    }

    /// The zenoh session, e.g. for its id or to declare more.
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// Publishes one event (state change, outcome…) on `eima/<robot>/events`,
    /// as JSON. A failure is logged, not returned: the runtime goes on.
    pub fn publish_event(&self, event: &Value) {
        if let Err(e) = self.events.put(event.to_string()).wait() {
            tracing::warn!("zenoh: could not publish an event on eima/{}/events: {e}", self.robot);
        }
    }

    /// Publishes a telemetry message: topic `/sensor/arm.pose` goes to key
    /// `eima/<robot>/sensor/arm.pose` (topics as eima's recordings name them:
    /// `/state`, `/sensor/<channel>`, `/command/<actuator>`), decimated by
    /// `log_time_ns` (simulated time): at most the node's rate of messages a
    /// second per topic, the rest dropped and counted in [`Self::dropped`]. A log
    /// time earlier than the topic's last one (a new run) starts it afresh. A
    /// topic that makes no valid key is dropped whole, with one warning.
    pub fn publish_telemetry(&self, topic: &str, log_time_ns: u64, payload: &[u8]) {
        let mut topics = self.topics.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
        if !topics.contains_key(topic) {
            let publisher = self.declare_topic(topic);
            topics.insert(topic.to_owned(), Topic { publisher, last_ns: None });
        }
        let Some(entry) = topics.get_mut(topic) else { return };
        let due = match entry.last_ns {
            None => true,
            Some(last) => log_time_ns < last || log_time_ns - last >= self.min_interval_ns,
        };
        let Some(publisher) = entry.publisher.as_ref().filter(|_| due && self.min_interval_ns != u64::MAX) else {
            self.dropped.fetch_add(1, Ordering::Relaxed);
            return;
        };
        entry.last_ns = Some(log_time_ns);
        if let Err(e) = publisher.put(payload).wait() {
            tracing::warn!("zenoh: could not publish on {}: {e}", publisher.key_expr());
        }
    }

    /// How many telemetry messages were dropped, by the decimation or for an invalid topic.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// The publisher of a telemetry topic, `None` (warned) where it makes no key.
    fn declare_topic(&self, topic: &str) -> Option<Publisher<'static>> {
        let key = format!("eima/{}/{}", self.robot, topic.trim_start_matches('/'));
        let declared = KeyExpr::try_from(key.clone()).and_then(|key_expr| {
            if key_expr.is_wild() {
                Err("a telemetry topic cannot be a wildcard".into())
            } else {
                // Telemetry is superseded by the next message: drop it rather than stall the runtime.
                self.session.declare_publisher(key_expr).congestion_control(CongestionControl::Drop).wait()
            }
        });
        declared
            .map_err(|e| tracing::warn!("zenoh: telemetry topic {topic:?} (key {key:?}) is not published: {e}"))
            .ok()
    }
}

/// Refuses a robot name that is no single non-wild chunk of a key expression.
fn check_robot(robot: &str) -> Result<(), ZenohError> {
    let refuse = |reason: String| Err(ZenohError::Robot { robot: robot.to_owned(), reason });
    if robot.is_empty() {
        return refuse("it is empty".into());
    }
    if robot.contains('/') {
        return refuse("it contains '/', which would make it several chunks".into());
    }
    match nonwild_keyexpr::new(robot) {
        Ok(_) => Ok(()),
        Err(e) => refuse(e.to_string()),
    }
}

/// The least log time between two messages of a topic at `max_rate_hz`; `u64::MAX` for none at all.
fn interval_ns(max_rate_hz: f64) -> u64 {
    if max_rate_hz.is_finite() && max_rate_hz > 0.0 {
        // Rounded down so that a message exactly one period later passes; saturating for tiny rates.
        (1e9 / max_rate_hz) as u64
    } else {
        u64::MAX
    }
}

/// The request in a query's payload: a JSON object (none or blank: `{}`), with `"cmd"` set.
fn request(payload: Option<&[u8]>, cmd: &str) -> Result<Value, String> {
    let text = match payload.map(std::str::from_utf8) {
        None => "",
        Some(Ok(text)) => text,
        Some(Err(e)) => return Err(format!("the {cmd} request is not UTF-8 text: {e}")),
    };
    let mut value = if text.trim().is_empty() {
        json!({})
    } else {
        serde_json::from_str::<Value>(text).map_err(|e| format!("the {cmd} request is not JSON: {e}"))?
    };
    let Some(object) = value.as_object_mut() else {
        return Err(format!("the {cmd} request must be a JSON object, not {text}"));
    };
    object.insert("cmd".into(), Value::String(cmd.into()));
    Ok(value)
}

/// Answers one query of `cmd`: the handler's reply, or the error that kept it from being called.
fn answer(query: &Query, cmd: &str, handler: &Handler) {
    let payload = query.payload().map(|bytes| bytes.to_bytes());
    let reply = match request(payload.as_deref(), cmd) {
        Ok(request) => catch_unwind(AssertUnwindSafe(|| handler(request)))
            .unwrap_or_else(|_| json!({"ok": false, "error": format!("the {cmd} handler panicked")})),
        Err(error) => json!({"ok": false, "error": error}),
    };
    let sent = query.reply(query.key_expr().clone(), reply.to_string()).encoding(Encoding::APPLICATION_JSON).wait();
    if let Err(e) = sent {
        tracing::warn!("zenoh: could not reply to a query on {}: {e}", query.key_expr());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    /// A node on `tcp/127.0.0.1:<free port>` with an echo handler, and a client session connected to it.
    fn node_and_client(robot: &str) -> (ZenohNode, Session, tempfile::TempDir) {
        let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("zenoh.json5");
        let config = format!(
            r#"{{ mode: "peer", listen: {{ endpoints: ["tcp/127.0.0.1:{port}"] }}, scouting: {{ multicast: {{ enabled: false }} }} }}"#
        );
        std::fs::write(&path, config).unwrap();
        let handler: Handler = Arc::new(|request| json!({"ok": true, "echo": request}));
        let node = ZenohNode::open(Some(&path), robot, handler).unwrap();
        let mut client = zenoh::Config::default();
        client.insert_json5("mode", r#""client""#).unwrap();
        client.insert_json5("connect/endpoints", &format!(r#"["tcp/127.0.0.1:{port}"]"#)).unwrap();
        client.insert_json5("scouting/multicast/enabled", "false").unwrap();
        let client = zenoh::open(client).wait().unwrap();
        (node, client, dir)
    }

    /// The one reply to a query of `key` with `payload`, as JSON.
    fn get(client: &Session, key: &str, payload: &[u8]) -> Value {
        let replies = client.get(key).payload(payload).timeout(Duration::from_secs(5)).wait().unwrap();
        let reply = replies.recv().expect("a reply");
        let sample = reply.result().expect("an ok reply");
        serde_json::from_slice(&sample.payload().to_bytes()).unwrap()
    }

    #[test]
    fn serves_the_protocol_events_and_decimated_telemetry() {
        let (node, client, _dir) = node_and_client("test");

        let reply = get(&client, "eima/test/status", b"");
        assert_eq!(reply, json!({"ok": true, "echo": {"cmd": "status"}}));
        let reply = get(&client, "eima/test/submit", br#"{"action": "pick", "cmd": "other"}"#);
        assert_eq!(reply, json!({"ok": true, "echo": {"action": "pick", "cmd": "submit"}}));
        let reply = get(&client, "eima/test/abort", b"not json");
        assert_eq!(reply["ok"], json!(false));
        assert!(reply["error"].as_str().unwrap().contains("not JSON"), "{reply}");
        let reply = get(&client, "eima/test/queue", b"[1, 2]");
        assert!(reply["error"].as_str().unwrap().contains("JSON object"), "{reply}");

        // Events: published until the subscriber's declaration has reached the node.
        let events = client.declare_subscriber("eima/test/events").wait().unwrap();
        let event = json!({"event": "outcome", "outcome": "success"});
        let deadline = Instant::now() + Duration::from_secs(5);
        let received = loop {
            node.publish_event(&event);
            if let Ok(Some(sample)) = events.recv_timeout(Duration::from_millis(100)) {
                break serde_json::from_slice::<Value>(&sample.payload().to_bytes()).unwrap();
            }
            assert!(Instant::now() < deadline, "no event arrived");
        };
        assert_eq!(received, event);

        // Telemetry: a probe topic, one second of log time apart, until the subscriber is known.
        let telemetry = client.declare_subscriber("eima/test/sensor/**").wait().unwrap();
        let mut probe_ns = 0;
        loop {
            node.publish_telemetry("/sensor/probe", probe_ns, b"probe");
            if let Ok(Some(_)) = telemetry.recv_timeout(Duration::from_millis(100)) {
                break;
            }
            probe_ns += 1_000_000_000;
            assert!(probe_ns < 50_000_000_000, "no telemetry arrived");
        }
        assert_eq!(node.dropped(), 0);
        for i in 0..1000u64 {
            node.publish_telemetry("/sensor/arm.pose", i * 1_000_000, &i.to_le_bytes());
        }
        assert_eq!(node.dropped(), 950, "1 s of log time at 50 Hz keeps 50 of 1000");
        let mut arrived = 0;
        while let Ok(Some(sample)) = telemetry.recv_timeout(Duration::from_millis(500)) {
            assert_eq!(sample.key_expr().as_str(), "eima/test/sensor/arm.pose");
            arrived += 1;
        }
        assert!((40..=50).contains(&arrived), "{arrived} of 50 telemetry messages arrived");
    }

    /// The Python client of the integration tests (eclipse-zenoh 1.10.2) against this node: run with
    /// `EIMA_ZENOH_PYTHONPATH=DIR cargo test -p eima-runtime --features zenoh -- --ignored python_client`,
    /// DIR holding `pip install --no-deps --only-binary :all: --target DIR eclipse-zenoh==1.10.2`.
    #[test]
    #[ignore = "needs the Python package eclipse-zenoh==1.10.2 in EIMA_ZENOH_PYTHONPATH"]
    fn python_client() {
        use std::io::{BufRead, BufReader};
        use std::process::{Command, Stdio};
        let python_path = std::env::var("EIMA_ZENOH_PYTHONPATH").expect("EIMA_ZENOH_PYTHONPATH");
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/clients/zenoh_client.py");
        let client = |args: &[&str]| {
            let mut command = Command::new("python3");
            command.arg(script).args(args).env("PYTHONPATH", &python_path);
            command
        };
        // Two servers; a submit is answered at once, its outcome published by this thread.
        let (submitted, submissions) = std::sync::mpsc::channel::<String>();
        let mut nodes = HashMap::new();
        let mut endpoints = Vec::new();
        for robot in ["alpha", "beta"] {
            let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
            let endpoint = format!("tcp/127.0.0.1:{port}");
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("zenoh.json5");
            let config = format!(
                r#"{{ mode: "peer", listen: {{ endpoints: ["{endpoint}"] }}, scouting: {{ multicast: {{ enabled: false }} }} }}"#
            );
            std::fs::write(&path, config).unwrap();
            let submitted = Mutex::new(submitted.clone());
            let handler: Handler = Arc::new(move |request| {
                if request["cmd"] == "submit" {
                    submitted.lock().unwrap().send(robot.to_owned()).unwrap();
                }
                json!({"ok": true, "robot": robot, "echo": request})
            });
            nodes.insert(robot.to_owned(), ZenohNode::open(Some(&path), robot, handler).unwrap());
            endpoints.push(endpoint);
        }
        let publish_outcomes = |count: usize| {
            for _ in 0..count {
                let robot = submissions.recv_timeout(Duration::from_secs(20)).expect("a submit");
                let node = &nodes[&robot];
                node.publish_event(&json!({"event": "state", "state": "running"}));
                node.publish_event(&json!({"event": "outcome", "outcome": "success", "robot": robot}));
            }
        };

        let output = client(&[&endpoints[0], "alpha", "status", r#"{"verbose": true}"#]).output().unwrap();
        assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
        let reply: Value = serde_json::from_slice(&output.stdout).unwrap();
        assert_eq!(reply, json!({"ok": true, "robot": "alpha", "echo": {"verbose": true, "cmd": "status"}}));
        let output = client(&[&endpoints[0], "alpha", "reset", "{oops"]).output().unwrap();
        let reply: Value = serde_json::from_slice(&output.stdout).unwrap();
        assert_eq!(reply["ok"], json!(false), "{reply}");

        // --events: ready once it says so on stderr.
        let mut watcher = client(&[&endpoints[1], "beta", "--events", "20", "--until-outcomes", "1"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut stderr = BufReader::new(watcher.stderr.take().unwrap());
        let mut line = String::new();
        stderr.read_line(&mut line).unwrap();
        assert_eq!(line.trim(), "zenoh_client: subscribed");
        nodes["beta"].publish_event(&json!({"event": "outcome", "outcome": "failure"}));
        let output = watcher.wait_with_output().unwrap();
        assert!(output.status.success());
        assert_eq!(String::from_utf8(output.stdout).unwrap(), "{\"event\":\"outcome\",\"outcome\":\"failure\"}\n");

        // One client, two servers: a submit to each, then both outcomes.
        let both = endpoints.join(",");
        let driver = client(&[&both, "--robots", "alpha,beta", "submit", r#"{"action": "pick"}"#, "--outcomes", "20"])
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        publish_outcomes(2);
        let output = driver.wait_with_output().unwrap();
        let lines: Vec<Value> =
            String::from_utf8(output.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        assert!(output.status.success(), "{lines:?}");
        for robot in ["alpha", "beta"] {
            assert!(lines.iter().any(|l| l["robot"] == robot && l["reply"]["ok"] == json!(true)), "{lines:?}");
            assert!(lines.iter().any(|l| l["robot"] == robot && l["event"]["outcome"] == "success"), "{lines:?}");
        }
    }

    #[test]
    fn serves_on_a_unix_socket() {
        let dir = tempfile::tempdir().unwrap();
        let endpoint = format!("unixsock-stream/{}", dir.path().join("eima.sock").display());
        let path = dir.path().join("zenoh.json5");
        let config = format!(
            r#"{{ mode: "peer", listen: {{ endpoints: ["{endpoint}"] }}, scouting: {{ multicast: {{ enabled: false }} }} }}"#
        );
        std::fs::write(&path, config).unwrap();
        let _node =
            ZenohNode::open(Some(&path), "test", Arc::new(|request| json!({"ok": true, "echo": request}))).unwrap();
        let mut client = zenoh::Config::default();
        client.insert_json5("mode", r#""client""#).unwrap();
        client.insert_json5("connect/endpoints", &serde_json::to_string(&[&endpoint]).unwrap()).unwrap();
        client.insert_json5("scouting/multicast/enabled", "false").unwrap();
        let client = zenoh::open(client).wait().unwrap();
        assert_eq!(get(&client, "eima/test/reset", b"{}"), json!({"ok": true, "echo": {"cmd": "reset"}}));
    }

    #[test]
    fn refuses_bad_robot_names_and_configs() {
        let handler: Handler = Arc::new(|request| request);
        for robot in ["", "a/b", "*", "arm$", "a?b", "a#b"] {
            let error = ZenohNode::open(None, robot, handler.clone()).err().expect("refused");
            assert!(matches!(error, ZenohError::Robot { .. }), "{robot:?}: {error}");
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("broken.json5");
        std::fs::write(&path, "{ mode: ").unwrap();
        let error = ZenohNode::open(Some(&path), "test", handler).err().expect("refused");
        assert!(matches!(error, ZenohError::Config { .. }), "{error}");
        assert!(error.to_string().contains("broken.json5"), "{error}");
    }

    #[test]
    fn reads_requests() {
        assert_eq!(request(None, "status").unwrap(), json!({"cmd": "status"}));
        assert_eq!(request(Some(b"  \n"), "reset").unwrap(), json!({"cmd": "reset"}));
        assert!(request(Some(b"\xff"), "submit").is_err());
        assert!(request(Some(b"42"), "submit").is_err());
        assert_eq!(interval_ns(50.0), 20_000_000);
        assert_eq!(interval_ns(0.0), u64::MAX);
    }
}
