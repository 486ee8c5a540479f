//! # eima-world
//!
//! The world a simulated run starts in, modelled once: the runtime builds it
//! from a scenario (or from the action's beliefs), hands it to every driver
//! in `DriverSetup::world` across the plugin ABI, and a simulation backend
//! (`eima-sim-world`) builds its physics from it. Every type is
//! `#[repr(C)]` [`StableAbi`] and serde-serialisable (the embodied machine
//! and the recordings carry it as JSON).
//!
//! ```
//! use eima_world::{ObjectSpec, Shape, WorldSpec};
//!
//! let mut world = WorldSpec::empty(7);
//! world.objects.push(ObjectSpec::believed("bottle", [0.45, 0.0, 0.1], [0.0, 0.0, 0.0, 1.0], [0.06, 0.06, 0.2], 0.5));
//! assert_eq!(world.objects[0].shape, Shape::Box);
//! assert!(world.problems().is_empty());
//! world.objects[0].mass = -1.0;
//! assert_eq!(world.problems()[0].0, "objects[0].mass");
//! ```

#![warn(clippy::must_use_candidate, clippy::return_self_not_must_use)]
use abi_stable::{
    StableAbi,
    std_types::{RString, RVec},
};
use serde::{Deserialize, Serialize};

/// The seed of a run without a scenario, or of a scenario that sets none.
pub const DEFAULT_SEED: u64 = 1;

/// Static friction between a finger pad and an object when nothing says
/// otherwise (a rubber-like pad on plastic; the action's beliefs carry no
/// friction). An assumption, kept in this one place.
pub const NOMINAL_STATIC_FRICTION: f64 = 0.6;

/// Kinetic friction when nothing says otherwise (see [`NOMINAL_STATIC_FRICTION`]).
pub const NOMINAL_KINETIC_FRICTION: f64 = 0.45;

/// The identity orientation, quaternion `x y z w`.
pub const IDENTITY: [f64; 4] = [0.0, 0.0, 0.0, 1.0];

/// An object's shape.
#[repr(u8)]
#[derive(StableAbi, Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    /// A box of `size` (x y z, in the object's frame).
    #[default]
    Box,
    /// An upright cylinder (axis along the object's z): diameter `size[0]`
    /// (= `size[1]`), height `size[2]`.
    Cylinder,
}

impl Shape {
    /// Every shape.
    pub const ALL: [Shape; 2] = [Shape::Box, Shape::Cylinder];

    /// Its name in scenarios and in JSON.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Shape::Box => "box",
            Shape::Cylinder => "cylinder",
        }
    }

    /// The shape named `name`.
    #[must_use]
    pub fn from_name(name: &str) -> Option<Shape> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }
}

/// One object of the world.
#[repr(C)]
#[derive(StableAbi, Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    /// Its name.
    pub name: RString,
    /// Its shape.
    #[serde(default)]
    pub shape: Shape,
    /// Its centre, world frame, m.
    pub position: [f64; 3],
    /// Its orientation, unit quaternion `x y z w`.
    #[serde(default = "identity")]
    pub orientation: [f64; 4],
    /// Its size, m (see [`Shape`]).
    pub size: [f64; 3],
    /// Its true mass, kg.
    pub mass: f64,
    /// Static friction against the finger pads.
    #[serde(default = "nominal_static")]
    pub static_friction: f64,
    /// Kinetic friction against the finger pads (at most the static).
    #[serde(default = "nominal_kinetic")]
    pub kinetic_friction: f64,
}

/// One obstacle: a box.
#[repr(C)]
#[derive(StableAbi, Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSpec {
    /// Its name.
    pub name: RString,
    /// Its centre, world frame, m.
    pub position: [f64; 3],
    /// Its orientation, unit quaternion `x y z w`.
    #[serde(default = "identity")]
    pub orientation: [f64; 4],
    /// Its size, m.
    pub size: [f64; 3],
}

/// The world a simulated run starts in: the scenario's truth, or the
/// action's beliefs with nominal friction.
#[repr(C)]
#[derive(StableAbi, Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldSpec {
    /// The seed of every noise source.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Whether sensors add their noise.
    #[serde(default = "yes")]
    pub noise: bool,
    /// The objects.
    #[serde(default)]
    pub objects: RVec<ObjectSpec>,
    /// The obstacles.
    #[serde(default)]
    pub obstacles: RVec<ObstacleSpec>,
}

fn identity() -> [f64; 4] {
    IDENTITY
}
fn nominal_static() -> f64 {
    NOMINAL_STATIC_FRICTION
}
fn nominal_kinetic() -> f64 {
    NOMINAL_KINETIC_FRICTION
}
fn default_seed() -> u64 {
    DEFAULT_SEED
}
fn yes() -> bool {
    true
}

