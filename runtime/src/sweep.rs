//! Sweeps: one action run over a grid of the true world's factors — the
//! grasped object's mass, friction and position — each run on the lockstep
//! clock, deterministic per seed (`eima sweep`).
//!
//! A [`Factor`] is a linear grid over one [`Key`], both ends included; a
//! [`Grid`] is every combination of its factors, each with every seed. A
//! [`Point`] of the grid is applied to a scenario's world with
//! [`Grid::world`], and a run's report is measured with [`Measures::of`].
//!
//! ```
//! use eima_runtime::sweep::{Factor, Grid, Key};
//!
//! let mass: Factor = "mass=0.25..4:16".parse()?;
//! assert_eq!((mass.key, mass.points), (Key::Mass, 16));
//! assert_eq!(mass.values().first(), Some(&0.25));
//! assert_eq!(mass.values().last(), Some(&4.0));
//! let grid = Grid::new(vec![mass, "friction=0.2..1.5:12".parse()?], 1, 3)?;
//! assert_eq!(grid.len(), 16 * 12 * 3);
//! let p = grid.point(grid.len() - 1);
//! assert_eq!((p.values.as_slice(), p.seed), ([4.0, 1.5].as_slice(), 3));
//! # Ok::<(), eima_runtime::sweep::SweepError>(())
//! ```

use std::str::FromStr;

use crate::{
    exec::{Outcome, RunReport},
    scenario::WorldSpec,
};

/// What a factor varies, of the object the action grasps (the world's
/// first object: the one that stands for the action's).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Key {
    /// Scales its true mass.
    Mass,
    /// Sets its static friction; the kinetic friction keeps the scenario's
    /// kinetic-to-static ratio.
    Friction,
    /// Offsets its position along the world's x, m.
    PositionX,
    /// Offsets its position along the world's y, m.
    PositionY,
}

impl Key {
    /// Every key, as `--vary` names it.
    pub const ALL: [Key; 4] = [Key::Mass, Key::Friction, Key::PositionX, Key::PositionY];

    /// Its name in `--vary KEY=…`, and in the rows' columns.
    pub fn name(self) -> &'static str {
        match self {
            Key::Mass => "mass",
            Key::Friction => "friction",
            Key::PositionX => "position.x",
            Key::PositionY => "position.y",
        }
    }

    /// What its values mean, for an axis.
    pub fn label(self) -> &'static str {
        match self {
            Key::Mass => "mass (× the scenario's)",
            Key::Friction => "static friction μs",
            Key::PositionX => "position x offset (m)",
            Key::PositionY => "position y offset (m)",
        }
    }
}

/// Why a sweep cannot be run as asked.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SweepError {
    /// A `--vary` that does not read `KEY=FROM..TO:POINTS`.
    #[error("--vary {spec}: {reason}")]
    Factor {
        /// The `--vary` value.
        spec: String,
        /// What is wrong, and what to write.
        reason: String,
    },
    /// A key varied twice.
    #[error("--vary {0} is given twice: vary each key once")]
    Twice(&'static str),
    /// No seed.
    #[error("--seeds must be at least 1")]
    NoSeed,
    /// The grid's size overflows.
    #[error("the grid has more runs than can be counted: fewer points")]
    TooLarge,
    /// The scenario's world has no object to vary.
    #[error("the world has no object: the action names none, and the scenario adds none")]
    NoObject,
}

/// A linear grid over one key, `points` values from `from` to `to`, both included.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Factor {
    /// What it varies.
    pub key: Key,
    /// The first value.
    pub from: f64,
    /// The last value.
    pub to: f64,
    /// How many values (1 exactly when `from` equals `to`).
    pub points: usize,
}

impl FromStr for Factor {
    type Err = SweepError;

