//! `eima serve --manifest M.toml [--scenario S.toml] --control SOCKET …`: the
//! long-lived runtime (`eima_runtime::serve`), and its command-line client,
//! `eima submit SOCKET ACTION.xml` and `eima status SOCKET`.

use std::{
    io::{BufRead, BufReader, Write},
    os::unix::net::UnixStream,
    path::PathBuf,
    sync::{
        Arc,
        atomic::{AtomicBool, Ordering},
    },
    time::Duration,
};

use eima_runtime::{
    Manifest, Registry, SearchPath,
    exec::Clock,
    exit,
    live::foxglove::FoxgloveServer,
    scenario::Scenario,
    serve::{ServeEnd, ServeOptions, Server, socket},
};
use serde_json::{Value, json};

use super::{Failure, plugins::manifest_failure, print_json, print_text, run::scenario_failure};

#[derive(Debug, clap::Args)]
pub struct ServeArgs {
    /// The platform manifest (TOML).
    #[arg(long, short)]
    manifest: PathBuf,
    /// The true world to simulate (TOML), whole: every object and obstacle
    /// (the table too). Without it the simulated world is empty but for the robot.
    #[arg(long, value_name = "S.toml")]
    scenario: Option<PathBuf>,
    /// Serve the control protocol (JSON lines) on this Unix socket.
    #[arg(long, value_name = "SOCKET", required_unless_present = "zenoh_config")]
    control: Option<PathBuf>,
    /// Serve the control protocol, the events and the telemetry over Zenoh
    /// too (`eima/<robot>/…`), configured by this file (zenoh's JSON5: mode,
    /// listen and connect endpoints, scouting). Needs an eima built with the
    /// `zenoh` feature.
    #[arg(long, value_name = "F.json5")]
    zenoh_config: Option<PathBuf>,
    /// `realtime` (default): at the control rate, the arm held still
    /// between actions. `lockstep`: as fast as possible, the simulation
    /// advancing only while an action runs.
    #[arg(long, value_enum, default_value_t = super::run::ClockArg::Realtime)]
    clock: super::run::ClockArg,
    /// The robot's name in the protocol (default: the platform's).
    #[arg(long)]
    robot: Option<String>,
    /// Write each action's report here, as `<id>.json`.
    #[arg(long, value_name = "DIR")]
    report_dir: Option<PathBuf>,
    /// Record each action here, as `<id>.mcap`.
    #[arg(long, value_name = "DIR")]
    record_dir: Option<PathBuf>,
    /// Stream the recordings' topics live to Foxglove or Lichtblick: a
    /// foxglove.websocket.v1 server at this address (e.g. 127.0.0.1:8765).
    #[arg(long, value_name = "HOST:PORT")]
    foxglove: Option<String>,
}

/// Set by SIGINT and SIGTERM.
static SIGNALLED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    // Async-signal-safe: one atomic store.
    SIGNALLED.store(true, Ordering::Release);
}

/// Routes SIGINT and SIGTERM to [`SIGNALLED`].
fn catch_signals() -> Result<(), Failure> {
    for signal in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: `on_signal` is an `extern "C" fn(c_int)` that only stores
        // to an atomic, which is async-signal-safe; `signal` has no other
        // precondition.
        let previous = unsafe { libc::signal(signal, on_signal as *const () as libc::sighandler_t) };
        if previous == libc::SIG_ERR {
            return Err(Failure::new(exit::IO_ERROR, "cannot catch SIGINT/SIGTERM"));
        }
    }
    Ok(())
}

