//! `eima serve`: a runtime that stays connected to its robot and runs the
//! actions a planner submits, one at a time, from a queue (the paper's slow
//! asynchronous interface, Fig. 3, for a session rather than one run).
//!
//! The drivers are built and started once ([`Rig`]); between actions they
//! are parked (the arm commanded still, the hand left holding), and on the
//! realtime clock a hold machine keeps commanding the arm still, so no
//! driver's command watchdog trips while the server waits. On the lockstep
//! clock the simulation advances only while an action runs. The simulated
//! world persists from one action to the next; `reset` restores the
//! scenario's.
//!
//! Every request is translated and checked when it arrives, on the thread
//! that received it: a bad action is refused at once, and the robot goes
//! on holding. The protocol ([`PROTOCOL_VERSION`], docs/serve.md) is one
//! JSON object per request and per reply, served on a Unix socket
//! ([`socket`]) and, with the `zenoh` feature, over Zenoh; events (state
//! changes, outcomes) go to every subscriber.
//!
//! ```no_run
//! use eima_runtime::{Manifest, Registry, SearchPath, serve::{Server, ServeOptions}};
//!
//! let manifest = Manifest::from_path("manifests/melfa_rv3sb_pg70.toml".as_ref())?;
//! let registry = Registry::load(&manifest.bundles, &SearchPath::new(&manifest.dir))?;
//! let server = Server::start(manifest, registry, None, ServeOptions::default())?;
//! let reply = server.handle(&serde_json::json!({"cmd": "status"}));
//! assert_eq!(reply["ok"], true);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod socket;

use std::{
    collections::{BTreeMap, VecDeque},
    path::PathBuf,
    sync::{
        Arc, Condvar, Mutex, MutexGuard,
        atomic::{AtomicBool, AtomicU64, Ordering},
        mpsc::{Receiver, SyncSender, TrySendError},
    },
    time::Duration,
};

use serde_json::{Value, json};

use crate::{
    Manifest, Registry,
    action::{ActionOptions, StateType, check_text},
    exec::{Clock, Outcome, Rig, RigError, RunControl, RunOptions, RunReport, fail, prepare_on},
    live::LiveSink,
    scenario::{Scenario, WorldSpec},
    translate::{EMBODIED_FORMAT, EMBODIED_FORMAT_VERSION, EmbodiedMachine, EmbodiedState, World, translate},
};

/// The protocol's version: replies to `hello` and `status` carry it. A
/// change that breaks a client raises it.
pub const PROTOCOL_VERSION: u32 = 1;

/// The largest request accepted, bytes: an action at DESIGN.md's 16 MiB
/// limit, with room for its JSON escaping and the request's other fields.
pub const MAX_REQUEST_BYTES: usize = 17 * 1024 * 1024;

/// How many finished actions' reports the server keeps for `status`.
const KEPT_REPORTS: usize = 256;

/// How a server runs.
#[derive(Debug, Clone)]
pub struct ServeOptions {
    /// The clock of every action (and of the hold between them, on realtime).
    pub clock: Clock,
    /// The robot's name in the protocol (Zenoh keys `eima/<robot>/…`).
    pub robot: Option<String>,
    /// Each action's report is written here as `<id>.json`.
    pub report_dir: Option<PathBuf>,
    /// Each action is recorded here as `<id>.mcap`.
    pub record_dir: Option<PathBuf>,
    /// The longest an action may run, s of simulated time.
    pub max_sim_time_s: f64,
}

impl Default for ServeOptions {
    fn default() -> Self {
        Self {
            clock: Clock::Realtime,
            robot: None,
            report_dir: None,
            record_dir: None,
            max_sim_time_s: RunOptions::default().max_sim_time_s,
        }
    }
}

/// Why a server could not start.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The drivers could not be started.
    #[error("the drivers could not be started: {0}")]
    Rig(#[from] RigError),
}

/// How the server ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ServeEnd {
    /// Shut down as asked (SIGINT, SIGTERM): exit 0.
    Shutdown,
    /// A driver died, or a plugin call did not return (exit 70): why.
    Fault(String),
}

/// A job of the queue.
enum Job {
    Action(Box<ActionJob>),
    /// Restore the scenario's world.
    Reset {
        id: u64,
    },
}

/// An action, translated and checked, waiting for its turn.
struct ActionJob {
    id: u64,
    name: String,
    machine: EmbodiedMachine,
    /// The world to reset to first (a submit's object overrides).
    world: Option<WorldSpec>,
    /// Whether its report gives where the tool and objects were at each state's entry.
    poses: bool,
    /// The action's text (the recording's attachment).
    text: Vec<u8>,
}

