//! Checking an embodied machine read from a file (`eima run --embodied`).
//!
//! People edit the output of `eima translate --json` by hand (paper
//! §III-B), so a file gets every check an action gets from `validate` and
//! `translate`: its structure and types (unknown keys, state types and
//! properties, non-finite numbers), its states (unique names, end states
//! that run nothing, working states with a way out, every state reachable,
//! a success end state reachable), its components (known to the loaded
//! bundles, of the right kind, on their own actuator, one controller per
//! actuator and priority, every attribute within its schema) and its
//! waypoints (inside the workspace, within reach, outside the obstacles).
//! Every problem is reported at once, located by its JSON Pointer
//! (RFC 6901: `/states/5/type`).

use std::{collections::VecDeque, fmt};

use eima_plugin_api::{AttrSpec, ComponentKind};
use serde_json::{Map, Value};

use super::{EmbodiedMachine, ObstacleBox, attr_from_json, waypoint_problems};
use crate::{
    action::{Property, StateType},
    manifest::Manifest,
    plugin::Registry,
    suggest::did_you_mean,
};

/// One problem of an embodied-machine file.
#[derive(Debug, Clone, PartialEq)]
pub struct EmbodiedIssue {
    /// Where: a JSON Pointer into the file (`""` is the whole document).
    pub pointer: String,
    /// What is wrong.
    pub message: String,
    /// What to do, where there is something to say.
    pub help: Option<String>,
}

impl fmt::Display for EmbodiedIssue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let at = if self.pointer.is_empty() { "(the document)" } else { &self.pointer };
        write!(f, "{at}: {}", self.message)?;
        if let Some(h) = &self.help {
            write!(f, "\n  = help: {h}")?;
        }
        Ok(())
    }
}

/// A JSON Pointer being built.
#[derive(Clone)]
struct Ptr(String);

impl Ptr {
    fn key(&self, k: &str) -> Ptr {
        Ptr(format!("{}/{}", self.0, k.replace('~', "~0").replace('/', "~1")))
    }

    fn index(&self, i: usize) -> Ptr {
        Ptr(format!("{}/{i}", self.0))
    }
}

struct Checker<'a> {
    registry: &'a Registry,
    issues: Vec<EmbodiedIssue>,
}

/// The keys of each kind of object in the format.
const TOP_KEYS: [&str; 8] =
    ["format", "format_version", "platform", "action", "initial", "control_rate_hz", "world", "states"];
const WORLD_KEYS: [&str; 2] = ["objects", "obstacles"];
const OBJECT_KEYS: [&str; 5] = ["name", "position", "orientation", "mass", "size"];
const OBSTACLE_KEYS: [&str; 4] = ["name", "position", "orientation", "size"];
const STATE_KEYS: [&str; 5] = ["name", "type", "implicit", "controllers", "transitions"];
const CONTROLLER_KEYS: [&str; 4] = ["id", "actuator", "priority", "attributes"];
const TRANSITION_KEYS: [&str; 3] = ["destination", "implicit", "conditions"];
const CONDITION_KEYS: [&str; 3] = ["id", "property", "attributes"];

