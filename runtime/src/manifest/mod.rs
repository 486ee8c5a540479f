//! Platform manifests (TOML): the platform, its bundles, its drivers, the
//! robot's base pose and home configuration, the control rate, the default
//! state timeout, safety limits, and the **mapping** that translates an
//! abstract action for this platform (DESIGN.md, "The platform manifest").
//!
//! The document is read against a fixed schema by hand, so that every
//! problem — an unknown key, a value of the wrong type, a number out of
//! range (NaN never passes) — is reported at once with its TOML path and
//! line. Only the `[[bundle]]` part is needed to list plugins; translation
//! needs the rest.
//!
//! An optional `[budgets]` table sets per-call time budgets, in µs of the
//! calling thread's CPU time (each key optional, each from 1 to 100,000):
//!
//! ```toml
//! [budgets]
//! controller_us = 200   # each controller call: enter, step
//! condition_us = 50     # each condition call: enter, check
//! driver_us = 500       # each driver call on its thread: command, publish, advance
//! ```
//!
//! They apply on the `realtime` clock only (`lockstep` has no wall-clock
//! budget and ignores them): a call that exceeds its budget is a fault, a
//! safe stop, exit 70 (see [`crate::exec`]).

pub(crate) mod walk;

use std::{
    collections::BTreeMap,
    fs,
    path::{Path, PathBuf},
};

use eima_plugin_api::AttributeSet;
pub use walk::Located;
use walk::{Table, Walker, join, key_str};

pub use crate::diagnostic::Issue;
use crate::{
    action::{Movement, Property, SEED_HAND_SHAPES, StateType},
    diagnostic::{IssueList, Source, Style},
    plugin::{BundleRequest, BundleSource, absolute},
};

/// The manifest format version this runtime reads.
pub const MANIFEST_VERSION: i64 = 1;

/// A platform manifest, validated.
#[derive(Debug, Clone)]
pub struct Manifest {
    /// The manifest file (full path).
    pub file: PathBuf,
    /// The folder relative paths in it are resolved against.
    pub dir: PathBuf,
    /// The platform's name.
    pub platform: String,
    /// One sentence on the platform.
    pub description: String,
    /// The control rate, Hz (default 1000).
    pub control_rate_hz: f64,
    /// The timeout of states without their own, s (default 30).
    pub default_timeout_s: f64,
    /// The bundles it loads, in order.
    pub bundles: Vec<BundleRequest>,
    /// The drivers, in order.
    pub drivers: Vec<DriverEntry>,
    /// Where the robot stands and rests.
    pub robot: Option<Robot>,
    /// Safety limits.
    pub limits: Option<Limits>,
    /// Per-call time budgets (realtime clock only); `None` without `[budgets]`.
    pub budgets: Option<Budgets>,
    /// Abstract state → primitive controllers.
    pub states: Vec<StateRule>,
    /// Abstract hand shape → the platform's hand configuration.
    pub hand_shapes: BTreeMap<String, HandShape>,
    /// Abstract transition property → the platform's conditions.
    pub properties: BTreeMap<Property, PropertyRule>,
    /// Where `[platform]` is.
    pub at: Located,
}

/// A driver and its backend.
#[derive(Debug, Clone)]
pub struct DriverEntry {
    /// The driver component's id.
    pub id: String,
    /// The backend asked for (`sim`, or another the driver offers through its
    /// `backend` attribute); `None`: the driver's default.
    pub backend: Option<String>,
    /// The driver's attributes.
    pub attributes: AttributeSet,
    /// Where it is.
    pub at: Located,
}

/// The robot's placement.
#[derive(Debug, Clone)]
pub struct Robot {
    /// The base's position in the world, m.
    pub base_position: [f64; 3],
    /// The base's orientation in the world, unit quaternion `x y z w`.
    pub base_orientation: [f64; 4],
    /// The arm's home joint configuration, rad.
    pub home_joints: Vec<f64>,
    /// The centre of the arm's reachable sphere in the base frame (the
    /// shoulder), m.
    pub reach_center: [f64; 3],
    /// The radius of the reachable sphere, m.
    pub reach_radius: f64,
    /// Where `[robot]` is.
    pub at: Located,
}

/// Safety limits the executor's safety filter enforces.
#[derive(Debug, Clone)]
pub struct Limits {
    /// Cartesian linear speed, m/s.
    pub max_linear_speed: f64,
    /// Cartesian angular speed, rad/s.
    pub max_angular_speed: f64,
    /// The workspace box in the world: minimum corner, m.
    pub workspace_min: [f64; 3],
    /// The workspace box in the world: maximum corner, m.
    pub workspace_max: [f64; 3],
    /// Where `[limits]` is.
    pub at: Located,
}