    /// `KEY=FROM..TO:POINTS`, e.g. `mass=0.25..4:16`.
    fn from_str(spec: &str) -> Result<Self, SweepError> {
        let bad = |reason: String| SweepError::Factor { spec: spec.to_owned(), reason };
        let form = "write KEY=FROM..TO:POINTS, e.g. mass=0.25..4:16";
        let (name, range) = spec.split_once('=').ok_or_else(|| bad(format!("no `=`: {form}")))?;
        let key = Key::ALL.into_iter().find(|k| k.name() == name.trim()).ok_or_else(|| {
            let names: Vec<&str> = Key::ALL.iter().map(|k| k.name()).collect();
            let hint = crate::suggest::closest(name.trim(), names.iter().copied())
                .map_or_else(String::new, |s| format!(" (did you mean `{s}`?)"));
            bad(format!("unknown key `{}`{hint}: the keys are {}", name.trim(), names.join(", ")))
        })?;
        let (ends, points) = range.split_once(':').ok_or_else(|| bad(format!("no `:POINTS`: {form}")))?;
        let (from, to) = ends.split_once("..").ok_or_else(|| bad(format!("no `FROM..TO`: {form}")))?;
        let number = |s: &str| {
            s.trim().parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| bad(format!("`{s}` is not a number")))
        };
        let (from, to) = (number(from)?, number(to)?);
        let points: usize = points
            .trim()
            .parse()
            .map_err(|_| bad(format!("`{points}` is not a count of points: a whole number, at least 1")))?;
        if points == 0 {
            return Err(bad("an empty range (0 points): give at least 1".to_owned()));
        }
        if to < from || (points == 1) != (to == from) {
            return Err(bad(format!(
                "an empty range: {to} < {from}, 1 point between two ends, or several at one value; give FROM < TO with 2 or more points, or FROM = TO with 1"
            )));
        }
        if matches!(key, Key::Mass | Key::Friction) && from <= 0.0 {
            return Err(bad(format!("{} must stay above 0 (from {from})", key.name())));
        }
        Ok(Factor { key, from, to, points })
    }
}

impl Factor {
    /// Its values, `from` first, `to` last, evenly spaced.
    pub fn values(&self) -> Vec<f64> {
        if self.points == 1 {
            return vec![self.from];
        }
        // Integer weights of the two ends: each end exact, and decimal
        // steps as near their decimal values as the ends allow.
        let last = (self.points - 1) as f64;
        (0..self.points).map(|k| (self.from * (last - k as f64) + self.to * k as f64) / last).collect()
    }
}

/// One run of a grid: a value of each factor, and the seed.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// One value per factor, in the grid's order.
    pub values: Vec<f64>,
    /// Which of its factor's values each one is (a map's cell, without
    /// comparing floats).
    pub indices: Vec<usize>,
    /// The noise seed.
    pub seed: u64,
}

/// Every combination of some factors, each with every seed.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// The factors, the first the slowest to change.
    pub factors: Vec<Factor>,
    /// The first seed.
    pub first_seed: u64,
    /// How many seeds, from `first_seed` on.
    pub seeds: u64,
    values: Vec<Vec<f64>>,
    len: usize,
}

impl Grid {
    /// The grid of `factors` with `seeds` seeds from `first_seed`.
    pub fn new(factors: Vec<Factor>, first_seed: u64, seeds: u64) -> Result<Self, SweepError> {
        for (i, f) in factors.iter().enumerate() {
            if factors[..i].iter().any(|g| g.key == f.key) {
                return Err(SweepError::Twice(f.key.name()));
            }
        }
        if seeds == 0 {
            return Err(SweepError::NoSeed);
        }
        let seeds_len = usize::try_from(seeds).map_err(|_| SweepError::TooLarge)?;
        let len = factors.iter().try_fold(seeds_len, |n, f| n.checked_mul(f.points)).ok_or(SweepError::TooLarge)?;
        let values = factors.iter().map(Factor::values).collect();
        Ok(Self { factors, first_seed, seeds, values, len })
    }

    /// How many runs.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether it has no run (never: every factor has a point, and there is a seed).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Run `i` (< [`Grid::len`]): the seeds change fastest, then the last factor.
    pub fn point(&self, i: usize) -> Point {
        let seeds = self.seeds as usize;
        let seed = self.first_seed + (i % seeds) as u64;
        let mut rest = i / seeds;
        let mut indices = vec![0; self.factors.len()];
        for (k, v) in self.values.iter().enumerate().rev() {
            indices[k] = rest % v.len();
            rest /= v.len();
        }
        let values = indices.iter().zip(&self.values).map(|(&i, v)| v[i]).collect();
        Point { values, indices, seed }
    }

    /// `world` with `point` applied to its first object (the action's).
    pub fn world(&self, world: &WorldSpec, point: &Point) -> Result<WorldSpec, SweepError> {
        let mut world = world.clone();
        world.seed = point.seed;
        let o = world.objects.first_mut().ok_or(SweepError::NoObject)?;
        for (f, v) in self.factors.iter().zip(&point.values) {
            match f.key {
                Key::Mass => o.mass *= v,
                Key::Friction => {
                    let ratio = o.kinetic_friction / o.static_friction;
                    o.static_friction = *v;
                    o.kinetic_friction = v * ratio;
                }
                Key::PositionX => o.position[0] += v,
                Key::PositionY => o.position[1] += v,
            }
        }
        Ok(world)
    }
}

