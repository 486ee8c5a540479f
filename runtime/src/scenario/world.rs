//! The simulated world as drivers receive it (`DriverSetup::world`): the
//! types are `eima-world`'s, shared with the simulation backends.

pub use eima_plugin_api::world::{
    DEFAULT_SEED, NOMINAL_KINETIC_FRICTION, NOMINAL_STATIC_FRICTION, ObjectSpec, ObstacleSpec, Shape, WorldSpec,
};

use crate::translate::{World, WorldObject, WorldObstacle};

/// An action's object as the world of a run without a scenario has it: a
/// box, with the believed pose, size and mass, and nominal friction.
pub fn object_from_belief(o: &WorldObject) -> ObjectSpec {
    ObjectSpec::believed(&o.name, o.position, o.orientation, o.size, o.mass)
}

/// An action's obstacle, as it is.
pub fn obstacle_from_belief(o: &WorldObstacle) -> ObstacleSpec {
    ObstacleSpec { name: o.name.as_str().into(), position: o.position, orientation: o.orientation, size: o.size }
}

/// The world of a run without a scenario: the action's beliefs, every
/// object a box with nominal friction, seed [`DEFAULT_SEED`], noise on.
pub fn world_from_beliefs(beliefs: &World) -> WorldSpec {
    WorldSpec {
        seed: DEFAULT_SEED,
        noise: true,
        objects: beliefs.objects.iter().map(object_from_belief).collect(),
        obstacles: beliefs.obstacles.iter().map(obstacle_from_belief).collect(),
    }
}
