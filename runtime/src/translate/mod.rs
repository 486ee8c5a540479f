//! Translation (paper §III-C): an [`AbstractMachine`], a platform
//! [`Manifest`] and the loaded bundles make an [`EmbodiedMachine`].
//!
//! For each working state the most specific `[[state]]` rule of the mapping
//! gives the primitive controllers; each controller receives, for every
//! attribute of its schema, the first value found in: the rule's own
//! attributes; for hand controllers, the platform's configuration of the
//! state's hand shape; the state's own properties (`positions` and
//! `orientations` of its trajectory, resolved to world coordinates;
//! `guarded`); and the action's beliefs about the object (`object_mass`,
//! `object_size`, which conditions get too); else the schema's default.
//! This is how one abstract action adapts each platform's primitives. Each
//! transition becomes the conjunction of the conditions its properties map
//! to, in document order
//! (`timeout` conditions receive the action's seconds, or the manifest's
//! default). Every working state without its own transition on
//! `hardware_failure` alone, or on `timeout` alone, gets one, marked
//! implicit: `hardware_failure` checked first, `timeout` last.
//!
//! Every failure is reported at once, before any run, pointing at the
//! action's element and the manifest entry involved.

mod check;
mod embodied;

use std::{fmt, path::Path};

use eima_plugin_api::{AttrSpec, AttrValue, AttributeSet, ComponentDescriptor, ComponentKind, HAND};
use serde::Deserialize;
use serde_json::Value;

pub use check::{EmbodiedIssue, check_embodied};
pub use embodied::{
    ConditionInstance, ControllerInstance, EMBODIED_FORMAT, EMBODIED_FORMAT_VERSION, EmbodiedMachine, EmbodiedState,
    EmbodiedTransition, World, WorldObject, WorldObstacle,
};

use crate::{
    action::{AbstractMachine, Frame, Property, Source, Span, State, StateType, Transition, Waypoint},
    manifest::{ComponentUse, HandShape, Located, Manifest, StateRule},
    plugin::Registry,
};

/// Whose problem a translation error is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Blame {
    /// The action cannot be translated by this mapping (exit 65).
    Action,
    /// The manifest or its bundles are wrong whatever the action (exit 78).
    Configuration,
}

/// One translation failure, located in the action and in the manifest.
#[derive(Debug, Clone, PartialEq)]
pub struct TranslateError {
    /// Whose problem it is.
    pub blame: Blame,
    /// What is wrong.
    pub message: String,
    /// Where in the action (`file:line:col`), if anywhere.
    pub action_at: Option<String>,
    /// Where in the manifest (`file:line:col` and TOML path), if anywhere.
    pub manifest_at: Option<String>,
    /// What to do.
    pub help: Option<String>,
}

impl fmt::Display for TranslateError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.message)?;
        if let Some(a) = &self.action_at {
            write!(f, "\n  --> {a}")?;
        }
        if let Some(m) = &self.manifest_at {
            write!(f, "\n  --> {m}")?;
        }
        if let Some(h) = &self.help {
            write!(f, "\n  = help: {h}")?;
        }
        Ok(())
    }
}

/// The name of the failure end state translation adds when the action has none.
pub use crate::action::IMPLICIT_FAILURE;

/// The properties of the implicit transitions every working state gets: a
/// manifest must map both.
const IMPLICIT_PROPERTIES: [Property; 2] = [Property::HardwareFailure, Property::Timeout];

/// A state's trajectory in world coordinates, as the arm controller's attributes.
struct WorldTrajectory {
    positions: Vec<f64>,
    orientations: Vec<f64>,
    any_orientation: bool,
}

struct Ctx<'a> {
    machine: &'a AbstractMachine,
    source: &'a Source,
    manifest: &'a Manifest,
    registry: &'a Registry,
    errors: Vec<TranslateError>,
}

/// An attribute value from JSON (a number, a boolean, a string or an array
/// of numbers); the error says what kind of value is expected.
pub fn attr_from_json(v: &Value) -> Result<AttrValue, String> {
    AttrValue::deserialize(v).map_err(|e| e.to_string())
}