/// What the server is doing.
#[derive(Debug, Clone, PartialEq)]
enum Phase {
    /// Waiting for an action, the drivers parked (lockstep: the sim stands still).
    Idle,
    /// Holding the arm still between actions (realtime).
    Holding,
    /// Running action `id`.
    Running(u64),
    /// The last action faulted: it waits for `reset`.
    Faulted(String),
    /// Shutting down.
    Stopping,
}

impl Phase {
    fn name(&self) -> &'static str {
        match self {
            Phase::Idle => "idle",
            Phase::Holding => "holding",
            Phase::Running(_) => "running",
            Phase::Faulted(_) => "faulted",
            Phase::Stopping => "stopping",
        }
    }
}

/// What is known of one job.
#[derive(Clone)]
struct JobInfo {
    action: String,
    /// `queued`, `running`, `done`, `cancelled`, `refused`.
    status: &'static str,
    /// The outcome, once done.
    result: Option<&'static str>,
    report: Option<Arc<Value>>,
}

struct Inner {
    next_id: u64,
    queue: VecDeque<Job>,
    phase: Phase,
    /// The run in progress's control (an action's, or the hold's).
    running: Option<RunControl>,
    jobs: BTreeMap<u64, JobInfo>,
    /// The session's time at the last action's end, s.
    session_time_s: f64,
    /// An `abort` of the action taken from the queue, before its run began.
    abort_requested: Option<u64>,
    /// The hold's control, while the arm is held between actions.
    holding: Option<RunControl>,
}

/// Where events go: every subscriber's queue, and hooks (Zenoh), handed on
/// in the order they were published by a thread of their own, so that
/// publishing never waits (a hook's network send may), and may happen under
/// the server's lock, which orders the events as the state changes.
struct Events {
    queue: std::sync::mpsc::Sender<Handed>,
    to: Arc<Subscribers>,
}

/// What the events' thread is handed: an event, or a mark to report back on.
enum Handed {
    Event(Value),
    Mark(SyncSender<()>),
}

#[derive(Default)]
struct Subscribers {
    lines: Mutex<Vec<SyncSender<Arc<str>>>>,
    hooks: Mutex<Vec<EventHook>>,
    dropped: AtomicU64,
}

/// A function every event is handed to.
pub type EventHook = Box<dyn Fn(&Value) + Send + Sync>;

impl Events {
    fn start() -> Events {
        let (queue, events) = std::sync::mpsc::channel::<Handed>();
        let to = Arc::new(Subscribers::default());
        let them = to.clone();
        let _ = std::thread::Builder::new().name("eima-serve-events".to_owned()).spawn(move || {
            while let Ok(handed) = events.recv() {
                match handed {
                    Handed::Event(event) => them.hand_on(&event),
                    Handed::Mark(done) => {
                        let _ = done.send(());
                    }
                }
            }
        });
        Events { queue, to }
    }

    fn publish(&self, event: &Value) {
        let _ = self.queue.send(Handed::Event(event.clone()));
    }

    /// Waits (at most `limit`) until every event published so far is handed on.
    fn flush(&self, limit: Duration) {
        let (done, marked) = std::sync::mpsc::sync_channel(1);
        if self.queue.send(Handed::Mark(done)).is_ok() {
            let _ = marked.recv_timeout(limit);
        }
    }
}

impl Subscribers {
    fn hand_on(&self, event: &Value) {
        let line: Arc<str> = Arc::from(event.to_string());
        if let Ok(mut subs) = self.lines.lock() {
            subs.retain(|s| match s.try_send(line.clone()) {
                Ok(()) => true,
                Err(TrySendError::Full(_)) => {
                    self.dropped.fetch_add(1, Ordering::Relaxed);
                    true
                }
                Err(TrySendError::Disconnected(_)) => false,
            });
        }
        if let Ok(hooks) = self.hooks.lock() {
            hooks.iter().for_each(|h| h(event));
        }
    }
}

struct Shared {
    manifest: Manifest,
    registry: Registry,
    scenario: Option<Scenario>,
    /// The world `reset` restores.
    world: WorldSpec,
    options: ServeOptions,
    robot: String,
    inner: Mutex<Inner>,
    wake: Condvar,
    events: Events,
    stop: AtomicBool,
    /// How many times the drivers were started.
    driver_starts: AtomicU64,
    /// The drivers between runs (taken by the runner for each run, put back after).
    rig: Mutex<Option<Rig>>,
    /// Where every run's telemetry also goes (a live view, Zenoh).
    live: Mutex<Vec<Arc<dyn LiveSink>>>,
    /// More of `status`: each transport's figures, by name.
    reports: Mutex<Vec<(String, StatusFn)>>,
}

/// A part of the server's `status` (a transport's clients and drops).
pub type StatusFn = Box<dyn Fn() -> Value + Send + Sync>;

/// A running server: cheap to clone, shared by the runner and every
/// connection's thread.
#[derive(Clone)]
pub struct Server {
    shared: Arc<Shared>,
}