impl Checker<'_> {
    fn issue(&mut self, at: &Ptr, message: impl Into<String>, help: Option<String>) {
        self.issues.push(EmbodiedIssue { pointer: at.0.clone(), message: message.into(), help });
    }

    /// `v` as an object whose keys are among `known`, every one of
    /// `required` present.
    fn object<'v>(
        &mut self,
        v: &'v Value,
        at: &Ptr,
        what: &str,
        known: &[&str],
        required: &[&str],
    ) -> Option<&'v Map<String, Value>> {
        let Some(map) = v.as_object() else {
            self.issue(at, format!("{what} must be a JSON object"), None);
            return None;
        };
        for k in map.keys() {
            if !known.contains(&k.as_str()) {
                let help = did_you_mean(k, known).or_else(|| Some(format!("{what} has the keys {}", known.join(", "))));
                self.issue(&at.key(k), format!("unknown key `{k}` in {what}"), help);
            }
        }
        for k in required {
            if !map.contains_key(*k) {
                self.issue(at, format!("{what} lacks `{k}`"), None);
            }
        }
        Some(map)
    }

    fn string<'v>(&mut self, map: &'v Map<String, Value>, at: &Ptr, key: &str) -> Option<&'v str> {
        let v = map.get(key)?;
        let s = v.as_str();
        if s.is_none() {
            self.issue(&at.key(key), format!("`{key}` must be a string"), None);
        }
        s
    }

    fn boolean(&mut self, map: &Map<String, Value>, at: &Ptr, key: &str) {
        if map.get(key).is_some_and(|v| !v.is_boolean()) {
            self.issue(&at.key(key), format!("`{key}` must be true or false"), None);
        }
    }

    /// An array of `n` finite numbers.
    fn numbers<const N: usize>(&mut self, map: &Map<String, Value>, at: &Ptr, key: &str) -> Option<[f64; N]> {
        let v = map.get(key)?;
        let xs: Option<Vec<f64>> = v.as_array().and_then(|a| a.iter().map(Value::as_f64).collect());
        match xs.and_then(|xs| <[f64; N]>::try_from(xs).ok()) {
            Some(xs) if xs.iter().all(|x| x.is_finite()) => Some(xs),
            _ => {
                self.issue(&at.key(key), format!("`{key}` must be an array of {N} finite numbers"), None);
                None
            }
        }
    }

    fn positive<const N: usize>(&mut self, map: &Map<String, Value>, at: &Ptr, key: &str) -> Option<[f64; N]> {
        let xs = self.numbers::<N>(map, at, key)?;
        if xs.iter().any(|x| *x <= 0.0) {
            self.issue(&at.key(key), format!("`{key}` must be positive"), None);
            return None;
        }
        Some(xs)
    }

    fn quaternion(&mut self, map: &Map<String, Value>, at: &Ptr, key: &str) -> Option<[f64; 4]> {
        let q = self.numbers::<4>(map, at, key)?;
        let norm = q.iter().map(|x| x * x).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > 1e-3 {
            self.issue(&at.key(key), format!("`{key}` is not a unit quaternion (length {norm})"), None);
            return None;
        }
        Some(q)
    }

    /// The world's obstacles as boxes (those that are well formed).
    fn world(&mut self, v: &Value, at: &Ptr) -> Vec<ObstacleBox> {
        let mut boxes = Vec::new();
        let Some(world) = self.object(v, at, "the world", &WORLD_KEYS, &WORLD_KEYS) else { return boxes };
        for (key, known) in [("objects", &OBJECT_KEYS[..]), ("obstacles", &OBSTACLE_KEYS[..])] {
            let Some(list) = world.get(key) else { continue };
            let Some(items) = list.as_array() else {
                self.issue(&at.key(key), format!("`{key}` must be an array"), None);
                continue;
            };
            for (i, item) in items.iter().enumerate() {
                let at = at.key(key).index(i);
                let what = if key == "objects" { "an object" } else { "an obstacle" };
                let Some(o) = self.object(item, &at, what, known, known) else { continue };
                let name = self.string(o, &at, "name").unwrap_or_default().to_owned();
                let position = self.numbers::<3>(o, &at, "position");
                let orientation = self.quaternion(o, &at, "orientation");
                let size = self.positive::<3>(o, &at, "size");
                if key == "objects" {
                    if let Some(m) = o.get("mass")
                        && !m.as_f64().is_some_and(|m| m.is_finite() && m > 0.0)
                    {
                        self.issue(&at.key("mass"), "`mass` must be a positive number of kg", None);
                    }
                } else if let (Some(position), Some(orientation), Some(size)) = (position, orientation, size) {
                    boxes.push(ObstacleBox { name, position, orientation, size });
                }
            }
        }
        boxes
    }

    /// Checks `attributes` against the component's schema, each problem at
    /// the attribute's own pointer.
    fn attributes(&mut self, v: Option<&Value>, at: &Ptr, id: &str, schema: &[AttrSpec]) {
        let at = at.key("attributes");
        let Some(v) = v else { return };
        let Some(map) = v.as_object() else {
            self.issue(&at, "`attributes` must be a JSON object of name → value", None);
            return;
        };
        for (name, value) in map {
            let at = at.key(name);
            let Some(spec) = schema.iter().find(|s| s.name == name.as_str()) else {
                let known: Vec<&str> = schema.iter().map(|s| s.name.as_str()).collect();
                let help = did_you_mean(name, &known).unwrap_or_else(|| {
                    format!("`{id}` accepts: {}", if known.is_empty() { "none".to_owned() } else { known.join(", ") })
                });
                self.issue(&at, format!("`{id}` has no attribute `{name}`"), Some(help));
                continue;
            };
            match attr_from_json(value) {
                Ok(value) => {
                    if let Err(e) = spec.check(&spec.coerce(&value)) {
                        self.issue(&at, format!("`{id}`: {e}"), None);
                    }
                }
                Err(e) => self.issue(&at, format!("`{id}`: attribute `{name}`: {e}"), None),
            }
        }
        for spec in schema {
            if spec.default.is_none() && !map.contains_key(spec.name.as_str()) {
                self.issue(&at, format!("`{id}` needs the attribute `{}` ({})", spec.name, spec.ty), None);
            }
        }
    }

    /// The component `id` (at `at/id`), if it is loaded and of `kind`.
    fn component(&mut self, id: &str, at: &Ptr, kind: ComponentKind) -> Option<eima_plugin_api::ComponentDescriptor> {
        match self.registry.component(id) {
            Some((_, d)) if d.kind == kind => Some(d.clone()),
            Some((_, d)) => {
                self.issue(&at.key("id"), format!("`{id}` is a {}, not a {kind}", d.kind), None);
                None
            }
            None => {
                let ids: Vec<&str> = self
                    .registry
                    .bundles()
                    .iter()
                    .flat_map(|b| b.components.iter().filter(|c| c.kind == kind).map(|c| c.id.as_str()))
                    .collect();
                let help = did_you_mean(id, &ids).or_else(|| {
                    Some(
                        "the manifest's bundles provide it or nothing can run it (`eima plugins` lists them)"
                            .to_owned(),
                    )
                });
                self.issue(&at.key("id"), format!("no loaded bundle provides a {kind} `{id}`"), help);
                None
            }
        }
    }
}

