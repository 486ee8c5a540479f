use std::{
    io::{BufRead, BufReader, Write},
    os::unix::net::UnixStream,
    path::{Path, PathBuf},
    process::{Child, Stdio},
    time::{Duration, Instant},
};

use serde_json::{Value, json};

use crate::support::{Run, eima, repo, with_fixture};

/// An `eima serve` process, killed if a test ends without stopping it.
pub struct Served {
    child: Option<Child>,
    pub socket: PathBuf,
}

impl Served {
    /// Starts `eima serve --manifest M --control DIR/s.sock [extra…]` and
    /// waits until its socket answers.
    pub fn start(dir: &Path, manifest: &Path, extra: &[&str]) -> Served {
        let socket = dir.join("s.sock");
        let child = eima()
            .arg("serve")
            .arg("--manifest")
            .arg(manifest)
            .arg("--control")
            .arg(&socket)
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut served = Served { child: Some(child), socket };
        let until = Instant::now() + Duration::from_secs(20);
        while UnixStream::connect(&served.socket).is_err() {
            if let Some(status) = served.child.as_mut().unwrap().try_wait().unwrap() {
                let out: Run = served.child.take().unwrap().wait_with_output().unwrap().into();
                panic!("eima serve ended ({status}) before serving: {}", out.stderr);
            }
            assert!(Instant::now() < until, "eima serve did not open its socket");
            std::thread::sleep(Duration::from_millis(20));
        }
        served
    }

    pub fn client(&self) -> Client {
        Client::connect(&self.socket)
    }

    /// Sends SIGTERM and waits (at most `limit`) for the exit.
    pub fn terminate(self, limit: Duration) -> Run {
        let pid = self.child.as_ref().unwrap().id();
        // SAFETY: `kill` with a child's pid and a signal number.
        unsafe { libc::kill(pid as libc::pid_t, libc::SIGTERM) };
        self.wait(limit)
    }

