//! The run report (`eima run --report`, `--json`).

use eima_plugin_api::Pose;
use serde::Serialize;

use crate::plugin::ComponentFault;

/// How a run ended. Its name ([`Outcome::name`]) is the one text of it, in
/// the report's `result` and in messages alike.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// A success end state was reached.
    Success,
    /// A failure end state was reached (or the run was stopped).
    Failure,
    /// A plugin faulted; safe stop.
    Fault,
}

impl Outcome {
    /// Its name in reports and messages (`success`, `failure`, `fault`).
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Success => "success",
            Outcome::Failure => "failure",
            Outcome::Fault => "fault",
        }
    }

    /// The command's exit code for this outcome.
    pub fn exit_code(self) -> u8 {
        match self {
            Outcome::Success => crate::exit::SUCCESS,
            Outcome::Failure => crate::exit::FAILURE,
            Outcome::Fault => crate::exit::FAULT,
        }
    }
}

impl Serialize for Outcome {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

/// A fault: which component of which bundle, in which call, why.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Fault {
    /// The component id.
    pub component: String,
    /// The bundle that provides it (empty when the runtime cannot tell).
    #[serde(skip_serializing_if = "String::is_empty", default)]
    pub bundle: String,
    /// The call (`step`, `check`, `publish`, …).
    pub during: String,
    /// What went wrong.
    pub reason: String,
    /// The call never returned: the runtime watchdog ended the run, and the
    /// thread stuck in it cannot be stopped, so the process must exit once
    /// the report is written.
    #[serde(skip_serializing_if = "std::ops::Not::not", default)]
    pub stuck: bool,
}

impl From<ComponentFault> for Fault {
    fn from(f: ComponentFault) -> Self {
        Self {
            component: f.component,
            bundle: String::new(),
            during: f.during.to_owned(),
            reason: f.error.to_string(),
            stuck: false,
        }
    }
}

impl Fault {
    /// The one-line summary: ``fault: `x.y` (bundle b) in `step`: why``.
    pub fn summary(&self) -> String {
        let bundle = if self.bundle.is_empty() { String::new() } else { format!(" (bundle {})", self.bundle) };
        format!("fault: `{}`{bundle} in `{}`: {}", self.component, self.during, self.reason)
    }
}

/// One visit of a state.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StateVisit {
    /// The state.
    pub name: String,
    /// When it was entered, s of simulated time.
    pub entered_at: f64,
    /// When it was left (absent for the final state).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub exited_at: Option<f64>,
    /// The properties of the transition that entered it (absent for the initial state).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub via: Option<Vec<String>>,
}

/// What a run did. Deterministic on the lockstep clock: no wall-clock
/// figures are part of it, and the only path is the scenario's, as given.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunReport {
    /// How it ended.
    pub result: Outcome,
    /// The last state.
    pub final_state: String,
    /// Every state visited, in order.
    pub states: Vec<StateVisit>,
    /// Control ticks run.
    pub ticks: u64,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// The arm's joints over the run (absent when no driver provides
    /// `arm.joints`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub joints: Option<Vec<JointSummary>>,
    /// Where the arm ended (absent when no driver provides `arm.joints`, or
    /// it never published).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub arm: Option<ArmSummary>,
    /// The platform.
    pub platform: String,
    /// The action.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub action: Option<String>,
    /// The scenario the run simulated (absent without `--scenario`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scenario: Option<ScenarioInfo>,
    /// The fault, if the result is `fault`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fault: Option<Fault>,
    /// Why the run was stopped without an end state, if it was.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stopped: Option<String>,
    /// Where the arm stalled, if it did: commanded to move, it did not.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stalled: Option<Stalled>,
    /// The tool centre point's pose of the last `arm.pose` sample, in the
    /// world frame (`frame: "world"`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub final_tool_pose: Option<ReportPose>,
    /// Heap allocations made during the ticks (start-up excluded): by the
    /// runtime, and by each bundle. There should be none; a fault's own
    /// message is the one expected exception.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tick_allocations: Option<TickAllocations>,
    /// Why the recording is incomplete or missing, if it is.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recording_error: Option<String>,
    /// Realtime clock only: pacing figures (wall-clock, so not deterministic).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub realtime: Option<RealtimeFigures>,
    /// Where the tool and the world's objects were as each state visited
    /// was first entered (`eima run --poses` only; objects only from a sim
    /// driver's `sim.object_poses`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub state_poses: Option<Vec<StatePoses>>,
}

/// A state's first entry: where the tool and the objects were.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StatePoses {
    /// The state.
    pub state: String,
    /// When it was first entered, s of simulated time.
    pub entered_at: f64,
    /// The tool centre point's position, world frame, m (NaN: no sample yet).
    pub tool: [f64; 3],
    /// Each object of the world, in its order.
    pub objects: Vec<ObjectPosition>,
}

/// Where an object was.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObjectPosition {
    /// The object.
    pub name: String,
    /// Its centre, world frame, m (NaN: no sample yet).
    pub position: [f64; 3],
}

/// The arm stalled: its commands asked it to move, and it did not follow.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stalled {
    /// The state it stalled in.
    pub state: String,
    /// When the stall was seen, s of simulated time.
    pub at_s: f64,
    /// What blocks the motion.
    pub reason: String,
}

