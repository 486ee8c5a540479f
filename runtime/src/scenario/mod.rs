//! Scenarios (TOML): the true world of a simulated run (DESIGN.md,
//! "Scenarios (TOML)"). The action holds only beliefs; `eima run --scenario
//! S.toml` runs it in the world the scenario describes, and sim drivers
//! receive that world, typed ([`WorldSpec`], `DriverSetup::world`).
//!
//! ```toml
//! seed = 1            # optional, default 1: the seed of every noise source
//! noise = true        # optional, default true: sensors add their noise
//!
//! [[object]]
//! name = "salt"                 # required
//! stands_for = "bottle"         # optional: the action's object this one is
//! shape = "cylinder"            # "box" | "cylinder" (upright: diameter size[0] = size[1], height size[2])
//! size = [0.055, 0.055, 0.13]   # m, each > 0
//! mass = 0.5                    # kg, > 0: the truth (may differ from the belief)
//! static_friction = 0.6         # optional, default 0.6, > 0
//! kinetic_friction = 0.45       # optional, default 0.45, 0 < kinetic <= static
//! position = [0.45, 0.0, 0.065] # optional: default the belief's position
//! orientation = [0, 0, 0, 1]    # optional x y z w (normalised): default the belief's
//!
//! [[obstacle]]                  # optional: when the key is absent, the action's obstacles
//! name = "table"
//! position = [0.45, 0, -0.01]
//! orientation = [0, 0, 0, 1]    # optional, default identity
//! size = [0.8, 1.2, 0.02]
//! ```
//!
//! Semantics:
//! - A scenario object stands for the action object its `stands_for` names,
//!   or, without `stands_for`, for the action object of its own name. An
//!   explicit `stands_for` that names no action object is an error (with a
//!   suggestion); an object whose name matches no action object, without
//!   `stands_for`, is an extra object in the world, and then needs its
//!   `position`. Two scenario objects standing for one action object are an
//!   error.
//! - The world's objects are the action's objects, in order, each replaced
//!   by the scenario object standing for it (named as the scenario names
//!   it; position and orientation from the belief unless given), then the
//!   extra objects in scenario order. An action object no scenario object
//!   stands for is kept from its belief: a box with nominal friction.
//! - `[[obstacle]]` tables, when the scenario has the key (even `obstacle =
//!   []`), replace the action's obstacles; without the key the action's are
//!   used.
//! - Every name in the world (objects and obstacles) is unique.
//!
//! The document is read against a fixed schema by the same hand-written
//! walker as platform manifests: unknown keys are refused (with a
//! suggestion), every problem is reported at once with its TOML path
//! (`object[1].mass`) and line:column, and range checks are written so that
//! NaN never passes.

mod world;

use std::{
    ops::Range,
    path::{Path, PathBuf},
};

pub use world::{
    DEFAULT_SEED, NOMINAL_KINETIC_FRICTION, NOMINAL_STATIC_FRICTION, ObjectSpec, ObstacleSpec, Shape, WorldSpec,
    world_from_beliefs,
};

pub use crate::diagnostic::Issue;
use crate::{
    diagnostic::{IssueList, Source, Style},
    manifest::walk::{Table, Value, Walker, join},
    plugin::absolute,
    suggest::did_you_mean,
    translate::World,
};

/// A scenario, read, checked and resolved against the action's beliefs.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// The scenario file, as it was given.
    pub path: PathBuf,
    /// The seed of every noise source.
    pub seed: u64,
    /// Whether sensors add their noise.
    pub noise: bool,
    /// The world the drivers receive.
    pub world: WorldSpec,
}

/// Why a scenario could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file cannot be read.
    #[error("{}: cannot read the scenario: {source}", path.display())]
    Read {
        /// The full path.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The scenario is invalid; every issue found is listed.
    #[error("{}", IssueList { path, issues })]
    Invalid {
        /// The full path.
        path: PathBuf,
        /// Every issue, in file order.
        issues: Vec<Issue>,
        /// The scenario's text, for rendering the issues.
        document: Box<Source>,
    },
}

impl ScenarioError {
    /// One sentence per problem (`FILE:LINE:COL: `path`: what is wrong …`).
    pub fn messages(&self) -> Vec<String> {
        match self {
            ScenarioError::Read { .. } => vec![self.to_string()],
            ScenarioError::Invalid { path, issues, .. } => {
                issues.iter().map(|i| IssueList { path, issues: std::slice::from_ref(i) }.to_string()).collect()
            }
        }
    }