/// Gives `d`'s attribute `name` the action's `value`, unless `d` has no such
/// attribute or the manifest already gave one; notes that the action gave it.
fn offer(
    d: &ComponentDescriptor,
    given: &mut AttributeSet,
    from_action: &mut Vec<&'static str>,
    name: &'static str,
    value: AttrValue,
) {
    if d.attribute_index(name).is_some() && given.get(name).is_none() {
        given.set(name, value);
        from_action.push(name);
    }
}

/// Resolves every relative path that a file attribute (`AttrSpec::file`) of
/// `schema` holds against `dir` (the manifest's folder), so a component gets
/// a path it can open wherever eima runs from. An empty value stays empty.
pub(crate) fn resolve_files(schema: &[AttrSpec], attributes: &mut AttributeSet, dir: &Path) {
    for a in attributes.entries.iter_mut() {
        let is_file = schema.iter().any(|s| s.file && s.name == a.name);
        if let (true, AttrValue::Text(t)) = (is_file, &mut a.value)
            && !t.is_empty()
            && Path::new(t.as_str()).is_relative()
        {
            *t = dir.join(t.as_str()).display().to_string().into();
        }
    }
}

/// Rotates `v` by the unit quaternion `q = [x, y, z, w]`.
fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let [x, y, z, w] = q;
    // t = 2 q_vec × v; v' = v + w t + q_vec × t
    let t = [2.0 * (y * v[2] - z * v[1]), 2.0 * (z * v[0] - x * v[2]), 2.0 * (x * v[1] - y * v[0])];
    [
        v[0] + w * t[0] + (y * t[2] - z * t[1]),
        v[1] + w * t[1] + (z * t[0] - x * t[2]),
        v[2] + w * t[2] + (x * t[1] - y * t[0]),
    ]
}

/// The quaternion product `a ⊗ b`.
fn compose(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let [ax, ay, az, aw] = a;
    let [bx, by, bz, bw] = b;
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

fn conjugate(q: [f64; 4]) -> [f64; 4] {
    [-q[0], -q[1], -q[2], q[3]]
}

/// An obstacle box a waypoint is checked against.
pub(crate) struct ObstacleBox {
    pub name: String,
    pub position: [f64; 3],
    pub orientation: [f64; 4],
    pub size: [f64; 3],
}

/// What is wrong with a waypoint.
pub(crate) struct WaypointProblem {
    pub message: String,
    pub help: Option<String>,
    /// The manifest entry it goes against (`[limits]`, `[robot]`).
    pub manifest_at: Option<Located>,
    /// The obstacle it lies inside, by index.
    pub obstacle: Option<usize>,
}

/// Every problem of the world-frame waypoint `p` of state `state`: outside
/// the manifest's workspace box, beyond the arm's reach, inside an obstacle.
/// Translation and the embodied-machine check share it.
pub(crate) fn waypoint_problems(
    manifest: &Manifest,
    obstacles: &[ObstacleBox],
    state: &str,
    p: [f64; 3],
) -> Vec<WaypointProblem> {
    let fmt = |p: [f64; 3]| format!("({:.3}, {:.3}, {:.3})", p[0], p[1], p[2]);
    let mut out = Vec::new();
    if let Some(l) = &manifest.limits
        && (0..3).any(|i| p[i] < l.workspace_min[i] || p[i] > l.workspace_max[i])
    {
        out.push(WaypointProblem {
            message: format!(
                "state `{state}`: waypoint {} m lies outside the workspace box {}–{} m",
                fmt(p),
                fmt(l.workspace_min),
                fmt(l.workspace_max)
            ),
            help: Some(
                "move the waypoint, or widen the platform's workspace if the robot really reaches there".to_owned(),
            ),
            manifest_at: Some(l.at.clone()),
            obstacle: None,
        });
    }
    if let Some(r) = &manifest.robot {
        let c = rotate(r.base_orientation, r.reach_center);
        let c = [c[0] + r.base_position[0], c[1] + r.base_position[1], c[2] + r.base_position[2]];
        let d = ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2)).sqrt();
        if d > r.reach_radius {
            out.push(WaypointProblem {
                message: format!(
                    "state `{state}`: waypoint {} m is {d:.3} m from the arm's shoulder at {} m, beyond its reach of {} m",
                    fmt(p),
                    fmt(c),
                    r.reach_radius
                ),
                help: None,
                manifest_at: Some(r.at.clone()),
                obstacle: None,
            });
        }
    }
    for (i, o) in obstacles.iter().enumerate() {
        let rel = [p[0] - o.position[0], p[1] - o.position[1], p[2] - o.position[2]];
        let local = rotate(conjugate(o.orientation), rel);
        if (0..3).all(|k| local[k].abs() < o.size[k] / 2.0) {
            out.push(WaypointProblem {
                message: format!("state `{state}`: waypoint {} m lies inside the obstacle `{}`", fmt(p), o.name),
                help: None,
                manifest_at: None,
                obstacle: Some(i),
            });
        }
    }
    out
}

