//! The executor: runs an [`EmbodiedMachine`](crate::translate::EmbodiedMachine), the hybrid automaton, tick by
//! tick (DESIGN.md, "Execution").
//!
//! Everything is built at start-up ([`prepare`]): every controller and
//! condition of every state is instantiated with its typed attributes and
//! bound to its sensor channels' slots, every actuator resolved to its
//! driver. A tick then does: drivers publish into the preallocated sensor
//! frame → samples with a non-finite value are refused → stale channels
//! raise the hardware fault flag → every condition of the current state is
//! checked, and the first transition whose conditions all hold fires (the
//! next state's controllers and conditions are `enter`ed) → the state's
//! controllers step → the control arbitrator keeps one command per actuator,
//! the highest priority's → the safety filter clamps the arm's twist to the
//! manifest's limits → drivers receive the commands and advance one tick.
//!
//! Two clocks: `lockstep` (the simulation advances exactly one tick per
//! control tick, as fast as possible: deterministic) and `realtime` (each
//! tick starts at its wall-clock deadline, sleeping then spinning; the
//! report carries the lateness histogram and the overruns). Under
//! `realtime` every driver runs on a thread of its own at the control rate,
//! and sensor samples and commands cross between threads through lock-free
//! latest-value channels (triple buffers). A channel is stale when it is
//! older than three of its periods in its driver's own time, so a driver
//! thread the machine did not schedule for a while is not a dead link.
//!
//! Outcomes: `success` (a success end state), `failure` (a failure end
//! state, through the machine's own transitions, or an abort), `fault` (a
//! plugin failed, panicked, commanded a non-finite value, overran its time
//! budget or did not return within its deadline: safe stop — zero twist,
//! the hand keeps its last command — and the component and reason reported).
//!
//! Time budgets (the manifest's `[budgets]`, opt-in) apply on the realtime
//! clock only: each controller call (`enter`, `step`) and condition call
//! (`enter`, `check`) on the control thread, and each driver call
//! (`command`, `publish`, `advance`) on its driver thread, is measured in
//! that thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`); one that takes longer
//! than its kind's budget is a fault: "exceeded its budget of N µs of CPU
//! time (took M µs)". The lockstep clock ignores budgets: it has no
//! wall-clock budget at all, and its runs stay deterministic.
//!
//! The runtime watchdog (`exec/watchdog.rs`) puts a wall-clock deadline on every
//! plugin call, on both clocks: the control loop runs on a thread of its
//! own, and the thread that called [`Prepared::run`] watches every call.
//! One that does not return in time ends the run: the driver threads stop
//! the arm safely, the recording is closed, the report names the call
//! (``fault: `x.y` in `step`: did not return within 1000 ms``). A stuck
//! thread cannot be killed safely, so the process must exit once the
//! report is written ([`RunReport::stuck`]). The control socket works
//! while the control thread is stuck: `status` names the call in progress
//! and `abort` ends the run the same way.
//!
//! A realtime run can show a one-line status view ([`Prepared::show_status`]):
//! platform, state, simulated time and overruns, redrawn a few times a
//! second from a thread of its own out of atomics the tick stores.

mod budget;
mod control;
mod drivers;
mod joints;
pub mod latest;
mod monitor;
mod observe;
mod prepare;
mod report;
mod rig;
mod run;
mod stall;
mod status;
mod threads;
mod watchdog;

use std::{collections::HashMap, sync::Arc};

use eima_plugin_api::{ChannelSlot, Command, DriverSetup, Pose, SensorFrame, Twist};

pub use control::{ControlSocket, RunControl, VisitInfo};
pub(crate) use control::{accept_on, bind_unix, fail};
pub use joints::{FLANGE_CHANNEL, JOINTS_CHANNEL};
pub use prepare::{NotPrepared, prepare, prepare_on};
pub use report::{
    ArmSummary, Fault, JointSummary, ObjectPosition, Outcome, PoseFrame, RealtimeFigures, ReportPose, RunReport,
    ScenarioInfo, Stalled, StatePoses, StateVisit, TickAllocations,
};
pub use rig::{Rig, RigError};
pub use status::status_line;

use crate::{
    action::Property,
    plugin::{ComponentFault, Condition, Controller, Driver},
    scenario::Scenario,
};
use monitor::{CallId, CallTable, Monitor};