    /// Each problem rendered with its TOML line (without `error: `), or the
    /// one reason the file cannot be read.
    pub fn render(&self, style: Style) -> Vec<String> {
        match self {
            ScenarioError::Read { .. } => vec![self.to_string()],
            ScenarioError::Invalid { path, issues, document } => {
                issues.iter().map(|i| i.render(path, document, style)).collect()
            }
        }
    }
}

impl Scenario {
    /// Reads the scenario at `path` and resolves it against the action's
    /// `beliefs` (the embodied machine's `world`).
    pub fn from_path(path: &Path, beliefs: &World) -> Result<Scenario, ScenarioError> {
        let text =
            std::fs::read_to_string(path).map_err(|source| ScenarioError::Read { path: absolute(path), source })?;
        Self::from_str(&text, path, beliefs)
    }

    /// Checks scenario `text`, read from `file`, and resolves it against the
    /// action's `beliefs`. Every problem is returned at once.
    pub fn from_str(text: &str, file: &Path, beliefs: &World) -> Result<Scenario, ScenarioError> {
        Self::read_text(text, file, beliefs, false)
    }

    /// Reads the scenario at `path` as a whole world, which no action's
    /// beliefs fill in (`eima serve`): every object is complete, with its
    /// position, and a `stands_for` only says which action object it plays.
    pub fn whole_world_from_path(path: &Path) -> Result<Scenario, ScenarioError> {
        let text =
            std::fs::read_to_string(path).map_err(|source| ScenarioError::Read { path: absolute(path), source })?;
        Self::read_text(&text, path, &World::default(), true)
    }

    fn read_text(text: &str, file: &Path, beliefs: &World, whole: bool) -> Result<Scenario, ScenarioError> {
        let path = absolute(file);
        let read =
            Walker::walk(text, path.display().to_string(), "the scenario", |w, top| read(w, top, beliefs, whole));
        match read {
            Ok((seed, noise, world)) => Ok(Scenario { path: file.to_path_buf(), seed, noise, world }),
            Err((mut issues, document)) => {
                issues.dedup();
                Err(ScenarioError::Invalid { path, issues, document })
            }
        }
    }
}

const TOP_KEYS: &[&str] = &["seed", "noise", "object", "obstacle"];
const OBJECT_KEYS: &[&str] =
    &["name", "stands_for", "shape", "size", "mass", "static_friction", "kinetic_friction", "position", "orientation"];
const OBSTACLE_KEYS: &[&str] = &["name", "position", "orientation", "size"];

/// Where an entry's key is: its TOML path and span.
#[derive(Clone)]
struct At {
    path: String,
    span: Range<usize>,
}

/// A `[[object]]` as written; `None` where a value is missing or wrong.
struct ObjectEntry {
    at: At,
    name: Option<(String, At)>,
    stands_for: Option<(String, At)>,
    shape: Option<Shape>,
    size: Option<[f64; 3]>,
    mass: Option<f64>,
    static_friction: Option<f64>,
    kinetic_friction: Option<f64>,
    position: Option<[f64; 3]>,
    /// Whether the table has `position` (right or wrong).
    position_given: bool,
    orientation: Option<[f64; 4]>,
}

/// An `[[obstacle]]` as written.
struct ObstacleEntry {
    name: Option<(String, At)>,
    position: Option<[f64; 3]>,
    orientation: Option<[f64; 4]>,
    size: Option<[f64; 3]>,
}

fn read(w: &mut Walker<'_>, top: Table<'_, '_>, beliefs: &World, whole: bool) -> Option<(u64, bool, WorldSpec)> {
    w.allow(top, TOP_KEYS);
    let seed = read_seed(w, top);
    let noise = match w.get(top, "noise", false) {
        None => Some(true),
        Some(v) => w.boolean("noise", v),
    };
    let mut objects = Vec::new();
    for (path, table, span) in w.tables(top, "object") {
        let t = Table { table, path: &path, span: &span };
        objects.push(read_object(w, t));
    }
    let obstacles: Option<Vec<ObstacleEntry>> = top.table.get("obstacle").map(|_| {
        w.tables(top, "obstacle")
            .into_iter()
            .map(|(path, table, span)| read_obstacle(w, Table { table, path: &path, span: &span }))
            .collect()
    });
    let roles = match_objects_to_beliefs(w, &objects, beliefs, whole);
    check_names_are_unique(w, &objects, obstacles.as_deref(), beliefs, &roles);
    if !w.issues.is_empty() {
        return None;
    }
    let world_objects = resolve_objects(&objects, beliefs, &roles)?;
    let world_obstacles = match obstacles {
        None => beliefs.obstacles.iter().map(world::obstacle_from_belief).collect(),
        Some(list) => list.into_iter().map(resolve_obstacle).collect::<Option<_>>()?,
    };
    let (seed, noise) = (seed?, noise?);
    Some((seed, noise, WorldSpec { seed, noise, objects: world_objects.into(), obstacles: world_obstacles }))
}