impl Server {
    /// Starts the manifest's drivers in the scenario's world (none: an
    /// empty world, but for the robot).
    pub fn start(
        manifest: Manifest,
        registry: Registry,
        scenario: Option<Scenario>,
        options: ServeOptions,
    ) -> Result<Server, ServeError> {
        let world = scenario.as_ref().map_or_else(
            || WorldSpec {
                seed: crate::scenario::DEFAULT_SEED,
                noise: true,
                objects: Default::default(),
                obstacles: Default::default(),
            },
            |s| s.world.clone(),
        );
        let rig = Rig::start(&manifest, &registry, world.clone())?;
        let robot = options.robot.clone().unwrap_or_else(|| manifest.platform.clone());
        let inner = Inner {
            next_id: 1,
            queue: VecDeque::new(),
            phase: Phase::Idle,
            running: None,
            jobs: BTreeMap::new(),
            session_time_s: 0.0,
            abort_requested: None,
            holding: None,
        };
        Ok(Server {
            shared: Arc::new(Shared {
                manifest,
                registry,
                scenario,
                world,
                options,
                robot,
                inner: Mutex::new(inner),
                wake: Condvar::new(),
                events: Events::start(),
                stop: AtomicBool::new(false),
                driver_starts: AtomicU64::new(1),
                rig: Mutex::new(Some(rig)),
                live: Mutex::new(Vec::new()),
                reports: Mutex::new(Vec::new()),
            }),
        })
    }

    /// The robot's name in the protocol.
    pub fn robot(&self) -> &str {
        &self.shared.robot
    }

    fn inner(&self) -> MutexGuard<'_, Inner> {
        // A poisoned lock means a panic on a connection's thread: the state
        // it guards is still consistent (every change is one assignment).
        self.shared.inner.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// A queue of every event from now on, one JSON line each (a
    /// subscriber that does not keep up loses events; they are counted).
    pub fn subscribe(&self) -> Receiver<Arc<str>> {
        let (tx, rx) = std::sync::mpsc::sync_channel(1024);
        if let Ok(mut subs) = self.shared.events.to.lines.lock() {
            subs.push(tx);
        }
        rx
    }

    /// Streams every run's telemetry (the recordings' topics) to `sink`
    /// too, from the recorder's thread: the held arm between actions as well.
    pub fn add_live(&self, sink: Arc<dyn LiveSink>) {
        if let Ok(mut live) = self.shared.live.lock() {
            live.push(sink);
        }
    }

    /// Adds `name` to the server's `status`, as `part()` gives it then.
    pub fn add_status(&self, name: &str, part: StatusFn) {
        if let Ok(mut r) = self.shared.reports.lock() {
            r.push((name.to_owned(), part));
        }
    }

    fn live(&self) -> Vec<Arc<dyn LiveSink>> {
        self.shared.live.lock().map(|l| l.clone()).unwrap_or_default()
    }

    /// Hands every event to `hook` too (a Zenoh publisher).
    pub fn on_event(&self, hook: EventHook) {
        if let Ok(mut hooks) = self.shared.events.to.hooks.lock() {
            hooks.push(hook);
        }
    }

    /// Asks the server to shut down: the action in progress is aborted
    /// safely, the queue dropped, the drivers stopped; [`run`](Self::run)
    /// then returns. Safe from any thread.
    pub fn shutdown(&self) {
        self.shared.stop.store(true, Ordering::Release);
        let inner = self.inner();
        for r in inner.running.iter().chain(&inner.holding) {
            r.abort();
        }
        self.shared.wake.notify_all();
    }

    /// Answers one request (a JSON object with `cmd`; see docs/serve.md).
    pub fn handle(&self, request: &Value) -> Value {
        let Some(cmd) = request.get("cmd").and_then(Value::as_str) else {
            return fail(
                "a request is a JSON object with `cmd` (hello, submit, status, abort, set_attribute, queue, reset, subscribe)",
            );
        };
        match cmd {
            "hello" => {
                json!({"ok": true, "protocol": "eima.serve", "version": PROTOCOL_VERSION, "robot": self.shared.robot, "platform": self.shared.manifest.platform})
            }
            "submit" => self.submit(request).unwrap_or_else(fail),
            "status" => self.status(request),
            "abort" => self.abort(request),
            "set_attribute" => self.set_attribute(request),
            "queue" => self.queue(),
            "reset" => self.reset(request.get("wait").and_then(Value::as_bool).unwrap_or(true)),
            "subscribe" => fail(
                "`subscribe` turns a connection into an event stream: send it on the Unix socket (over Zenoh, subscribe to `eima/<robot>/events`)",
            ),
            other => fail(format!(
                "unknown cmd `{other}`{} (hello, submit, status, abort, set_attribute, queue, reset, subscribe)",
                crate::suggest::did_you_mean(
                    other,
                    ["hello", "submit", "status", "abort", "set_attribute", "queue", "reset", "subscribe"]
                )
                .map(|h| format!(" ({h})"))
                .unwrap_or_default()
            )),
        }
    }

