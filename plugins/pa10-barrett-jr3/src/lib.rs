//! # eima_pa10_barrett_jr3
//!
//! The platform bundle of the paper's second robot: a Mitsubishi PA-10 arm
//! (7 DOF), a JR3 force/torque sensor at its wrist and a Barrett BH8-280
//! hand with Weiss tactile arrays on its fingertips.
//!
//! - **Driver** `pa10.sim` ([`Pa10Sim`]): the three devices simulated in the
//!   shared world, each with its real channels, rate, resolution and noise
//!   (figures in [`spec`], the assumed ones marked); the PA-10's servo
//!   watchdog brakes the arm when its commands stop.
//! - **Hand controllers**: `barrett.preshape` (spread and finger angles of a
//!   hand shape), `barrett.strain_grasp` (each finger closes until its own
//!   strain gauge feels the object, then all squeeze to balanced force
//!   targets from the believed mass, a friction estimate and a safety
//!   factor), `barrett.release`.
//! - **Conditions**, from the sensor frame alone: `barrett.finger_contact`,
//!   `barrett.finger_contact_lost` (strain gauges), `barrett.grasp_stable`
//!   (opposing fingers, steady forces, no fingertip slip),
//!   `barrett.grasp_lost` (a finger losing contact, a fingertip image drifting
//!   or changing), `jr3.collision` (the JR3's wrench).
//!
//! The arm is driven by the common bundle's Cartesian controllers, the same
//! ones the Melfa uses. `manifests/pa10_barrett_jr3.toml` maps the abstract
//! vocabulary to these components.
//!
//! ```
//! use eima_pa10_barrett_jr3::{force_targets, spec::centre_spread};
//!
//! // 0.5 kg, safety factor 2, fingertip friction estimated at 0.5:
//! let t = force_targets(0.5 * 9.81 * 2.0, 0.5, centre_spread());
//! assert!(t[2] > t[0]); // F3 opposes F1 and F2 together
//! assert!((0.5 * (t[0] + t[1] + t[2]) - 9.81).abs() < 1e-9);
//! ```

mod conditions;
mod hand;
mod sim;
pub mod spec;

use eima_plugin_api::{AttrSpec, AttrValue, AttributeSet, Attributes, PluginError};

pub use conditions::{
    Collision, CollisionAttributes, FingerContact, FingerContactLost, GraspLost, GraspLostAttributes, GraspStable,
    GraspStableAttributes, SamplesAttributes,
};
pub use hand::{
    ContactAttributes, Preshape, PreshapeAttributes, Release, ReleaseAttributes, StrainGrasp, StrainGraspAttributes,
    finger_forces, force_targets,
};
pub use sim::{Pa10Sim, Pa10SimAttributes, tool};

/// Two attribute structs as one component's: the first's attributes, then
/// the second's. So an attribute several components share
/// ([`ContactAttributes`]) is declared once.
#[derive(Clone, Debug)]
pub struct Both<A, B>(pub A, pub B);

impl<A: Attributes, B: Attributes> Attributes for Both<A, B> {
    fn schema() -> Vec<AttrSpec> {
        let mut schema = A::schema();
        schema.extend(B::schema());
        schema
    }

    fn from_set(set: &AttributeSet) -> Result<Self, PluginError> {
        Ok(Both(A::from_set(set)?, B::from_set(set)?))
    }

    fn set(&mut self, index: usize, value: &AttrValue) -> Result<(), PluginError> {
        match index.checked_sub(A::schema().len()) {
            None => self.0.set(index, value),
            Some(i) => self.1.set(i, value),
        }
    }
}

eima_plugin_api::export_bundle! {
    controllers: [Preshape, StrainGrasp, Release],
    conditions: [FingerContact, FingerContactLost, GraspStable, GraspLost, Collision],
    drivers: [Pa10Sim],
}

#[cfg(test)]
mod tests {
    use eima_sim_world::pa10;
    use nalgebra::{Isometry3, Translation3};

    use crate::tool;

    /// The manifest's placement (base 0.4 m behind the world origin) and home
    /// configuration, read from `manifests/pa10_barrett_jr3.toml`: home
    /// points the tool down above the table, and every seed waypoint is
    /// reachable top-down from it, clear of the joint limits.
    #[test]
    fn home_and_the_seed_waypoints_are_reachable_top_down() {
        let manifest: toml::Table = include_str!("../../../manifests/pa10_barrett_jr3.toml").parse().unwrap();
        let numbers = |key: &str| -> Vec<f64> {
            let v = manifest["robot"][key].as_array().unwrap_or_else(|| panic!("robot.{key}"));
            v.iter().map(|x| x.as_float().or_else(|| x.as_integer().map(|i| i as f64)).unwrap()).collect()
        };
        let (base, orientation) = (numbers("base_position"), numbers("base_orientation"));
        assert_eq!(orientation, [0.0, 0.0, 0.0, 1.0], "the test places the base unturned");
        let arm = pa10(Isometry3::translation(base[0], base[1], base[2]), tool());
        let home: [f64; 7] = numbers("home_joints").try_into().unwrap();
        let at_home = arm.tool_in_world(&home);
        assert!(at_home.rotation.angle() < 0.02, "home points the tool down: {at_home}");
        assert!(at_home.translation.z > 0.3, "{at_home}");
        for p in [[0.45, 0.0, 0.23], [0.45, 0.0, 0.08], [0.45, 0.2, 0.23], [0.45, 0.2, 0.08]] {
            let target = Isometry3::from_parts(Translation3::new(p[0], p[1], p[2]), Default::default());
            let q = arm.inverse(&target, &home).unwrap_or_else(|| panic!("{p:?} is out of reach"));
            let margin =
                q.iter().zip(arm.joints()).map(|(v, j)| (v - j.min).min(j.max - v)).fold(f64::INFINITY, f64::min);
            assert!(margin > 0.2, "{p:?}: {q:?} within {margin} rad of a limit");
        }
    }
}