/// `seed`, a whole number from 0 up (default [`DEFAULT_SEED`]).
fn read_seed(w: &mut Walker<'_>, top: Table<'_, '_>) -> Option<u64> {
    let Some(v) = w.get(top, "seed", false) else { return Some(DEFAULT_SEED) };
    let x = w.integer_value("seed", v)?;
    match u64::try_from(x) {
        Ok(x) => Some(x),
        Err(_) => {
            w.issue("seed", &v.span(), format!("a seed is a whole number from 0 up, not {x}"));
            None
        }
    }
}

/// What each scenario object is: the stand-in for an action object, or an
/// extra object of the world.
struct Roles {
    /// For each of the action's objects, the scenario object that stands for it.
    stand_in: Vec<Option<usize>>,
    /// The scenario objects that stand for none.
    extras: Vec<usize>,
}

/// Which action object each scenario object stands for (by `stands_for`, or
/// else by name): one scenario object per action object, and an extra
/// object needs a position.
/// In a `whole` world every object is an extra.
fn match_objects_to_beliefs(w: &mut Walker<'_>, objects: &[ObjectEntry], beliefs: &World, whole: bool) -> Roles {
    let belief_names: Vec<&str> = beliefs.objects.iter().map(|o| o.name.as_str()).collect();
    let mut roles = Roles { stand_in: vec![None; beliefs.objects.len()], extras: Vec::new() };
    for (i, o) in objects.iter().enumerate() {
        let target = match &o.stands_for {
            Some(_) if whole => None,
            Some((s, at)) => match belief_names.iter().position(|n| n == s) {
                Some(k) => Some(k),
                None => {
                    w.issue(&at.path, &at.span, unknown_stands_for(s, o, &belief_names));
                    continue;
                }
            },
            None => match &o.name {
                Some((n, _)) => belief_names.iter().position(|b| b == n),
                // Nameless: already reported; not an extra either.
                None => continue,
            },
        };
        match target {
            Some(k) => match roles.stand_in[k] {
                Some(first) => {
                    let at = o.stands_for.as_ref().or(o.name.as_ref()).map_or(&o.at, |(_, at)| at);
                    let first_at = &objects[first].at;
                    let (line, column) = w.source.line_col(first_at.span.start);
                    let message = format!(
                        "this object stands for the action's `{}`, and so does `{}` (at {line}:{column}): give one scenario object per action object",
                        belief_names[k], first_at.path
                    );
                    w.issue(&at.path, &at.span, message);
                }
                None => roles.stand_in[k] = Some(i),
            },
            None => {
                if !o.position_given {
                    w.issue(
                        &o.at.path,
                        &o.at.span,
                        format!(
                            "`{}` stands for no object of the action (it is an extra object in the world), so it needs `position = [x, y, z]`",
                            o.name.as_ref().map_or("", |(n, _)| n.as_str())
                        ),
                    );
                }
                roles.extras.push(i);
            }
        }
    }
    roles
}

/// The message for `stands_for = "s"` of object `o` naming none of the
/// action's objects (`belief_names`).
fn unknown_stands_for(s: &str, o: &ObjectEntry, belief_names: &[&str]) -> String {
    if belief_names.is_empty() {
        format!(
            "`stands_for = \"{s}\"` names no object of the action, which has none: leave `stands_for` out to add `{}` as an extra object",
            o.name.as_ref().map_or("it", |(n, _)| n.as_str())
        )
    } else {
        let hint = did_you_mean(s, belief_names).map_or_else(String::new, |h| format!(" ({h})"));
        let list = belief_names.iter().map(|n| format!("`{n}`")).collect::<Vec<_>>().join(", ");
        format!(
            "`stands_for = \"{s}\"` names no object of the action{hint}: name one of the action's objects ({list}), or leave `stands_for` out to add an extra object"
        )
    }
}