impl ObjectSpec {
    /// An object as an action believes it: a box with nominal friction.
    #[must_use]
    pub fn believed(name: &str, position: [f64; 3], orientation: [f64; 4], size: [f64; 3], mass: f64) -> Self {
        Self {
            name: name.into(),
            shape: Shape::Box,
            position,
            orientation,
            size,
            mass,
            static_friction: NOMINAL_STATIC_FRICTION,
            kinetic_friction: NOMINAL_KINETIC_FRICTION,
        }
    }
}

impl WorldSpec {
    /// A world with nothing in it, noise on.
    #[must_use]
    pub fn empty(seed: u64) -> Self {
        Self { seed, noise: true, objects: RVec::new(), obstacles: RVec::new() }
    }

    /// Every problem that makes this world unsimulable, each with the path
    /// of the field (`objects[1].mass`) and a sentence: non-finite numbers,
    /// sizes and masses that are not positive, a quaternion that is not a
    /// rotation, kinetic friction above static.
    #[must_use]
    pub fn problems(&self) -> Vec<(String, String)> {
        let mut out = Problems(Vec::new());
        for (i, o) in self.objects.iter().enumerate() {
            let at = |f: &str| format!("objects[{i}].{f}");
            out.pose(&at, &o.position, &o.orientation);
            out.size(&at, &o.size);
            if out.finite(at("mass"), &[o.mass]) && o.mass <= 0.0 {
                out.push(at("mass"), "must be positive".to_owned());
            }
            let frictions = out.finite(at("static_friction"), &[o.static_friction])
                & out.finite(at("kinetic_friction"), &[o.kinetic_friction]);
            if frictions && !(o.kinetic_friction > 0.0 && o.kinetic_friction <= o.static_friction) {
                let found = o.kinetic_friction;
                let most = o.static_friction;
                out.push(
                    at("kinetic_friction"),
                    format!("must be positive and at most static_friction ({most}), found {found}"),
                );
            }
        }
        for (i, o) in self.obstacles.iter().enumerate() {
            let at = |f: &str| format!("obstacles[{i}].{f}");
            out.pose(&at, &o.position, &o.orientation);
            out.size(&at, &o.size);
        }
        out.0
    }
}

struct Problems(Vec<(String, String)>);

impl Problems {
    fn push(&mut self, path: String, problem: String) {
        self.0.push((path, problem));
    }

    fn finite(&mut self, path: String, values: &[f64]) -> bool {
        let ok = values.iter().all(|v| v.is_finite());
        if !ok {
            self.push(path, "must be finite".to_owned());
        }
        ok
    }

    fn pose(&mut self, at: &dyn Fn(&str) -> String, position: &[f64; 3], orientation: &[f64; 4]) {
        self.finite(at("position"), position);
        if self.finite(at("orientation"), orientation)
            && let Some(p) = rotation_problem(orientation)
        {
            self.push(at("orientation"), p);
        }
    }

    fn size(&mut self, at: &dyn Fn(&str) -> String, size: &[f64; 3]) {
        if self.finite(at("size"), size) && !size.iter().all(|s| *s > 0.0) {
            self.push(at("size"), "every size must be positive".to_owned());
        }
    }
}

fn rotation_problem(q: &[f64; 4]) -> Option<String> {
    let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    ((norm - 1.0).abs() > 1e-6).then(|| format!("must be a unit quaternion x y z w, found norm {norm}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_defaults_fill_what_a_scenario_leaves_out() {
        let w: WorldSpec = serde_json::from_str(
            r#"{"objects":[{"name":"a","position":[0,0,0],"size":[0.1,0.1,0.1],"mass":1}],"obstacles":[]}"#,
        )
        .unwrap();
        assert_eq!(w.seed, DEFAULT_SEED);
        assert!(w.noise);
        let o = &w.objects[0];
        assert_eq!((o.shape, o.orientation, o.static_friction), (Shape::Box, IDENTITY, NOMINAL_STATIC_FRICTION));
        let back: WorldSpec = serde_json::from_str(&serde_json::to_string(&w).unwrap()).unwrap();
        assert_eq!(back, w);
    }

    #[test]
    fn every_problem_is_reported_at_its_field() {
        let mut w = WorldSpec::empty(1);
        let mut o = ObjectSpec::believed("a", [0.0, f64::NAN, 0.0], [0.0, 0.0, 0.0, 2.0], [0.1, 0.0, 0.1], 0.0);
        o.kinetic_friction = 0.9;
        w.objects.push(o);
        let paths: Vec<String> = w.problems().into_iter().map(|(p, _)| p).collect();
        assert_eq!(
            paths,
            [
                "objects[0].position",
                "objects[0].orientation",
                "objects[0].size",
                "objects[0].mass",
                "objects[0].kinetic_friction"
            ]
        );
    }
}