/// One joint of the arm over a run: the range it moved through and its
/// fastest speed, beside the limits its driver declares.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JointSummary {
    /// `J1` … `JN`.
    pub name: String,
    /// The lowest position sampled, rad (null if none was).
    pub min: Option<f64>,
    /// The highest position sampled, rad (null if none was).
    pub max: Option<f64>,
    /// The highest |speed|, rad/s: finite differences of consecutive
    /// samples with distinct stamps.
    pub max_speed: f64,
    /// The driver's `joint_min`, rad (null if it declares none).
    pub limit_min: Option<f64>,
    /// The driver's `joint_max`, rad (null if it declares none).
    pub limit_max: Option<f64>,
    /// The driver's `joint_max_speed`, rad/s (null if it declares none).
    pub speed_limit: Option<f64>,
}

/// The arm's last joint sample and the flange pose it gives.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ArmSummary {
    /// The last `arm.joints` sample, rad.
    pub final_joints: Vec<f64>,
    /// The last `arm.flange_pose` sample: the flange, in the robot's base
    /// frame (`frame: "base"`; absent when no driver provides the channel).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub final_flange_pose: Option<ReportPose>,
}

/// The scenario of a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScenarioInfo {
    /// The scenario file, as given on the command line.
    pub path: String,
    /// Its seed.
    pub seed: u64,
}

/// How well a realtime run kept its rate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RealtimeFigures {
    /// The control rate, Hz.
    pub rate_hz: f64,
    /// Ticks that started more than one period late.
    pub overruns: u64,
    /// Median lateness of a tick's start, µs (1 µs resolution).
    pub lateness_p50_us: f64,
    /// 99th percentile, µs.
    pub lateness_p99_us: f64,
    /// 99.9th percentile, µs.
    pub lateness_p999_us: f64,
    /// The worst, µs.
    pub lateness_max_us: f64,
    /// Wall-clock duration of the tick loop, s.
    pub wall_time_s: f64,
}

/// Allocations counted during a run's ticks.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TickAllocations {
    /// By the runtime (0 when the host's allocator does not count).
    pub runtime: u64,
    /// By each bundle, by name.
    #[serde(serialize_with = "as_map")]
    pub bundles: Vec<(String, u64)>,
}

fn as_map<S: serde::Serializer>(v: &[(String, u64)], s: S) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeMap;
    let mut m = s.serialize_map(Some(v.len()))?;
    for (k, n) in v {
        m.serialize_entry(k, n)?;
    }
    m.end()
}

/// The frame a reported pose is expressed in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PoseFrame {
    /// The world frame: the one actions, scenarios and `arm.pose` use (z up,
    /// the table's frame).
    World,
    /// The robot's base frame (the manifest's `robot.base_position` and
    /// `base_orientation` place it in the world).
    Base,
}

/// A pose in a report, with the frame it is expressed in.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ReportPose {
    /// The frame of `position` and `orientation`.
    pub frame: PoseFrame,
    /// Position, m.
    pub position: [f64; 3],
    /// Orientation `x y z w`.
    pub orientation: [f64; 4],
}

impl ReportPose {
    /// `p`, expressed in `frame`.
    pub fn new(frame: PoseFrame, p: Pose) -> Self {
        Self { frame, position: p.position, orientation: p.orientation }
    }
}

impl RunReport {
    pub(super) fn new(platform: String, action: Option<String>) -> Self {
        Self {
            result: Outcome::Failure,
            final_state: String::new(),
            states: Vec::new(),
            ticks: 0,
            sim_time_s: 0.0,
            joints: None,
            arm: None,
            platform,
            action,
            scenario: None,
            fault: None,
            stopped: None,
            stalled: None,
            final_tool_pose: None,
            tick_allocations: None,
            recording_error: None,
            realtime: None,
            state_poses: None,
        }
    }

    /// Whether a plugin call of the run never returned (see [`Fault::stuck`]):
    /// the caller must end the process once it has written the report.
    pub fn stuck(&self) -> bool {
        self.fault.as_ref().is_some_and(|f| f.stuck)
    }

    pub(super) fn enter(&mut self, name: &str, at: f64, via: Option<Vec<String>>) {
        self.states.push(StateVisit { name: name.to_owned(), entered_at: at, exited_at: None, via });
    }

    pub(super) fn exit(&mut self, at: f64) {
        if let Some(v) = self.states.last_mut() {
            v.exited_at = Some(at);
        }
    }

    pub(super) fn faulted(mut self, f: ComponentFault, ticks: u64, time: f64, state: &str) -> Self {
        self.fault = Some(f.into());
        if self.states.is_empty() {
            self.enter(state, 0.0, None);
        }
        self.finish(Outcome::Fault, ticks, time);
        self
    }

    pub(super) fn finish(&mut self, outcome: Outcome, ticks: u64, time: f64) {
        self.result = outcome;
        self.ticks = ticks;
        self.sim_time_s = time;
        self.final_state = self.states.last().map(|s| s.name.clone()).unwrap_or_default();
    }
}

#[cfg(test)]
mod tests {
    use super::Outcome;

    #[test]
    fn the_report_names_an_outcome_by_its_name() {
        for o in [Outcome::Success, Outcome::Failure, Outcome::Fault] {
            assert_eq!(serde_json::to_value(o).unwrap(), serde_json::json!(o.name()));
        }
    }
}