impl<'a> Ctx<'a> {
    fn at_action(&self, span: Span) -> String {
        let (l, c) = self.source.line_col(span.start);
        format!("{}:{l}:{c}", self.source.name())
    }

    fn at_manifest(&self, at: &Located) -> String {
        format!("{}:{}:{} (`{}`)", self.manifest.file.display(), at.line, at.column, at.toml_path)
    }

    fn error(
        &mut self,
        blame: Blame,
        message: String,
        action: Option<Span>,
        manifest: Option<&Located>,
        help: Option<String>,
    ) {
        let action_at = action.map(|s| self.at_action(s));
        let manifest_at = manifest.map(|m| self.at_manifest(m));
        let error = TranslateError { blame, message, action_at, manifest_at, help };
        // One manifest entry used by many states would otherwise say the same
        // thing once per use.
        if !self.errors.contains(&error) {
            self.errors.push(error);
        }
    }

    /// A waypoint in world coordinates.
    fn world_waypoint(&self, frame: Frame, w: &Waypoint) -> ([f64; 3], Option<[f64; 4]>) {
        match (frame, &self.machine.object) {
            (Frame::Object, Some(o)) => {
                let r = rotate(o.pose.orientation, w.position);
                let p = [o.pose.position[0] + r[0], o.pose.position[1] + r[1], o.pose.position[2] + r[2]];
                (p, w.orientation.map(|q| compose(o.pose.orientation, q)))
            }
            _ => (w.position, w.orientation),
        }
    }

    /// Checks a world-frame waypoint against the workspace, the reach and the obstacles.
    fn check_waypoint(&mut self, state: &State, w: &Waypoint, p: [f64; 3]) {
        let obstacles: Vec<ObstacleBox> = self
            .machine
            .obstacles
            .iter()
            .map(|o| ObstacleBox {
                name: o.name.clone(),
                position: o.pose.position,
                orientation: o.pose.orientation,
                size: o.size,
            })
            .collect();
        for problem in waypoint_problems(self.manifest, &obstacles, &state.name, p) {
            let help = match problem.obstacle {
                Some(i) => {
                    Some(format!("the obstacle is declared at {}", self.at_action(self.machine.obstacles[i].span)))
                }
                None => problem.help,
            };
            self.error(Blame::Action, problem.message, Some(w.span), problem.manifest_at.as_ref(), help);
        }
    }

    /// Looks a component up, checking its kind; reports a configuration error if absent.
    fn component(&mut self, u: &ComponentUse, kind: ComponentKind) -> Option<eima_plugin_api::ComponentDescriptor> {
        match self.registry.component(&u.id) {
            Some((_, d)) if d.kind == kind => Some(d.clone()),
            Some((_, d)) => {
                let msg = format!("`{}` is a {}, not a {}", u.id, d.kind, kind);
                self.error(Blame::Configuration, msg, None, Some(&u.at), None);
                None
            }
            None => {
                let ids: Vec<&str> =
                    self.registry.bundles().iter().flat_map(|b| b.components.iter().map(|c| c.id.as_str())).collect();
                let help = crate::suggest::did_you_mean(&u.id, &ids)
                    .or_else(|| Some("add the bundle that provides it to the manifest's [[bundle]]s (`eima plugins` lists what is loaded)".to_owned()));
                self.error(
                    Blame::Configuration,
                    format!("no loaded bundle provides a {kind} `{}`", u.id),
                    None,
                    Some(&u.at),
                    help,
                );
                None
            }
        }
    }

