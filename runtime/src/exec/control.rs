//! The slow asynchronous interface (paper Fig. 3): JSON lines on a Unix
//! socket (`eima run --control PATH`), served by threads of their own.
//!
//! Requests, one per line, each answered by one line:
//! - `{"cmd":"status"}` → `{"ok":true,"state":…,"tick":…,"time_s":…}`: the
//!   state executing, the tick and its simulated time; and, when a plugin
//!   call has been running for longer than the watchdog's look interval,
//!   `"call":{"component":…,"bundle":…,"call":…,"running_ms":…}` (a call
//!   stuck in a plugin, named while it is stuck)
//! - `{"cmd":"abort"}` → `{"ok":true}`; the run stops safely as a failure
//!   (exit 1). If the control thread is stuck in a plugin call, the
//!   watchdog's thread stops the drivers and ends the run without it (a
//!   fault, exit 70).
//! - `{"cmd":"set_attribute","state":…,"component":…,"name":…,"value":…}` →
//!   `{"ok":true}` or `{"ok":false,"error":"…"}`
//!
//! Everything that can fail — the state, the component, the attribute, the
//! value's type and range — is checked here, off the control thread. The tick
//! only reads atomics and pops typed updates from a lock-free queue, applied
//! at the next tick boundary; a value set for a state that is not active
//! holds from its next entry.

use std::{
    io::{BufRead, BufReader, Write},
    os::unix::net::{UnixListener, UnixStream},
    path::{Path, PathBuf},
    sync::{Arc, atomic::Ordering},
};

use eima_plugin_api::{AttrSpec, AttrValue};
use serde_json::{Value, json};

use super::monitor::{CallTable, Monitor};

/// Which component of a state an update is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Target {
    /// The state's `i`-th controller.
    Controller(usize),
    /// Condition `c` of the state's transition `t`.
    Condition(usize, usize),
}

/// A checked, typed attribute change.
pub(super) struct AttrUpdate {
    pub state: usize,
    pub target: Target,
    pub index: u32,
    pub value: AttrValue,
}

/// One component of a state, as the socket threads know it.
pub(super) struct CatalogComponent {
    pub id: String,
    /// For a condition: the property it stands for.
    pub property: Option<String>,
    pub target: Target,
    pub schema: Vec<AttrSpec>,
}

/// The machine's states and their components' schemas.
pub(super) struct Catalog {
    pub states: Vec<(String, Vec<CatalogComponent>)>,
}

/// Keeps the socket file while the run lasts; removes it after.
pub struct ControlSocket {
    path: PathBuf,
}

impl Drop for ControlSocket {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// What the socket threads read and write.
struct Served {
    monitor: Arc<Monitor>,
    calls: Arc<CallTable>,
    catalog: Catalog,
    /// The states' and transitions' names, and the run's start on the
    /// session's clock (for [`RunControl::visits`]).
    names: Arc<super::Names>,
    time0: f64,
}

/// One state entry of a run, as [`RunControl::visits`] gives it.
#[derive(Debug, Clone, PartialEq)]
pub struct VisitInfo {
    /// The state entered.
    pub state: String,
    /// When, s from the run's start.
    pub at_s: f64,
    /// The properties of the transition that entered it (none for the initial state).
    pub via: Option<Vec<String>>,
}

/// The slow interface of one run, for a server that outlives its runs
/// (`eima serve`): the same requests as the control socket, answered from
/// any thread while the run goes on, and the states it has entered so far.
#[derive(Clone)]
pub struct RunControl(Arc<Served>);

impl RunControl {
    /// Answers `status`, `abort` or `set_attribute` (the request's `cmd`).
    pub fn answer(&self, request: &Value) -> Value {
        answer_value(&self.0, request)
    }

    /// Ends the run safely, as a failure (or, if it is stuck in a call,
    /// lets the watchdog end it).
    pub fn abort(&self) {
        self.0.monitor.abort.store(true, Ordering::Relaxed);
    }

    /// The states entered so far, from the `from`-th on.
    pub fn visits(&self, from: usize) -> Vec<VisitInfo> {
        let (visits, _) = self.0.monitor.visits();
        let names = &self.0.names;
        (visits.iter().skip(from))
            .map(|v| VisitInfo {
                state: names.states.get(v.state).cloned().unwrap_or_default(),
                at_s: v.at - self.0.time0,
                via: v.via.and_then(|(s, t)| names.vias.get(s).and_then(|s| s.get(t)).cloned()),
            })
            .collect()
    }