    /// `submit`: the action translated and checked now, queued; its id.
    fn submit(&self, request: &Value) -> Result<Value, String> {
        let (name, bytes) = match (request.get("action"), request.get("path")) {
            (Some(Value::String(text)), None) => ("submitted action".to_owned(), text.as_bytes().to_vec()),
            (None, Some(Value::String(path))) => {
                let bytes = std::fs::read(path).map_err(|e| format!("{path}: cannot read the action: {e}"))?;
                (path.clone(), bytes)
            }
            (Some(_), Some(_)) => return Err("give the action's text (`action`) or its path (`path`), not both".into()),
            _ => {
                return Err(
                    "submit needs `action` (the action's XML text) or `path` (a file the server can read)".into()
                );
            }
        };
        let checked = check_text(&name, &bytes, &ActionOptions::default());
        let Some(abstract_machine) = &checked.machine else {
            let diagnostics = checked
                .errors()
                .map(|d| d.render_styled(&checked.source, crate::diagnostic::Style::Plain))
                .collect::<Vec<_>>();
            return Ok(
                json!({"ok": false, "error": format!("{name} is not a valid action"), "diagnostics": diagnostics}),
            );
        };
        let shared = &self.shared;
        let machine =
            translate(abstract_machine, &checked.source, &shared.manifest, &shared.registry).map_err(|errors| {
                let all: Vec<String> = errors.iter().map(ToString::to_string).collect();
                format!("the action cannot be translated for `{}`: {}", shared.manifest.platform, all.join("; "))
            })?;
        let world = match request.get("objects") {
            None | Some(Value::Null) => None,
            Some(overrides) => Some(overridden(&shared.world, overrides)?),
        };
        let poses = request.get("poses").and_then(Value::as_bool).unwrap_or(false);
        let mut inner = self.inner();
        if let Phase::Faulted(why) = &inner.phase {
            return Err(format!("the server is faulted ({why}): send `reset` first"));
        }
        if shared.stop.load(Ordering::Acquire) {
            return Err("the server is shutting down".into());
        }
        let id = inner.next_id;
        inner.next_id += 1;
        let action = machine.action.clone().unwrap_or_else(|| name.clone());
        inner.jobs.insert(id, JobInfo { action: action.clone(), status: "queued", result: None, report: None });
        let action_name = action.clone();
        inner.queue.push_back(Job::Action(Box::new(ActionJob {
            id,
            name: action,
            machine,
            world,
            poses,
            text: bytes,
        })));
        let position = inner.queue.len() - 1;
        // Under the lock: before the runner can take it and say `started`.
        shared.events.publish(&json!({"event": "queued", "id": id, "action": action_name}));
        if let Some(hold) = &inner.holding {
            hold.abort();
        }
        forget_old(&mut inner.jobs);
        drop(inner);
        shared.wake.notify_all();
        Ok(json!({"ok": true, "id": id, "position": position}))
    }

    /// `status`: the server's, or one action's (`id`).
    fn status(&self, request: &Value) -> Value {
        let inner = self.inner();
        if let Some(id) = request.get("id") {
            let Some(job) = id.as_u64().and_then(|id| inner.jobs.get(&id)) else {
                return fail(format!("no action with id {id} (ids are those `submit` gave)"));
            };
            let mut v = json!({"ok": true, "id": id, "action": job.action, "status": job.status});
            if let Some(r) = job.result {
                v["result"] = json!(r);
            }
            if let Some(r) = &job.report {
                v["report"] = (**r).clone();
            }
            if job.status == "running"
                && let Some(run) = &inner.running
            {
                let (state, tick, time_s) = run.progress();
                v["state"] = json!(state);
                v["tick"] = json!(tick);
                v["time_s"] = json!(time_s);
            }
            return v;
        }
        let mut v = json!({
            "ok": true,
            "protocol": PROTOCOL_VERSION,
            "robot": self.shared.robot,
            "platform": self.shared.manifest.platform,
            "clock": match self.shared.options.clock { Clock::Lockstep => "lockstep", Clock::Realtime => "realtime" },
            "phase": inner.phase.name(),
            "scenario": self.shared.scenario.as_ref().map(|s| s.path.display().to_string()),
            "driver_starts": self.shared.driver_starts.load(Ordering::Relaxed),
            "session_time_s": inner.session_time_s,
            "queue": queued_ids(&inner.queue),
            "events_dropped": self.shared.events.to.dropped.load(Ordering::Relaxed),
        });
        if let Phase::Faulted(why) = &inner.phase {
            v["fault"] = json!(why);
        }
        if let Ok(parts) = self.shared.reports.lock() {
            for (name, part) in parts.iter() {
                v[name.as_str()] = part();
            }
        }
        if let Phase::Running(id) = inner.phase
            && let Some(run) = &inner.running
        {
            let (state, tick, time_s) = run.progress();
            v["current"] = json!({"id": id, "action": inner.jobs.get(&id).map(|j| j.action.clone()), "state": state, "tick": tick, "time_s": time_s});
        }
        v
    }