/// The states' names, types and objects, read before their bodies so that
/// transitions can be resolved.
struct StateHeads<'v> {
    names: Vec<Option<&'v str>>,
    types: Vec<Option<StateType>>,
    maps: Vec<Option<&'v Map<String, Value>>>,
}

impl<'v> StateHeads<'v> {
    fn index_of(&self, n: &str) -> Option<usize> {
        self.names.iter().position(|m| *m == Some(n))
    }

    fn known_names(&self) -> Vec<&'v str> {
        self.names.iter().flatten().copied().collect()
    }
}

/// What the state bodies tell about the graph.
struct Graph {
    successors: Vec<Vec<usize>>,
    /// Whether every transition's destination is a state.
    all_resolved: bool,
}

/// Checks the embodied machine `value` (a parsed file) against the
/// manifest and the loaded bundles; the typed machine, or every problem.
pub fn check_embodied(
    value: &Value,
    manifest: &Manifest,
    registry: &Registry,
) -> Result<EmbodiedMachine, Vec<EmbodiedIssue>> {
    let mut cx = Checker { registry, issues: Vec::new() };
    let root = Ptr(String::new());
    let required = ["format", "format_version", "platform", "initial", "control_rate_hz", "world", "states"];
    let Some(top) = cx.object(value, &root, "an embodied machine", &TOP_KEYS, &required) else {
        return Err(cx.issues);
    };
    cx.header(top, &root, manifest);
    let obstacles = top.get("world").map(|w| cx.world(w, &root.key("world"))).unwrap_or_default();
    let states_at = root.key("states");
    let states = cx.array(top, &root, "states");
    let heads = cx.state_heads(states, &states_at);
    let initial = cx.string(top, &root, "initial").and_then(|n| {
        let i = heads.index_of(n);
        if i.is_none() {
            let help = did_you_mean(n, heads.known_names());
            cx.issue(&root.key("initial"), format!("the initial state `{n}` is no state of the machine"), help);
        }
        i
    });
    let mut graph = Graph { successors: vec![Vec::new(); states.len()], all_resolved: true };
    for (i, map) in heads.maps.iter().enumerate() {
        if let Some(map) = map {
            cx.state_body(map, i, &heads, &mut graph, (manifest, &obstacles), &states_at);
        }
    }
    if let Some(initial) = initial
        && graph.all_resolved
        && heads.names.iter().all(Option::is_some)
    {
        cx.reachability(initial, &heads, &graph, &states_at);
    }
    if !cx.issues.is_empty() {
        return Err(cx.issues);
    }
    serde_json::from_value(value.clone())
        .map_err(|e| vec![EmbodiedIssue { pointer: String::new(), message: e.to_string(), help: None }])
}