/// Per-call time budgets, in µs of the calling thread's CPU time
/// (`[budgets]`). Honoured on the realtime clock only; each is optional.
#[derive(Debug, Clone, PartialEq)]
pub struct Budgets {
    /// Each controller call (`enter`, `step`), µs.
    pub controller_us: Option<f64>,
    /// Each condition call (`enter`, `check`), µs.
    pub condition_us: Option<f64>,
    /// Each driver call on its driver thread (`command`, `publish`, `advance`), µs.
    pub driver_us: Option<f64>,
    /// The runtime watchdog's wall-clock deadline of each controller call,
    /// ms, on both clocks (default: 1000 on lockstep, max(200, 50 control
    /// periods) on realtime).
    pub controller_deadline_ms: Option<f64>,
    /// The same for each condition call, ms.
    pub condition_deadline_ms: Option<f64>,
    /// The same for each driver call, ms (`start` and `stop`: at least 10 s).
    pub driver_deadline_ms: Option<f64>,
    /// `false` switches the runtime watchdog off: for testing the drivers'
    /// own command watchdogs, never for running a robot.
    pub watchdog: bool,
    /// Where `[budgets]` is.
    pub at: Located,
}

/// The range of every budget, µs.
pub const BUDGET_RANGE_US: (f64, f64) = (1.0, 100_000.0);

/// The range of each `[budgets]` watchdog deadline, ms.
pub const DEADLINE_RANGE_MS: (f64, f64) = (1.0, 600_000.0);

/// A component used by the mapping, with its attributes.
#[derive(Debug, Clone)]
pub struct ComponentUse {
    /// The component id.
    pub id: String,
    /// Arbitration priority (controllers; higher wins).
    pub priority: i64,
    /// Attributes the manifest sets.
    pub attributes: AttributeSet,
    /// Where each attribute is.
    pub attribute_at: Vec<(String, Located)>,
    /// Where the entry is.
    pub at: Located,
}

/// One rule of the state mapping: a pattern and the controllers it runs.
#[derive(Debug, Clone)]
pub struct StateRule {
    /// The state type, or `None` for `*`.
    pub ty: Option<StateType>,
    /// The movement, or `None` for `*`.
    pub movement: Option<Movement>,
    /// The hand shape, or `None` for `*`.
    pub hand_shape: Option<String>,
    /// The controllers to run.
    pub controllers: Vec<ComponentUse>,
    /// Where the rule is.
    pub at: Located,
}

impl StateRule {
    /// Whether the rule matches a state.
    pub fn matches(&self, ty: StateType, movement: Option<Movement>, hand_shape: Option<&str>) -> bool {
        self.ty.is_none_or(|t| t == ty)
            && self.movement.is_none_or(|m| Some(m) == movement)
            && self.hand_shape.as_deref().is_none_or(|h| Some(h) == hand_shape)
    }

    /// How specific the rule is: (type, movement, hand shape) each given or
    /// not; rules compare lexicographically, so a given type outranks a
    /// given movement, which outranks a given hand shape.
    pub fn specificity(&self) -> (bool, bool, bool) {
        (self.ty.is_some(), self.movement.is_some(), self.hand_shape.is_some())
    }

    /// The pattern as text.
    pub fn pattern(&self) -> String {
        format!(
            "type = {}, movement = {}, hand_shape = {}",
            self.ty.map_or("*", StateType::name),
            self.movement.map_or("*", Movement::name),
            self.hand_shape.as_deref().unwrap_or("*")
        )
    }
}

/// The platform's hand configuration for one abstract hand shape: the
/// attributes given to the hand controllers of states with that shape.
#[derive(Debug, Clone)]
pub struct HandShape {
    /// The attributes.
    pub attributes: AttributeSet,
    /// Where each attribute is.
    pub attribute_at: Vec<(String, Located)>,
    /// Where the table is.
    pub at: Located,
}

/// The conditions that stand for one abstract property (all must hold).
#[derive(Debug, Clone)]
pub struct PropertyRule {
    /// The conditions.
    pub conditions: Vec<ComponentUse>,
    /// Where the rule is.
    pub at: Located,
}

/// Why a manifest could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ManifestError {
    /// The file cannot be read.
    #[error("{}: cannot read the manifest: {source}", path.display())]
    Read {
        /// The full path.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The manifest is invalid; every issue found is listed.
    #[error("{}", IssueList { path, issues })]
    Invalid {
        /// The full path.
        path: PathBuf,
        /// Every issue, in file order.
        issues: Vec<Issue>,
        /// The manifest's text, for rendering the issues.
        document: Box<Source>,
    },
}

impl ManifestError {
    /// Each problem rendered with its TOML line (without `error: `), or the
    /// one reason the file cannot be read.
    pub fn render(&self, style: Style) -> Vec<String> {
        match self {
            ManifestError::Read { .. } => vec![self.to_string()],
            ManifestError::Invalid { path, issues, document } => {
                issues.iter().map(|i| i.render(path, document, style)).collect()
            }
        }
    }
}