    /// Resolves attributes against a schema, reporting each problem at the
    /// manifest entry (and the action element, when the action supplied the value);
    /// a relative path in a file attribute is first made the manifest folder's.
    fn resolve(
        &mut self,
        u: &ComponentUse,
        d: &eima_plugin_api::ComponentDescriptor,
        mut given: AttributeSet,
        from_action: &[&str],
        from_hand_shape: &[(String, Located)],
        action_span: Span,
    ) -> Option<AttributeSet> {
        resolve_files(&d.attributes, &mut given, &self.manifest.dir);
        match AttributeSet::resolve(&d.attributes, &given) {
            Ok(set) => Some(set),
            Err(problems) => {
                for p in problems {
                    // Where the value was written: the rule, or the hand shape's table.
                    let attr_at = u
                        .attribute_at
                        .iter()
                        .chain(from_hand_shape)
                        .find(|(n, _)| p.contains(&format!("`{n}`")))
                        .map(|(_, at)| at.clone());
                    let action_supplied = from_action.iter().any(|n| p.contains(&format!("`{n}`")));
                    let blame = if action_supplied { Blame::Action } else { Blame::Configuration };
                    let at = attr_at.unwrap_or_else(|| u.at.clone());
                    self.error(blame, format!("`{}`: {p}", u.id), Some(action_span), Some(&at), None);
                }
                None
            }
        }
    }