/// What a sweep keeps of one run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Measures {
    /// `success`, `failure` or `fault`.
    pub outcome: &'static str,
    /// The last state.
    pub final_state: String,
    /// The properties of the transition into it.
    pub via: Vec<String>,
    /// From the lift's start (the first entry of the first transport
    /// state) to the failure state, s: how soon the failure was felt.
    pub detection_latency_s: Option<f64>,
    /// How far the object lagged the tool then: the tool's displacement
    /// since the lift's start less the object's, mm.
    pub lag_mm: Option<f64>,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// The fault's summary, if the run faulted.
    pub fault: Option<String>,
}

/// A state's first entry, as [`Measures`] reads it: its name, when, the
/// tool's position and the first object's.
struct Entry<'a> {
    state: &'a str,
    at: f64,
    tool: [f64; 3],
    object: Option<[f64; 3]>,
}

impl Measures {
    /// What `report` (of a run with [`crate::exec::Prepared::log_poses`])
    /// says, with the lift starting at the first entry of `lift` (the
    /// machine's first transport state).
    pub fn of(report: &RunReport, lift: Option<&str>) -> Self {
        let poses = report.state_poses.as_deref().unwrap_or_default();
        let entries = poses.iter().map(|p| Entry {
            state: &p.state,
            at: p.entered_at,
            tool: p.tool,
            object: p.objects.first().map(|o| o.position),
        });
        let mut m = Measures {
            outcome: report.result.name(),
            final_state: report.final_state.clone(),
            via: report.states.last().and_then(|s| s.via.clone()).unwrap_or_default(),
            detection_latency_s: None,
            lag_mm: None,
            sim_time_s: report.sim_time_s,
            fault: report.fault.as_ref().map(|f| f.summary()),
        };
        m.measure_lift(entries.collect(), lift);
        m
    }

    /// A run that ended without a report (its process died): a fault, `why`.
    pub fn died(why: &str) -> Self {
        Measures {
            outcome: Outcome::Fault.name(),
            final_state: String::new(),
            via: Vec::new(),
            detection_latency_s: None,
            lag_mm: None,
            sim_time_s: f64::NAN,
            fault: Some(why.to_owned()),
        }
    }

    /// The same of an `eima run --json --poses` report; `None` if it is not one.
    pub fn of_json(report: &serde_json::Value, lift: Option<&str>) -> Option<Self> {
        let outcome = [Outcome::Success, Outcome::Failure, Outcome::Fault]
            .into_iter()
            .find(|o| report["result"].as_str() == Some(o.name()))?
            .name();
        let strings = |v: &serde_json::Value| -> Vec<String> {
            v.as_array().map(|a| a.iter().filter_map(|s| s.as_str().map(str::to_owned)).collect()).unwrap_or_default()
        };
        let point = |v: &serde_json::Value| -> [f64; 3] { std::array::from_fn(|k| v[k].as_f64().unwrap_or(f64::NAN)) };
        let poses = report["state_poses"].as_array()?;
        let entries = poses.iter().filter_map(|p| {
            Some(Entry {
                state: p["state"].as_str()?,
                at: p["entered_at"].as_f64()?,
                tool: point(&p["tool"]),
                object: p["objects"].get(0).map(|o| point(&o["position"])),
            })
        });
        let fault = serde_json::from_value::<crate::exec::Fault>(report["fault"].clone()).ok();
        let mut m = Measures {
            outcome,
            final_state: report["final_state"].as_str()?.to_owned(),
            via: report["states"].as_array()?.last().map(|s| strings(&s["via"])).unwrap_or_default(),
            detection_latency_s: None,
            lag_mm: None,
            sim_time_s: report["sim_time_s"].as_f64()?,
            fault: fault.map(|f| f.summary()),
        };
        m.measure_lift(entries.collect(), lift);
        Some(m)
    }