impl Manifest {
    /// Reads and validates the manifest at `path`.
    pub fn from_path(path: &Path) -> Result<Manifest, ManifestError> {
        let file = absolute(path);
        let text = fs::read_to_string(&file).map_err(|source| ManifestError::Read { path: file.clone(), source })?;
        Self::from_str(&text, &file)
    }

    /// Validates manifest `text` read from `file`.
    pub fn from_str(text: &str, file: &Path) -> Result<Manifest, ManifestError> {
        let file = absolute(file);
        Walker::walk(text, file.display().to_string(), "the manifest", |w, top| Some(read_manifest(w, top, &file)))
            .map_err(|(issues, document)| ManifestError::Invalid { path: file.clone(), issues, document })
    }
}

fn read_manifest(w: &mut Walker<'_>, top: Table<'_, '_>, file: &Path) -> Manifest {
    w.allow(
        top,
        &[
            "manifest_version",
            "platform",
            "bundle",
            "driver",
            "robot",
            "limits",
            "budgets",
            "state",
            "hand_shape",
            "property",
        ],
    );
    check_version(w, top);
    let platform = read_platform(w, top);
    let bundles = read_bundles(w, top);
    if top.table.get("bundle").is_none() {
        w.issue("bundle", top.span, "the manifest names no `[[bundle]]`");
    }
    let drivers = read_drivers(w, top);
    let robot = read_robot(w, top);
    let limits = read_limits(w, top);
    let budgets = read_budgets(w, top);
    let states = read_state_rules(w, top);
    let hand_shapes = read_hand_shapes(w, top);
    let properties = read_properties(w, top);
    check_rule_hand_shapes_are_configured(w, &states, &hand_shapes);

    let dir = file.parent().map(Path::to_path_buf).unwrap_or_default();
    Manifest {
        file: file.to_path_buf(),
        dir,
        platform: platform.name,
        description: platform.description,
        control_rate_hz: platform.control_rate_hz,
        default_timeout_s: platform.default_timeout_s,
        bundles,
        drivers,
        robot,
        limits,
        budgets,
        states,
        hand_shapes,
        properties,
        at: platform.at,
    }
}

/// `manifest_version` is given and is the one this runtime reads.
fn check_version(w: &mut Walker<'_>, top: Table<'_, '_>) {
    if let Some(v) = w.get(top, "manifest_version", true)
        && let Some(x) = w.number_value("manifest_version", v)
        && x != MANIFEST_VERSION as f64
    {
        w.issue(
            "manifest_version",
            &v.span(),
            format!("manifest_version {x} is not one this runtime reads (it reads {MANIFEST_VERSION})"),
        );
    }
}

/// `[platform]`, with its defaults where a value is missing or wrong.
struct Platform {
    name: String,
    description: String,
    control_rate_hz: f64,
    default_timeout_s: f64,
    at: Located,
}

fn read_platform(w: &mut Walker<'_>, top: Table<'_, '_>) -> Platform {
    let mut p = Platform {
        name: String::new(),
        description: String::new(),
        control_rate_hz: 1000.0,
        default_timeout_s: 30.0,
        at: Located::default(),
    };
    let Some(v) = w.get(top, "platform", true) else { return p };
    let Some(t) = w.table("platform", v) else { return p };
    p.at = w.locate("platform", &v.span());
    let span = v.span();
    let t = Table { table: t, path: "platform", span: &span };
    w.allow(t, &["name", "description", "control_rate_hz", "default_timeout_s"]);
    if let Some(v) = w.get(t, "name", true)
        && let Some(s) = w.string("platform.name", v)
    {
        if s.trim().is_empty() {
            w.issue("platform.name", &v.span(), "the platform needs a name");
        }
        p.name = s.to_owned();
    }
    if let Some(v) = w.get(t, "description", false)
        && let Some(s) = w.string("platform.description", v)
    {
        p.description = s.to_owned();
    }
    if let Some(x) = w.number_in(t, "control_rate_hz", false, 1.0, 100_000.0, "Hz") {
        p.control_rate_hz = x;
    }
    if let Some(x) = w.number_in(t, "default_timeout_s", false, 1e-3, 1e6, "s") {
        p.default_timeout_s = x;
    }
    p
}

/// `[[driver]]`: each with an id and, optionally, a backend.
fn read_drivers(w: &mut Walker<'_>, top: Table<'_, '_>) -> Vec<DriverEntry> {
    let mut drivers = Vec::new();
    for (path, table, span) in w.tables(top, "driver") {
        let t = Table { table, path: &path, span: &span };
        w.allow(t, &["id", "backend", "attributes"]);
        let id = w.get(t, "id", true).and_then(|v| w.string(&join(&path, "id"), v)).map(str::to_owned);
        let backend = match w.get(t, "backend", false) {
            Some(v) => w.string(&join(&path, "backend"), v).map(|b| Some(b.to_owned())),
            None => Some(None),
        };
        let (attributes, _) = w.attributes(t, "attributes");
        if let (Some(id), Some(backend)) = (id, backend) {
            drivers.push(DriverEntry { id, backend, attributes, at: w.locate(&path, &span) });
        }
    }
    drivers
}