    /// The most specific `[[state]]` rule of the mapping that matches `state`.
    fn mapping_rule(&mut self, state: &State) -> Option<&'a StateRule> {
        let manifest = self.manifest;
        let matching =
            manifest.states.iter().filter(|r| r.matches(state.ty, state.movement, state.hand_shape.as_deref()));
        let rule = matching.max_by_key(|r| r.specificity());
        if rule.is_none() {
            let pattern = format!(
                "type = \"{}\", movement = \"{}\", hand_shape = \"{}\"",
                state.ty.name(),
                state.movement.map_or("*", |m| m.name()),
                state.hand_shape.as_deref().unwrap_or("*")
            );
            self.error(
                Blame::Action,
                format!("platform `{}` has no mapping for state `{}` ({pattern})", manifest.platform, state.name),
                Some(state.span),
                None,
                Some(format!("add a [[state]] rule matching it to {}", manifest.file.display())),
            );
        }
        rule
    }

    /// The platform's configuration of the state's hand shape. `Err` when
    /// the state names a hand shape the platform does not map (reported).
    fn hand_shape(&mut self, state: &State, rule: &StateRule) -> Result<Option<&'a HandShape>, ()> {
        let Some(h) = &state.hand_shape else { return Ok(None) };
        if let Some(config) = self.manifest.hand_shapes.get(h) {
            return Ok(Some(config));
        }
        let known: Vec<&str> = self.manifest.hand_shapes.keys().map(String::as_str).collect();
        let help = crate::suggest::did_you_mean(h, &known)
            .unwrap_or_else(|| format!("the platform maps: {}", known.join(", ")));
        self.error(
            Blame::Action,
            format!("hand shape `{h}` of state `{}` is unknown to platform `{}`", state.name, self.manifest.platform),
            Some(state.span),
            Some(&rule.at),
            Some(help),
        );
        Err(())
    }

    /// The state's trajectory in world coordinates, each waypoint checked.
    /// A waypoint without orientation among some with one is `[0, 0, 0, 0]`:
    /// the arm controller keeps the orientation the tool has when it starts
    /// towards that waypoint (actions/README.md).
    fn trajectory(&mut self, state: &State) -> Option<WorldTrajectory> {
        let t = state.trajectory.as_ref()?;
        let mut out = WorldTrajectory { positions: Vec::new(), orientations: Vec::new(), any_orientation: false };
        for w in &t.waypoints {
            let (p, q) = self.world_waypoint(t.frame, w);
            self.check_waypoint(state, w, p);
            out.positions.extend(p);
            out.any_orientation |= q.is_some();
            out.orientations.extend(q.unwrap_or([0.0; 4]));
        }
        Some(out)
    }

    fn state_controllers(&mut self, state: &State) -> Vec<ControllerInstance> {
        let Some(rule) = self.mapping_rule(state) else { return Vec::new() };
        // An unknown hand shape is reported once, not again as each hand
        // controller's missing attributes.
        let hand = self.hand_shape(state, rule);
        let trajectory = self.trajectory(state);
        let mut out: Vec<ControllerInstance> = Vec::new();
        for u in &rule.controllers {
            let Some(d) = self.component(u, ComponentKind::Controller) else { continue };
            let actuator = d.actuators.first().map(|a| a.to_string()).unwrap_or_default();
            let hand = match hand {
                Err(()) if actuator == HAND => continue,
                Ok(Some(config)) if actuator == HAND => Some(config),
                _ => None,
            };
            let Some(attributes) = self.controller_attributes(state, u, &d, hand, trajectory.as_ref()) else {
                continue;
            };
            if let Some(other) = out.iter().find(|c| c.actuator == actuator && c.priority == u.priority) {
                let msg = format!(
                    "state `{}`: `{}` and `{}` both claim the {actuator} at priority {}",
                    state.name, other.id, u.id, u.priority
                );
                let help = "give them different priorities: the arbitrator picks one command per actuator by priority";
                self.error(Blame::Configuration, msg, Some(state.span), Some(&u.at), Some(help.to_owned()));
                continue;
            }
            out.push(ControllerInstance { id: u.id.clone(), actuator, priority: u.priority, attributes });
        }
        if out.len() == rule.controllers.len() {
            self.check_trajectory_followed(state, rule, &out);
        }
        out
    }

    /// A controller's attributes: the rule's, then the hand shape's, then
    /// the state's and the object's, then the schema's defaults.
    fn controller_attributes(
        &mut self,
        state: &State,
        u: &ComponentUse,
        d: &ComponentDescriptor,
        hand: Option<&HandShape>,
        trajectory: Option<&WorldTrajectory>,
    ) -> Option<AttributeSet> {
        let mut given = u.attributes.clone();
        let mut from_hand_shape = Vec::new();
        for a in hand.iter().flat_map(|config| config.attributes.entries.iter()) {
            if d.attribute_index(&a.name).is_some() && given.get(&a.name).is_none() {
                given.set(&a.name, a.value.clone());
                let at = hand.iter().flat_map(|config| &config.attribute_at);
                from_hand_shape.extend(at.filter(|(n, _)| *n == a.name.as_str()).cloned());
            }
        }
        let mut from_action = Vec::new();
        let mut offer = |name, value| offer(d, &mut given, &mut from_action, name, value);
        if let Some(t) = trajectory {
            offer("positions", AttrValue::Vector(t.positions.clone().into()));
            if t.any_orientation {
                offer("orientations", AttrValue::Vector(t.orientations.clone().into()));
            }
        }
        if let Some(m) = state.movement {
            offer("guarded", AttrValue::Bool(m == crate::action::Movement::Guarded));
        }
        self.offer_beliefs(d, &mut given, &mut from_action);
        self.resolve(u, d, given, &from_action, &from_hand_shape, state.span)
    }

    /// The action's beliefs about the object (`object_mass`, `object_size`),
    /// offered to a controller or condition that has them.
    fn offer_beliefs(&self, d: &ComponentDescriptor, given: &mut AttributeSet, from_action: &mut Vec<&'static str>) {
        if let Some(o) = &self.machine.object {
            offer(d, given, from_action, "object_mass", AttrValue::Number(o.mass));
            offer(d, given, from_action, "object_size", AttrValue::Vector(o.size.to_vec().into()));
        }
    }

    /// A trajectory that no controller of the rule follows would be dropped in silence.
    fn check_trajectory_followed(&mut self, state: &State, rule: &StateRule, controllers: &[ControllerInstance]) {
        let Some(t) = &state.trajectory else { return };
        if rule.controllers.is_empty() || controllers.iter().any(|c| c.attributes.get("positions").is_some()) {
            return;
        }
        let ids: Vec<&str> = controllers.iter().map(|c| c.id.as_str()).collect();
        self.error(
            Blame::Action,
            format!(
                "state `{}` has a trajectory, but none of the controllers its mapping runs ({}) follows one",
                state.name,
                ids.join(", ")
            ),
            Some(t.span),
            Some(&rule.at),
            Some(
                "map this kind of state to an arm controller that takes `positions`, or drop the trajectory".to_owned(),
            ),
        );
    }

    /// The conditions of one abstract property.
    fn conditions(&mut self, property: Property, seconds: Option<f64>, span: Span) -> Option<Vec<ConditionInstance>> {
        let manifest = self.manifest;
        let Some(rule) = manifest.properties.get(&property) else {
            if IMPLICIT_PROPERTIES.contains(&property) {
                return None; // said once, for the whole manifest, by `translate`
            }
            self.error(
                Blame::Action,
                format!("platform `{}` maps no condition to the property `{}`", manifest.platform, property.name()),
                Some(span),
                None,
                Some(format!("add [[property.{}.condition]] to {}", property.name(), manifest.file.display())),
            );
            return None;
        };
        let mut out = Vec::new();
        let mut ok = true;
        for u in &rule.conditions {
            let Some(d) = self.component(u, ComponentKind::Condition) else {
                ok = false;
                continue;
            };
            let mut given = u.attributes.clone();
            let mut from_action = Vec::new();
            if property == Property::Timeout && d.attribute_index("seconds").is_some() && given.get("seconds").is_none()
            {
                given.set("seconds", AttrValue::Number(seconds.unwrap_or(manifest.default_timeout_s)));
                if seconds.is_some() {
                    from_action.push("seconds");
                }
            }
            self.offer_beliefs(&d, &mut given, &mut from_action);
            match self.resolve(u, &d, given, &from_action, &[], span) {
                Some(attributes) => out.push(ConditionInstance { id: u.id.clone(), property, attributes }),
                None => ok = false,
            }
        }
        ok.then_some(out)
    }
}