    /// `abort`: the action running (or, with `id`, a queued one).
    fn abort(&self, request: &Value) -> Value {
        let mut inner = self.inner();
        let running = match inner.phase {
            Phase::Running(id) => Some(id),
            _ => None,
        };
        let id = match request.get("id") {
            None => match running {
                Some(id) => id,
                None => return fail("no action is running (give `id` to take a queued one off the queue)"),
            },
            Some(v) => match v.as_u64() {
                Some(id) => id,
                None => return fail("`id` is an action's id, a whole number"),
            },
        };
        if running == Some(id) {
            match &inner.running {
                Some(r) => r.abort(),
                // Taken from the queue, its run not begun yet.
                None => inner.abort_requested = Some(id),
            }
            return json!({"ok": true, "id": id, "aborted": "running"});
        }
        let before = inner.queue.len();
        inner.queue.retain(|j| !matches!(j, Job::Action(a) if a.id == id));
        if inner.queue.len() == before {
            return fail(format!("action {id} is neither running nor queued"));
        }
        if let Some(j) = inner.jobs.get_mut(&id) {
            j.status = "cancelled";
        }
        drop(inner);
        self.shared.events.publish(&json!({"event": "cancelled", "id": id}));
        json!({"ok": true, "id": id, "aborted": "queued"})
    }

    /// `set_attribute`, for the action running.
    fn set_attribute(&self, request: &Value) -> Value {
        let inner = self.inner();
        match (&inner.phase, &inner.running) {
            (Phase::Running(_), Some(run)) => run.answer(request),
            _ => fail("no action is running: `set_attribute` changes the running action's states"),
        }
    }

    fn queue(&self) -> Value {
        let inner = self.inner();
        let list: Vec<Value> = inner
            .queue
            .iter()
            .map(|j| match j {
                Job::Action(a) => json!({"id": a.id, "action": a.name}),
                Job::Reset { id } => json!({"id": id, "reset": true}),
            })
            .collect();
        json!({"ok": true, "queue": list})
    }

    /// `reset`: queued; answered once the world is restored (within 60 s;
    /// else, or with `"wait": false`, at once with `"status": "queued"`: the
    /// `reset` event tells when it is done).
    fn reset(&self, wait: bool) -> Value {
        let mut inner = self.inner();
        let id = inner.next_id;
        inner.next_id += 1;
        inner.jobs.insert(id, JobInfo { action: "reset".into(), status: "queued", result: None, report: None });
        inner.queue.push_back(Job::Reset { id });
        if let Some(hold) = &inner.holding {
            hold.abort();
        }
        self.shared.wake.notify_all();
        if !wait {
            return json!({"ok": true, "id": id, "status": "queued"});
        }
        let until = std::time::Instant::now() + Duration::from_secs(60);
        loop {
            match inner.jobs.get(&id).map(|j| j.status) {
                Some("done") => return json!({"ok": true, "id": id}),
                Some("refused") => {
                    let why = inner.jobs.get(&id).and_then(|j| j.report.as_ref()).map(|r| r.to_string());
                    return fail(format!("the reset failed: {}", why.unwrap_or_default()));
                }
                _ => {}
            }
            let now = std::time::Instant::now();
            if now >= until {
                return json!({"ok": true, "id": id, "status": "queued"});
            }
            inner = match self.shared.wake.wait_timeout(inner, until - now) {
                Ok((g, _)) => g,
                Err(p) => p.into_inner().0,
            };
        }
    }

    /// Runs the queue until [`shutdown`](Self::shutdown), or until a driver
    /// dies or a plugin call does not return.
    pub fn run(&self) -> ServeEnd {
        let end = self.run_queue();
        // The queue is dropped: each job cancelled, and said so.
        let dropped: Vec<u64> = {
            let mut inner = self.inner();
            let ids = queued_ids(&inner.queue);
            inner.queue.clear();
            for id in &ids {
                if let Some(j) = inner.jobs.get_mut(id) {
                    j.status = "cancelled";
                }
            }
            ids
        };
        for id in dropped {
            self.shared.events.publish(&json!({"event": "cancelled", "id": id}));
        }
        let rig = self.shared.rig.lock().ok().and_then(|mut r| r.take());
        if let Some(rig) = rig
            && let Err(e) = rig.stop()
        {
            tracing::error!("stopping the drivers: {e}");
        }
        self.inner().phase = Phase::Stopping;
        // The last events out before the process ends (and a moment for
        // the connections' threads to write them).
        self.shared.events.flush(Duration::from_secs(1));
        std::thread::sleep(Duration::from_millis(50));
        tracing::info!("the server has stopped");
        end
    }