pub fn serve(args: &ServeArgs) -> Result<u8, Failure> {
    let manifest = Manifest::from_path(&args.manifest).map_err(manifest_failure)?;
    let registry = Registry::load(&manifest.bundles, &SearchPath::new(&manifest.dir))
        .map_err(|e| Failure::many(exit::CONFIG_ERROR, e.0))?;
    // The scenario is the whole world: no action's beliefs fill it in.
    let scenario =
        args.scenario.as_deref().map(Scenario::whole_world_from_path).transpose().map_err(scenario_failure)?;
    if scenario.is_none() {
        tracing::warn!("no --scenario: the simulated world holds no objects and no table");
    }
    for dir in [&args.report_dir, &args.record_dir].into_iter().flatten() {
        std::fs::create_dir_all(dir).map_err(|e| Failure::new(exit::IO_ERROR, format!("{}: {e}", dir.display())))?;
    }
    let options = ServeOptions {
        clock: match args.clock {
            super::run::ClockArg::Lockstep => Clock::Lockstep,
            super::run::ClockArg::Realtime => Clock::Realtime,
        },
        robot: args.robot.clone(),
        report_dir: args.report_dir.clone(),
        record_dir: args.record_dir.clone(),
        ..ServeOptions::default()
    };
    catch_signals()?;
    let server = Server::start(manifest, registry, scenario, options).map_err(|e| Failure::new(exit::FAULT, e))?;
    // The drivers run from here: a transport that cannot open stops them
    // before the error is given.
    let (_socket, _zenoh) = match open_transports(&server, args) {
        Ok(opened) => opened,
        Err(failure) => {
            server.shutdown();
            let _ = server.run();
            return Err(failure);
        }
    };
    let watcher = server.clone();
    std::thread::spawn(move || {
        while !SIGNALLED.load(Ordering::Acquire) {
            std::thread::sleep(Duration::from_millis(20));
        }
        tracing::info!("signalled: shutting down");
        watcher.shutdown();
    });
    let on: Vec<String> = (args.control.iter().map(|p| p.display().to_string()))
        .chain(args.zenoh_config.iter().map(|_| format!("zenoh eima/{}/…", server.robot())))
        .collect();
    eprintln!("eima serve: `{}` ready on {}", server.robot(), on.join(" and "));
    match server.run() {
        ServeEnd::Shutdown => Ok(exit::SUCCESS),
        ServeEnd::Fault(why) => Err(Failure::new(exit::FAULT, format!("the server stopped: {why}"))),
    }
}

/// What serves a server while it runs: its socket and its Zenoh node.
type Transports = (Option<socket::SocketGuard>, Option<zenoh::Node>);

/// The server's socket, its Zenoh node and its live view, as asked.
fn open_transports(server: &Server, args: &ServeArgs) -> Result<Transports, Failure> {
    let socket = match &args.control {
        Some(path) => Some(socket::serve(server, path).map_err(|e| Failure::new(exit::USAGE, e))?),
        None => None,
    };
    let node = match &args.zenoh_config {
        Some(config) => Some(zenoh::open(server, config)?),
        None => None,
    };
    if let Some(addr) = &args.foxglove {
        let fox = FoxgloveServer::start(addr, &format!("eima {}", server.robot()))
            .map_err(|e| Failure::new(exit::USAGE, e))?;
        let at = fox.local_addr();
        eprintln!("eima serve: the live view on ws://{at} (Foxglove: open a connection, Foxglove WebSocket)");
        server.add_live(Arc::new(fox.clone()));
        server.add_status(
            "foxglove",
            Box::new(
                move || json!({"address": format!("ws://{at}"), "clients": fox.clients(), "dropped": fox.dropped()}),
            ),
        );
    }
    Ok((socket, node))
}

#[derive(Debug, clap::Args)]
pub struct SubmitArgs {
    /// The server's control socket.
    socket: PathBuf,
    /// The abstract action (XML): read here, sent as text.
    action: PathBuf,
    /// Wait for the action's outcome: print its report, exit as `eima run` would (0, 1, 70).
    #[arg(long)]
    wait: bool,
    /// Give in the report where the tool and each object were as each state was first entered.
    #[arg(long)]
    poses: bool,
    /// Print JSON on stdout (the reply, or with --wait the report).
    #[arg(long)]
    json: bool,
}