/// Translates `machine` (read from `source`) for the platform of `manifest`,
/// whose bundles are loaded in `registry`.
pub fn translate(
    machine: &AbstractMachine,
    source: &Source,
    manifest: &Manifest,
    registry: &Registry,
) -> Result<EmbodiedMachine, Vec<TranslateError>> {
    let mut cx = Ctx { machine, source, manifest, registry, errors: Vec::new() };
    cx.check_manifest_complete();
    let failure = machine.implicit_failure_end();
    let outgoing = machine.outgoing_by_state();
    let mut states: Vec<EmbodiedState> = machine
        .states
        .iter()
        .zip(&outgoing)
        .map(|(s, explicit)| cx.embodied_state(s, explicit, &failure.name))
        .collect();
    if failure.added {
        states.push(EmbodiedState {
            name: failure.name.clone(),
            ty: StateType::Failure,
            implicit: true,
            controllers: Vec::new(),
            transitions: Vec::new(),
        });
    }
    cx.check_hand_shape_attributes();
    if !cx.errors.is_empty() {
        return Err(cx.errors);
    }
    Ok(EmbodiedMachine {
        format: EMBODIED_FORMAT.to_owned(),
        format_version: EMBODIED_FORMAT_VERSION,
        platform: manifest.platform.clone(),
        action: machine.name.clone(),
        initial: machine.states[machine.initial].name.clone(),
        control_rate_hz: manifest.control_rate_hz,
        world: believed_world(machine),
        states,
    })
}