/// Why a run could not start.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    /// A component could not be built.
    #[error("state `{state}`: {error}")]
    Build {
        /// The state it belongs to (or `drivers`).
        state: String,
        /// Why.
        error: crate::plugin::BuildError,
    },
    /// A component reads a channel no driver publishes.
    #[error(
        "state `{state}`: `{component}` reads the channel `{channel}`, which no driver of the manifest publishes (published: {published})"
    )]
    MissingChannel {
        /// The state.
        state: String,
        /// The component.
        component: String,
        /// The channel.
        channel: String,
        /// What is published.
        published: String,
    },
    /// A controller commands an actuator no driver drives.
    #[error("state `{state}`: `{component}` commands the `{actuator}`, which no driver of the manifest drives")]
    MissingActuator {
        /// The state.
        state: String,
        /// The controller.
        component: String,
        /// The actuator.
        actuator: String,
    },
    /// An embodied-machine file refers to a state that does not exist.
    #[error("the embodied machine is inconsistent: {0}")]
    Inconsistent(String),
    /// A driver failed to start.
    #[error("{0}")]
    DriverStart(ComponentFault),
    /// The manifest lacks what a run needs.
    #[error("{0}")]
    Manifest(String),
}

/// How ticks are paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Clock {
    /// As fast as the machine allows; the simulation advances exactly one
    /// tick per tick; deterministic.
    #[default]
    Lockstep,
    /// At the control rate in wall-clock time: each tick starts at its
    /// deadline (sleep, then spin for the last stretch); lateness is measured.
    Realtime,
}

/// Options of a run.
#[derive(Debug, Clone, Copy)]
pub struct RunOptions {
    /// Simulated time after which the run is stopped as a failure, s (a
    /// guard against machines whose transitions never fire).
    pub max_sim_time_s: f64,
    /// The clock.
    pub clock: Clock,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self { max_sim_time_s: 3600.0, clock: Clock::Lockstep }
    }
}

struct Channel {
    name: String,
    unit: String,
    slot: ChannelSlot,
    period_s: f64,
    /// The driver publishing it (its index in `Prepared::drivers`).
    driver: usize,
    /// For recordings and live views only ([`crate::plugin::DISPLAY_ONLY_CHANNELS`]):
    /// no component reads it, and its values past the content may be NaN.
    display_only: bool,
}

/// What the tick checks of each channel, packed tight (it runs every tick).
#[derive(Clone, Copy)]
struct Watched {
    /// The channel's stamp index, data offset and length.
    index: u32,
    offset: u32,
    len: u32,
    /// Its driver.
    driver: u32,
    /// How old a sample may be before the channel is stale: three of its
    /// periods, or of the tick's when it is faster than the control rate, s.
    stale_after: f64,
    /// Display-only: not checked for finite values.
    display_only: bool,
}

struct ExecController {
    controller: Controller,
    actuator: usize,
    priority: i64,
    /// Its `enter`, `step` and `set_attribute` calls.
    calls: [CallId; 3],
}

struct ExecCondition {
    condition: Condition,
    /// Its `enter`, `check` and `set_attribute` calls.
    calls: [CallId; 3],
}

/// The names a report needs of the machine: the states', and the
/// properties of each state's transitions.
pub(crate) struct Names {
    pub states: Vec<String>,
    pub vias: Vec<Vec<Vec<String>>>,
}

impl Names {
    /// The report's states, from the visits logged (at times of the
    /// session's clock, given from `time0` s: the run's start).
    fn visits_into(&self, report: &mut RunReport, visits: &[monitor::Visit], time0: f64) {
        for (k, v) in visits.iter().enumerate() {
            let at = v.at - time0;
            if k > 0 {
                report.exit(at);
            }
            let via = v.via.and_then(|(from, t)| self.vias.get(from).and_then(|s| s.get(t)).cloned());
            report.enter(self.states.get(v.state).map_or("?", String::as_str), at, via);
        }
    }
}

struct ExecTransition {
    destination: usize,
    conditions: Vec<ExecCondition>,
    properties: Vec<Property>,
    /// Whether one of its properties is `hardware_failure`.
    hardware_failure: bool,
}

struct ExecState {
    name: String,
    end: Option<Outcome>,
    controllers: Vec<ExecController>,
    transitions: Vec<ExecTransition>,
}

struct Actuator {
    name: String,
    driver: usize,
    index: u32,
}