#[derive(Debug, clap::Args)]
pub struct StatusArgs {
    /// The server's control socket.
    socket: PathBuf,
    /// One action's status and report, by the id `submit` gave.
    #[arg(long)]
    id: Option<u64>,
    /// Print the reply as JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// A connection to a server's socket.
struct Client {
    reader: BufReader<UnixStream>,
    writer: UnixStream,
}

impl Client {
    fn connect(path: &std::path::Path) -> Result<Client, Failure> {
        let stream = UnixStream::connect(path).map_err(|e| {
            Failure::new(
                exit::IO_ERROR,
                format!(
                    "{}: cannot connect ({e}): is `eima serve --control {}` running?",
                    path.display(),
                    path.display()
                ),
            )
        })?;
        let writer = stream.try_clone().map_err(|e| Failure::new(exit::IO_ERROR, e))?;
        Ok(Client { reader: BufReader::new(stream), writer })
    }

    fn send(&mut self, request: &Value) -> Result<(), Failure> {
        let mut line = request.to_string();
        line.push('\n');
        self.writer.write_all(line.as_bytes()).map_err(|e| Failure::new(exit::IO_ERROR, format!("sending: {e}")))
    }

    /// The next line that is a reply (events skipped) or, with `events`, any line.
    fn next(&mut self) -> Result<Value, Failure> {
        let mut line = String::new();
        let n = self.reader.read_line(&mut line).map_err(|e| Failure::new(exit::IO_ERROR, format!("reading: {e}")))?;
        if n == 0 {
            return Err(Failure::new(exit::IO_ERROR, "the server closed the connection"));
        }
        serde_json::from_str(&line).map_err(|e| Failure::new(exit::IO_ERROR, format!("the server sent no JSON: {e}")))
    }

    fn reply(&mut self) -> Result<Value, Failure> {
        loop {
            let v = self.next()?;
            if v.get("ok").is_some() {
                return Ok(v);
            }
        }
    }
}

fn refused(reply: &Value, code: u8) -> Failure {
    let mut errors = vec![reply["error"].as_str().unwrap_or("refused").to_owned()];
    if let Some(d) = reply["diagnostics"].as_array() {
        errors.extend(d.iter().filter_map(|d| d.as_str().map(str::to_owned)));
    }
    Failure::many(code, errors)
}

pub fn submit(args: &SubmitArgs) -> Result<u8, Failure> {
    let text = std::fs::read_to_string(&args.action).map_err(|e| {
        Failure::new(exit::DATA_ERROR, format!("{}: cannot read the action: {e}", args.action.display()))
    })?;
    let mut client = Client::connect(&args.socket)?;
    if args.wait {
        client.send(&json!({"cmd": "subscribe"}))?;
        client.reply()?;
    }
    client.send(&json!({"cmd": "submit", "action": text, "poses": args.poses}))?;
    let reply = client.reply()?;
    if reply["ok"] != true {
        return Err(refused(&reply, exit::DATA_ERROR));
    }
    let id = reply["id"].as_u64().unwrap_or_default();
    if !args.wait {
        if args.json {
            print_json(&reply)?;
        } else {
            print_text(&format!("{id}\n"))?;
        }
        return Ok(exit::SUCCESS);
    }
    loop {
        let v = client.next()?;
        if v["id"].as_u64() != Some(id) {
            continue;
        }
        match v["event"].as_str() {
            Some("outcome") => {
                let report = &v["report"];
                if args.json {
                    print_json(report)?;
                } else {
                    print_text(&format!(
                        "action {id}: {} in `{}`\n",
                        v["result"].as_str().unwrap_or("?"),
                        v["final_state"].as_str().unwrap_or("?")
                    ))?;
                }
                return Ok(match v["result"].as_str() {
                    Some("success") => exit::SUCCESS,
                    Some("failure") => exit::FAILURE,
                    Some("refused") => exit::CONFIG_ERROR,
                    _ => exit::FAULT,
                });
            }
            Some("cancelled") => {
                return Err(Failure::new(exit::FAILURE, format!("action {id} was taken off the queue")));
            }
            _ => {}
        }
    }
}

pub fn status(args: &StatusArgs) -> Result<u8, Failure> {
    let mut client = Client::connect(&args.socket)?;
    let mut request = json!({"cmd": "status"});
    if let Some(id) = args.id {
        request["id"] = json!(id);
    }
    client.send(&request)?;
    let reply = client.reply()?;
    if reply["ok"] != true {
        return Err(refused(&reply, exit::USAGE));
    }
    if args.json {
        print_json(&reply)?;
    } else if args.id.is_some() {
        print_text(&format!(
            "{} {}: {}\n",
            reply["id"],
            reply["action"].as_str().unwrap_or("?"),
            reply["result"].as_str().or(reply["status"].as_str()).unwrap_or("?")
        ))?;
    } else {
        let current = reply
            .get("current")
            .map(|c| format!(", running {} in `{}`", c["id"], c["state"].as_str().unwrap_or("?")))
            .unwrap_or_default();
        print_text(&format!(
            "{} ({}, {} clock): {}{current}; queue {}\n",
            reply["robot"].as_str().unwrap_or("?"),
            reply["platform"].as_str().unwrap_or("?"),
            reply["clock"].as_str().unwrap_or("?"),
            reply["phase"].as_str().unwrap_or("?"),
            reply["queue"]
        ))?;
    }
    Ok(exit::SUCCESS)
}

/// The Zenoh node of a server: its requests answered by the server, its
/// events and telemetry published.
#[cfg(feature = "zenoh")]
mod zenoh {
    use std::sync::{Arc, Mutex};

