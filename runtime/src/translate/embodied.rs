//! The embodied machine: the hybrid automaton one platform runs, as data and
//! as the documented, versioned JSON format of DESIGN.md (`eima translate
//! --json` writes it; `eima run --embodied` reads it).

use eima_plugin_api::AttributeSet;
use serde::{Deserialize, Serialize};

use crate::action::{Property, StateType};

/// The `format` field of every embodied-machine file.
pub const EMBODIED_FORMAT: &str = "eima.embodied_machine";
/// The version of the embodied-machine format this runtime writes and reads.
pub const EMBODIED_FORMAT_VERSION: u32 = 1;

/// The embodiment-specific state machine of one action on one platform.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EmbodiedMachine {
    /// Always [`EMBODIED_FORMAT`].
    pub format: String,
    /// Always [`EMBODIED_FORMAT_VERSION`] for this layout.
    pub format_version: u32,
    /// The platform (the manifest's `platform.name`).
    pub platform: String,
    /// The action's name, if it has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action: Option<String>,
    /// The initial state's name.
    pub initial: String,
    /// The control rate, Hz.
    pub control_rate_hz: f64,
    /// The world the action believes in (the default simulated world).
    pub world: World,
    /// The states, in the action's order (implicit ones last).
    pub states: Vec<EmbodiedState>,
}

/// The action's beliefs about the world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct World {
    /// Objects to manipulate.
    pub objects: Vec<WorldObject>,
    /// Obstacles (boxes).
    pub obstacles: Vec<WorldObstacle>,
}

/// An object the action believes in.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldObject {
    /// Its name.
    pub name: String,
    /// Its centre, world frame, m.
    pub position: [f64; 3],
    /// Its orientation, `x y z w`.
    pub orientation: [f64; 4],
    /// Its believed mass, kg.
    pub mass: f64,
    /// Its bounding box, m.
    pub size: [f64; 3],
}

/// An obstacle (a box).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldObstacle {
    /// Its name.
    pub name: String,
    /// Its centre, world frame, m.
    pub position: [f64; 3],
    /// Its orientation, `x y z w`.
    pub orientation: [f64; 4],
    /// Its size, m.
    pub size: [f64; 3],
}

/// One state of the embodied machine.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EmbodiedState {
    /// Its name (the abstract state's).
    pub name: String,
    /// The abstract state type (`move`, …, `success`, `failure`).
    #[serde(rename = "type")]
    pub ty: StateType,
    /// Whether translation added it (a failure end state for implicit transitions).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub implicit: bool,
    /// The primitive controllers it runs.
    pub controllers: Vec<ControllerInstance>,
    /// Its transitions, checked in this order.
    pub transitions: Vec<EmbodiedTransition>,
}

/// A primitive controller instance of a state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerInstance {
    /// The component id.
    pub id: String,
    /// The actuator it commands.
    pub actuator: String,
    /// Its arbitration priority (higher wins).
    pub priority: i64,
    /// Every attribute of its schema, typed and checked.
    pub attributes: AttributeSet,
}

/// A transition of the embodied machine: a conjunction of condition instances.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EmbodiedTransition {
    /// The destination state's name.
    pub destination: String,
    /// Whether translation added it (the implicit timeout and hardware_failure).
    #[serde(default)]
    pub implicit: bool,
    /// The conditions, all of which must hold.
    pub conditions: Vec<ConditionInstance>,
}

/// A transition condition instance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConditionInstance {
    /// The component id.
    pub id: String,
    /// The abstract property it stands for.
    pub property: Property,
    /// Every attribute of its schema, typed and checked.
    pub attributes: AttributeSet,
}