/// Every name in the world is unique: the scenario's own, and the action's
/// objects and obstacles that the world keeps.
fn check_names_are_unique(
    w: &mut Walker<'_>,
    objects: &[ObjectEntry],
    obstacles: Option<&[ObstacleEntry]>,
    beliefs: &World,
    roles: &Roles,
) {
    let mut names: Vec<(&str, Option<&At>)> = Vec::new();
    for (k, b) in beliefs.objects.iter().enumerate() {
        match roles.stand_in[k] {
            Some(i) => {
                if let Some((n, at)) = &objects[i].name {
                    names.push((n, Some(at)));
                }
            }
            None => names.push((&b.name, None)),
        }
    }
    for &i in &roles.extras {
        if let Some((n, at)) = &objects[i].name {
            names.push((n, Some(at)));
        }
    }
    match obstacles {
        Some(list) => names.extend(list.iter().filter_map(|o| o.name.as_ref().map(|(n, at)| (n.as_str(), Some(at))))),
        None => names.extend(beliefs.obstacles.iter().map(|o| (o.name.as_str(), None))),
    }
    for (j, &(name, at)) in names.iter().enumerate() {
        let Some((_, first)) = names[..j].iter().find(|(n, _)| *n == name) else { continue };
        let (here, other) = match (at, *first) {
            (Some(here), Some(first)) => {
                let (line, column) = w.source.line_col(first.span.start);
                let entry = first.path.strip_suffix(".name").unwrap_or(&first.path);
                (here, format!("`{entry}` (at {line}:{column})"))
            }
            (Some(here), None) => (here, "one of the action's objects or obstacles".to_owned()),
            (None, Some(first)) => (first, "one of the action's objects or obstacles".to_owned()),
            (None, None) => continue,
        };
        w.issue(
            &here.path,
            &here.span,
            format!("`{name}` already names {other}: give every object and obstacle its own name"),
        );
    }
}

/// The world's objects: the action's, each replaced by its stand-in (which
/// keeps the belief's pose where it gives none), then the extras.
fn resolve_objects(objects: &[ObjectEntry], beliefs: &World, roles: &Roles) -> Option<Vec<ObjectSpec>> {
    let resolve = |o: &ObjectEntry, belief: Option<&crate::translate::WorldObject>| -> Option<ObjectSpec> {
        Some(ObjectSpec {
            name: o.name.as_ref()?.0.as_str().into(),
            shape: o.shape?,
            position: o.position.or(belief.map(|b| b.position))?,
            orientation: o.orientation.or(belief.map(|b| b.orientation)).unwrap_or([0.0, 0.0, 0.0, 1.0]),
            size: o.size?,
            mass: o.mass?,
            static_friction: o.static_friction?,
            kinetic_friction: o.kinetic_friction?,
        })
    };
    let mut world_objects = Vec::with_capacity(beliefs.objects.len() + roles.extras.len());
    for (k, b) in beliefs.objects.iter().enumerate() {
        world_objects.push(match roles.stand_in[k] {
            Some(i) => resolve(&objects[i], Some(b))?,
            None => world::object_from_belief(b),
        });
    }
    for &i in &roles.extras {
        world_objects.push(resolve(&objects[i], None)?);
    }
    Some(world_objects)
}

/// A scenario obstacle, complete.
fn resolve_obstacle(o: ObstacleEntry) -> Option<ObstacleSpec> {
    Some(ObstacleSpec {
        name: o.name?.0.into(),
        position: o.position?,
        orientation: o.orientation.unwrap_or([0.0, 0.0, 0.0, 1.0]),
        size: o.size?,
    })
}

fn read_name(w: &mut Walker<'_>, t: Table<'_, '_>, key: &str, required: bool) -> Option<(String, At)> {
    let path = join(t.path, key);
    let v = w.get(t, key, required)?;
    let s = w.string(&path, v)?;
    if s.trim().is_empty() {
        w.issue(&path, &v.span(), format!("`{key}` needs a name, not an empty string"));
        return None;
    }
    Some((s.to_owned(), At { path, span: v.span() }))
}

/// A number more than 0 (NaN and infinities never pass).
fn positive(w: &mut Walker<'_>, path: &str, v: Value<'_, '_>, what: &str, unit: &str) -> Option<f64> {
    let x = w.number_value(path, v)?;
    if x > 0.0 {
        Some(x)
    } else {
        let unit = if unit.is_empty() { String::new() } else { format!(" {unit}") };
        w.issue(path, &v.span(), format!("{what} must be more than 0{unit}, not {x}"));
        None
    }
}

/// Three numbers, each more than 0.
fn size(w: &mut Walker<'_>, t: Table<'_, '_>, key: &str) -> Option<[f64; 3]> {
    let path = join(t.path, key);
    let v = w.get(t, key, true)?;
    let items = w.array(&path, v)?;
    if items.len() != 3 {
        w.issue(&path, &v.span(), format!("expected 3 numbers (x y z, m), found {}", items.len()));
        return None;
    }
    let mut out = [0.0; 3];
    let mut ok = true;
    for (i, item) in items.iter().enumerate() {
        match positive(w, &format!("{path}[{i}]"), item, "every size", "m") {
            Some(x) => out[i] = x,
            None => ok = false,
        }
    }
    ok.then_some(out)
}

