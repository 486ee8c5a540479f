//! The simulated world as drivers receive it (`DriverSetup::world_json`).

use serde::{Deserialize, Serialize};

use crate::translate::World;

/// The seed of a run without a scenario, or of a scenario that sets none.
pub const DEFAULT_SEED: u64 = 1;
/// Static friction between finger pads and an object when nothing says
/// otherwise (the action's beliefs carry no friction).
pub const NOMINAL_STATIC_FRICTION: f64 = 0.6;
/// Kinetic friction when nothing says otherwise (see [`NOMINAL_STATIC_FRICTION`]).
pub const NOMINAL_KINETIC_FRICTION: f64 = 0.45;

/// An object's shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    /// A box of `size` (x y z, in the object's frame).
    Box,
    /// An upright cylinder (axis along the object's z): diameter `size[0]`
    /// (= `size[1]`), height `size[2]`.
    Cylinder,
}

impl Shape {
    /// Every shape.
    pub const ALL: [Shape; 2] = [Shape::Box, Shape::Cylinder];

    /// Its name in scenarios and in the world JSON.
    pub fn name(self) -> &'static str {
        match self {
            Shape::Box => "box",
            Shape::Cylinder => "cylinder",
        }
    }

    /// The shape named `name`.
    pub fn from_name(name: &str) -> Option<Shape> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }
}

/// The world a simulated run starts in: the scenario's truth, or the
/// action's beliefs with nominal friction. Serialised by
/// [`SimWorld::to_json`] into the exact JSON sim drivers parse:
/// `{"seed", "noise", "objects": [{"name", "shape", "position",
/// "orientation", "size", "mass", "static_friction", "kinetic_friction"}],
/// "obstacles": [{"name", "position", "orientation", "size"}]}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimWorld {
    /// The seed of every noise source.
    pub seed: u64,
    /// Whether sensors add their noise.
    pub noise: bool,
    /// The objects: the action's, in its order (each replaced by the
    /// scenario object standing for it), then the scenario's extra objects.
    pub objects: Vec<SimObject>,
    /// The obstacles (boxes).
    pub obstacles: Vec<SimObstacle>,
}

/// One object of the simulated world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimObject {
    /// Its name (the scenario object's; an action object's when no scenario
    /// object stands for it).
    pub name: String,
    /// Its shape.
    pub shape: Shape,
    /// Its centre, world frame, m.
    pub position: [f64; 3],
    /// Its orientation, unit quaternion `x y z w`.
    pub orientation: [f64; 4],
    /// Its size, m (see [`Shape`]).
    pub size: [f64; 3],
    /// Its true mass, kg.
    pub mass: f64,
    /// Static friction against the finger pads.
    pub static_friction: f64,
    /// Kinetic friction against the finger pads (at most the static).
    pub kinetic_friction: f64,
}

/// One obstacle: a box.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimObstacle {
    /// Its name.
    pub name: String,
    /// Its centre, world frame, m.
    pub position: [f64; 3],
    /// Its orientation, unit quaternion `x y z w`.
    pub orientation: [f64; 4],
    /// Its size, m.
    pub size: [f64; 3],
}

impl SimObject {
    /// An action's object as the world of a run without a scenario has it:
    /// a box, with the believed pose, size and mass, and nominal friction.
    pub fn from_belief(o: &crate::translate::WorldObject) -> Self {
        Self {
            name: o.name.clone(),
            shape: Shape::Box,
            position: o.position,
            orientation: o.orientation,
            size: o.size,
            mass: o.mass,
            static_friction: NOMINAL_STATIC_FRICTION,
            kinetic_friction: NOMINAL_KINETIC_FRICTION,
        }
    }
}

impl SimObstacle {
    /// An action's obstacle, as it is.
    pub fn from_belief(o: &crate::translate::WorldObstacle) -> Self {
        Self { name: o.name.clone(), position: o.position, orientation: o.orientation, size: o.size }
    }
}

impl SimWorld {
    /// The world of a run without a scenario: the action's beliefs, every
    /// object a box with nominal friction, seed [`DEFAULT_SEED`], noise on.
    pub fn from_beliefs(beliefs: &World) -> Self {
        Self {
            seed: DEFAULT_SEED,
            noise: true,
            objects: beliefs.objects.iter().map(SimObject::from_belief).collect(),
            obstacles: beliefs.obstacles.iter().map(SimObstacle::from_belief).collect(),
        }
    }

    /// The JSON drivers receive as `DriverSetup::world_json`.
    pub fn to_json(&self) -> String {
        // Plain structs of strings and numbers: serialisation cannot fail.
        serde_json::to_string(self).expect("a world serialises")
    }
}