    /// The state executing, and the run's tick and time (s from its start).
    pub fn progress(&self) -> (Option<String>, u64, f64) {
        let m = &self.0.monitor;
        let state = self.0.catalog.states.get(m.state.load(Ordering::Relaxed)).map(|(n, _)| n.clone());
        (state, m.tick.load(Ordering::Relaxed), m.time_s() - self.0.time0)
    }
}

/// The run control of a prepared run (its catalog moves into it).
pub(super) fn run_control(
    catalog: Catalog,
    monitor: Arc<Monitor>,
    calls: Arc<CallTable>,
    names: Arc<super::Names>,
    time0: f64,
) -> RunControl {
    RunControl(Arc::new(Served { monitor, calls, catalog, names, time0 }))
}

/// The call in progress that has been seen running longest, if any.
fn call_in_progress(monitor: &Monitor, calls: &CallTable) -> Option<Value> {
    (0..monitor.slots())
        .filter_map(|slot| {
            let info = calls.get(monitor.in_progress(slot).1)?;
            let ms = monitor.age_ms(slot);
            (ms > 0).then_some((ms, info))
        })
        .max_by_key(|(ms, _)| *ms)
        .map(|(ms, i)| json!({"component": i.component, "bundle": i.bundle, "call": i.call, "running_ms": ms}))
}

/// The protocol's error reply: `{"ok": false, "error": …}`.
pub(crate) fn fail(error: impl std::fmt::Display) -> Value {
    json!({"ok": false, "error": error.to_string()})
}

fn answer(served: &Served, line: &str) -> Value {
    let Ok(req) = serde_json::from_str::<Value>(line) else {
        return fail("not a JSON object; send one request per line, e.g. {\"cmd\":\"status\"}".to_owned());
    };
    answer_value(served, &req)
}

fn answer_value(served: &Served, req: &Value) -> Value {
    match req.get("cmd").and_then(Value::as_str) {
        Some("status") => status(served),
        Some("abort") => {
            served.monitor.abort.store(true, Ordering::Relaxed);
            json!({"ok": true})
        }
        Some("set_attribute") => set_attribute(served, req).unwrap_or_else(fail),
        Some(other) => fail(format!("unknown cmd `{other}` (status, abort, set_attribute)")),
        None => fail("a request needs `cmd`".to_owned()),
    }
}

/// `status`: the state, the tick, the simulated time, the call in progress.
fn status(served: &Served) -> Value {
    let shared = &*served.monitor;
    let s = shared.state.load(Ordering::Relaxed);
    let mut status = json!({
        "ok": true,
        "state": served.catalog.states.get(s).map(|(n, _)| n.as_str()),
        "tick": shared.tick.load(Ordering::Relaxed),
        "time_s": shared.time_s() - served.time0,
    });
    if let Some(call) = call_in_progress(shared, &served.calls) {
        status["call"] = call;
    }
    status
}

/// The one component of `state` a `set_attribute` names (with `property`,
/// when one condition component stands for several).
fn named_component<'c>(
    catalog: &'c Catalog,
    state: &str,
    component: &str,
    property: Option<&str>,
) -> Result<(usize, &'c CatalogComponent), String> {
    let Some(si) = catalog.states.iter().position(|(n, _)| n == state) else {
        let hint = crate::suggest::did_you_mean(state, catalog.states.iter().map(|(n, _)| n.as_str()))
            .map(|h| format!(" ({h})"))
            .unwrap_or_default();
        return Err(format!("no state `{state}`{hint}"));
    };
    let all = &catalog.states[si].1;
    let matching: Vec<&CatalogComponent> =
        all.iter().filter(|c| c.id == component && (property.is_none() || c.property.as_deref() == property)).collect();
    match matching.as_slice() {
        [c] => Ok((si, *c)),
        [] => {
            let ids: Vec<&str> = all.iter().map(|c| c.id.as_str()).collect();
            Err(format!(
                "state `{state}` has no component `{component}`{} (it has: {})",
                property.map(|p| format!(" for `{p}`")).unwrap_or_default(),
                ids.join(", ")
            ))
        }
        several => {
            // One condition component can stand for several properties
            // (a collision and a grasp threshold, say): never guess which.
            let props: Vec<&str> = several.iter().filter_map(|c| c.property.as_deref()).collect();
            Err(format!(
                "state `{state}` runs `{component}` {} times (for {}): add \"property\" to say which",
                several.len(),
                props.join(", ")
            ))
        }
    }
}

