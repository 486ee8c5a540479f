//! The deterministic simulated world shared by eima's platform bundles.
//!
//! Nothing here is random unless seeded, and every step is a fixed step.
//! Only drivers use this crate: controllers and conditions see sensor
//! channels, never the world.
//!
//! - [`Arm`]: a serial arm by DH parameters ([`rv3sb`], [`pa10`]), or by the
//!   chain of a URDF file ([`UrdfChain`]), with the common Cartesian velocity
//!   interface ([`Arm::velocity_step`]).
//! - [`World`]: objects, obstacles, gravity, built from the [`WorldSpec`] a
//!   driver receives as JSON.
//! - [`ParallelGrip`]: two opposing finger pads on an object, with Coulomb
//!   stick and slip; [`BarrettHand`]: three coupled fingers with breakaway.
//! - [`Rng`], [`NoiseTable`], [`CellNoise`]: seeded sensor noise, the last
//!   for tactile arrays' cells (noise, clamping and rounding to counts).
//!
//! ```
//! use eima_sim_world::{rv3sb, Arm};
//! use nalgebra::{Isometry3, Vector6};
//!
//! let arm = rv3sb(Isometry3::identity(), Isometry3::identity());
//! let mut q = [0.0, 0.3, 1.2, 0.0, 0.8, 0.0];
//! let before = arm.tool_in_world(&q).translation.vector;
//! arm.velocity_step(&mut q, &Vector6::new(0.0, 0.0, 0.1, 0.0, 0.0, 0.0), 0.001);
//! let after = arm.tool_in_world(&q).translation.vector;
//! assert!((after.z - before.z - 1e-4).abs() < 1e-6);
//! ```

mod barrett;
mod driver;
mod friction;
mod grip;
mod kinematics;
mod rng;
mod robots;
mod urdf;
mod watchdog;
mod world;

pub use barrett::{BarrettGeometry, BarrettHand, Finger, HandCommand, HandStep};
pub use driver::{DISPLAY_PERIOD, due, link_poses, object_poses, place_arm, pose_array, tool_along_flange};
pub use friction::{MAX_CONTACTS, PointContact, friction_capacity};
pub use grip::{GripContact, GripStep, PadGeometry, ParallelGrip};
pub use kinematics::{Arm, DhJoint, VelocityStep};
pub use rng::{CellNoise, NoiseTable, Rng};
pub use robots::{pa10, rv3sb};
pub use urdf::{ChainJoint, UrdfChain};
pub use watchdog::{CommandWatchdog, WatchdogState};
pub use world::{
    FLOOR_Z, GRAVITY, NOMINAL_KINETIC_FRICTION, NOMINAL_STATIC_FRICTION, Obb, Object, ObjectSpec, Obstacle,
    ObstacleSpec, Phase, Shape, World, WorldSpec,
};