/// `[robot]`: where the robot stands, rests and reaches.
fn read_robot(w: &mut Walker<'_>, top: Table<'_, '_>) -> Option<Robot> {
    let v = w.get(top, "robot", false)?;
    let table = w.table("robot", v)?;
    let span = v.span();
    let t = Table { table, path: "robot", span: &span };
    w.allow(t, &["base_position", "base_orientation", "home_joints", "reach_center", "reach_radius"]);
    let base_position = w.numbers::<3>(t, "base_position", true);
    let base_orientation = read_unit_base_orientation(w, t);
    let home_joints = w.get(t, "home_joints", true).and_then(|v| w.vector("robot.home_joints", v));
    let reach_center = w.numbers::<3>(t, "reach_center", true);
    let reach_radius = w.number_in(t, "reach_radius", true, 1e-3, 100.0, "m");
    Some(Robot {
        base_position: base_position?,
        base_orientation: base_orientation?,
        home_joints: home_joints?,
        reach_center: reach_center?,
        reach_radius: reach_radius?,
        at: w.locate("robot", &span),
    })
}

/// `robot.base_orientation`, a unit quaternion (default: the identity).
fn read_unit_base_orientation(w: &mut Walker<'_>, t: Table<'_, '_>) -> Option<[f64; 4]> {
    let Some(v) = t.table.get("base_orientation") else { return Some([0.0, 0.0, 0.0, 1.0]) };
    let q = w.numbers::<4>(t, "base_orientation", true)?;
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    if (n - 1.0).abs() > 1e-6 {
        w.issue(
            "robot.base_orientation",
            &v.span(),
            format!("a unit quaternion x y z w is needed; this one has length {n}"),
        );
        return None;
    }
    Some(q)
}

/// `[limits]`: the speed limits and a workspace box that is not empty.
fn read_limits(w: &mut Walker<'_>, top: Table<'_, '_>) -> Option<Limits> {
    let v = w.get(top, "limits", false)?;
    let table = w.table("limits", v)?;
    let span = v.span();
    let t = Table { table, path: "limits", span: &span };
    w.allow(t, &["max_linear_speed", "max_angular_speed", "workspace_min", "workspace_max"]);
    let lin = w.number_in(t, "max_linear_speed", true, 1e-6, 10.0, "m/s");
    let ang = w.number_in(t, "max_angular_speed", true, 1e-6, 50.0, "rad/s");
    let min = w.numbers::<3>(t, "workspace_min", true);
    let max = w.numbers::<3>(t, "workspace_max", true);
    if let (Some(lo), Some(hi)) = (min, max)
        && (0..3).any(|i| lo[i] >= hi[i])
    {
        let v = t.table.get("workspace_max").map_or(span.clone(), |v| v.span());
        w.issue("limits.workspace_max", &v, "every coordinate of workspace_max must exceed workspace_min's");
        return None;
    }
    Some(Limits {
        max_linear_speed: lin?,
        max_angular_speed: ang?,
        workspace_min: min?,
        workspace_max: max?,
        at: w.locate("limits", &span),
    })
}

/// `[budgets]`: each budget and deadline optional, each within its range.
fn read_budgets(w: &mut Walker<'_>, top: Table<'_, '_>) -> Option<Budgets> {
    let v = w.get(top, "budgets", false)?;
    let table = w.table("budgets", v)?;
    let span = v.span();
    let t = Table { table, path: "budgets", span: &span };
    w.allow(
        t,
        &[
            "controller_us",
            "condition_us",
            "driver_us",
            "controller_deadline_ms",
            "condition_deadline_ms",
            "driver_deadline_ms",
            "watchdog",
        ],
    );
    let get = |w: &mut Walker<'_>, key: &str, (lo, hi): (f64, f64), unit: &str| -> Result<Option<f64>, ()> {
        match t.table.get(key) {
            None => Ok(None),
            Some(_) => w.number_in(t, key, false, lo, hi, unit).map(Some).ok_or(()),
        }
    };
    let controller_us = get(w, "controller_us", BUDGET_RANGE_US, "µs");
    let condition_us = get(w, "condition_us", BUDGET_RANGE_US, "µs");
    let driver_us = get(w, "driver_us", BUDGET_RANGE_US, "µs");
    let controller_deadline_ms = get(w, "controller_deadline_ms", DEADLINE_RANGE_MS, "ms");
    let condition_deadline_ms = get(w, "condition_deadline_ms", DEADLINE_RANGE_MS, "ms");
    let driver_deadline_ms = get(w, "driver_deadline_ms", DEADLINE_RANGE_MS, "ms");
    let watchdog = match w.get(t, "watchdog", false) {
        None => Some(true),
        Some(v) => w.boolean("budgets.watchdog", v),
    };
    Some(Budgets {
        controller_us: controller_us.ok()?,
        condition_us: condition_us.ok()?,
        driver_us: driver_us.ok()?,
        controller_deadline_ms: controller_deadline_ms.ok()?,
        condition_deadline_ms: condition_deadline_ms.ok()?,
        driver_deadline_ms: driver_deadline_ms.ok()?,
        watchdog: watchdog?,
        at: w.locate("budgets", &span),
    })
}