    /// A failure's latency and lag from the lift's start to the final state.
    fn measure_lift(&mut self, entries: Vec<Entry<'_>>, lift: Option<&str>) {
        let entry = |name: &str| entries.iter().find(|e| e.state == name);
        let (Some(start), Some(end)) = (lift.and_then(entry), entry(&self.final_state)) else { return };
        if self.outcome != Outcome::Failure.name() {
            return;
        }
        self.detection_latency_s = Some(end.at - start.at);
        if let (Some(a), Some(b)) = (start.object, end.object) {
            let lag = (0..3).map(|k| ((end.tool[k] - start.tool[k]) - (b[k] - a[k])).powi(2)).sum::<f64>().sqrt();
            self.lag_mm = lag.is_finite().then_some(lag * 1e3);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(spec: &str) -> String {
        spec.parse::<Factor>().unwrap_err().to_string()
    }

    #[test]
    fn a_factor_includes_both_ends_and_refuses_what_it_cannot_grid() {
        let f: Factor = "friction=0.2..1.5:12".parse().unwrap();
        let v = f.values();
        assert_eq!((v.len(), v[0], v[11]), (12, 0.2, 1.5));
        assert!(((v[1] - v[0]) - 1.3 / 11.0).abs() < 1e-15);
        assert_eq!("friction=0.3..0.9:3".parse::<Factor>().unwrap().values(), [0.3, 0.6, 0.9]);
        assert_eq!("position.x=-0.02..0.02:5".parse::<Factor>().unwrap().values()[2], 0.0);
        assert_eq!("mass=2..2:1".parse::<Factor>().unwrap().values(), [2.0]);
        assert!(err("mas=0.25..4:16").contains("did you mean `mass`?"), "{}", err("mas=0.25..4:16"));
        assert!(err("mass=4..0.25:16").contains("empty range"));
        assert!(err("mass=0.25..4:0").contains("empty range"));
        assert!(err("mass=1..2:1").contains("empty range"));
        assert!(err("mass=1..1:3").contains("empty range"));
        assert!(err("mass=0..2:3").contains("above 0"));
        assert!(err("mass=0.25..4").contains("POINTS"));
        assert!(err("mass=x..4:3").contains("not a number"));
        assert!(err("mass=NaN..4:3").contains("not a number"));
    }

    #[test]
    fn a_grid_counts_every_combination_and_seed_and_refuses_a_key_twice() {
        let f = |s: &str| s.parse::<Factor>().unwrap();
        let g = Grid::new(vec![f("mass=1..3:3"), f("friction=0.5..1:2")], 7, 2).unwrap();
        let points: Vec<Point> = (0..g.len()).map(|i| g.point(i)).collect();
        assert_eq!(points.len(), 12);
        for (i, p) in points.iter().enumerate() {
            assert!(!points[..i].contains(p), "{p:?} twice");
        }
        assert_eq!(points[0], Point { values: vec![1.0, 0.5], indices: vec![0, 0], seed: 7 });
        assert_eq!(points[1], Point { values: vec![1.0, 0.5], indices: vec![0, 0], seed: 8 });
        assert_eq!(points[2], Point { values: vec![1.0, 1.0], indices: vec![0, 1], seed: 7 });
        assert_eq!(Grid::new(vec![f("mass=1..3:3"), f("mass=1..2:2")], 1, 1), Err(SweepError::Twice("mass")));
        assert_eq!(Grid::new(vec![f("mass=1..3:3")], 1, 0), Err(SweepError::NoSeed));
        let huge = f(&format!("mass=1..2:{}", usize::MAX / 2));
        assert_eq!(Grid::new(vec![huge, f("friction=1..2:4")], 1, 1), Err(SweepError::TooLarge));
    }

    #[test]
    fn a_point_scales_the_mass_sets_the_friction_at_the_scenarios_ratio_and_offsets_the_position() {
        let object = crate::scenario::ObjectSpec {
            name: "bottle".into(),
            shape: crate::scenario::Shape::Cylinder,
            position: [0.45, 0.0, 0.08],
            orientation: [0.0, 0.0, 0.0, 1.0],
            size: [0.05, 0.05, 0.16],
            mass: 0.5,
            static_friction: 0.6,
            kinetic_friction: 0.45,
        };
        let world = WorldSpec { seed: 1, noise: true, objects: vec![object].into(), obstacles: Vec::new().into() };
        let factors = ["mass=3..3:1", "friction=0.2..0.2:1", "position.x=-0.01..-0.01:1"];
        let g = Grid::new(factors.iter().map(|s| s.parse().unwrap()).collect(), 5, 1).unwrap();
        let w = g.world(&world, &g.point(0)).unwrap();
        let o = &w.objects[0];
        assert_eq!((w.seed, o.mass, o.static_friction), (5, 1.5, 0.2));
        assert!((o.kinetic_friction / o.static_friction - 0.75).abs() < 1e-15);
        assert_eq!(o.position, [0.44, 0.0, 0.08]);
        let empty = WorldSpec { objects: Vec::new().into(), ..w };
        assert_eq!(g.world(&empty, &g.point(0)), Err(SweepError::NoObject));
    }
}
