//! The executor: runs an [`EmbodiedMachine`], the hybrid automaton, tick by
//! tick (DESIGN.md, "Execution").
//!
//! Everything is built at start-up: every controller and condition of every
//! state is instantiated with its typed attributes and bound to its sensor
//! channels' slots, every actuator resolved to its driver. A tick then does:
//! drivers publish into the preallocated sensor frame → stale channels raise
//! the hardware fault flag → every condition of the current state is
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
//! latest-value channels (triple buffers).
//!
//! Outcomes: `success` (a success end state), `failure` (a failure end
//! state, through the machine's own transitions), `fault` (a plugin failed,
//! panicked, commanded a non-finite value or overran its time budget: safe
//! stop — zero twist, the hand keeps its last command — and the component
//! and reason reported).
//!
//! Time budgets (the manifest's `[budgets]`, opt-in) apply on the realtime
//! clock only: each controller call (`enter`, `step`) and condition call
//! (`enter`, `check`) on the control thread, and each driver call
//! (`command`, `publish`, `advance`) on its driver thread, is measured in
//! that thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`); one that takes longer
//! than its kind's budget is a fault: "exceeded its budget of N µs of CPU
//! time (took M µs)". The lockstep clock ignores budgets: it has no
//! wall-clock budget at all, and its runs stay deterministic. A driver's
//! `start` and `stop` are not budgeted (they are outside the ticks).
//!
//! A realtime run can show a one-line status view ([`Prepared::show_status`]):
//! platform, state, simulated time and overruns, redrawn a few times a
//! second from a thread of its own out of atomics the tick stores.

mod budget;
mod control;
mod joints;
pub mod latest;
mod report;
mod status;
mod threads;

use std::collections::HashMap;

use eima_plugin_api::{
    ActuatorCommand, AttrValue, AttributeSet, ChannelSlot, ChannelWriter, DriverSetup, Pose, SensorFrame, StepStatus,
    TickContext,
};

pub use control::ControlSocket;
pub use joints::{FLANGE_CHANNEL, JOINTS_CHANNEL};
pub use report::{
    ArmSummary, Fault, JointSummary, Outcome, PoseFrame, RealtimeFigures, ReportPose, RunReport, ScenarioInfo,
    StateVisit, TickAllocations,
};
pub use status::status_line;

use crate::{
    action::{Property, StateType},
    manifest::Manifest,
    plugin::{BuildError, ComponentFault, Condition, Controller, Driver, Registry},
    scenario::{Scenario, SimWorld},
    translate::EmbodiedMachine,
};