/// A driver's calls, as the monitor names them.
#[derive(Debug, Clone, Copy, Default)]
struct DriverCalls {
    start: CallId,
    command: CallId,
    publish: CallId,
    advance: CallId,
    stop: CallId,
}

struct ExecDriver {
    driver: Driver,
    slots: Vec<ChannelSlot>,
    calls: DriverCalls,
}

/// A machine ready to run: every component built and bound.
pub struct Prepared {
    platform: String,
    action: Option<String>,
    dt: f64,
    initial: usize,
    states: Vec<ExecState>,
    drivers: Vec<ExecDriver>,
    actuators: Vec<Actuator>,
    channels: Vec<Channel>,
    data: Vec<f64>,
    stamps: Vec<f64>,
    /// Each channel as the tick checks it.
    watched: Vec<Watched>,
    /// The stamp of each channel's last sample checked to be finite.
    checked_stamps: Vec<f64>,
    /// Each driver's id (its index in `drivers`), for fault messages.
    driver_ids: Vec<String>,
    arm: Option<usize>,
    pose_slot: Option<ChannelSlot>,
    limits: Option<crate::manifest::Limits>,
    setup: DriverSetup,
    /// The arm's joint figures, if a driver provides `arm.joints`.
    joints: Option<joints::JointStats>,
    /// Whether the arm follows its commands, if a driver provides `arm.pose`.
    stall: Option<stall::StallWatch>,
    /// The scenario simulated, for the report.
    scenario: Option<ScenarioInfo>,
    /// Each loaded bundle's allocation counter.
    counters: Vec<(String, eima_plugin_api::BundleAllocationsFn)>,
    /// The states' components and schemas, for the control socket.
    catalog: Option<control::Catalog>,
    control: Option<ControlSocket>,
    recording: Option<observe::Recording>,
    /// Whether the report gives where the tool and the objects were at each state's first entry.
    log_poses: bool,
    poses: Option<observe::PoseLog>,
    /// The manifest's per-call budgets (honoured on the realtime clock).
    budgets: budget::Budgets,
    /// The manifest's `[budgets]` as written (the watchdog's deadlines).
    manifest_budgets: Option<crate::manifest::Budgets>,
    /// Every kind of plugin call of the run, for the monitor.
    calls: Arc<CallTable>,
    /// What the run shares with its watchers.
    monitor: Arc<Monitor>,
    /// Each component's bundle, for fault messages.
    bundle_of: HashMap<String, String>,
    /// The states' and transitions' names, for reports and recordings.
    names: Arc<Names>,
    /// Where the realtime status line is drawn, if it is.
    status: Option<Box<dyn std::io::Write + Send>>,
    /// On a session's drivers ([`prepare_on`]): started already, parked at the end.
    session: Option<Session>,
    /// The session's drivers after the run, parked.
    parked: Option<Rig>,
}

/// A run on a session's drivers.
#[derive(Debug, Clone)]
struct Session {
    /// Each driver's time at its first tick of the run, s (a driver thread's
    /// own clock may lag the control thread's).
    driver_times: Vec<f64>,
    /// The session's time at the run's first tick, s.
    time0_s: f64,
}

/// Scales a 3-vector down to at most `max` in length.
fn clamp_norm(v: &mut [f64], max: f64) {
    let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    if n > max {
        v.iter_mut().for_each(|x| *x *= max / n);
    }
}

/// The safety filter: clamps the arm's twist to the manifest's speed
/// limits, and stops any motion that would leave the workspace box by the
/// next tick (`dt` s on; the tool's pose from `pose_slot`). A command that is
/// not a twist is left alone (the arbitrator refuses one for the arm).
fn safety(
    cmd: &mut Command,
    frame: &SensorFrame<'_>,
    limits: Option<&crate::manifest::Limits>,
    pose_slot: Option<ChannelSlot>,
    dt: f64,
) {
    let (Some(limits), Command::Twist(t)) = (limits, cmd) else { return };
    clamp_norm(&mut t.linear, limits.max_linear_speed);
    clamp_norm(&mut t.angular, limits.max_angular_speed);
    // No `arm.pose` channel: the box cannot be checked here (the
    // translation checked the waypoints).
    let Some(slot) = pose_slot else { return };
    match Pose::from_slice(frame.read(slot)).filter(|p| p.position.iter().all(|x| x.is_finite())) {
        // Stop any component of the motion that would take the tool out of
        // the box by the next tick.
        Some(pose) => {
            for i in 0..3 {
                let next = pose.position[i] + t.linear[i] * dt;
                if (next < limits.workspace_min[i] && t.linear[i] < 0.0)
                    || (next > limits.workspace_max[i] && t.linear[i] > 0.0)
                {
                    t.linear[i] = 0.0;
                }
            }
        }
        // A pose channel without a valid pose: no motion at all.
        None => *t = Twist::ZERO,
    }
}