/// `[[state]]`: the state mapping, one rule per pattern.
fn read_state_rules(w: &mut Walker<'_>, top: Table<'_, '_>) -> Vec<StateRule> {
    let mut states: Vec<StateRule> = Vec::new();
    for (path, table, span) in w.tables(top, "state") {
        let t = Table { table, path: &path, span: &span };
        let Some((rule, controllers_ok)) = read_state_rule(w, t) else { continue };
        if let Some(first) =
            states.iter().find(|r| r.ty == rule.ty && r.movement == rule.movement && r.hand_shape == rule.hand_shape)
        {
            let msg =
                format!("a second rule for {} (the first is at {}:{})", rule.pattern(), first.at.line, first.at.column);
            w.issue(&path, &span, msg);
            continue;
        }
        if controllers_ok {
            states.push(rule);
        }
    }
    states
}

/// One `[[state]]` rule, if its pattern is valid, and whether every one of
/// its controllers is.
fn read_state_rule(w: &mut Walker<'_>, t: Table<'_, '_>) -> Option<(StateRule, bool)> {
    w.allow(t, &["type", "movement", "hand_shape", "controller"]);
    let types: Vec<&str> = StateType::ALL.iter().map(|t| t.name()).collect();
    let ty = read_pattern(w, t, "type", &types);
    let movement = read_pattern(w, t, "movement", &["free", "guarded"]);
    let hand_shape = read_pattern(w, t, "hand_shape", &[]);
    let mut controllers = Vec::new();
    let mut ok = true;
    for (cpath, ctable, cspan) in w.tables(t, "controller") {
        let c = Table { table: ctable, path: &cpath, span: &cspan };
        match read_component(w, c, true) {
            Some(u) => controllers.push(u),
            None => ok = false,
        }
    }
    let (ty, movement, hand_shape) = (ty?, movement?, hand_shape?);
    let rule = StateRule {
        ty: ty.as_deref().and_then(StateType::from_name),
        movement: movement.as_deref().and_then(Movement::from_name),
        hand_shape,
        controllers,
        at: w.locate(t.path, t.span),
    };
    Some((rule, ok))
}

/// One part of a rule's pattern: `Some(None)` for `*` or a missing key,
/// `Some(Some(name))` for a name among `names` (any name if `names` is
/// empty), `None` for a wrong one. An end state type is refused: no rule
/// applies to it.
fn read_pattern(w: &mut Walker<'_>, t: Table<'_, '_>, key: &str, names: &[&str]) -> Option<Option<String>> {
    let Some(v) = t.table.get(key) else { return Some(None) };
    let p = join(t.path, key);
    let s = w.string(&p, v)?;
    if s == "*" {
        return Some(None);
    }
    if key == "type" && StateType::from_name(s).is_some_and(StateType::is_end) {
        let msg = format!(
            "an end state (`{s}`) runs no controllers, so no rule applies to it: remove this rule \
             (rules map move, transport, grasp and release states)"
        );
        w.issue(&p, &v.span(), msg);
        return None;
    }
    if !names.is_empty() && !names.contains(&s) {
        let hint = crate::suggest::did_you_mean(s, names)
            .map_or_else(|| format!(" (one of: {}, or *)", names.join(", ")), |h| format!(" ({h})"));
        w.issue(&p, &v.span(), format!("unknown {key} `{s}`{hint}"));
        return None;
    }
    Some(Some(s.to_owned()))
}

/// `[hand_shape.NAME]`: the attributes of each hand shape.
fn read_hand_shapes(w: &mut Walker<'_>, top: Table<'_, '_>) -> BTreeMap<String, HandShape> {
    let mut hand_shapes = BTreeMap::new();
    let Some(v) = w.get(top, "hand_shape", false) else { return hand_shapes };
    let Some(table) = w.table("hand_shape", v) else { return hand_shapes };
    for (k, v) in table.iter() {
        let name = key_str(k);
        let path = join("hand_shape", name);
        let Some(inner) = w.table(&path, v) else { continue };
        let (attributes, attribute_at) = w.attribute_table(&path, inner);
        hand_shapes.insert(name.to_owned(), HandShape { attributes, attribute_at, at: w.locate(&path, &k.span()) });
    }
    hand_shapes
}