/// An orientation `x y z w`, normalised, if the table has a valid one (a
/// zero quaternion is an error).
fn orientation(w: &mut Walker<'_>, t: Table<'_, '_>) -> Option<[f64; 4]> {
    let path = join(t.path, "orientation");
    let v = t.table.get("orientation")?;
    let q = w.numbers::<4>(t, "orientation", false)?;
    // The components are finite (checked above). Scaled by the largest
    // first, so that the norm cannot overflow (1e300) or underflow.
    let m = q.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    if m == 0.0 {
        w.issue(&path, &v.span(), "a zero quaternion is no orientation: give x y z w, e.g. [0, 0, 0, 1]");
        return None;
    }
    let s = q.map(|x| x / m);
    let n = s.iter().map(|x| x * x).sum::<f64>().sqrt();
    Some(s.map(|x| x / n))
}

fn read_object(w: &mut Walker<'_>, t: Table<'_, '_>) -> ObjectEntry {
    w.allow(t, OBJECT_KEYS);
    let name = read_name(w, t, "name", true);
    let stands_for = read_name(w, t, "stands_for", false);
    let shape = w.get(t, "shape", true).and_then(|v| {
        let path = join(t.path, "shape");
        let s = w.string(&path, v)?;
        let shape = Shape::from_name(s);
        if shape.is_none() {
            let names: Vec<&str> = Shape::ALL.iter().map(|s| s.name()).collect();
            let hint = did_you_mean(s, &names).map_or_else(String::new, |h| format!(" ({h})"));
            w.issue(&path, &v.span(), format!("unknown shape `{s}`{hint}: `box` or `cylinder`"));
        }
        shape
    });
    let size = size(w, t, "size");
    if let (Some(Shape::Cylinder), Some(s)) = (shape, size)
        && (s[0] - s[1]).abs() > 1e-9 * s[0].max(s[1])
    {
        let v = t.table.get("size").map_or(t.span.clone(), |v| v.span());
        w.issue(
            &join(t.path, "size"),
            &v,
            format!(
                "a cylinder's size is [diameter, diameter, height]: size[1] ({}) must equal size[0] ({})",
                s[1], s[0]
            ),
        );
    }
    let mass = w.get(t, "mass", true).and_then(|v| positive(w, &join(t.path, "mass"), v, "the mass", "kg"));
    let friction = |w: &mut Walker<'_>, key: &str, default: f64| match t.table.get(key) {
        None => Some(default),
        Some(v) => positive(w, &join(t.path, key), v, key, ""),
    };
    let static_friction = friction(w, "static_friction", NOMINAL_STATIC_FRICTION);
    let mut kinetic_friction = friction(w, "kinetic_friction", NOMINAL_KINETIC_FRICTION);
    if let (Some(s), Some(k)) = (static_friction, kinetic_friction)
        && k > s
    {
        let kinetic = match t.table.get("kinetic_friction") {
            Some(_) => format!("kinetic_friction {k}"),
            None => format!("kinetic_friction (by default {NOMINAL_KINETIC_FRICTION})"),
        };
        let stat = match t.table.get("static_friction") {
            Some(_) => format!("static_friction {s}"),
            None => format!("static_friction (by default {NOMINAL_STATIC_FRICTION})"),
        };
        let (path, span) = match (t.table.get("kinetic_friction"), t.table.get("static_friction")) {
            (Some(v), _) => (join(t.path, "kinetic_friction"), v.span()),
            (None, Some(v)) => (join(t.path, "static_friction"), v.span()),
            (None, None) => (t.path.to_owned(), t.span.clone()),
        };
        w.issue(
            &path,
            &span,
            format!("{kinetic} is above {stat}: a sliding contact holds less than a sticking one, so give 0 < kinetic_friction <= static_friction"),
        );
        kinetic_friction = None;
    }
    let position = t.table.get("position").and_then(|_| w.numbers::<3>(t, "position", false));
    let orientation = orientation(w, t);
    ObjectEntry {
        at: At { path: t.path.to_owned(), span: t.span.clone() },
        name,
        stands_for,
        shape,
        size,
        mass,
        static_friction,
        kinetic_friction,
        position,
        position_given: t.table.get("position").is_some(),
        orientation,
    }
}

fn read_obstacle(w: &mut Walker<'_>, t: Table<'_, '_>) -> ObstacleEntry {
    w.allow(t, OBSTACLE_KEYS);
    ObstacleEntry {
        name: read_name(w, t, "name", true),
        position: w.numbers::<3>(t, "position", true),
        orientation: orientation(w, t),
        size: size(w, t, "size"),
    }
}