impl Prepared {
    /// Records this run into the MCAP file `path` (see [`crate::record`]),
    /// with `attachments` (name, media type, bytes: the action, the manifest).
    pub fn record_to(
        &mut self,
        path: &std::path::Path,
        attachments: Vec<(String, String, Vec<u8>)>,
    ) -> Result<(), String> {
        self.observe_to(Some(path), attachments, Vec::new())
    }

    /// Records this run into `path` (if given) and streams the recording's
    /// messages to the `live` sinks (a live view), from the recorder's
    /// thread: the tick only copies fixed-size records into its queue.
    pub fn observe_to(
        &mut self,
        path: Option<&std::path::Path>,
        attachments: Vec<(String, String, Vec<u8>)>,
        live: Vec<Arc<dyn crate::live::LiveSink>>,
    ) -> Result<(), String> {
        let names = crate::record::Names {
            states: self.names.states.clone(),
            vias: self.names.vias.clone(),
            channels: self.channels.iter().map(|c| (c.name.clone(), c.unit.clone())).collect(),
            actuators: self.actuators.iter().map(|a| a.name.clone()).collect(),
            scene: Some({
                let find = |name: &str| self.channels.iter().position(|c| c.name == name);
                crate::record::Scene {
                    links: find(crate::record::LINK_POSES),
                    objects: find(crate::record::OBJECT_POSES),
                    world: self.setup.world.clone(),
                }
            }),
            start_s: self.time0(),
        };
        let recorder = crate::record::Recorder::start(path, names, attachments, live)?;
        self.recording = Some(observe::Recording::new(recorder, self.channels.len()));
        Ok(())
    }

    /// Runs in the world of `scenario` instead of the action's beliefs: the
    /// drivers receive its [`WorldSpec`](crate::scenario::WorldSpec), and the report names it.
    pub fn use_scenario(&mut self, scenario: &Scenario) {
        self.setup.world = scenario.world.clone();
        self.scenario = Some(ScenarioInfo { path: scenario.path.display().to_string(), seed: scenario.seed });
    }

    /// Gives, in the report ([`RunReport::state_poses`]), where the tool
    /// and each object were as each state was first entered.
    pub fn log_poses(&mut self) {
        self.log_poses = true;
    }

    /// A run on a session's drivers that will not be run: the drivers back,
    /// untouched (nothing was started or ticked).
    pub fn into_rig(mut self) -> Rig {
        let session = self.session.take().unwrap_or(Session { driver_times: Vec::new(), time0_s: 0.0 });
        Rig {
            drivers: std::mem::take(&mut self.drivers),
            data: std::mem::take(&mut self.data),
            stamps: std::mem::take(&mut self.stamps),
            time_s: session.time0_s,
            driver_times: session.driver_times,
            world: self.setup.world.clone(),
            dt: self.dt,
        }
    }

    /// The session time the run starts at, s (0 but on a session's drivers).
    fn time0(&self) -> f64 {
        self.session.as_ref().map_or(0.0, |s| s.time0_s)
    }

    /// The world the drivers will receive (`DriverSetup::world`).
    pub fn world(&self) -> &crate::scenario::WorldSpec {
        &self.setup.world
    }

    /// Draws the one-line status view of a realtime run on `out` (a
    /// terminal: the line is redrawn in place with `\r` and cleared at the
    /// end). Ignored on the lockstep clock.
    pub fn show_status(&mut self, out: Box<dyn std::io::Write + Send>) {
        self.status = Some(out);
    }

    /// Serves the control socket at `path` for this run (see [`ControlSocket`]).
    pub fn open_control(&mut self, path: &std::path::Path) -> Result<(), String> {
        let control = self.run_control()?;
        self.control = Some(control::open(path, control)?);
        Ok(())
    }