/// `[property.NAME]`: the conditions of each known property.
fn read_properties(w: &mut Walker<'_>, top: Table<'_, '_>) -> BTreeMap<Property, PropertyRule> {
    let mut properties = BTreeMap::new();
    let Some(v) = w.get(top, "property", false) else { return properties };
    let Some(table) = w.table("property", v) else { return properties };
    let span = v.span();
    let names: Vec<&str> = Property::ALL.iter().map(|p| p.name()).collect();
    w.allow(Table { table, path: "property", span: &span }, &names);
    for (k, v) in table.iter() {
        let name = key_str(k);
        let Some(property) = Property::from_name(name) else { continue };
        let path = join("property", name);
        let Some(inner) = w.table(&path, v) else { continue };
        let pspan = v.span();
        let t = Table { table: inner, path: &path, span: &pspan };
        let conditions = read_property_conditions(w, t, name, &k.span());
        properties.insert(property, PropertyRule { conditions, at: w.locate(&path, &k.span()) });
    }
    properties
}

/// The `[[property.NAME.condition]]`s of one property: at least one.
fn read_property_conditions(
    w: &mut Walker<'_>,
    t: Table<'_, '_>,
    name: &str,
    key_span: &std::ops::Range<usize>,
) -> Vec<ComponentUse> {
    w.allow(t, &["condition"]);
    let mut conditions = Vec::new();
    let (issues_before, mut listed) = (w.issues.len(), 0);
    for (cpath, ctable, cspan) in w.tables(t, "condition") {
        listed += 1;
        let c = Table { table: ctable, path: &cpath, span: &cspan };
        if let Some(u) = read_component(w, c, false) {
            conditions.push(u);
        }
    }
    // No condition at all (the key missing, or `condition = []`) would make
    // the property hold at once: a transition on it would fire on its
    // state's first tick.
    if listed == 0 && w.issues.len() == issues_before {
        w.issue(
            t.path,
            key_span,
            format!(
                "property `{name}` maps to no condition (a transition on it would fire at once): add [[property.{name}.condition]]"
            ),
        );
    }
    conditions
}

/// A rule for a hand shape the platform does not configure could never run;
/// most likely a typo, which would let a less specific rule take over.
fn check_rule_hand_shapes_are_configured(
    w: &mut Walker<'_>,
    states: &[StateRule],
    hand_shapes: &BTreeMap<String, HandShape>,
) {
    for rule in states {
        if let Some(h) = &rule.hand_shape
            && !hand_shapes.contains_key(h)
        {
            let known: Vec<&str> = hand_shapes.keys().map(String::as_str).collect();
            let hint = crate::suggest::did_you_mean(h, &known)
                .map_or_else(|| format!(" (configured: {})", known.join(", ")), |h| format!(" ({h})"));
            let message = format!("hand shape `{h}` has no [hand_shape.{h}] table{hint}");
            w.issues.push(rule.at.issue(format!("{}.hand_shape", rule.at.toml_path), message));
        }
    }
}

fn read_component(w: &mut Walker<'_>, t: Table<'_, '_>, controller: bool) -> Option<ComponentUse> {
    let allowed: &[&str] = if controller { &["id", "priority", "attributes"] } else { &["id", "attributes"] };
    w.allow(t, allowed);
    let id = w.get(t, "id", true).and_then(|v| w.string(&join(t.path, "id"), v)).map(str::to_owned);
    let priority = if controller {
        match t.table.get("priority") {
            None => Some(0),
            Some(v) => w.number_value(&join(t.path, "priority"), v).and_then(|p| {
                if p.fract() != 0.0 || !(0.0..=1000.0).contains(&p) {
                    w.issue(
                        &join(t.path, "priority"),
                        &v.span(),
                        format!("a priority is a whole number from 0 to 1000, not {p}"),
                    );
                    None
                } else {
                    Some(p as i64)
                }
            }),
        }
    } else {
        Some(0)
    };
    // A bad value is said with the component it is for, as the schema's
    // range errors at translation are.
    let before = w.issue_count();
    let (attributes, attribute_at) = w.attributes(t, "attributes");
    if let Some(id) = &id {
        w.prefix_issues_since(before, &format!("`{id}`: "));
    }
    Some(ComponentUse { id: id?, priority: priority?, attributes, attribute_at, at: w.locate(t.path, t.span) })
}