impl<'a> Checker<'a> {
    /// `map[key]` as an array (absent: empty).
    fn array<'v>(&mut self, map: &'v Map<String, Value>, at: &Ptr, key: &str) -> &'v [Value] {
        match map.get(key).map(|v| v.as_array()) {
            Some(Some(a)) => a,
            Some(None) => {
                self.issue(&at.key(key), format!("`{key}` must be an array"), None);
                &[]
            }
            None => &[],
        }
    }

    /// The platform, the action's name and the rate.
    fn header(&mut self, top: &Map<String, Value>, root: &Ptr, manifest: &Manifest) {
        if let Some(p) = self.string(top, root, "platform")
            && p != manifest.platform
        {
            let help =
                Some(format!("translate the action with this platform's manifest ({})", manifest.file.display()));
            let message = format!("the machine is for platform `{p}`, the manifest is `{}`", manifest.platform);
            self.issue(&root.key("platform"), message, help);
        }
        if top.get("action").is_some_and(|a| !a.is_string()) {
            self.issue(&root.key("action"), "`action` must be a string", None);
        }
        if let Some(r) = top.get("control_rate_hz")
            && !r.as_f64().is_some_and(|r| r.is_finite() && r > 0.0)
        {
            self.issue(&root.key("control_rate_hz"), "`control_rate_hz` must be a positive number of Hz", None);
        }
    }

    /// Each state's name (unique, not empty) and type.
    fn state_heads<'v>(&mut self, states: &'v [Value], states_at: &Ptr) -> StateHeads<'v> {
        let mut heads = StateHeads { names: Vec::new(), types: Vec::new(), maps: Vec::new() };
        for (i, s) in states.iter().enumerate() {
            let at = states_at.index(i);
            let map = self.object(s, &at, "a state", &STATE_KEYS, &["name", "type", "controllers", "transitions"]);
            let name = map.and_then(|m| self.string(m, &at, "name"));
            if let Some(n) = name {
                if n.is_empty() {
                    self.issue(&at.key("name"), "a state's name must not be empty", None);
                } else if let Some(first) = heads.index_of(n) {
                    self.issue(
                        &at.key("name"),
                        format!("a second state named `{n}` (the first is /states/{first})"),
                        None,
                    );
                }
            }
            let ty = map.and_then(|m| self.string(m, &at, "type")).and_then(|t| {
                let ty = StateType::from_name(t);
                if ty.is_none() {
                    let help = did_you_mean(t, StateType::ALL.map(StateType::name))
                        .or_else(|| Some(format!("the types: {}", StateType::ALL.map(StateType::name).join(", "))));
                    self.issue(&at.key("type"), format!("unknown state type `{t}`"), help);
                }
                ty
            });
            if let Some(m) = map {
                self.boolean(m, &at, "implicit");
            }
            heads.names.push(name);
            heads.types.push(ty);
            heads.maps.push(map);
        }
        heads
    }

    /// State `i`'s controllers and transitions.
    fn state_body(
        &mut self,
        map: &Map<String, Value>,
        i: usize,
        heads: &StateHeads<'_>,
        graph: &mut Graph,
        (manifest, obstacles): (&Manifest, &[ObstacleBox]),
        states_at: &Ptr,
    ) {
        let at = states_at.index(i);
        let end = heads.types[i].is_some_and(StateType::is_end);
        let name = heads.names[i].unwrap_or("?");
        let controllers = self.array(map, &at, "controllers");
        let transitions = self.array(map, &at, "transitions");
        if end && !controllers.is_empty() {
            self.issue(
                &at.key("controllers"),
                format!("end state `{name}` runs controllers"),
                Some("an end state ends the machine: it runs nothing; remove them".to_owned()),
            );
        }
        if end && !transitions.is_empty() {
            self.issue(
                &at.key("transitions"),
                format!("end state `{name}` has outgoing transitions"),
                Some("an end state ends the machine; remove them".to_owned()),
            );
        }
        if !end && heads.types[i].is_some() && transitions.is_empty() {
            self.issue(
                &at.key("transitions"),
                format!("state `{name}` has no outgoing transition"),
                Some("the machine would stop here: add a transition from it".to_owned()),
            );
        }
        let mut claimed: Vec<(String, i64, usize)> = Vec::new();
        for (j, c) in controllers.iter().enumerate() {
            let at = at.key("controllers").index(j);
            let waypoints = self.controller(c, &at, &mut claimed, j);
            // The waypoints it follows, in the world frame.
            for (k, p) in waypoints.chunks_exact(3).enumerate() {
                for problem in waypoint_problems(manifest, obstacles, name, [p[0], p[1], p[2]]) {
                    let at = at.key("attributes").key("positions");
                    self.issue(&at, format!("waypoint {k}: {}", problem.message), problem.help);
                }
            }
        }
        for (j, t) in transitions.iter().enumerate() {
            let at = at.key("transitions").index(j);
            match self.transition(t, &at, heads) {
                Some(k) => graph.successors[i].push(k),
                None => graph.all_resolved = false,
            }
        }
    }

    /// A controller instance; the waypoints it follows (its `positions`).
    fn controller(&mut self, c: &Value, at: &Ptr, claimed: &mut Vec<(String, i64, usize)>, j: usize) -> Vec<f64> {
        let Some(c) = self.object(c, at, "a controller", &CONTROLLER_KEYS, &CONTROLLER_KEYS) else { return Vec::new() };
        let actuator = self.string(c, at, "actuator");
        let priority = c.get("priority").and_then(Value::as_i64);
        if c.get("priority").is_some() && priority.is_none() {
            self.issue(&at.key("priority"), "`priority` must be an integer", None);
        }
        let Some(id) = self.string(c, at, "id") else { return Vec::new() };
        let Some(d) = self.component(id, at, ComponentKind::Controller) else { return Vec::new() };
        let own = d.actuators.first().map(|a| a.as_str()).unwrap_or_default();
        if let Some(a) = actuator
            && a != own
        {
            self.issue(&at.key("actuator"), format!("`{id}` commands the `{own}`, not the `{a}`"), None);
        }
        if let Some(p) = priority {
            if let Some((other, _, k)) = claimed.iter().find(|(a, q, _)| a == own && *q == p) {
                self.issue(
                    &at.key("priority"),
                    format!("`{other}` (controllers/{k}) and `{id}` both claim the {own} at priority {p}"),
                    Some(
                        "give them different priorities: the arbitrator picks one command per actuator by priority"
                            .to_owned(),
                    ),
                );
            }
            claimed.push((id.to_owned(), p, j));
        }
        self.attributes(c.get("attributes"), at, id, &d.attributes);
        let positions = c.get("attributes").and_then(|a| a.get("positions")).and_then(Value::as_array);
        positions.into_iter().flatten().filter_map(Value::as_f64).collect()
    }

    /// A transition and its conditions; its destination's index, if it is a state.
    fn transition(&mut self, t: &Value, at: &Ptr, heads: &StateHeads<'_>) -> Option<usize> {
        let t = self.object(t, at, "a transition", &TRANSITION_KEYS, &["destination", "conditions"])?;
        self.boolean(t, at, "implicit");
        let destination = self.string(t, at, "destination").and_then(|d| {
            let k = heads.index_of(d);
            if k.is_none() {
                let help = did_you_mean(d, heads.known_names());
                self.issue(&at.key("destination"), format!("a transition to `{d}`, which is no state"), help);
            }
            k
        });
        let conditions = self.array(t, at, "conditions");
        if t.get("conditions").is_some_and(Value::is_array) && conditions.is_empty() {
            self.issue(
                &at.key("conditions"),
                "a transition without conditions would fire at once",
                Some("give it the conditions of its properties".to_owned()),
            );
        }
        for (k, c) in conditions.iter().enumerate() {
            self.condition(c, &at.key("conditions").index(k));
        }
        destination
    }

    fn condition(&mut self, c: &Value, at: &Ptr) {
        let Some(c) = self.object(c, at, "a condition", &CONDITION_KEYS, &CONDITION_KEYS) else { return };
        if let Some(p) = self.string(c, at, "property")
            && Property::from_name(p).is_none()
        {
            let help = did_you_mean(p, Property::ALL.map(Property::name))
                .or_else(|| Some(format!("the properties: {}", Property::ALL.map(Property::name).join(", "))));
            self.issue(&at.key("property"), format!("unknown transition property `{p}`"), help);
        }
        let Some(id) = self.string(c, at, "id") else { return };
        if let Some(d) = self.component(id, at, ComponentKind::Condition) {
            self.attributes(c.get("attributes"), at, id, &d.attributes);
        }
    }

    /// Every state reachable from the initial one, and a success end state
    /// among them, as `validate` checks it for actions.
    fn reachability(&mut self, initial: usize, heads: &StateHeads<'_>, graph: &Graph, states_at: &Ptr) {
        let mut seen = vec![false; heads.names.len()];
        let mut queue = VecDeque::from([initial]);
        seen[initial] = true;
        while let Some(s) = queue.pop_front() {
            for &d in &graph.successors[s] {
                if !seen[d] {
                    seen[d] = true;
                    queue.push_back(d);
                }
            }
        }
        let initial_name = heads.names[initial].unwrap_or_default();
        for (i, reached) in seen.iter().enumerate() {
            if !reached {
                let message = format!(
                    "state `{}` cannot be reached from the initial state `{initial_name}`",
                    heads.names[i].unwrap_or_default()
                );
                self.issue(&states_at.index(i), message, Some("add a transition into it, or remove it".to_owned()));
            }
        }
        if heads.types.iter().all(Option::is_some) && !heads.types.contains(&Some(StateType::Success)) {
            self.issue(
                states_at,
                "the machine has no success end state",
                Some("add a state of type `success`".to_owned()),
            );
        }
    }
}