/// `set_attribute`: the value checked against the attribute's spec and
/// queued for the next tick.
fn set_attribute(served: &Served, req: &Value) -> Result<Value, String> {
    let field = |k: &str| req.get(k).and_then(Value::as_str);
    let (Some(state), Some(component), Some(name), Some(value)) =
        (field("state"), field("component"), field("name"), req.get("value"))
    else {
        return Err("set_attribute needs `state`, `component`, `name` and `value`".to_owned());
    };
    let (si, c) = named_component(&served.catalog, state, component, field("property"))?;
    let Some(index) = c.schema.iter().position(|a| a.name == name) else {
        let names: Vec<&str> = c.schema.iter().map(|a| a.name.as_str()).collect();
        return Err(format!("`{component}` has no attribute `{name}` (it has: {})", names.join(", ")));
    };
    let spec = &c.schema[index];
    let value = spec.coerce(&crate::translate::attr_from_json(value).map_err(|e| format!("`value`: {e}"))?);
    spec.check(&value)?;
    let update = AttrUpdate { state: si, target: c.target, index: index as u32, value };
    if served.monitor.updates.push(update).is_err() {
        return Err("too many attribute changes waiting for the next tick; try again".to_owned());
    }
    Ok(json!({"ok": true}))
}

fn serve(stream: UnixStream, served: Arc<Served>) {
    let Ok(mut out) = stream.try_clone() else { return };
    for line in BufReader::new(stream).lines() {
        let Ok(line) = line else { return };
        if line.trim().is_empty() {
            continue;
        }
        let mut reply = answer(&served, &line).to_string();
        reply.push('\n');
        if out.write_all(reply.as_bytes()).is_err() {
            return;
        }
    }
}

/// Binds a Unix socket at `path` for `what` (the control socket, a
/// server's): a socket nobody serves any more (left by a process that ended
/// abnormally) is replaced; one served, or a file that is no socket, is refused.
pub(crate) fn bind_unix(path: &Path, what: &str) -> Result<UnixListener, String> {
    if path.exists() {
        if UnixStream::connect(path).is_ok() {
            return Err(format!(
                "{}: {what} is already served there (another eima?); choose another path",
                path.display()
            ));
        }
        use std::os::unix::fs::FileTypeExt;
        let is_socket = std::fs::symlink_metadata(path).map(|m| m.file_type().is_socket()).unwrap_or(false);
        if !is_socket {
            return Err(format!("{}: exists and is not a socket; choose another path", path.display()));
        }
        let _ = std::fs::remove_file(path);
    }
    UnixListener::bind(path).map_err(|e| format!("{}: cannot open {what}: {e}", path.display()))
}

/// Opens the control socket at `path` and serves it on background threads.
pub(super) fn open(path: &Path, control: RunControl) -> Result<ControlSocket, String> {
    let listener = bind_unix(path, "a control socket")?;
    let served = control.0;
    accept_on(listener, "eima-control", move |stream| serve(stream, served.clone()))?;
    Ok(ControlSocket { path: path.to_path_buf() })
}

/// Accepts connections on `listener` from a thread named `name`, each one
/// handled by `connection` on a thread of its own.
pub(crate) fn accept_on(
    listener: UnixListener,
    name: &str,
    connection: impl Fn(UnixStream) + Clone + Send + 'static,
) -> Result<(), String> {
    let each = format!("{name}-conn");
    std::thread::Builder::new()
        .name(name.to_owned())
        .spawn(move || {
            for stream in listener.incoming().flatten() {
                let handle = connection.clone();
                let _ = std::thread::Builder::new().name(each.clone()).spawn(move || handle(stream));
            }
        })
        .map(|_| ())
        .map_err(|e| format!("cannot start the thread of {name}: {e}"))
}