fn read_bundles(w: &mut Walker<'_>, top: Table<'_, '_>) -> Vec<BundleRequest> {
    let mut bundles = Vec::new();
    for (here, table, span) in w.tables(top, "bundle") {
        let t = Table { table, path: &here, span: &span };
        w.allow(t, &["name", "path", "sha256"]);
        let name = t.table.get("name");
        let path = t.table.get("path");
        let source = match (name, path) {
            (Some(v), None) => {
                let Some(n) = w.string(&join(&here, "name"), v) else { continue };
                if n.is_empty() || n.contains(['/', '\\']) {
                    w.issue(
                        &join(&here, "name"),
                        &v.span(),
                        format!("`{n}` is not a bundle name (a library name such as `eima_common`); use `path = …` for a file"),
                    );
                    continue;
                }
                BundleSource::Name(n.to_owned())
            }
            (None, Some(v)) => {
                let Some(p) = w.string(&join(&here, "path"), v) else { continue };
                BundleSource::Path(PathBuf::from(p))
            }
            (Some(_), Some(v)) => {
                w.issue(&join(&here, "path"), &v.span(), "give either `name` or `path`, not both");
                continue;
            }
            (None, None) => {
                w.issue(
                    &here,
                    &span,
                    "a bundle needs `name = \"…\"` (searched for) or `path = \"…\"` (relative to this manifest)",
                );
                continue;
            }
        };
        let sha256 = match t.table.get("sha256") {
            None => None,
            Some(v) => {
                let Some(p) = w.string(&join(&here, "sha256"), v) else { continue };
                if p.len() != 64 || !p.chars().all(|c| c.is_ascii_hexdigit()) {
                    w.issue(
                        &join(&here, "sha256"),
                        &v.span(),
                        "a sha256 pin is 64 hexadecimal digits (as `sha256sum` prints them)",
                    );
                    continue;
                }
                Some(p.to_ascii_lowercase())
            }
        };
        bundles.push(BundleRequest { source, sha256 });
    }
    bundles
}