    /// Waits (at most `limit`) for the server to end.
    pub fn wait(mut self, limit: Duration) -> Run {
        let mut child = self.child.take().unwrap();
        let until = Instant::now() + limit;
        while child.try_wait().unwrap().is_none() {
            if Instant::now() > until {
                let _ = child.kill();
                let out: Run = child.wait_with_output().unwrap().into();
                panic!("eima serve still ran {limit:?} after it was due to end: {}", out.stderr);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        child.wait_with_output().unwrap().into()
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// One connection to a server's socket: JSON lines.
pub struct Client {
    pub reader: BufReader<UnixStream>,
    writer: UnixStream,
    /// Events read while waiting for replies.
    pub events: Vec<Value>,
}

impl Client {
    pub fn connect(socket: &Path) -> Client {
        let stream = UnixStream::connect(socket).unwrap();
        stream.set_read_timeout(Some(Duration::from_secs(120))).unwrap();
        Client { writer: stream.try_clone().unwrap(), reader: BufReader::new(stream), events: Vec::new() }
    }

    pub fn send_raw(&mut self, bytes: &[u8]) {
        self.writer.write_all(bytes).unwrap();
    }

    fn line(&mut self) -> Value {
        let mut line = String::new();
        let n = self.reader.read_line(&mut line).unwrap();
        assert!(n > 0, "the server closed the connection");
        serde_json::from_str(&line).unwrap_or_else(|e| panic!("{e}: {line}"))
    }

    /// The next reply (events kept in `events`).
    pub fn reply(&mut self) -> Value {
        loop {
            let v = self.line();
            if v.get("ok").is_some() {
                return v;
            }
            self.events.push(v);
        }
    }

    pub fn request(&mut self, request: Value) -> Value {
        self.send_raw(format!("{request}\n").as_bytes());
        self.reply()
    }

    /// Submits the action file `action` (relative to the repository) as text; its id.
    pub fn submit(&mut self, action: &str, extra: Value) -> u64 {
        let text = std::fs::read_to_string(repo().join(action)).unwrap();
        let mut request = json!({"cmd": "submit", "action": text});
        for (k, v) in extra.as_object().unwrap() {
            request[k] = v.clone();
        }
        let reply = self.request(request);
        assert_eq!(reply["ok"], true, "{reply}");
        reply["id"].as_u64().unwrap()
    }

    /// Waits for the outcome event of action `id` (the connection subscribed).
    pub fn outcome(&mut self, id: u64) -> Value {
        let e = self.ended(id);
        assert_eq!(e["event"], "outcome", "{e}");
        e
    }

    /// Waits for the event that ends action `id`: its outcome, or its cancellation.
    pub fn ended(&mut self, id: u64) -> Value {
        loop {
            let end = |e: &Value| (e["event"] == "outcome" || e["event"] == "cancelled") && e["id"] == id;
            if let Some(k) = self.events.iter().position(end) {
                return self.events[k].clone();
            }
            let v = self.line();
            self.events.push(v);
        }
    }
}

fn melfa() -> PathBuf {
    repo().join("manifests/melfa_rv3sb_pg70.toml")
}

fn scenario(name: &str) -> String {
    repo().join("scenarios").join(name).display().to_string()
}

/// The object's position as the report's first state was entered, and at the end of the run.
fn object_at_start(report: &Value) -> Vec<f64> {
    let first = &report["state_poses"][0]["objects"][0]["position"];
    first.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

/// The issue's own test: the drivers start once across N actions, the
/// simulated world persists between them (the bottle stays where the
/// pick-and-place put it, 20 cm to the side, so the same action run again
/// finds nothing to grasp and fails), and `reset` restores the scenario
/// (the bottle back, the drivers started a second time, the action succeeds).
#[test]
fn the_drivers_start_once_across_actions_and_the_world_persists_until_reset() {
    let dir = tempfile::tempdir().unwrap();
    let s = scenario("bottle.toml");
    let records = dir.path().join("records").display().to_string();
    let server =
        Served::start(dir.path(), &melfa(), &["--scenario", &s, "--clock", "lockstep", "--record-dir", &records]);
    let mut c = server.client();
    assert_eq!(c.request(json!({"cmd": "subscribe"}))["ok"], true);
    let first = c.submit("actions/pick_and_place.xml", json!({"poses": true}));
    let second = c.submit("actions/pick_and_place.xml", json!({"poses": true}));
    let (a, b) = (c.outcome(first), c.outcome(second));
    assert_eq!(a["result"], "success", "{a}");
    let placed = object_at_start(&b["report"]);
    // The first action found the bottle where the scenario put it …
    assert_eq!(object_at_start(&a["report"])[..2], [0.45, 0.0]);
    // … the second where the first left it: 20 cm to the side.
    assert!((placed[1] - 0.20).abs() < 0.01 && (placed[0] - 0.45).abs() < 0.01, "{placed:?}");
    assert_eq!(b["result"], "failure", "nothing to grasp where the action believes the bottle: {}", b["final_state"]);
    let status = c.request(json!({"cmd": "status"}));
    assert_eq!(status["driver_starts"], 1, "{status}");
    // The session's clock went on: the second run started where the first ended.
    let (ta, tb) = (a["report"]["sim_time_s"].as_f64().unwrap(), b["report"]["sim_time_s"].as_f64().unwrap());
    assert!(status["session_time_s"].as_f64().unwrap() >= ta + tb, "{status}");
    // Each report reads as `eima run`'s: times from the run's own start.
    assert_eq!(b["report"]["states"][0]["entered_at"], 0.0);
    // The second action's recording (read by the `mcap` package) lies on the
    // session's clock from that action's start (its first state), but for the
    // latest samples it started with, each at the time it was measured.
    const TIMES: &str = "import json, sys\nfrom mcap.reader import make_reader\n\
        t = [(c.topic, m.log_time) for _, c, m in make_reader(open(sys.argv[1], 'rb')).iter_messages()]\n\
        print(json.dumps({'min': min(x for _, x in t), 'state': next(x for k, x in t if k == '/state')}))";
    let times = crate::support::python_mcap(TIMES, &Path::new(&records).join(format!("{second}.mcap")));
    let (first, state) = (times["min"].as_f64().unwrap() / 1e9, times["state"].as_f64().unwrap() / 1e9);
    assert!((state - ta).abs() < 0.01, "{times} vs the first action's {ta} s");
    assert!(first <= state && first > state - 0.1, "{times}");

    assert_eq!(c.request(json!({"cmd": "reset"}))["ok"], true);
    let third = c.submit("actions/pick_and_place.xml", json!({"poses": true}));
    let t = c.outcome(third);
    assert_eq!(t["result"], "success", "{t}");
    assert_eq!(object_at_start(&t["report"])[..2], [0.45, 0.0]);
    assert_eq!(c.request(json!({"cmd": "status"}))["driver_starts"], 2);

    // Its events, in order: queued, started, every state, the outcome.
    let mine: Vec<&Value> = c.events.iter().filter(|e| e["id"] == third).collect();
    let kinds: Vec<&str> = mine.iter().map(|e| e["event"].as_str().unwrap()).collect();
    assert_eq!(kinds.first(), Some(&"queued"), "{kinds:?}");
    assert_eq!(kinds.last(), Some(&"outcome"), "{kinds:?}");
    let states: Vec<&str> =
        mine.iter().filter(|e| e["event"] == "state").map(|e| e["state"].as_str().unwrap()).collect();
    let reported: Vec<&str> =
        t["report"]["states"].as_array().unwrap().iter().map(|s| s["name"].as_str().unwrap()).collect();
    assert_eq!(states, reported);

    let out = server.terminate(Duration::from_secs(10));
    assert_eq!(out.code, 0, "{}", out.stderr);
}

/// A submit's object overrides reset the world with them first: the heavy
/// bottle (3× the belief) slips; and an override naming no object is refused.
#[test]
fn object_overrides_change_the_world_of_one_action() {
    let dir = tempfile::tempdir().unwrap();
    let s = scenario("bottle.toml");
    let server = Served::start(dir.path(), &melfa(), &["--scenario", &s, "--clock", "lockstep"]);
    let mut c = server.client();
    c.request(json!({"cmd": "subscribe"}));
    let heavy = c.submit("actions/grasp_lift.xml", json!({"objects": [{"name": "bottle", "mass": 1.5}]}));
    let o = c.outcome(heavy);
    assert_eq!(o["result"], "failure", "{o}");
    assert!(o["report"]["states"].as_array().unwrap().iter().any(|s| s["via"][0] == "grasp_lost"), "{o}");
    let text = std::fs::read_to_string(repo().join("actions/grasp_lift.xml")).unwrap();
    let r = c.request(json!({"cmd": "submit", "action": text, "objects": [{"name": "botle", "mass": 1.0}]}));
    assert_eq!(r["ok"], false);
    assert!(r["error"].as_str().unwrap().contains("no object `botle` (it has: bottle)"), "{r}");
    let r = c.request(json!({"cmd": "submit", "action": text, "objects": [{"name": "bottle", "weight": 1.0}]}));
    assert!(r["error"].as_str().unwrap().contains("unknown key `weight`"), "{r}");
}

/// Bad requests are answered with an error and change nothing: not JSON,
/// no `cmd`, an unknown `cmd`, an invalid action (its diagnostics), and a
/// request over 17 MiB (the connection closed); an action at DESIGN.md's
/// 16 MiB limit still fits. On the realtime clock the robot holds all the
/// while: the server says `holding`, and the tool has not moved.
#[test]
fn malformed_and_oversized_requests_get_errors_while_the_robot_keeps_holding() {
    let dir = tempfile::tempdir().unwrap();
    let s = scenario("bottle.toml");
    let server = Served::start(dir.path(), &melfa(), &["--scenario", &s]);
    let mut c = server.client();
    for (bad, needle) in [
        ("{not json\n", "not JSON"),
        ("[1, 2]\n", "a request is a JSON object"),
        ("{\"command\": \"status\"}\n", "with `cmd`"),
        ("{\"cmd\": \"stauts\"}\n", "unknown cmd `stauts` (did you mean `status`?)"),
        ("{\"cmd\": \"submit\", \"action\": \"<statemachine>\"}\n", "is not a valid action"),
        ("{\"cmd\": \"set_attribute\", \"state\": \"grasp\"}\n", "no action is running"),
    ] {
        c.send_raw(bad.as_bytes());
        let r = c.reply();
        assert_eq!(r["ok"], false, "{bad}: {r}");
        assert!(r["error"].as_str().unwrap().contains(needle), "{bad}: {r}");
    }
    let status = c.request(json!({"cmd": "status"}));
    assert_eq!(status["phase"], "holding", "{status}");
    assert_eq!(status["clock"], "realtime");
    // Held: an action now starts where the arm was left, at home.
    c.request(json!({"cmd": "subscribe"}));
    let id = c.submit("actions/grasp_lift.xml", json!({"poses": true}));
    let o = c.outcome(id);
    // (its outcome on a loaded 2-core machine's realtime clock is not the point)
    assert_ne!(o["result"], "fault", "{o}");
    let fresh: Run = eima()
        .args(["run", "--json", "--poses", "--manifest"])
        .arg(melfa())
        .arg(repo().join("actions/grasp_lift.xml"))
        .args(["--scenario", &s])
        .output()
        .unwrap()
        .into();
    let fresh: Value = serde_json::from_str(&fresh.stdout).unwrap();
    let point = |v: &Value| -> Vec<f64> { v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect() };
    let (held, home) = (point(&o["report"]["state_poses"][0]["tool"]), point(&fresh["state_poses"][0]["tool"]));
    let moved = held.iter().zip(&home).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt();
    assert!(moved < 1e-4, "the tool moved {moved} m while the server held: {held:?} vs {home:?}");

    // An action padded to 16 MiB with a comment: accepted (and aborted).
    let text = std::fs::read_to_string(repo().join("actions/grasp_lift.xml")).unwrap();
    let pad = 16 * 1024 * 1024 - text.len() - 16;
    let big = text.replacen("<statemachine", &format!("<!--{}-->\n<statemachine", "x".repeat(pad)), 1);
    assert!(big.len() <= 16 * 1024 * 1024);
    let r = c.request(json!({"cmd": "submit", "action": big}));
    assert_eq!(r["ok"], true, "an action at the 16 MiB limit: {}", r["error"]);
    let id = r["id"].as_u64().unwrap();
    let r = c.request(json!({"cmd": "abort", "id": id}));
    assert_eq!(r["ok"], true, "{r}");
    // Taken off the queue, or stopped if it had begun.
    c.ended(id);

    // Over 17 MiB: an error, the connection closed; the server goes on.
    let mut big = Client::connect(&server.socket);
    let over = format!("{{\"cmd\": \"submit\", \"action\": \"{}\"}}\n", "x".repeat(17 * 1024 * 1024 + 10));
    // The server stops reading at the limit: the rest may not be taken.
    let _ = big.writer.write_all(over.as_bytes());
    let r = big.reply();
    assert!(r["error"].as_str().unwrap().contains("longer than 17 MiB"), "{r}");
    let status = c.request(json!({"cmd": "status"}));
    assert_eq!(status["ok"], true, "{status}");
    assert_ne!(status["phase"], "faulted", "{status}");
    let out = server.terminate(Duration::from_secs(10));
    assert_eq!(out.code, 0, "{}", out.stderr);
}

/// SIGTERM during an action (realtime): the action is aborted safely, its
/// report written (a failure: aborted), the drivers stopped, exit 0. Before
/// it, `set_attribute` reaches the running action's states.
#[test]
fn sigterm_during_an_action_ends_it_safely_with_the_report_written() {
    let dir = tempfile::tempdir().unwrap();
    let s = scenario("bottle.toml");
    let reports = dir.path().join("reports");
    let r = reports.display().to_string();
    let server = Served::start(dir.path(), &melfa(), &["--scenario", &s, "--report-dir", &r]);
    let mut c = server.client();
    c.request(json!({"cmd": "subscribe"}));
    let id = c.submit("actions/pick_and_place.xml", json!({}));
    // Into the action: its second state.
    let until = Instant::now() + Duration::from_secs(30);
    while !c.events.iter().any(|e| e["event"] == "state" && e["id"] == id && e["state"] != "approach") {
        assert!(Instant::now() < until, "no state change: {:?}", c.events);
        let v = c.line();
        c.events.push(v);
    }
    // While it runs, the slow interface reaches its states (checked off the control thread).
    let set = |name: &str| {
        json!({"cmd": "set_attribute", "state": "lift_and_move", "component": "common.cartesian_move_to_pose",
               "name": name, "value": 0.05})
    };
    let r = c.request(set("max_linear_speed"));
    assert_eq!(r["ok"], true, "{r}");
    let r = c.request(set("max_speed"));
    assert!(r["error"].as_str().unwrap().contains("has no attribute `max_speed`"), "{r}");
    let queued = c.submit("actions/grasp_lift.xml", json!({}));
    let out = server.terminate(Duration::from_secs(10));
    assert_eq!(out.code, 0, "{}", out.stderr);
    // The queue was dropped, and each job said so before the server ended.
    let mut rest = String::new();
    let _ = std::io::Read::read_to_string(&mut c.reader, &mut rest);
    let cancelled = rest
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .any(|e| e["event"] == "cancelled" && e["id"] == queued);
    assert!(cancelled || c.events.iter().any(|e| e["event"] == "cancelled" && e["id"] == queued), "{rest}");
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(reports.join(format!("{id}.json"))).unwrap()).unwrap();
    assert_eq!(report["result"], "failure", "{report}");
    assert!(report["stopped"].as_str().unwrap().contains("aborted"), "{report}");
    assert!(report["sim_time_s"].as_f64().unwrap() > 0.0);
}

/// A fault in an action stops it safely and is reported; the server then
/// refuses new actions until `reset` (and keeps answering).
#[test]
fn after_a_fault_the_server_waits_for_reset() {
    let dir = tempfile::tempdir().unwrap();
    let panics = "id = \"fixture.panic_in_step\"\npriority = 0\nattributes = { after = 5 }";
    let m =
        with_fixture(dir.path(), "tests/fixtures/manifests/test_platform.toml", "movement = \"guarded\"", panics, "");
    let server = Served::start(dir.path(), &m, &["--clock", "lockstep"]);
    let mut c = server.client();
    c.request(json!({"cmd": "subscribe"}));
    let id = c.submit("actions/grasp_lift.xml", json!({}));
    let o = c.outcome(id);
    assert_eq!(o["result"], "fault", "{o}");
    assert_eq!(o["report"]["fault"]["component"], "fixture.panic_in_step");
    let status = c.request(json!({"cmd": "status"}));
    assert_eq!(status["phase"], "faulted", "{status}");
    assert!(status["fault"].as_str().unwrap().contains("fixture.panic_in_step"), "{status}");
    let text = std::fs::read_to_string(repo().join("actions/grasp_lift.xml")).unwrap();
    let r = c.request(json!({"cmd": "submit", "action": text}));
    assert!(r["error"].as_str().unwrap().contains("send `reset` first"), "{r}");
    assert_eq!(c.request(json!({"cmd": "reset"}))["ok"], true);
    assert_eq!(c.request(json!({"cmd": "status"}))["phase"], "idle");
    let out = server.terminate(Duration::from_secs(10));
    assert_eq!(out.code, 0, "{}", out.stderr);
}

/// A plugin call that never returns ends the server: the report written,
/// exit 70.
#[test]
fn a_stuck_call_ends_the_server_with_its_report() {
    let dir = tempfile::tempdir().unwrap();
    let m = crate::support::hanging(dir.path(), "");
    let reports = dir.path().join("reports");
    let r = reports.display().to_string();
    let server = Served::start(dir.path(), &m, &["--clock", "lockstep", "--report-dir", &r]);
    let mut c = server.client();
    let id = c.submit("actions/grasp_lift.xml", json!({}));
    let out = server.wait(Duration::from_secs(20));
    assert_eq!(out.code, 70, "{}", out.stderr);
    assert!(out.stderr.contains("did not return within 1000 ms"), "{}", out.stderr);
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(reports.join(format!("{id}.json"))).unwrap()).unwrap();
    assert_eq!(report["result"], "fault");
    assert_eq!(report["fault"]["stuck"], true);
}

/// `eima submit --wait` and `eima status`, the command-line client.
#[test]
fn eima_submit_waits_for_the_outcome_and_exits_as_run_would() {
    let dir = tempfile::tempdir().unwrap();
    let s = scenario("heavy_bottle.toml");
    let server = Served::start(dir.path(), &melfa(), &["--scenario", &s, "--clock", "lockstep"]);
    let socket = server.socket.clone();
    let action = repo().join("actions/grasp_lift.xml");
    let r: Run = eima().arg("submit").arg(&socket).arg(&action).arg("--wait").arg("--json").output().unwrap().into();
    assert_eq!(r.code, 1, "the heavy bottle slips: {}", r.stderr);
    let report: Value = serde_json::from_str(&r.stdout).unwrap();
    assert_eq!(report["result"], "failure");
    let r: Run = eima().arg("status").arg(&socket).output().unwrap().into();
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert!(r.stdout.starts_with("melfa_rv3sb_pg70 (melfa_rv3sb_pg70, lockstep clock): idle"), "{}", r.stdout);
    let r: Run = eima().arg("status").arg(&socket).arg("--id").arg("1").arg("--json").output().unwrap().into();
    let v: Value = serde_json::from_str(&r.stdout).unwrap();
    assert_eq!(v["result"], "failure");
    let bad = dir.path().join("bad.xml");
    std::fs::write(&bad, "<statemachine name=\"x\" initial=\"nowhere\"></statemachine>").unwrap();
    let r: Run = eima().arg("submit").arg(&socket).arg(&bad).output().unwrap().into();
    assert_eq!(r.code, 65, "{}", r.stderr);
    let r: Run = eima().arg("status").arg(dir.path().join("nobody.sock")).output().unwrap().into();
    assert_eq!(r.code, 74, "{}", r.stderr);
    assert!(r.stderr.contains("is `eima serve --control"), "{}", r.stderr);
}

/// A free TCP port on localhost (bound, read, released).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// The live view, checked by a client of other people's making: a Python
/// `websockets` client speaking foxglove.websocket.v1
/// (`runtime/tests/clients/foxglove_subscribe.py`) subscribes to `/state`
/// and receives each state the action enters, in order, as the report
/// gives them; the server's status counts the client.
#[test]
fn a_foxglove_websocket_client_receives_the_state_changes_live() {
    let dir = tempfile::tempdir().unwrap();
    let s = scenario("heavy_bottle.toml");
    let port = free_port().to_string();
    let addr = format!("127.0.0.1:{port}");
    let server = Served::start(dir.path(), &melfa(), &["--scenario", &s, "--clock", "lockstep", "--foxglove", &addr]);
    let mut c = server.client();
    c.request(json!({"cmd": "subscribe"}));
    // A first action advertises the topics.
    let first = c.submit("actions/grasp_lift.xml", json!({}));
    let first = c.outcome(first)["report"].clone();
    let expected: Vec<String> =
        first["states"].as_array().unwrap().iter().map(|s| s["name"].as_str().unwrap().to_owned()).collect();
    c.request(json!({"cmd": "reset"}));
    let script = repo().join("runtime/tests/clients/foxglove_subscribe.py");
    let client = crate::support::python()
        .arg(&script)
        .arg(format!("ws://{addr}"))
        .arg("/state")
        .arg("60")
        .arg(expected.len().to_string())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Connected (and, a moment later, subscribed): then the action.
    let until = Instant::now() + Duration::from_secs(30);
    while c.request(json!({"cmd": "status"}))["foxglove"]["clients"] != 1 {
        assert!(Instant::now() < until, "the client did not connect");
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(500));
    let second = c.submit("actions/grasp_lift.xml", json!({}));
    let report = c.outcome(second)["report"].clone();
    let out = client.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let got: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(got["server"], "eima melfa_rv3sb_pg70");
    let topics: Vec<&str> = got["topics"].as_array().unwrap().iter().map(|t| t.as_str().unwrap()).collect();
    for t in ["/state", "/sensor/arm.pose", "/command/arm", "/tf", "/scene/objects"] {
        assert!(topics.contains(&t), "{t} not advertised: {topics:?}");
    }
    let states: Vec<&str> =
        got["messages"].as_array().unwrap().iter().map(|m| m["payload"]["state"].as_str().unwrap()).collect();
    let reported: Vec<&str> =
        report["states"].as_array().unwrap().iter().map(|s| s["name"].as_str().unwrap()).collect();
    assert_eq!(states, reported);
    // Log times are the session's clock, which the reset started again.
    assert_eq!(got["messages"][0]["log_time_ns"], 0, "{got}");
}