    /// The slow interface of this run, for a server that answers it from
    /// threads of its own (once per run: the control socket uses it too).
    pub fn run_control(&mut self) -> Result<RunControl, String> {
        let catalog = self.catalog.take().ok_or("the run's control is already taken")?;
        Ok(control::run_control(catalog, self.monitor.clone(), self.calls.clone(), self.names.clone(), self.time0()))
    }

    /// A sample holding a non-finite value (NaN, ±∞) is no measurement: a
    /// driver with no measurement publishes nothing (its channel goes stale),
    /// so one that publishes a non-finite value is at fault — safe stop, the
    /// driver and the channel named — before any component reads the value
    /// or the recorder writes it. Display-only channels are exempt (NaN pads
    /// them past their content; nothing reads them). Each sample is checked
    /// once (a driver thread's latest is read again until it publishes
    /// another); allocation-free but for the fault's message.
    fn check_finite_samples(&mut self) -> Result<(), Fault> {
        for (i, w) in self.watched.iter().enumerate() {
            let k = w.index as usize;
            let stamp = self.stamps[k];
            if stamp.to_bits() == self.checked_stamps[k].to_bits() || w.display_only {
                continue; // no new sample
            }
            self.checked_stamps[k] = stamp;
            let values = &self.data[w.offset as usize..(w.offset + w.len) as usize];
            if !(stamp.is_finite() || stamp.is_nan()) || !all_finite(values) {
                let c = &self.channels[i];
                return Err(Fault {
                    component: self.driver_ids[c.driver].clone(),
                    bundle: String::new(),
                    during: "publish".to_owned(),
                    reason: format!(
                        "published a non-finite value on `{}` (a driver with no measurement publishes nothing): {values:?}",
                        c.name
                    ),
                    stuck: false,
                });
            }
        }
        Ok(())
    }

    /// Whether a channel is stale: older than three of its periods in its
    /// driver's own time (`times`), one that never published counted from 0.
    /// A channel faster than the control rate is published once a tick, so
    /// its period counts as the tick's.
    /// A driver whose time has not moved for `frozen_after` s of control
    /// time (a driver thread starved, or stuck where no deadline sees it)
    /// counts as stale too: its samples are not news. `progress` holds, per
    /// driver, its time last seen and the control time it last moved.
    fn stale(&self, times: &[f64], now: f64, progress: &mut [(f64, f64)], frozen_after: f64) -> bool {
        let mut frozen = false;
        for (t, (seen, moved_at)) in times.iter().zip(progress.iter_mut()) {
            if t.to_bits() != seen.to_bits() {
                *seen = *t;
                *moved_at = now;
            }
            frozen |= now - *moved_at > frozen_after;
        }
        frozen
            || self.watched.iter().any(|w| {
                let now = times[w.driver as usize];
                let s = self.stamps[w.index as usize];
                // A NaN stamp (never published) compares false: age from 0.
                let age = if s.is_nan() { now } else { now - s };
                age > w.stale_after
            })
    }
}

/// The names of `properties`, for reports and recordings.
fn property_names(properties: &[Property]) -> Vec<String> {
    properties.iter().map(|p| p.name().to_owned()).collect()
}

/// Whether every value is finite: `x − x` is 0 for a finite `x` and NaN
/// for NaN or ±∞, so the sum of those is 0 exactly when all are finite (in
/// any order: four lanes, which the compiler vectorises).
#[inline]
#[allow(clippy::eq_op)] // x − x on purpose: 0, or NaN for a non-finite x
fn all_finite(values: &[f64]) -> bool {
    let mut lanes = [0.0; 4];
    let mut chunks = values.chunks_exact(4);
    for c in &mut chunks {
        for (lane, x) in lanes.iter_mut().zip(c) {
            *lane += x - x;
        }
    }
    let rest: f64 = chunks.remainder().iter().map(|x| x - x).sum();
    lanes[0] + lanes[1] + lanes[2] + lanes[3] + rest == 0.0
}

#[cfg(test)]
mod tests {
    use super::all_finite;

    #[test]
    fn all_finite_finds_any_nan_or_infinity_wherever_it_is() {
        for n in 0..13 {
            let mut v: Vec<f64> = (0..n).map(|i| (i as f64 - 6.0) * 1e300).collect();
            assert!(all_finite(&v), "{v:?}");
            for i in 0..n {
                for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                    let keep = v[i];
                    v[i] = bad;
                    assert!(!all_finite(&v), "{bad} at {i} of {n}");
                    v[i] = keep;
                }
            }
        }
    }
}