    fn run_queue(&self) -> ServeEnd {
        let shared = &self.shared;
        loop {
            if shared.stop.load(Ordering::Acquire) {
                return ServeEnd::Shutdown;
            }
            let job = {
                let mut inner = self.inner();
                let faulted = matches!(inner.phase, Phase::Faulted(_));
                let next = if faulted {
                    // Only a reset is run now.
                    inner.queue.iter().position(|j| matches!(j, Job::Reset { .. })).and_then(|i| inner.queue.remove(i))
                } else {
                    inner.queue.pop_front()
                };
                match next {
                    Some(job) => {
                        if let Job::Action(a) = &job {
                            // Running from now on, for `abort` and `status`.
                            inner.phase = Phase::Running(a.id);
                            inner.running = None;
                        }
                        job
                    }
                    None if shared.options.clock == Clock::Realtime => {
                        drop(inner);
                        if let Some(end) = self.hold() {
                            return end;
                        }
                        continue;
                    }
                    None => {
                        let _ = shared.wake.wait_timeout(inner, Duration::from_millis(100));
                        continue;
                    }
                }
            };
            let end = match job {
                Job::Reset { id } => self.run_reset(id, shared.world.clone()),
                Job::Action(a) => self.run_action(*a),
            };
            shared.wake.notify_all();
            if let Some(end) = end {
                return end;
            }
        }
    }

    /// Takes the parked rig.
    fn take_rig(&self) -> Option<Rig> {
        self.shared.rig.lock().ok().and_then(|mut r| r.take())
    }

    fn put_rig(&self, rig: Rig) {
        self.inner().session_time_s = rig.time_s();
        if let Ok(mut r) = self.shared.rig.lock() {
            *r = Some(rig);
        }
    }

    /// Stops the drivers and starts them again in `world`.
    /// The session's clock starts again at 0 with them (see [`Rig::start`]).
    fn restart(&self, world: WorldSpec) -> Result<(), ServeEnd> {
        if let Some(rig) = self.take_rig()
            && let Err(e) = rig.stop()
        {
            return Err(ServeEnd::Fault(format!("stopping the drivers for a reset: {e}")));
        }
        let rig = Rig::start(&self.shared.manifest, &self.shared.registry, world)
            .map_err(|e| ServeEnd::Fault(format!("starting the drivers again: {e}")))?;
        self.shared.driver_starts.fetch_add(1, Ordering::Relaxed);
        self.put_rig(rig);
        Ok(())
    }

    fn run_reset(&self, id: u64, world: WorldSpec) -> Option<ServeEnd> {
        self.inner().running = None;
        let restarted = self.restart(world);
        let mut inner = self.inner();
        if let Some(j) = inner.jobs.get_mut(&id) {
            j.status = if restarted.is_ok() { "done" } else { "refused" };
        }
        if restarted.is_ok() {
            inner.phase = Phase::Idle;
        }
        drop(inner);
        self.shared.events.publish(&json!({"event": "reset", "id": id, "done": restarted.is_ok()}));
        restarted.err()
    }

    /// Holds the arm still until a job arrives (realtime).
    fn hold(&self) -> Option<ServeEnd> {
        let rig = self.take_rig()?;
        let machine = hold_machine(&self.shared.manifest);
        let mut prepared = match prepare_on(&machine, &self.shared.manifest, &self.shared.registry, rig) {
            Ok(p) => p,
            Err(not) => {
                self.put_rig(not.rig);
                return Some(ServeEnd::Fault(format!("cannot hold the arm between actions: {}", not.error)));
            }
        };
        {
            let mut inner = self.inner();
            if runnable(&inner) || self.shared.stop.load(Ordering::Acquire) {
                drop(inner);
                self.put_rig(prepared.into_rig());
                return None;
            }
            inner.holding = prepared.run_control().ok();
            if !matches!(inner.phase, Phase::Faulted(_)) {
                inner.phase = Phase::Holding;
            }
        }
        let live = self.live();
        if !live.is_empty()
            && let Err(e) = prepared.observe_to(None, Vec::new(), live)
        {
            tracing::warn!("the live view misses the hold: {e}");
        }
        let (report, rig) = prepared.run_on_rig(&RunOptions { max_sim_time_s: f64::INFINITY, clock: Clock::Realtime });
        let mut inner = self.inner();
        inner.holding = None;
        if inner.phase == Phase::Holding {
            inner.phase = Phase::Idle;
        }
        drop(inner);
        self.after_run(&report, rig, "holding the arm between actions")
    }