/// `world` as a scenario file that reads back as the same world: its first
/// object standing for the action's `belief` (the only object an action
/// has), every obstacle given, floats written to round-trip exactly. (`eima
/// sweep`'s process workers run their worlds so.)
pub fn to_toml(world: &WorldSpec, belief: Option<&str>) -> String {
    let v3 = |v: &[f64; 3]| format!("[{:?}, {:?}, {:?}]", v[0], v[1], v[2]);
    let v4 = |v: &[f64; 4]| format!("[{:?}, {:?}, {:?}, {:?}]", v[0], v[1], v[2], v[3]);
    let mut t = format!("seed = {}\nnoise = {}\n", world.seed, world.noise);
    if world.obstacles.is_empty() {
        // (Before the first table, or it would be that table's key.)
        t += "obstacle = []\n";
    }
    for (i, o) in world.objects.iter().enumerate() {
        t += &format!("\n[[object]]\nname = {:?}\n", o.name.as_str());
        if let (0, Some(b)) = (i, belief) {
            t += &format!("stands_for = {b:?}\n");
        }
        let shape = match o.shape {
            Shape::Box => "box",
            Shape::Cylinder => "cylinder",
        };
        t += &format!(
            "shape = \"{shape}\"\nsize = {}\nmass = {:?}\nstatic_friction = {:?}\nkinetic_friction = {:?}\nposition = {}\norientation = {}\n",
            v3(&o.size),
            o.mass,
            o.static_friction,
            o.kinetic_friction,
            v3(&o.position),
            v4(&o.orientation)
        );
    }
    for o in world.obstacles.iter() {
        t += &format!(
            "\n[[obstacle]]\nname = {:?}\nposition = {}\norientation = {}\nsize = {}\n",
            o.name.as_str(),
            v3(&o.position),
            v4(&o.orientation),
            v3(&o.size)
        );
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::translate::{WorldObject, WorldObstacle};

    fn beliefs() -> World {
        World {
            objects: vec![WorldObject {
                name: "bottle".into(),
                position: [0.45, 0.0, 0.08],
                orientation: [0.0, 0.0, 0.0, 1.0],
                mass: 0.5,
                size: [0.05, 0.05, 0.16],
            }],
            obstacles: vec![WorldObstacle {
                name: "table".into(),
                position: [0.45, 0.0, -0.01],
                orientation: [0.0, 0.0, 0.0, 1.0],
                size: [0.8, 1.2, 0.02],
            }],
        }
    }

    /// What [`to_toml`] writes reads back as the world it was written from,
    /// bit for bit: the scenario a sweep's process worker is given is the
    /// world its thread worker would run.
    #[test]
    fn a_world_written_as_a_scenario_reads_back_the_same() {
        let text = "seed = 7\nnoise = false\n[[object]]\nname = \"salt\"\nstands_for = \"bottle\"\nshape = \"box\"\n\
                    size = [0.055, 0.04, 0.13]\nmass = 0.6000000000000001\nstatic_friction = 0.31818181818181823\n\
                    kinetic_friction = 0.2386363636363637\nposition = [0.44, 0.0, 0.065]\n\
                    [[object]]\nname = \"cup\"\nshape = \"cylinder\"\nsize = [0.08, 0.08, 0.1]\nmass = 0.2\n\
                    position = [0.3, 0.2, 0.05]\n";
        let s = Scenario::from_str(text, Path::new("s.toml"), &beliefs()).unwrap();
        let again = Scenario::from_str(&to_toml(&s.world, Some("bottle")), Path::new("t.toml"), &beliefs()).unwrap();
        assert_eq!(again.world, s.world);
        assert_eq!((again.seed, again.noise), (7, false));
        let bare = WorldSpec { obstacles: Vec::new().into(), ..s.world.clone() };
        let again = Scenario::from_str(&to_toml(&bare, Some("bottle")), Path::new("u.toml"), &beliefs()).unwrap();
        assert_eq!(again.world, bare, "no obstacle stays none, not the action's");
    }

    fn parse(text: &str) -> Result<Scenario, Vec<Issue>> {
        Scenario::from_str(text, Path::new("s.toml"), &beliefs()).map_err(|e| match e {
            ScenarioError::Invalid { issues, .. } => issues,
            ScenarioError::Read { .. } => unreachable!(),
        })
    }

    fn paths(issues: &[Issue]) -> Vec<(&str, usize)> {
        issues.iter().map(|i| (i.toml_path.as_str(), i.line)).collect()
    }

    #[test]
    fn without_a_scenario_the_world_is_the_beliefs_with_nominal_friction() {
        let w = world_from_beliefs(&beliefs());
        let json = serde_json::to_value(&w).unwrap();
        assert_eq!(
            json,
            serde_json::json!({
                "seed": 1, "noise": true,
                "objects": [{"name": "bottle", "shape": "box", "position": [0.45, 0.0, 0.08],
                    "orientation": [0.0, 0.0, 0.0, 1.0], "size": [0.05, 0.05, 0.16], "mass": 0.5,
                    "static_friction": 0.6, "kinetic_friction": 0.45}],
                "obstacles": [{"name": "table", "position": [0.45, 0.0, -0.01],
                    "orientation": [0.0, 0.0, 0.0, 1.0], "size": [0.8, 1.2, 0.02]}]
            })
        );
        // It reads back whole (deny_unknown_fields).
        assert_eq!(serde_json::from_value::<WorldSpec>(json).unwrap(), w);
    }

    #[test]
    fn an_object_of_the_actions_name_replaces_its_belief_with_defaults_from_it() {
        let s = parse("[[object]]\nname = \"bottle\"\nshape = \"cylinder\"\nsize = [0.05, 0.05, 0.2]\nmass = 1.5\n")
            .unwrap();
        assert_eq!((s.seed, s.noise), (1, true));
        let o = &s.world.objects[0];
        assert_eq!(s.world.objects.len(), 1);
        assert_eq!((o.name.as_str(), o.shape, o.mass), ("bottle", Shape::Cylinder, 1.5));
        assert_eq!(o.position, [0.45, 0.0, 0.08], "the belief's position");
        assert_eq!(o.orientation, [0.0, 0.0, 0.0, 1.0]);
        assert_eq!((o.static_friction, o.kinetic_friction), (0.6, 0.45));
        assert_eq!(s.world.obstacles[0].name, "table", "the action's obstacles, none listed");
    }

    #[test]
    fn stands_for_extras_obstacles_seed_and_orientation() {
        let s = parse(
            "seed = 42\nnoise = false\n\
             [[object]]\nname = \"cup\"\nshape = \"box\"\nsize = [0.05, 0.05, 0.1]\nmass = 0.2\nposition = [0.3, 0.2, 0.05]\n\
             [[object]]\nname = \"salt\"\nstands_for = \"bottle\"\nshape = \"box\"\nsize = [0.055, 0.055, 0.13]\nmass = 0.5\n\
             static_friction = 0.3\nkinetic_friction = 0.2\nposition = [0.5, 0.0, 0.065]\norientation = [0, 0, 2, 2]\n\
             [[obstacle]]\nname = \"shelf\"\nposition = [0.4, 0, -0.02]\nsize = [1, 1, 0.04]\n",
        )
        .unwrap();
        assert_eq!((s.seed, s.noise, s.world.seed, s.world.noise), (42, false, 42, false));
        let names: Vec<&str> = s.world.objects.iter().map(|o| o.name.as_str()).collect();
        assert_eq!(names, ["salt", "cup"], "the action's object first, then the extras");
        let salt = &s.world.objects[0];
        assert_eq!(salt.position, [0.5, 0.0, 0.065]);
        let r = std::f64::consts::FRAC_1_SQRT_2;
        assert!((salt.orientation[2] - r).abs() < 1e-12 && (salt.orientation[3] - r).abs() < 1e-12);
        assert_eq!((salt.static_friction, salt.kinetic_friction), (0.3, 0.2));
        let obstacles: Vec<&str> = s.world.obstacles.iter().map(|o| o.name.as_str()).collect();
        assert_eq!(obstacles, ["shelf"], "listed obstacles replace the action's");
        assert_eq!(s.world.obstacles[0].orientation, [0.0, 0.0, 0.0, 1.0]);
        // `obstacle = []` is a world without obstacles.
        assert!(parse("obstacle = []\n").unwrap().world.obstacles.is_empty());
    }

    #[test]
    fn every_problem_is_reported_at_once_with_path_and_line() {
        let issues = parse(
            "seed = -1\nnoize = false\n\
             [[object]]\nname = \"bottle\"\nshape = \"sphere\"\nsize = [0.05, 0, 0.1]\nmass = nan\nkinetic_friction = 0.9\n\
             [[object]]\nname = \"salt\"\nstands_for = \"botle\"\nshape = \"box\"\nsize = [0.05, 0.05]\nmass = -0.5\nmas = 1\n\
             orientation = [0, 0, 0, 0]\n\
             [[object]]\nname = \"pepper\"\nstands_for = \"bottle\"\nshape = \"cylinder\"\nsize = [0.05, 0.04, 0.1]\nmass = inf\n\
             [[object]]\nname = \"cup\"\nshape = \"box\"\nsize = [0.1, 0.1, 0.1]\nmass = 0.1\n\
             [[obstacle]]\nname = \"cup\"\nposition = [0, 0, 0]\nsize = [1, 1, 1]\n",
        )
        .unwrap_err();
        assert_eq!(
            paths(&issues),
            vec![
                ("seed", 1),
                ("noize", 2),
                ("object[0].shape", 5),
                ("object[0].size[1]", 6),
                ("object[0].mass", 7),
                ("object[0].kinetic_friction", 8),
                ("object[1].stands_for", 11),
                ("object[1].size", 13),
                ("object[1].mass", 14),
                ("object[1].mas", 15),
                ("object[1].orientation", 16),
                ("object[2].stands_for", 19),
                ("object[2].size", 21),
                ("object[2].mass", 22),
                ("object[3]", 23),
                ("obstacle[0].name", 29),
            ],
            "{issues:#?}"
        );
        let msg = |p: &str| issues.iter().find(|i| i.toml_path == p).unwrap().message.as_str();
        assert!(msg("noize").contains("did you mean `noise`?"));
        assert!(msg("object[0].mass").contains("not a finite number"));
        assert!(msg("object[0].kinetic_friction").contains("above static_friction (by default 0.6)"));
        assert!(msg("object[1].stands_for").contains("did you mean `bottle`?"));
        assert!(msg("object[1].mass").contains("more than 0 kg"));
        assert!(msg("object[1].mas").contains("did you mean `mass`?"));
        assert!(
            msg("object[2].stands_for").contains("so does `object[0]` (at 3:1)"),
            "{}",
            msg("object[2].stands_for")
        );
        assert!(msg("object[2].size").contains("cylinder"));
        assert!(msg("object[3]").contains("needs `position"));
        assert!(msg("obstacle[0].name").contains("`object[3]` (at 24:8)"), "{}", msg("obstacle[0].name"));
    }

    #[test]
    fn a_nan_or_negative_anywhere_never_passes() {
        for (text, path) in [
            ("size = [nan, 0.05, 0.1]\nmass = 1", "object[0].size[0]"),
            ("size = [0.05, 0.05, 0.1]\nmass = -nan", "object[0].mass"),
            ("size = [0.05, 0.05, 0.1]\nmass = 1\nstatic_friction = nan", "object[0].static_friction"),
            ("size = [0.05, 0.05, 0.1]\nmass = 1\nkinetic_friction = -0.1", "object[0].kinetic_friction"),
            ("size = [0.05, 0.05, 0.1]\nmass = 1\nposition = [0, nan, 0]", "object[0].position[1]"),
            ("size = [0.05, 0.05, 0.1]\nmass = 1\norientation = [0, 0, inf, 1]", "object[0].orientation[2]"),
            ("size = [0.05, 0.05, 0.1]\nmass = 0", "object[0].mass"),
        ] {
            let issues = parse(&format!("[[object]]\nname = \"bottle\"\nshape = \"box\"\n{text}\n")).unwrap_err();
            assert_eq!(issues.len(), 1, "{text}: {issues:#?}");
            assert_eq!(issues[0].toml_path, path, "{text}");
        }
    }

    #[test]
    fn not_toml_and_wrong_types_are_located() {
        let issues = parse("seed = 1\n[[object]\n").unwrap_err();
        assert_eq!(issues[0].line, 2, "{issues:?}");
        assert!(issues[0].message.starts_with("not valid TOML"), "{issues:?}");
        let issues = parse("seed = 1.5\nnoise = \"yes\"\nobject = 3\n").unwrap_err();
        assert_eq!(paths(&issues), vec![("seed", 1), ("noise", 2), ("object", 3)]);
        let e = Scenario::from_str("seed = 1.5\n", Path::new("/x/s.toml"), &beliefs()).unwrap_err();
        assert_eq!(e.messages(), vec!["/x/s.toml:1:8: `seed`: expected a whole number, found a number".to_owned()]);
    }

    #[test]
    fn an_action_without_objects_takes_only_extras() {
        let issues = Scenario::from_str(
            "[[object]]\nname = \"a\"\nstands_for = \"bottle\"\nshape = \"box\"\nsize = [1, 1, 1]\nmass = 1\n",
            Path::new("s.toml"),
            &World::default(),
        )
        .unwrap_err();
        assert!(issues.to_string().contains("which has none"), "{issues}");
    }
}