    use eima_runtime::{exit, live::LiveSink, live::zenoh::ZenohNode, serve::Server};
    use serde_json::json;

    use super::Failure;

    /// The recordings' state, sensor and command topics, to the node's
    /// decimated telemetry (the 3D scene's are for the live view only).
    struct Telemetry {
        node: Arc<ZenohNode>,
        /// Each advertised topic, and whether it is telemetry (told once, when advertised).
        topics: Mutex<Vec<(String, bool)>>,
    }

    impl LiveSink for Telemetry {
        fn advertise(&self, topic: &str, _: &str, _: &str) -> u32 {
            let mut topics = self.topics.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            let at = topics.iter().position(|(t, _)| t == topic).unwrap_or_else(|| {
                let telemetry = topic == "/state" || topic.starts_with("/sensor/") || topic.starts_with("/command/");
                topics.push((topic.to_owned(), telemetry));
                topics.len() - 1
            });
            at as u32
        }

        fn publish(&self, channel: u32, log_time_ns: u64, payload: &[u8]) {
            let topics = self.topics.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            if let Some((topic, true)) = topics.get(channel as usize) {
                self.node.publish_telemetry(topic, log_time_ns, payload);
            }
        }
    }

    pub type Node = Arc<ZenohNode>;

    pub fn open(server: &Server, config: &std::path::Path) -> Result<Node, Failure> {
        let handler = server.clone();
        // Answered on zenoh's own thread: nothing may wait there (a reset
        // is queued and its event says when it is done).
        let answer = move |mut request: serde_json::Value| {
            if request.get("cmd").and_then(|c| c.as_str()) == Some("reset") {
                request["wait"] = json!(false);
            }
            handler.handle(&request)
        };
        let node = ZenohNode::open(Some(config), server.robot(), Arc::new(answer))
            .map_err(|e| Failure::new(exit::CONFIG_ERROR, e))?;
        let node = Arc::new(node);
        let events = node.clone();
        server.on_event(Box::new(move |e| events.publish_event(e)));
        server.add_live(Arc::new(Telemetry { node: node.clone(), topics: Mutex::new(Vec::new()) }));
        let status = node.clone();
        server.add_status(
            "zenoh",
            Box::new(move || json!({"session": status.session().zid().to_string(), "dropped": status.dropped()})),
        );
        Ok(node)
    }
}

/// Without the `zenoh` feature: a clear refusal.
#[cfg(not(feature = "zenoh"))]
mod zenoh {
    use eima_runtime::{exit, serve::Server};

    use super::Failure;

    pub type Node = ();

    pub fn open(_: &Server, _: &std::path::Path) -> Result<Node, Failure> {
        Err(Failure::new(
            exit::USAGE,
            "--zenoh-config: this eima was built without Zenoh; build it with `cargo build --release --features eima-runtime/zenoh`",
        ))
    }
}