    /// What a run's end means for the server: the rig back, or the end.
    fn after_run(&self, report: &RunReport, rig: Option<Rig>, what: &str) -> Option<ServeEnd> {
        let Some(rig) = rig else {
            let why =
                report.fault.as_ref().map_or_else(|| "the drivers could not be parked".to_owned(), |f| f.summary());
            return Some(ServeEnd::Fault(format!("{what}: {why}")));
        };
        if let Some(f) = &report.fault {
            let driver = self.shared.manifest.drivers.iter().any(|d| d.id == f.component);
            self.put_rig(rig);
            if driver {
                return Some(ServeEnd::Fault(format!("{what}: a driver died: {}", f.summary())));
            }
            let mut inner = self.inner();
            inner.phase = Phase::Faulted(f.summary());
            // What was queued behind it waits for the reset, then runs in
            // the reset world (`abort` with its id takes it off).
            return None;
        }
        self.put_rig(rig);
        None
    }

    fn run_action(&self, job: ActionJob) -> Option<ServeEnd> {
        let shared = &self.shared;
        let id = job.id;
        if let Some(world) = job.world.clone()
            && let Err(end) = self.restart(world)
        {
            return Some(end);
        }
        let rig = self.take_rig()?;
        let mut prepared = match prepare_on(&job.machine, &shared.manifest, &shared.registry, rig) {
            Ok(p) => p,
            Err(not) => {
                let e = not.error;
                self.put_rig(not.rig);
                let mut inner = self.inner();
                inner.phase = Phase::Idle;
                inner.abort_requested = None;
                if let Some(j) = inner.jobs.get_mut(&id) {
                    j.status = "refused";
                    j.result = Some("refused");
                    j.report = Some(Arc::new(json!({"error": e.to_string()})));
                }
                drop(inner);
                shared.events.publish(&json!({"event": "outcome", "id": id, "action": job.name, "result": "refused", "error": e.to_string()}));
                return None;
            }
        };
        if job.poses {
            prepared.log_poses();
        }
        let live = self.live();
        let record = shared.options.record_dir.as_ref().map(|dir| dir.join(format!("{id}.mcap")));
        if record.is_some() || !live.is_empty() {
            let attachments = vec![(format!("{}.xml", job.name), "application/xml".to_owned(), job.text.clone())];
            if let Err(e) = prepared.observe_to(record.as_deref(), attachments, live) {
                tracing::warn!("action {id}: not recorded: {e}");
            }
        }
        let control = prepared.run_control().ok();
        {
            let mut inner = self.inner();
            inner.phase = Phase::Running(id);
            inner.running = control.clone();
            if let Some(j) = inner.jobs.get_mut(&id) {
                j.status = "running";
            }
            let asked = inner.abort_requested.take() == Some(id);
            if (asked || shared.stop.load(Ordering::Acquire))
                && let Some(c) = &control
            {
                c.abort();
            }
        }
        shared.events.publish(&json!({"event": "started", "id": id, "action": job.name}));
        let watching = control.map(|c| self.watch_states(id, c));
        let options = RunOptions { clock: shared.options.clock, max_sim_time_s: shared.options.max_sim_time_s };
        let (report, rig) = prepared.run_on_rig(&options);
        if let Some((stop, thread)) = watching {
            stop.store(true, Ordering::Release);
            let _ = thread.join();
        }
        let value = Arc::new(serde_json::to_value(&report).unwrap_or_else(|e| json!({"error": e.to_string()})));
        if let Some(dir) = &shared.options.report_dir {
            let mut text = serde_json::to_string_pretty(&*value).unwrap_or_default();
            text.push('\n');
            if let Err(e) = crate::record::write_whole(&dir.join(format!("{id}.json")), text.as_bytes()) {
                tracing::error!("action {id}: the report could not be written: {e}");
            }
        }
        // The server's state first (faulted, say, in the same step as the
        // job's result), then the outcome: a client that asks for `status`
        // on the outcome sees it.
        {
            let mut inner = self.inner();
            inner.running = None;
            inner.phase = Phase::Idle;
            if let Some(j) = inner.jobs.get_mut(&id) {
                j.status = "done";
                j.result = Some(report.result.name());
                j.report = Some(value.clone());
            }
        }
        let end = self.after_run(&report, rig, &format!("action {id}"));
        tracing::info!("action {id} (`{}`): {} in `{}`", job.name, report.result.name(), report.final_state);
        if report.result == Outcome::Fault && end.is_none() {
            tracing::warn!("action {id} faulted: the server holds and waits for `reset`");
        }
        shared.events.publish(&json!({
            "event": "outcome",
            "id": id,
            "action": job.name,
            "result": report.result.name(),
            "final_state": report.final_state,
            "report": *value,
        }));
        end
    }