/// Why a run could not start.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    /// A component could not be built.
    #[error("state `{state}`: {error}")]
    Build {
        /// The state it belongs to (or `drivers`).
        state: String,
        /// Why.
        error: BuildError,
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

/// Lateness of tick starts against their deadlines, in 1 µs buckets up to
/// 100 ms (preallocated: recording a tick allocates nothing).
struct Lateness {
    buckets: Vec<u64>,
    max_ns: u64,
    overruns: u64,
    ticks: u64,
}

impl Lateness {
    const BUCKETS: usize = 100_000;

    fn new() -> Self {
        Self { buckets: vec![0; Self::BUCKETS + 1], max_ns: 0, overruns: 0, ticks: 0 }
    }

    #[inline]
    fn record(&mut self, late_ns: u64, period_ns: u64) {
        let us = (late_ns / 1000) as usize;
        self.buckets[us.min(Self::BUCKETS)] += 1;
        self.max_ns = self.max_ns.max(late_ns);
        self.overruns += u64::from(late_ns > period_ns);
        self.ticks += 1;
    }

    /// The lateness below which a fraction `q` of the ticks started, µs.
    fn quantile_us(&self, q: f64) -> f64 {
        let target = (q * self.ticks as f64).ceil().max(1.0) as u64;
        let mut seen = 0;
        for (us, n) in self.buckets.iter().enumerate() {
            seen += n;
            if seen >= target {
                return us as f64;
            }
        }
        Self::BUCKETS as f64
    }
}

/// Waits until `deadline`: sleeps while more than 200 µs remain, then spins.
#[inline]
fn wait_until(deadline: std::time::Instant) {
    const SPIN: std::time::Duration = std::time::Duration::from_micros(200);
    loop {
        let now = std::time::Instant::now();
        if now >= deadline {
            return;
        }
        let left = deadline - now;
        if left > SPIN {
            std::thread::sleep(left - SPIN);
        } else {
            std::hint::spin_loop();
        }
    }
}

struct Channel {
    name: String,
    unit: String,
    slot: ChannelSlot,
    period_s: f64,
    /// For recordings and live views only ([`crate::plugin::DISPLAY_ONLY_CHANNELS`]):
    /// no component reads it, and its values past the content may be NaN.
    display_only: bool,
}

struct ExecController {
    controller: Controller,
    actuator: usize,
    priority: i64,
}

struct ExecTransition {
    destination: usize,
    conditions: Vec<Condition>,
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

/// A state entered: which, through which transition (state, index), when.
#[derive(Clone, Copy)]
struct Visit {
    state: usize,
    via: Option<(usize, usize)>,
    at: f64,
}

struct Actuator {
    name: String,
    driver: usize,
    index: u32,
}

struct ExecDriver {
    driver: Driver,
    slots: Vec<ChannelSlot>,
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
    /// The last sample of each channel whose values were all finite, and its
    /// stamp: a sample with a non-finite value is replaced by it.
    good_data: Vec<f64>,
    good_stamps: Vec<f64>,
    /// The stamp of each channel's last refused sample.
    refused_stamps: Vec<f64>,
    /// Per channel, the samples refused for a non-finite value.
    non_finite: Vec<u64>,
    arm: Option<usize>,
    pose_slot: Option<ChannelSlot>,
    limits: Option<crate::manifest::Limits>,
    setup: DriverSetup,
    /// The arm's joint figures, if a driver provides `arm.joints`.
    joints: Option<joints::JointStats>,
    /// The scenario simulated, for the report.
    scenario: Option<ScenarioInfo>,
    /// Each loaded bundle's allocation counter.
    counters: Vec<(String, eima_plugin_api::BundleAllocationsFn)>,
    /// The states' components and schemas, for the control socket.
    catalog: Option<control::Catalog>,
    control: Option<ControlSocket>,
    recorder: Option<crate::record::Recorder>,
    /// The manifest's per-call budgets (honoured on the realtime clock).
    budgets: budget::Budgets,
    /// Where the realtime status line is drawn, if it is.
    status: Option<Box<dyn std::io::Write + Send>>,
}

fn attributes_from_json(map: &serde_json::Map<String, serde_json::Value>) -> Result<AttributeSet, String> {
    let mut set = AttributeSet::new();
    for (k, v) in map {
        set.set(k, crate::translate::attr_from_json(v).map_err(|e| format!("`{k}`: {e}"))?);
    }
    Ok(set)
}

/// Builds everything a run of `machine` needs from the manifest's drivers
/// and the loaded bundles.
pub fn prepare(machine: &EmbodiedMachine, manifest: &Manifest, registry: &Registry) -> Result<Prepared, StartError> {
    let rate = machine.control_rate_hz;
    if !(rate > 0.0 && rate.is_finite()) {
        return Err(StartError::Inconsistent(format!("control_rate_hz {rate} is not a positive rate")));
    }
    let dt = 1.0 / rate;
    if manifest.drivers.is_empty() {
        return Err(StartError::Manifest(format!(
            "{}: the manifest names no [[driver]]: nothing would move",
            manifest.file.display()
        )));
    }
    // Translation refuses a manifest without limits; an embodied machine
    // run directly (`--embodied`) has not been through it, and the safety
    // filter must never run without them.
    if manifest.limits.is_none() {
        return Err(StartError::Manifest(format!(
            "{}: the manifest has no [limits] (speeds and workspace box): nothing runs without its safety limits; add [limits]",
            manifest.file.display()
        )));
    }

    // Drivers, their channels and actuators.
    let mut channels: Vec<Channel> = Vec::new();
    let mut actuators: Vec<Actuator> = Vec::new();
    let mut drivers = Vec::new();
    let mut offset = 0u32;
    // The limits declared by the driver providing `arm.joints`.
    let mut joint_limits = None;
    for entry in &manifest.drivers {
        let mut attributes = entry.attributes.clone();
        if let Some(backend) = &entry.backend {
            let offers = registry.component(&entry.id).is_some_and(|(_, d)| d.attribute_index("backend").is_some());
            if !offers {
                return Err(StartError::Manifest(format!(
                    "{}:{}: driver `{}` offers no choice of backend (it has no `backend` attribute), so `backend = \"{backend}\"` cannot be honoured; remove it, or use a driver that has that backend",
                    manifest.file.display(),
                    entry.at.line,
                    entry.id
                )));
            }
            attributes.set("backend", AttrValue::Text(backend.as_str().into()));
        }
        let driver = registry
            .build_driver(&entry.id, &attributes)
            .map_err(|error| StartError::Build { state: "drivers".to_owned(), error })?;
        let (_, d) = registry.component(&entry.id).expect("built, so known");
        if joint_limits.is_none()
            && let Some(c) = d.provides.iter().find(|c| c.name == JOINTS_CHANNEL)
        {
            // The values the driver was built with, defaults filled in.
            let resolved = AttributeSet::resolve(&d.attributes, &attributes).unwrap_or_default();
            joint_limits = Some(joints::JointLimits::from_attributes(&resolved, c.len as usize, &entry.id));
            // The arm starts at the manifest's home joints: one per joint.
            if let Some(robot) = &manifest.robot
                && robot.home_joints.len() != c.len as usize
            {
                return Err(StartError::Manifest(format!(
                    "{}:{}: `robot.home_joints` has {} values, and the arm of driver `{}` has {} joints: give one value per joint",
                    manifest.file.display(),
                    robot.at.line,
                    robot.home_joints.len(),
                    entry.id,
                    c.len
                )));
            }
        }
        let mut slots = Vec::new();
        for c in d.provides.iter() {
            let slot = ChannelSlot { index: channels.len() as u32, offset, len: c.len };
            offset += c.len;
            slots.push(slot);
            let display_only = crate::plugin::DISPLAY_ONLY_CHANNELS.contains(&c.name.as_str());
            channels.push(Channel {
                name: c.name.to_string(),
                unit: c.unit.to_string(),
                slot,
                period_s: c.period_s,
                display_only,
            });
        }
        for (i, a) in d.actuators.iter().enumerate() {
            actuators.push(Actuator { name: a.to_string(), driver: drivers.len(), index: i as u32 });
        }
        drivers.push(ExecDriver { driver, slots });
    }
    let by_name: HashMap<&str, ChannelSlot> = channels.iter().map(|c| (c.name.as_str(), c.slot)).collect();
    let published = || channels.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(", ");
    let bind = |state: &str, id: &str| -> Result<Vec<ChannelSlot>, StartError> {
        let (_, d) = registry.component(id).ok_or_else(|| StartError::Build {
            state: state.to_owned(),
            error: BuildError::UnknownComponent { id: id.to_owned(), suggestion: None },
        })?;
        d.requires
            .iter()
            .map(|ch| {
                by_name.get(ch.as_str()).copied().ok_or_else(|| StartError::MissingChannel {
                    state: state.to_owned(),
                    component: id.to_owned(),
                    channel: ch.to_string(),
                    published: published(),
                })
            })
            .collect()
    };

    let index: HashMap<&str, usize> = machine.states.iter().enumerate().map(|(i, s)| (s.name.as_str(), i)).collect();
    let schema =
        |id: &str| registry.component(id).map(|(_, d)| d.attributes.iter().cloned().collect()).unwrap_or_default();
    let mut catalog = control::Catalog { states: Vec::new() };
    let mut states = Vec::new();
    for s in &machine.states {
        let end = match s.ty {
            StateType::Success => Some(Outcome::Success),
            StateType::Failure => Some(Outcome::Failure),
            _ => None,
        };
        let mut controllers = Vec::new();
        for c in &s.controllers {
            let attrs = attributes_from_json(&c.attributes)
                .map_err(|e| StartError::Inconsistent(format!("state `{}`, `{}`: {e}", s.name, c.id)))?;
            let slots = bind(&s.name, &c.id)?;
            let controller = registry
                .build_controller(&c.id, &attrs, &slots)
                .map_err(|error| StartError::Build { state: s.name.clone(), error })?;
            let actuator =
                actuators.iter().position(|a| a.name == c.actuator).ok_or_else(|| StartError::MissingActuator {
                    state: s.name.clone(),
                    component: c.id.clone(),
                    actuator: c.actuator.clone(),
                })?;
            controllers.push(ExecController { controller, actuator, priority: c.priority });
        }
        let mut transitions = Vec::new();
        for t in &s.transitions {
            let destination = *index.get(t.destination.as_str()).ok_or_else(|| {
                StartError::Inconsistent(format!(
                    "state `{}` has a transition to `{}`, which is no state",
                    s.name, t.destination
                ))
            })?;
            let mut conditions = Vec::new();
            let mut properties: Vec<Property> = Vec::new();
            for c in &t.conditions {
                let attrs = attributes_from_json(&c.attributes)
                    .map_err(|e| StartError::Inconsistent(format!("state `{}`, `{}`: {e}", s.name, c.id)))?;
                let slots = bind(&s.name, &c.id)?;
                conditions.push(
                    registry
                        .build_condition(&c.id, &attrs, &slots)
                        .map_err(|error| StartError::Build { state: s.name.clone(), error })?,
                );
                if !properties.contains(&c.property) {
                    properties.push(c.property);
                }
            }
            let hardware_failure = properties.contains(&Property::HardwareFailure);
            transitions.push(ExecTransition { destination, conditions, properties, hardware_failure });
        }
        let mut components: Vec<control::CatalogComponent> = s
            .controllers
            .iter()
            .enumerate()
            .map(|(i, c)| control::CatalogComponent {
                id: c.id.clone(),
                property: None,
                target: control::Target::Controller(i),
                schema: schema(&c.id),
            })
            .collect();
        for (ti, t) in s.transitions.iter().enumerate() {
            for (ci, c) in t.conditions.iter().enumerate() {
                components.push(control::CatalogComponent {
                    id: c.id.clone(),
                    property: Some(c.property.name().to_owned()),
                    target: control::Target::Condition(ti, ci),
                    schema: schema(&c.id),
                });
            }
        }
        catalog.states.push((s.name.clone(), components));
        states.push(ExecState { name: s.name.clone(), end, controllers, transitions });
    }
    let initial = *index
        .get(machine.initial.as_str())
        .ok_or_else(|| StartError::Inconsistent(format!("the initial state `{}` is no state", machine.initial)))?;

    let robot = manifest.robot.as_ref();
    let setup = DriverSetup {
        control_dt_s: dt,
        base_pose: Pose {
            position: robot.map_or([0.0; 3], |r| r.base_position),
            orientation: robot.map_or([0.0, 0.0, 0.0, 1.0], |r| r.base_orientation),
        },
        home_joints: robot.map(|r| r.home_joints.iter().copied().collect()).unwrap_or_default(),
        world_json: SimWorld::from_beliefs(&machine.world).to_json().into(),
    };
    let joints = by_name.get(JOINTS_CHANNEL).map(|&slot| {
        joints::JointStats::new(slot, by_name.get(FLANGE_CHANNEL).copied(), joint_limits.unwrap_or_default())
    });
    let total = offset as usize;
    Ok(Prepared {
        platform: machine.platform.clone(),
        action: machine.action.clone(),
        dt,
        initial,
        states,
        drivers,
        arm: actuators.iter().position(|a| a.name == "arm"),
        pose_slot: by_name.get("arm.pose").copied(),
        actuators,
        stamps: vec![f64::NAN; channels.len()],
        good_stamps: vec![f64::NAN; channels.len()],
        refused_stamps: vec![f64::NAN; channels.len()],
        non_finite: vec![0; channels.len()],
        channels,
        data: vec![0.0; total],
        good_data: vec![0.0; total],
        limits: manifest.limits.clone(),
        setup,
        joints,
        scenario: None,
        counters: registry.bundles().iter().filter_map(|b| b.allocations.map(|f| (b.name.clone(), f))).collect(),
        catalog: Some(catalog),
        control: None,
        recorder: None,
        budgets: budget::Budgets::from_manifest(manifest.budgets.as_ref()),
        status: None,
    })
}

/// Scales a 3-vector down to at most `max` in length.
fn clamp_norm(v: &mut [f64], max: f64) {
    let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    if n > max {
        v.iter_mut().for_each(|x| *x *= max / n);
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
        let names = crate::record::Names {
            states: self.states.iter().map(|s| s.name.clone()).collect(),
            vias: self
                .states
                .iter()
                .map(|s| {
                    s.transitions.iter().map(|t| t.properties.iter().map(|p| p.name().to_owned()).collect()).collect()
                })
                .collect(),
            channels: self.channels.iter().map(|c| (c.name.clone(), c.unit.clone())).collect(),
            actuators: self.actuators.iter().map(|a| a.name.clone()).collect(),
            scene: serde_json::from_str::<crate::scenario::SimWorld>(self.world_json()).ok().map(|world| {
                let find = |name: &str| self.channels.iter().position(|c| c.name == name);
                crate::record::Scene {
                    links: find(crate::record::LINK_POSES),
                    objects: find(crate::record::OBJECT_POSES),
                    world,
                }
            }),
        };
        self.recorder = Some(crate::record::Recorder::start(path, names, attachments)?);
        Ok(())
    }

    /// Runs in the world of `scenario` instead of the action's beliefs: the
    /// drivers receive its [`SimWorld`], and the report names it.
    pub fn use_scenario(&mut self, scenario: &Scenario) {
        self.setup.world_json = scenario.world.to_json().into();
        self.scenario = Some(ScenarioInfo { path: scenario.path.display().to_string(), seed: scenario.seed });
    }

    /// The world JSON the drivers will receive (`DriverSetup::world_json`).
    pub fn world_json(&self) -> &str {
        self.setup.world_json.as_str()
    }

    /// Draws the one-line status view of a realtime run on `out` (a
    /// terminal: the line is redrawn in place with `\r` and cleared at the
    /// end). Ignored on the lockstep clock.
    pub fn show_status(&mut self, out: Box<dyn std::io::Write + Send>) {
        self.status = Some(out);
    }

    /// Serves the control socket at `path` for this run (see [`ControlSocket`]).
    pub fn open_control(&mut self, path: &std::path::Path) -> Result<(), String> {
        let catalog = self.catalog.take().ok_or("the control socket is already open")?;
        self.control = Some(control::open(path, catalog)?);
        Ok(())
    }

    /// Runs the machine on the chosen clock until an end state, a fault or
    /// the time limit.
    pub fn run(mut self, options: &RunOptions) -> RunReport {
        let dt = self.dt;
        let mut report = RunReport::new(self.platform.clone(), self.action.clone());
        report.scenario = self.scenario.clone();
        for d in &mut self.drivers {
            if let Err(f) = d.driver.start(&self.setup) {
                return report.faulted(f, 0, 0.0, &self.states[self.initial].name);
            }
        }
        let mut commands: Vec<Option<(i64, ActuatorCommand)>> = vec![None; self.actuators.len()];
        let mut last: Vec<ActuatorCommand> = vec![ActuatorCommand::default(); self.actuators.len()];
        let mut current = self.initial;
        let mut entered_at = 0.0;
        let mut controllers_done = false;
        let mut tick: u64 = 0;
        // State visits as (state, the transition that entered it, time), in
        // room reserved now so that a transition does not allocate on the tick;
        // turned into the report's names after the run.
        let mut visits: Vec<Visit> = Vec::with_capacity(4096);
        visits.push(Visit { state: current, via: None, at: 0.0 });
        let mut fresh = true;
        let realtime = options.clock == Clock::Realtime;
        // Budgets hold on the realtime clock only.
        let budgets = if realtime { self.budgets } else { budget::Budgets::default() };
        tracing::info!(
            "running `{}` on `{}`: {} states, {} clock at {} Hz",
            self.action.as_deref().unwrap_or("(unnamed)"),
            self.platform,
            self.states.len(),
            if realtime { "realtime" } else { "lockstep" },
            1.0 / dt
        );
        if budgets.any() {
            let show = |b: budget::Budget| b.us().map_or_else(|| "none".to_owned(), |us| format!("{us} µs"));
            tracing::info!(
                "budgets of thread CPU time per call: controller {}, condition {}, driver {}",
                show(budgets.controller),
                show(budgets.condition),
                show(budgets.driver)
            );
        } else if self.budgets.any() {
            tracing::info!("the manifest's [budgets] are ignored on the lockstep clock");
        }
        let mut lateness = realtime.then(Lateness::new);
        let period_ns = (dt * 1e9) as u64;
        let start = std::time::Instant::now();
        // Realtime: every driver on a thread of its own.
        let mut driver_threads: Vec<threads::DriverThread> = Vec::new();
        if realtime {
            let frame_len = (self.data.len(), self.stamps.len());
            for (i, d) in std::mem::take(&mut self.drivers).into_iter().enumerate() {
                let own: Vec<usize> =
                    self.actuators.iter().enumerate().filter(|(_, a)| a.driver == i).map(|(k, _)| k).collect();
                match threads::spawn(d, own, start, dt, frame_len, budgets.driver) {
                    Ok(t) => driver_threads.push(t),
                    Err(e) => {
                        // No run with a driver missing: stop the others, give every
                        // driver back, end before the first tick.
                        for t in driver_threads.drain(..) {
                            self.drivers.extend(t.join());
                        }
                        report.stopped = Some(e);
                        for d in &mut self.drivers {
                            let _ = d.driver.stop();
                        }
                        report.finish(Outcome::Failure, 0, 0.0);
                        return report;
                    }
                }
            }
            // The first samples, before the first tick (stale channels would
            // otherwise raise hardware_failure while threads start).
            let wait_from = std::time::Instant::now();
            while !driver_threads.iter_mut().all(|t| t.read(&mut self.data, &mut self.stamps))
                && wait_from.elapsed() < std::time::Duration::from_secs(1)
            {
                std::thread::sleep(std::time::Duration::from_micros(50));
            }
        }
        let wait_for_recorder = !realtime;
        let mut recorded_stamps = vec![f64::NAN; self.channels.len()];
        if let Some(r) = &mut self.recorder {
            r.push(crate::record::Record::State { state: current as u16, via: None, time_s: 0.0 }, wait_for_recorder);
        }

        // The status view (realtime, when asked for): its own thread reads
        // what the tick stores.
        let mut progress = None;
        let mut view = None;
        if let Some(out) = self.status.take()
            && realtime
        {
            let p = std::sync::Arc::new(status::Progress::default());
            let names = self.states.iter().map(|s| s.name.clone()).collect();
            view = status::start(out, self.platform.clone(), names, p.clone());
            progress = view.is_some().then_some(p);
        }

        // Allocations counted from here to the end of the loop: every tick.
        let bundle_counts: Vec<u64> = self.counters.iter().map(|(_, f)| f()).collect();
        let runtime_count = eima_plugin_api::allocations();

        let outcome = loop {
            let time = tick as f64 * dt;
            if let Some(l) = &mut lateness {
                let deadline = start + std::time::Duration::from_nanos(tick * period_ns);
                wait_until(deadline);
                l.record(std::time::Instant::now().saturating_duration_since(deadline).as_nanos() as u64, period_ns);
            }
            // The slow interface: atomics and a lock-free queue, nothing else.
            if let Some(c) = &self.control {
                let shared = &c.shared;
                if shared.abort.load(std::sync::atomic::Ordering::Relaxed) {
                    report.stopped = Some("aborted through the control socket".to_owned());
                    break Outcome::Failure;
                }
                while let Some(u) = shared.updates.pop() {
                    let state = &mut self.states[u.state];
                    let applied = match u.target {
                        control::Target::Controller(i) => {
                            state.controllers.get_mut(i).map(|c| c.controller.set_attribute(u.index, &u.value))
                        }
                        control::Target::Condition(t, c) => state
                            .transitions
                            .get_mut(t)
                            .and_then(|t| t.conditions.get_mut(c))
                            .map(|c| c.set_attribute(u.index, &u.value)),
                    };
                    if let Some(Err(f)) = applied {
                        tracing::warn!("attribute change refused: {f}");
                    }
                }
                shared.state.store(current, std::sync::atomic::Ordering::Relaxed);
                shared.tick.store(tick, std::sync::atomic::Ordering::Relaxed);
                shared.time_bits.store(time.to_bits(), std::sync::atomic::Ordering::Relaxed);
            }
            if let (Some(p), Some(l)) = (&progress, &lateness) {
                p.publish(current, time, l.overruns);
            }
            // Sensors.
            for d in &mut self.drivers {
                let mut writer = ChannelWriter::new(&mut self.data, &mut self.stamps, &d.slots);
                if let Err(f) = d.driver.publish(time, &mut writer) {
                    break_fault(&mut report, f);
                }
            }
            for t in &mut driver_threads {
                t.read(&mut self.data, &mut self.stamps);
                if let Some(f) = t.fault() {
                    break_fault(&mut report, f);
                }
            }
            if report.fault.is_some() {
                break Outcome::Fault;
            }
            self.refuse_non_finite_samples();
            if let Some(j) = &mut self.joints {
                j.record(&SensorFrame::new(&self.data, &self.stamps));
            }
            // A channel is stale when older than three of its periods (one that
            // never published gets those three periods from the start). A
            // channel faster than the control rate is published once a tick,
            // so its period counts as the tick's.
            let hardware_fault = self.channels.iter().any(|c| {
                let s = self.stamps[c.slot.index as usize];
                let age = if s.is_nan() { time } else { time - s };
                age > 3.0 * c.period_s.max(dt) + 1e-9
            });
            if let Some(r) = &mut self.recorder {
                for (i, c) in self.channels.iter().enumerate() {
                    let stamp = self.stamps[c.slot.index as usize];
                    if stamp.is_nan() || stamp == recorded_stamps[i] {
                        continue; // no new sample since the last one recorded
                    }
                    recorded_stamps[i] = stamp;
                    let start = c.slot.offset as usize;
                    let len = (c.slot.len as usize).min(crate::record::MAX_VALUES);
                    let mut values = [0.0; crate::record::MAX_VALUES];
                    values[..len].copy_from_slice(&self.data[start..start + len]);
                    r.push(
                        crate::record::Record::Sample { channel: i as u16, time_s: stamp, len: len as u16, values },
                        wait_for_recorder,
                    );
                }
            }
            let frame = SensorFrame::new(&self.data, &self.stamps);
            let mut ctx = TickContext {
                tick,
                time_s: time,
                dt_s: dt,
                state_time_s: time - entered_at,
                controllers_done,
                hardware_fault,
            };

            if fresh {
                if let Err(f) = enter(&mut self.states[current], &ctx, &budgets) {
                    break_fault(&mut report, f);
                    break Outcome::Fault;
                }
                fresh = false;
            }

            // Transitions: every condition is checked each tick (stateful
            // conditions, debouncers among them, see every sample); the first
            // transition whose conditions all hold fires.
            let mut fired = None;
            let mut fired_hw = false;
            for (i, t) in self.states[current].transitions.iter_mut().enumerate() {
                let mut all = true;
                for c in &mut t.conditions {
                    let measured = budgets.condition.measure(|| c.check(&frame, &ctx));
                    match budgets.condition.check(measured, c.id(), "check") {
                        Ok(holds) => all &= holds,
                        Err(f) => {
                            break_fault(&mut report, f);
                            break;
                        }
                    }
                }
                if report.fault.is_some() {
                    break;
                }
                // While the hardware is faulty, a hardware_failure transition
                // that holds wins over any other: their sensor data is stale.
                if all && (fired.is_none() || (hardware_fault && t.hardware_failure && !fired_hw)) {
                    fired = Some(i);
                    fired_hw = t.hardware_failure;
                }
            }
            if report.fault.is_some() {
                break Outcome::Fault;
            }
            if let Some(i) = fired {
                let next = self.states[current].transitions[i].destination;
                visits.push(Visit { state: next, via: Some((current, i)), at: time });
                if let Some(r) = &mut self.recorder {
                    let via = Some((current as u16, i as u16));
                    r.push(crate::record::Record::State { state: next as u16, via, time_s: time }, wait_for_recorder);
                }
                current = next;
                entered_at = time;
                if let Some(end) = self.states[current].end {
                    break end;
                }
                ctx.state_time_s = 0.0;
                ctx.controllers_done = false;
                if let Err(f) = enter(&mut self.states[current], &ctx, &budgets) {
                    break_fault(&mut report, f);
                    break Outcome::Fault;
                }
            }

            // Controllers and the arbitrator.
            commands.iter_mut().for_each(|c| *c = None);
            let mut all_done = true;
            for c in &mut self.states[current].controllers {
                let mut out = ActuatorCommand::default();
                let measured = budgets.controller.measure(|| c.controller.step(&frame, &ctx, &mut out));
                match budgets.controller.check(measured, c.controller.id(), "step") {
                    Ok(status) => all_done &= status == StepStatus::Done,
                    Err(f) => {
                        break_fault(&mut report, f);
                        break;
                    }
                }
                if !out.is_finite() {
                    report.fault = Some(Fault {
                        component: c.controller.id().to_owned(),
                        during: "step".to_owned(),
                        reason: format!("commanded a non-finite value: {:?}", out.as_slice()),
                    });
                    break;
                }
                let slot = &mut commands[c.actuator];
                if slot.as_ref().is_none_or(|(p, _)| c.priority > *p) {
                    *slot = Some((c.priority, out));
                }
            }
            if report.fault.is_some() {
                break Outcome::Fault;
            }
            controllers_done = all_done;
            // An arm no controller of this state claims holds still (drivers
            // keep their last command, which may be the last state's motion).
            if let Some(a) = self.arm
                && commands[a].is_none()
            {
                commands[a] = Some((i64::MIN, ActuatorCommand::from_twist(eima_plugin_api::Twist::ZERO)));
            }

            // The safety filter, then the drivers.
            for (a, cmd) in commands.iter().enumerate() {
                let Some((_, mut cmd)) = *cmd else { continue };
                if Some(a) == self.arm {
                    self.safety(&mut cmd, &frame);
                }
                last[a] = cmd;
                if let Some(r) = &mut self.recorder {
                    let (len, values) = (cmd.len.min(eima_plugin_api::COMMAND_CAPACITY as u32) as u16, cmd.values);
                    r.push(
                        crate::record::Record::Command { actuator: a as u16, time_s: time, len, values },
                        wait_for_recorder,
                    );
                }
            }
            for t in &mut driver_threads {
                t.send(|a| commands[a].map(|_| last[a]));
            }
            for (a, act) in self.actuators.iter().enumerate() {
                if commands[a].is_none() || !driver_threads.is_empty() {
                    continue;
                }
                if let Err(f) = self.drivers[act.driver].driver.command(act.index, &last[a]) {
                    break_fault(&mut report, f);
                    break;
                }
            }
            if report.fault.is_some() {
                break Outcome::Fault;
            }
            for d in &mut self.drivers {
                if let Err(f) = d.driver.advance(dt) {
                    break_fault(&mut report, f);
                    break;
                }
            }
            if report.fault.is_some() {
                break Outcome::Fault;
            }
            tick += 1;
            if tick as f64 * dt > options.max_sim_time_s {
                report.stopped = Some(format!("no end state after {} s of simulated time", options.max_sim_time_s));
                break Outcome::Failure;
            }
        };

        let runtime_allocations = eima_plugin_api::allocations() - runtime_count;
        let bundle_allocations: Vec<(String, u64)> =
            self.counters.iter().zip(&bundle_counts).map(|((name, f), before)| (name.clone(), f() - before)).collect();
        report.tick_allocations =
            Some(report::TickAllocations { runtime: runtime_allocations, bundles: bundle_allocations });
        if let Some(l) = &lateness {
            report.realtime = Some(report::RealtimeFigures {
                rate_hz: 1.0 / dt,
                overruns: l.overruns,
                lateness_p50_us: l.quantile_us(0.50),
                lateness_p99_us: l.quantile_us(0.99),
                lateness_p999_us: l.quantile_us(0.999),
                lateness_max_us: l.max_ns as f64 / 1000.0,
                wall_time_s: start.elapsed().as_secs_f64(),
            });
        }
        let time = tick as f64 * dt;
        // The safe stop comes first, before anything slow (joining threads,
        // flushing the recording): through the driver threads while they
        // run, then directly once they are back. Whatever the outcome, the
        // arm stops: an end state runs nothing, and the last twist of the
        // state before would otherwise stay commanded; a fault is a safe
        // stop. The hand keeps its last command (holding the object, or open).
        if driver_threads.is_empty() {
            self.safe_stop();
        } else {
            let stop = ActuatorCommand::from_twist(eima_plugin_api::Twist::ZERO);
            let arm = self.arm;
            for t in &mut driver_threads {
                t.send(|a| (Some(a) == arm).then_some(stop));
            }
            std::thread::sleep(std::time::Duration::from_secs_f64(3.0 * dt));
            let mut lost = false;
            for t in driver_threads {
                let id = t.id.clone();
                match t.join() {
                    Some(d) => self.drivers.push(d),
                    None => {
                        lost = true;
                        tracing::error!("the thread of driver `{id}` panicked");
                    }
                }
            }
            // Driver indices hold only while every driver came back.
            if !lost {
                self.safe_stop();
            }
        }
        if let Some(v) = view {
            v.finish();
        }
        if let Some(r) = self.recorder.take() {
            let dropped = r.dropped;
            if let Err(e) = r.finish() {
                report.recording_error = Some(e);
            } else if dropped > 0 {
                report.recording_error =
                    Some(format!("{dropped} records were dropped: the recorder could not keep up"));
            }
        }
        for (k, &Visit { state, via, at }) in visits.iter().enumerate() {
            if k > 0 {
                report.exit(at);
            }
            let via = via.map(|(from, t)| {
                self.states[from].transitions[t].properties.iter().map(|p| p.name().to_owned()).collect()
            });
            report.enter(&self.states[state].name, at, via);
        }
        for d in &mut self.drivers {
            let _ = d.driver.stop();
        }
        if let Some(slot) = self.pose_slot {
            report.final_tool_pose = Pose::from_slice(SensorFrame::new(&self.data, &self.stamps).read(slot))
                .map(|p| ReportPose::new(PoseFrame::World, p));
        }
        if let Some(j) = &self.joints {
            let (joints, arm) = j.summary(&SensorFrame::new(&self.data, &self.stamps));
            report.joints = Some(joints);
            report.arm = arm;
        }
        report.non_finite_samples = self
            .channels
            .iter()
            .zip(&self.non_finite)
            .filter(|(_, n)| **n > 0)
            .map(|(c, n)| (c.name.clone(), *n))
            .collect();
        for (channel, n) in &report.non_finite_samples {
            tracing::warn!("{n} samples of `{channel}` held a non-finite value and were refused");
        }
        report.finish(outcome, tick, time);
        for v in &report.states {
            match &v.via {
                Some(via) => tracing::debug!("entered `{}` at {:.3} s via {}", v.name, v.entered_at, via.join(" ∧ ")),
                None => tracing::debug!("entered `{}` at {:.3} s", v.name, v.entered_at),
            }
        }
        if let Some(f) = &report.fault {
            tracing::info!("fault: `{}` in `{}`: {}", f.component, f.during, f.reason);
        }
        let result = match outcome {
            Outcome::Success => "success",
            Outcome::Failure => "failure",
            Outcome::Fault => "fault",
        };
        tracing::info!("{result} in `{}` after {tick} ticks ({time:.3} s)", report.final_state);
        report
    }

    /// A sample holding a non-finite value (NaN, ±∞) is no measurement: it is
    /// refused as if it had never arrived. The channel keeps its last good
    /// sample and that sample's stamp, so a driver that keeps publishing
    /// non-finite values lets its channel go stale, which raises
    /// `hardware_failure` as a dead link does; one bad sample among good ones
    /// costs nothing. Display-only channels are exempt (NaN pads them past
    /// their content; nothing reads them). Counted per channel in the report.
    /// Allocation-free: a copy of the channel's values per fresh sample.
    fn refuse_non_finite_samples(&mut self) {
        for (i, c) in self.channels.iter().enumerate() {
            let k = c.slot.index as usize;
            let stamp = self.stamps[k];
            if c.display_only || stamp.to_bits() == self.good_stamps[k].to_bits() {
                continue; // no new sample
            }
            let range = c.slot.offset as usize..(c.slot.offset + c.slot.len) as usize;
            if stamp.is_finite() && self.data[range.clone()].iter().all(|v| v.is_finite()) {
                self.good_data[range.clone()].copy_from_slice(&self.data[range]);
                self.good_stamps[k] = stamp;
            } else {
                self.data[range.clone()].copy_from_slice(&self.good_data[range]);
                self.stamps[k] = self.good_stamps[k];
                // A driver thread's latest sample is read again every tick
                // until it publishes another: count each sample once.
                if stamp.to_bits() != self.refused_stamps[k].to_bits() {
                    self.refused_stamps[k] = stamp;
                    self.non_finite[i] += 1;
                }
            }
        }
    }

    /// Clamps the arm's twist to the manifest's speed limits, and stops any
    /// motion that would leave the workspace box.
    fn safety(&self, cmd: &mut ActuatorCommand, frame: &SensorFrame<'_>) {
        let Some(limits) = &self.limits else { return };
        let mut t = cmd.twist();
        clamp_norm(&mut t.linear, limits.max_linear_speed);
        clamp_norm(&mut t.angular, limits.max_angular_speed);
        let Some(slot) = self.pose_slot else {
            // No `arm.pose` channel: the box cannot be checked here (the
            // translation checked the waypoints).
            cmd.set_twist(t);
            return;
        };
        match Pose::from_slice(frame.read(slot)).filter(|p| p.position.iter().all(|x| x.is_finite())) {
            // Stop any component of the motion that would take the tool out of
            // the box by the next tick.
            Some(pose) => {
                for i in 0..3 {
                    let next = pose.position[i] + t.linear[i] * self.dt;
                    if (next < limits.workspace_min[i] && t.linear[i] < 0.0)
                        || (next > limits.workspace_max[i] && t.linear[i] > 0.0)
                    {
                        t.linear[i] = 0.0;
                    }
                }
            }
            // A pose channel without a valid pose: no motion at all.
            None => t = eima_plugin_api::Twist::ZERO,
        }
        cmd.set_twist(t);
    }

    /// Zero twist to the arm; the hand keeps its last command. A driver the
    /// run lost (its thread panicked) is not in `drivers` any more: nothing
    /// is sent to it.
    fn safe_stop(&mut self) {
        if let Some(a) = self.arm {
            let act = &self.actuators[a];
            if let Some(d) = self.drivers.get_mut(act.driver) {
                let _ = d.driver.command(act.index, &ActuatorCommand::from_twist(eima_plugin_api::Twist::ZERO));
            }
        }
    }
}

fn enter(state: &mut ExecState, ctx: &TickContext, budgets: &budget::Budgets) -> Result<(), ComponentFault> {
    for c in &mut state.controllers {
        let measured = budgets.controller.measure(|| c.controller.enter(ctx));
        budgets.controller.check(measured, c.controller.id(), "enter")?;
    }
    for t in &mut state.transitions {
        for c in &mut t.conditions {
            let measured = budgets.condition.measure(|| c.enter(ctx));
            budgets.condition.check(measured, c.id(), "enter")?;
        }
    }
    Ok(())
}

fn break_fault(report: &mut RunReport, f: ComponentFault) {
    if report.fault.is_none() {
        report.fault = Some(f.into());
    }
}