/// The seed hand shapes a manifest does not map (for coverage checks).
pub fn unmapped_seed_hand_shapes(m: &Manifest) -> Vec<&'static str> {
    SEED_HAND_SHAPES.iter().copied().filter(|h| !m.hand_shapes.contains_key(*h)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Manifest, Vec<Issue>> {
        Manifest::from_str(text, Path::new("/m/p.toml")).map_err(|e| match e {
            ManifestError::Invalid { issues, .. } => issues,
            ManifestError::Read { .. } => unreachable!(),
        })
    }

    #[test]
    fn a_good_manifest_parses() {
        let m = parse(
            "manifest_version = 1\n[platform]\nname = \"x\"\n[[bundle]]\nname = \"eima_common\"\n[[bundle]]\npath = \"../lib/y.so\"\n",
        )
        .unwrap();
        assert_eq!(m.platform, "x");
        assert_eq!(m.bundles.len(), 2);
        assert_eq!(m.dir, PathBuf::from("/m"));
    }

    #[test]
    fn an_unknown_key_names_its_path_and_line() {
        let issues = parse(
            "manifest_version = 1\n[platform]\nname = \"x\"\n[[bundle]]\nname = \"a\"\n[[bundle]]\nname = \"b\"\nsha = \"00\"\n",
        )
        .unwrap_err();
        assert_eq!(issues.len(), 1);
        assert_eq!(issues[0].line, 8, "{issues:?}");
        assert!(issues[0].toml_path.starts_with("bundle[1]"), "{issues:?}");
        assert!(issues[0].message.contains("unknown key `sha`"), "{issues:?}");
    }

    #[test]
    fn every_bundle_problem_is_reported() {
        let issues = parse(
            "manifest_version = 2\n[platform]\nname = \"x\"\n[[bundle]]\nname = \"a\"\npath = \"b\"\n[[bundle]]\nsha256 = \"zz\"\n[[bundle]]\nname = \"c\"\nsha256 = \"abc\"\n",
        )
        .unwrap_err();
        let paths: Vec<_> = issues.iter().map(|i| (i.toml_path.as_str(), i.line)).collect();
        assert_eq!(
            paths,
            vec![("manifest_version", 1), ("bundle[0].path", 6), ("bundle[1]", 7), ("bundle[2].sha256", 11)]
        );
    }

    #[test]
    fn every_kind_of_problem_is_reported_at_once() {
        let issues = parse(
            "manifest_version = 1\n[platform]\nname = \"x\"\ncontrol_rate_hz = -5\n[[bundle]]\nname = \"a\"\n[limits]\nmax_linear_speed = nan\nmax_angular_speed = 1.0\nworkspace_min = [0, 0, 0]\nworkspace_max = [1, 1, 1]\nmax_lineer_speed = 2\n[[state]]\ntype = \"trasport\"\n[[state.controller]]\nid = \"c\"\npriority = 1.5\n",
        )
        .unwrap_err();
        let got: Vec<(&str, usize)> = issues.iter().map(|i| (i.toml_path.as_str(), i.line)).collect();
        assert_eq!(
            got,
            vec![
                ("platform.control_rate_hz", 4),
                ("limits.max_linear_speed", 8),
                ("limits.max_lineer_speed", 12),
                ("state[0].type", 14),
                ("state[0].controller[0].priority", 17),
            ],
            "{issues:#?}"
        );
        assert!(issues[1].message.contains("not a finite number"), "{:?}", issues[1]);
        assert!(issues[2].message.contains("did you mean `max_linear_speed`?"), "{:?}", issues[2]);
        assert!(issues[3].message.contains("did you mean `transport`?"), "{:?}", issues[3]);
    }

    #[test]
    fn a_rule_for_an_unconfigured_hand_shape_is_refused() {
        let issues = parse(
            "manifest_version = 1\n[platform]\nname = \"x\"\n[[bundle]]\nname = \"a\"\n[[state]]\nhand_shape = \"pinch_grsap\"\n[hand_shape.pinch_grasp]\nopening = 0.0\n",
        )
        .unwrap_err();
        assert_eq!(issues.len(), 1, "{issues:?}");
        assert_eq!(issues[0].toml_path, "state[0].hand_shape");
        assert!(issues[0].message.contains("did you mean `pinch_grasp`?"), "{issues:?}");
    }

    /// Regression (stop 12's review): a `[[state]]` rule for an end state was
    /// accepted, though end states run no controllers and it never applied.
    #[test]
    fn a_state_rule_for_an_end_state_is_refused() {
        let base = "manifest_version = 1\n[platform]\nname = \"x\"\n[[bundle]]\nname = \"a\"\n";
        for end in ["success", "failure"] {
            let rule = format!("[[state]]\ntype = \"{end}\"\n[[state.controller]]\nid = \"a.b\"\nactuator = \"arm\"\n");
            let issues = parse(&format!("{base}{rule}")).unwrap_err();
            let found = issues.iter().find(|i| i.toml_path == "state[0].type").unwrap_or_else(|| panic!("{issues:#?}"));
            assert_eq!(found.line, 7, "{issues:#?}");
            assert!(found.message.contains("end state") && found.message.contains("remove this rule"), "{found:?}");
        }
        let fine = "[[state]]\ntype = \"grasp\"\n[[state.controller]]\nid = \"a.b\"\nactuator = \"arm\"\n";
        let issues = parse(&format!("{base}{fine}")).err().unwrap_or_default();
        assert!(!issues.iter().any(|i| i.toml_path.starts_with("state[0].type")), "{issues:#?}");
    }

    /// Regression: `condition = []` passed, and a transition on the property
    /// fired on its state's first tick.
    #[test]
    fn a_property_mapped_to_an_empty_condition_list_is_refused() {
        let base = "manifest_version = 1\n[platform]\nname = \"x\"\n[[bundle]]\nname = \"a\"\n";
        for property in ["[property.success]\ncondition = []\n", "[property.success]\n"] {
            let issues = parse(&format!("{base}{property}")).unwrap_err();
            let got: Vec<(&str, usize)> = issues.iter().map(|i| (i.toml_path.as_str(), i.line)).collect();
            assert_eq!(got, vec![("property.success", 6)], "{property}: {issues:#?}");
            assert!(issues[0].message.contains("maps to no condition"), "{issues:?}");
        }
    }

    #[test]
    fn budgets_are_optional_and_each_key_too() {
        let base = "manifest_version = 1\n[platform]\nname = \"x\"\n[[bundle]]\nname = \"a\"\n";
        assert_eq!(parse(base).unwrap().budgets, None);
        let m = parse(&format!("{base}[budgets]\ncontroller_us = 200\ndriver_us = 12.5\n")).unwrap();
        let b = m.budgets.unwrap();
        assert_eq!((b.controller_us, b.condition_us, b.driver_us), (Some(200.0), None, Some(12.5)));
        assert_eq!((b.at.toml_path.as_str(), b.at.line), ("budgets", 6));
    }

    #[test]
    fn every_budget_problem_is_reported_at_once() {
        let issues = parse(
            "manifest_version = 1\n[platform]\nname = \"x\"\n[[bundle]]\nname = \"a\"\n[budgets]\ncontroller_us = nan\ncondition_us = 0\ndriver_us = 100001\ncontroler_us = 5\n",
        )
        .unwrap_err();
        let got: Vec<(&str, usize)> = issues.iter().map(|i| (i.toml_path.as_str(), i.line)).collect();
        assert_eq!(
            got,
            vec![
                ("budgets.controller_us", 7),
                ("budgets.condition_us", 8),
                ("budgets.driver_us", 9),
                ("budgets.controler_us", 10),
            ],
            "{issues:#?}"
        );
        assert!(issues[0].message.contains("not a finite number"), "{:?}", issues[0]);
        assert!(issues[1].message.contains("outside [1, 100000] µs"), "{:?}", issues[1]);
        assert!(issues[3].message.contains("did you mean `controller_us`?"), "{:?}", issues[3]);
        let issues = parse(
            "manifest_version = 1\n[platform]\nname = \"x\"\n[[bundle]]\nname = \"a\"\n[budgets]\ndriver_us = \"5\"\n",
        )
        .unwrap_err();
        assert_eq!(issues.len(), 1, "{issues:?}");
        assert!(issues[0].message.contains("expected a number, found a string"), "{issues:?}");
    }
}