    /// Publishes each state the run enters, from a thread of its own
    /// (polling the run's lock-free visit log); the last ones once it ends.
    fn watch_states(&self, id: u64, control: RunControl) -> (Arc<AtomicBool>, std::thread::JoinHandle<()>) {
        let stop = Arc::new(AtomicBool::new(false));
        let server = self.clone();
        let done = stop.clone();
        let thread = std::thread::spawn(move || {
            let mut seen = 0;
            loop {
                let last = done.load(Ordering::Acquire);
                for v in control.visits(seen) {
                    seen += 1;
                    server.shared.events.publish(
                        &json!({"event": "state", "id": id, "state": v.state, "time_s": v.at_s, "via": v.via}),
                    );
                }
                if last {
                    return;
                }
                std::thread::sleep(Duration::from_millis(2));
            }
        });
        (stop, thread)
    }
}

/// Whether the queue holds a job to run now (a faulted server runs only a reset).
fn runnable(inner: &Inner) -> bool {
    match inner.phase {
        Phase::Faulted(_) => inner.queue.iter().any(|j| matches!(j, Job::Reset { .. })),
        _ => !inner.queue.is_empty(),
    }
}

/// Forgets the oldest finished jobs past [`KEPT_REPORTS`].
fn forget_old(jobs: &mut BTreeMap<u64, JobInfo>) {
    while jobs.len() > KEPT_REPORTS {
        let Some((&oldest, _)) = jobs.iter().find(|(_, j)| matches!(j.status, "done" | "cancelled" | "refused")) else {
            return;
        };
        jobs.remove(&oldest);
    }
}

fn queued_ids(queue: &VecDeque<Job>) -> Vec<u64> {
    queue
        .iter()
        .map(|j| match j {
            Job::Action(a) => a.id,
            Job::Reset { id } => *id,
        })
        .collect()
}

/// The machine that holds the arm between actions: one state, no
/// controller (the arbitrator commands the arm a zero twist; the hand keeps
/// its last command), no transition.
fn hold_machine(manifest: &Manifest) -> EmbodiedMachine {
    EmbodiedMachine {
        format: EMBODIED_FORMAT.to_owned(),
        format_version: EMBODIED_FORMAT_VERSION,
        platform: manifest.platform.clone(),
        action: Some("hold".to_owned()),
        initial: "hold".to_owned(),
        control_rate_hz: manifest.control_rate_hz,
        world: World::default(),
        states: vec![EmbodiedState {
            name: "hold".to_owned(),
            ty: StateType::Move,
            implicit: false,
            controllers: Vec::new(),
            transitions: Vec::new(),
        }],
    }
}

/// The world `base` with a submit's object overrides: `[{"name", "mass",
/// "static_friction", "kinetic_friction", "position"}]`, each but `name`
/// optional.
fn overridden(base: &WorldSpec, overrides: &Value) -> Result<WorldSpec, String> {
    let Some(list) = overrides.as_array() else {
        return Err("`objects` is a list of overrides, e.g. [{\"name\": \"bottle\", \"mass\": 1.0}]".into());
    };
    let mut world = base.clone();
    for (i, o) in list.iter().enumerate() {
        let at = format!("objects[{i}]");
        let Some(fields) = o.as_object() else { return Err(format!("{at}: an object override is a JSON object")) };
        let Some(name) = fields.get("name").and_then(Value::as_str) else {
            return Err(format!("{at}: needs `name`, the scenario object it changes"));
        };
        let names: Vec<&str> = base.objects.iter().map(|o| o.name.as_str()).collect();
        let Some(k) = names.iter().position(|n| *n == name) else {
            return Err(format!(
                "{at}.name: the world has no object `{name}` (it has: {})",
                if names.is_empty() { "none; start the server with --scenario".to_owned() } else { names.join(", ") }
            ));
        };
        let object = &mut world.objects[k];
        for (key, v) in fields {
            let number = |what: &str| {
                v.as_f64()
                    .filter(|x| x.is_finite() && *x > 0.0)
                    .ok_or(format!("{at}.{key}: {what} is a number above 0"))
            };
            match key.as_str() {
                "name" => {}
                "mass" => object.mass = number("a mass, kg,")?,
                "static_friction" => object.static_friction = number("a friction coefficient")?,
                "kinetic_friction" => object.kinetic_friction = number("a friction coefficient")?,
                "position" => {
                    let p: Option<Vec<f64>> = v.as_array().map(|a| a.iter().filter_map(Value::as_f64).collect());
                    match p.as_deref() {
                        Some([x, y, z]) if [x, y, z].iter().all(|c| c.is_finite()) => object.position = [*x, *y, *z],
                        _ => return Err(format!("{at}.position: a position is [x, y, z] in m")),
                    }
                }
                other => {
                    return Err(format!(
                        "{at}: unknown key `{other}` (name, mass, static_friction, kinetic_friction, position)"
                    ));
                }
            }
        }
        if object.kinetic_friction > object.static_friction {
            return Err(format!("{at}: the kinetic friction is above the static friction"));
        }
    }
    Ok(world)
}