impl Ctx<'_> {
    /// What every translation needs of the manifest, whatever the action.
    fn check_manifest_complete(&mut self) {
        let manifest = self.manifest;
        if manifest.limits.is_none() {
            let msg = "the manifest has no [limits] (speeds and workspace box)".to_owned();
            self.error(Blame::Configuration, msg, None, Some(&manifest.at), None);
        }
        if manifest.robot.is_none() {
            let msg = "the manifest has no [robot] (base pose, home joints, reach)".to_owned();
            self.error(Blame::Configuration, msg, None, Some(&manifest.at), None);
        }
        for p in IMPLICIT_PROPERTIES {
            if !manifest.properties.contains_key(&p) {
                self.error(
                    Blame::Configuration,
                    format!(
                        "platform `{}` maps no condition to the property `{}`, which the implicit transition of every working state needs",
                        manifest.platform,
                        p.name()
                    ),
                    None,
                    Some(&manifest.at),
                    Some(format!("add [[property.{}.condition]] to {}", p.name(), manifest.file.display())),
                );
            }
        }
    }

    /// One state of the embodied machine; `failure` is where the implicit
    /// transitions lead.
    fn embodied_state(&mut self, state: &State, explicit: &[&Transition], failure: &str) -> EmbodiedState {
        let mut out = EmbodiedState {
            name: state.name.clone(),
            ty: state.ty,
            implicit: false,
            controllers: Vec::new(),
            transitions: Vec::new(),
        };
        if state.ty.is_end() {
            return out;
        }
        out.controllers = self.state_controllers(state);
        let implicit = |conditions| EmbodiedTransition { destination: failure.to_owned(), implicit: true, conditions };
        if crate::action::gets_implicit_from(state, explicit, Property::HardwareFailure)
            && let Some(conditions) = self.conditions(Property::HardwareFailure, None, state.span)
        {
            out.transitions.push(implicit(conditions));
        }
        for t in explicit {
            let mut conditions = Vec::new();
            let mut ok = true;
            for u in &t.properties {
                match self.conditions(u.property, u.seconds, u.span) {
                    Some(c) => conditions.extend(c),
                    None => ok = false,
                }
            }
            if ok {
                let destination = self.machine.states[t.destination].name.clone();
                out.transitions.push(EmbodiedTransition { destination, implicit: false, conditions });
            }
        }
        if crate::action::gets_implicit_from(state, explicit, Property::Timeout)
            && let Some(conditions) = self.conditions(Property::Timeout, None, state.span)
        {
            out.transitions.push(implicit(conditions));
        }
        out
    }

    /// A hand-shape attribute that no hand controller of the mapping accepts is a typo.
    fn check_hand_shape_attributes(&mut self) {
        let (manifest, registry) = (self.manifest, self.registry);
        for (name, config) in &manifest.hand_shapes {
            for (attr, at) in &config.attribute_at {
                let accepted = manifest.states.iter().flat_map(|r| &r.controllers).any(|u| {
                    registry.component(&u.id).is_some_and(|(_, d)| {
                        d.actuators.first().is_some_and(|a| a == HAND) && d.attribute_index(attr).is_some()
                    })
                });
                if !accepted {
                    let msg =
                        format!("hand shape `{name}` sets `{attr}`, which no hand controller of the mapping accepts");
                    self.error(Blame::Configuration, msg, None, Some(at), None);
                }
            }
        }
    }
}

/// The action's beliefs about the world, as the embodied machine carries them.
fn believed_world(machine: &AbstractMachine) -> World {
    World {
        objects: machine
            .object
            .iter()
            .map(|o| WorldObject {
                name: o.name.clone(),
                position: o.pose.position,
                orientation: o.pose.orientation,
                mass: o.mass,
                size: o.size,
            })
            .collect(),
        obstacles: machine
            .obstacles
            .iter()
            .map(|o| WorldObstacle {
                name: o.name.clone(),
                position: o.pose.position,
                orientation: o.pose.orientation,
                size: o.size,
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_rotation_and_composition() {
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let z90 = [0.0, 0.0, s, s];
        let r = rotate(z90, [1.0, 0.0, 0.0]);
        assert!((r[0]).abs() < 1e-12 && (r[1] - 1.0).abs() < 1e-12 && r[2].abs() < 1e-12, "{r:?}");
        let z180 = compose(z90, z90);
        let r = rotate(z180, [1.0, 0.0, 0.0]);
        assert!((r[0] + 1.0).abs() < 1e-12 && r[1].abs() < 1e-12, "{r:?}");
        let back = rotate(conjugate(z90), rotate(z90, [0.3, -0.2, 0.5]));
        assert!((back[0] - 0.3).abs() < 1e-12 && (back[1] + 0.2).abs() < 1e-12 && (back[2] - 0.5).abs() < 1e-12);
    }
}
