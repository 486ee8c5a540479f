//! From the XML tree to the abstract machine, checking every element,
//! attribute and value, then the machine as a graph. Every problem is
//! collected; nothing stops at the first.

use std::collections::{HashMap, HashSet, VecDeque};

use super::{
    diagnostic::Diagnostic,
    model::*,
    source::{Source, Span},
    xml::{Attr, Element},
};
use crate::suggest::closest;

/// How far from unit length a quaternion may be before it is normalised
/// with a warning (below: silently, as rounding).
const QUATERNION_TOLERANCE: f64 = 1e-6;

struct Builder<'a> {
    source: &'a Source,
    diags: Vec<Diagnostic>,
}

fn did_you_mean(word: &str, candidates: &[&str]) -> Option<String> {
    closest(word, candidates.iter().copied()).map(|c| format!("did you mean `{c}`?"))
}

fn is_identifier(s: &str) -> bool {
    let mut chars = s.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))
}

impl Builder<'_> {
    fn error(&mut self, d: Diagnostic) {
        self.diags.push(d);
    }

    /// Checks an element's attributes against `allowed`, reporting unknown
    /// ones and missing `required` ones.
    fn attrs<'e>(&mut self, el: &'e Element, allowed: &[&str], required: &[&str]) -> HashMap<&'static str, &'e Attr> {
        let mut found = HashMap::new();
        for a in &el.attrs {
            match allowed.iter().find(|&&n| n == a.name) {
                Some(&n) => {
                    // `allowed` holds 'static names; keep the static one as key.
                    let key: &'static str = static_name(n);
                    found.insert(key, a);
                }
                None => {
                    let help = did_you_mean(&a.name, allowed).unwrap_or_else(|| {
                        if allowed.is_empty() {
                            format!("<{}> takes no attributes", el.name)
                        } else {
                            format!("<{}> takes: {}", el.name, allowed.join(", "))
                        }
                    });
                    self.error(
                        Diagnostic::error(a.name_span, format!("unknown attribute `{}` on <{}>", a.name, el.name))
                            .help(help),
                    );
                }
            }
        }
        for r in required {
            if !found.contains_key(r) {
                self.error(
                    Diagnostic::error(el.name_span, format!("<{}> needs a `{r}` attribute", el.name))
                        .help(format!("write <{} {r}=\"…\">", el.name)),
                );
            }
        }
        found
    }

    /// Reports child elements not in `allowed`, and text where none belongs.
    fn children(&mut self, el: &Element, allowed: &[&str], text_allowed: bool) {
        for c in &el.children {
            if !allowed.contains(&c.name.as_str()) {
                let help = did_you_mean(&c.name, allowed).unwrap_or_else(|| {
                    if allowed.is_empty() {
                        format!("<{}> holds no elements", el.name)
                    } else {
                        format!(
                            "<{}> holds: {}",
                            el.name,
                            allowed.iter().map(|a| format!("<{a}>")).collect::<Vec<_>>().join(", ")
                        )
                    }
                });
                self.error(
                    Diagnostic::error(c.name_span, format!("unknown element <{}> in <{}>", c.name, el.name)).help(help),
                );
            }
        }
        if !text_allowed && !el.text.trim().is_empty() {
            self.error(Diagnostic::error(el.text_or_tag_span(), format!("unexpected text in <{}>", el.name)));
        }
    }

    /// The one child named `name`: reports a second one, and a missing one if `required`.
    fn one<'e>(&mut self, el: &'e Element, name: &str, required: bool) -> Option<&'e Element> {
        let mut it = el.children.iter().filter(|c| c.name == name);
        let first = it.next();
        for extra in it {
            let (l, c) = self.source.line_col(first.map_or(0, |f| f.tag_span.start));
            self.error(
                Diagnostic::error(extra.name_span, format!("a second <{name}> in <{}>", el.name))
                    .label(format!("the first is at {l}:{c}")),
            );
        }
        if first.is_none() && required {
            self.error(Diagnostic::error(el.name_span, format!("<{}> needs a <{name}>", el.name)));
        }
        first
    }

    /// Exactly `n` finite numbers in `el`'s text.
    fn numbers<const N: usize>(&mut self, el: &Element, what: &str) -> Option<[f64; N]> {
        self.children(el, &[], true);
        let span = el.text_or_tag_span();
        let raw = el.text_is_raw && el.text_span.is_some();
        let mut values = Vec::new();
        let mut ok = true;
        let mut offset = 0;
        let trimmed_start = el.text.len() - el.text.trim_start().len();
        for token in el.text.split_whitespace() {
            let at = el.text[offset..].find(token).map_or(0, |i| i + offset);
            offset = at + token.len();
            let token_span = if raw {
                Span::new(span.start + at - trimmed_start, span.start + at - trimmed_start + token.len())
            } else {
                span
            };
            match token.parse::<f64>() {
                Ok(v) if v.is_finite() => values.push(v),
                Ok(_) => {
                    ok = false;
                    self.error(Diagnostic::error(token_span, format!("{what}: `{token}` is not a finite number")));
                }
                Err(_) => {
                    ok = false;
                    self.error(
                        Diagnostic::error(token_span, format!("{what}: `{token}` is not a number"))
                            .help("numbers are written like 0.45, -1e-3"),
                    );
                }
            }
        }
        if !ok {
            return None;
        }
        if values.len() != N {
            let names = match N {
                3 => " (x y z)",
                4 => " (x y z w)",
                _ => "",
            };
            self.error(Diagnostic::error(span, format!("{what} needs {N} numbers{names}, found {}", values.len())));
            return None;
        }
        values.try_into().ok()
    }

    fn quaternion(&mut self, el: &Element) -> Option<[f64; 4]> {
        let q = self.numbers::<4>(el, "an orientation")?;
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !norm.is_finite() || norm <= 1e-9 {
            self.error(
                Diagnostic::error(el.text_or_tag_span(), "an orientation of length zero is not a rotation")
                    .help("the identity (the canonical top-down grasp) is `0 0 0 1`"),
            );
            return None;
        }
        if (norm - 1.0).abs() > QUATERNION_TOLERANCE {
            self.diags.push(
                Diagnostic::warning(
                    el.text_or_tag_span(),
                    format!("the orientation quaternion has length {norm:.6}, not 1"),
                )
                .label("normalised")
                .help("write a unit quaternion x y z w"),
            );
        }
        Some(q.map(|v| v / norm))
    }

    fn positive<const N: usize>(&mut self, el: &Element, what: &str) -> Option<[f64; N]> {
        let v = self.numbers::<N>(el, what)?;
        if v.iter().any(|&x| x <= 0.0) {
            self.error(Diagnostic::error(el.text_or_tag_span(), format!("{what} must be positive")));
            return None;
        }
        Some(v)
    }

    fn pose(&mut self, el: &Element) -> Option<Pose> {
        self.attrs(el, &[], &[]);
        self.children(el, &["position", "orientation"], false);
        let position = self.one(el, "position", true).and_then(|p| self.numbers::<3>(p, "a position"));
        let orientation = match self.one(el, "orientation", false) {
            Some(o) => Some(self.quaternion(o)?),
            None => None,
        };
        Some(Pose { position: position?, orientation: orientation.unwrap_or([0.0, 0.0, 0.0, 1.0]) })
    }

    fn named(&mut self, el: &Element, attrs: &HashMap<&'static str, &Attr>, what: &str) -> Option<String> {
        let a = attrs.get("name")?;
        if !is_identifier(&a.value) {
            let fixed: String = a.value.trim().chars().map(|c| if c.is_whitespace() { '_' } else { c }).collect();
            self.error(
                Diagnostic::error(a.value_span, format!("{what} name `{}` is not a valid name", a.value))
                    .label("names are letters, digits, `_`, `-` and `.`, starting with a letter or `_`")
                    .maybe_help(is_identifier(&fixed).then(|| format!("write `{fixed}`"))),
            );
            let _ = el;
            return Some(a.value.clone());
        }
        Some(a.value.clone())
    }

    fn object(&mut self, el: &Element) -> Option<ObjectBelief> {
        let attrs = self.attrs(el, &["name"], &["name"]);
        self.children(el, &["pose", "mass", "size"], false);
        let name = self.named(el, &attrs, "object");
        let pose = self.one(el, "pose", true).and_then(|p| self.pose(p));
        let mass = self.one(el, "mass", true).and_then(|m| self.positive::<1>(m, "the object's mass (kg)"));
        let size = self.one(el, "size", true).and_then(|s| self.positive::<3>(s, "the object's size (m)"));
        Some(ObjectBelief { name: name?, pose: pose?, mass: mass?[0], size: size?, span: el.tag_span })
    }

    fn obstacle(&mut self, el: &Element) -> Option<Obstacle> {
        let attrs = self.attrs(el, &["name"], &["name"]);
        self.children(el, &["pose", "size"], false);
        let name = self.named(el, &attrs, "obstacle");
        let pose = self.one(el, "pose", true).and_then(|p| self.pose(p));
        let size = self.one(el, "size", true).and_then(|s| self.positive::<3>(s, "an obstacle's size (m)"));
        Some(Obstacle { name: name?, pose: pose?, size: size?, span: el.tag_span })
    }

    fn trajectory(&mut self, el: &Element) -> (Option<Trajectory>, Option<Span>) {
        let attrs = self.attrs(el, &["frame"], &[]);
        self.children(el, &["position", "orientation", "waypoint"], false);
        let mut object_frame_at = None;
        let frame = match attrs.get("frame") {
            None => Frame::World,
            Some(a) if a.value == "world" => Frame::World,
            Some(a) if a.value == "object" => {
                object_frame_at = Some(a.value_span);
                Frame::Object
            }
            Some(a) => {
                self.error(
                    Diagnostic::error(a.value_span, format!("unknown frame `{}`", a.value)).help(
                        did_you_mean(&a.value, &["world", "object"])
                            .unwrap_or_else(|| "the frame is `world` (the default) or `object`".to_owned()),
                    ),
                );
                Frame::World
            }
        };
        let mut waypoints = Vec::new();
        let mut ok = true;
        let mut last_was_position = false;
        for c in &el.children {
            match c.name.as_str() {
                "position" => {
                    last_was_position = true;
                    match self.numbers::<3>(c, "a position") {
                        Some(p) => waypoints.push(Waypoint { position: p, orientation: None, span: c.tag_span }),
                        None => ok = false,
                    }
                }
                "orientation" => {
                    if !last_was_position {
                        ok = false;
                        self.error(
                            Diagnostic::error(
                                c.name_span,
                                "an <orientation> in a <trajectory> must follow its <position>",
                            )
                            .help("write <position>…</position><orientation>…</orientation>, or use <waypoint>"),
                        );
                        continue;
                    }
                    last_was_position = false;
                    match (self.quaternion(c), waypoints.last_mut()) {
                        (Some(q), Some(w)) => w.orientation = Some(q),
                        _ => ok = false,
                    }
                }
                "waypoint" => {
                    last_was_position = false;
                    self.attrs(c, &[], &[]);
                    self.children(c, &["position", "orientation"], false);
                    let p = self.one(c, "position", true).and_then(|p| self.numbers::<3>(p, "a position"));
                    let o = match self.one(c, "orientation", false) {
                        Some(o) => self.quaternion(o).map(Some),
                        None => Some(None),
                    };
                    match (p, o) {
                        (Some(position), Some(orientation)) => {
                            waypoints.push(Waypoint { position, orientation, span: c.tag_span })
                        }
                        _ => ok = false,
                    }
                }
                _ => {}
            }
        }
        if waypoints.is_empty() && ok {
            self.error(Diagnostic::error(el.name_span, "a <trajectory> needs at least one <position> or <waypoint>"));
            return (None, object_frame_at);
        }
        (ok.then_some(Trajectory { frame, waypoints, span: el.tag_span }), object_frame_at)
    }
}

fn static_name(n: &str) -> &'static str {
    const NAMES: [&str; 7] = ["name", "type", "initial", "frame", "origin", "destination", "seconds"];
    NAMES.into_iter().find(|&s| s == n).unwrap_or("?")
}

/// Builds and validates the machine. Returns it when there is no error, and
/// every diagnostic (errors and warnings) in source order.
pub fn build(source: &Source, root: &Element) -> (Option<AbstractMachine>, Vec<Diagnostic>) {
    let mut b = Builder { source, diags: Vec::new() };
    let machine = build_machine(&mut b, root);
    let mut diags = b.diags;
    diags.sort_by_key(|d| (d.span.start, d.severity));
    let machine = if diags.iter().any(|d| d.severity == super::Severity::Error) { None } else { machine };
    (machine, diags)
}

struct DraftTransition {
    origin: Option<usize>,
    destination: Option<usize>,
    origin_span: Span,
    properties: Vec<PropertyUse>,
    span: Span,
}

fn build_machine(b: &mut Builder<'_>, root: &Element) -> Option<AbstractMachine> {
    if root.name != "statemachine" {
        b.error(
            Diagnostic::error(root.name_span, format!("the root element is <{}>, not <statemachine>", root.name))
                .maybe_help(did_you_mean(&root.name, &["statemachine"])),
        );
        return None;
    }
    let attrs = b.attrs(root, &["name", "initial"], &[]);
    b.children(root, &["object", "obstacle", "state", "transition"], false);

    let object_element = b.one(root, "object", false);
    let object = object_element.and_then(|o| b.object(o));
    let mut names_seen: HashMap<String, Span> = HashMap::new();
    if let Some(o) = &object {
        names_seen.insert(o.name.clone(), o.span);
    }
    let mut obstacles = Vec::new();
    for el in root.children.iter().filter(|c| c.name == "obstacle") {
        if let Some(o) = b.obstacle(el) {
            if let Some(first) = names_seen.get(&o.name) {
                let (l, c) = b.source.line_col(first.start);
                b.error(
                    Diagnostic::error(el.tag_span, format!("a second thing named `{}` in the world", o.name))
                        .label(format!("the first is at {l}:{c}")),
                );
            }
            names_seen.insert(o.name.clone(), o.span);
            obstacles.push(o);
        }
    }

    // States.
    let mut states: Vec<Option<State>> = Vec::new();
    let mut index: HashMap<String, usize> = HashMap::new();
    let mut object_frames = Vec::new();
    for el in root.children.iter().filter(|c| c.name == "state") {
        let attrs = b.attrs(el, &["name", "type"], &["name", "type"]);
        b.children(el, &["movement", "hand_shape", "trajectory"], false);
        let name = b.named(el, &attrs, "state");
        let ty =
            attrs.get("type").and_then(|a| match StateType::from_name(&a.value) {
                Some(t) => Some(t),
                None => {
                    let all: Vec<&str> = StateType::ALL.iter().map(|t| t.name()).collect();
                    b.error(Diagnostic::error(a.value_span, format!("unknown state type `{}`", a.value)).help(
                        did_you_mean(&a.value, &all).unwrap_or_else(|| format!("the types are {}", all.join(", "))),
                    ));
                    None
                }
            });
        let movement = b.one(el, "movement", false).and_then(|m| {
            b.attrs(m, &[], &[]);
            b.children(m, &[], true);
            let v = m.text.trim();
            match Movement::from_name(v) {
                Some(mv) => Some(mv),
                None => {
                    b.error(
                        Diagnostic::error(m.text_or_tag_span(), format!("unknown movement `{v}`")).help(
                            did_you_mean(v, &["free", "guarded"])
                                .unwrap_or_else(|| "movement is `free` or `guarded`".to_owned()),
                        ),
                    );
                    None
                }
            }
        });
        let hand_shape = b.one(el, "hand_shape", false).and_then(|h| {
            b.attrs(h, &[], &[]);
            b.children(h, &[], true);
            let v = h.text.trim();
            if !is_identifier(v) {
                b.error(
                    Diagnostic::error(h.text_or_tag_span(), format!("`{v}` is not a hand shape name"))
                        .help(format!("the seed hand shapes are {}", SEED_HAND_SHAPES.join(", "))),
                );
                return None;
            }
            if !SEED_HAND_SHAPES.contains(&v)
                && let Some(help) = did_you_mean(v, &SEED_HAND_SHAPES)
            {
                b.diags.push(
                    Diagnostic::warning(
                        h.text_or_tag_span(),
                        format!("hand shape `{v}` is not in the seed vocabulary"),
                    )
                    .help(help),
                );
            }
            Some(v.to_owned())
        });
        let trajectory = match b.one(el, "trajectory", false) {
            Some(t) => {
                let (traj, object_frame) = b.trajectory(t);
                if let Some(span) = object_frame {
                    object_frames.push(span);
                }
                traj.map(Some)
            }
            None => Some(None),
        };
        let mut state_ok = true;
        if let Some(t) = ty {
            if t.is_end() {
                for part in ["movement", "hand_shape", "trajectory"] {
                    if let Some(p) = el.children.iter().find(|c| c.name == part) {
                        state_ok = false;
                        b.error(
                            Diagnostic::error(
                                p.name_span,
                                format!("the end state `{}` has a <{part}>", name.as_deref().unwrap_or("?")),
                            )
                            .label("an end state runs nothing")
                            .help("remove it"),
                        );
                    }
                }
            } else {
                for (part, present, what) in [
                    ("movement", el.children.iter().any(|c| c.name == "movement"), "free or guarded"),
                    ("hand_shape", el.children.iter().any(|c| c.name == "hand_shape"), "e.g. open, pinch_grasp"),
                ] {
                    if !present {
                        state_ok = false;
                        b.error(Diagnostic::error(
                            el.name_span,
                            format!(
                                "state `{}` ({}) needs a <{part}> ({what})",
                                name.as_deref().unwrap_or("?"),
                                t.name()
                            ),
                        ));
                    }
                }
            }
        }
        let state = match (name.clone(), ty, trajectory) {
            (Some(name), Some(ty), Some(trajectory)) if state_ok => {
                Some(State { name, ty, movement, hand_shape, trajectory, span: el.tag_span })
            }
            _ => None,
        };
        if let Some(n) = name {
            if let Some(&first) = index.get(&n) {
                let first_span =
                    root.children.iter().filter(|c| c.name == "state").nth(first).map_or(Span::at(0), |e| e.tag_span);
                let (l, c) = b.source.line_col(first_span.start);
                let at = attrs.get("name").map_or(el.name_span, |a| a.value_span);
                b.error(
                    Diagnostic::error(at, format!("a second state named `{n}`"))
                        .label(format!("the first is at {l}:{c}"))
                        .help("state names are unique"),
                );
            } else {
                index.insert(n.clone(), states.len());
                // A name with blanks is reported above; let references to its
                // underscored form resolve, so one typo gives one error.
                let fixed: String = n.chars().map(|c| if c.is_whitespace() { '_' } else { c }).collect();
                index.entry(fixed).or_insert(states.len());
            }
        }
        states.push(state);
    }
    let state_names: Vec<String> = {
        let mut v: Vec<(usize, &String)> = index.iter().map(|(k, &i)| (i, k)).collect();
        v.sort();
        v.into_iter().map(|(_, k)| k.clone()).collect()
    };
    let name_refs: Vec<&str> = state_names.iter().map(String::as_str).collect();
    let resolve = |b: &mut Builder<'_>, a: &Attr, role: &str| -> Option<usize> {
        match index.get(&a.value) {
            Some(&i) => Some(i),
            None => {
                b.error(
                    Diagnostic::error(a.value_span, format!("{role} `{}` names no state", a.value))
                        .maybe_help(did_you_mean(&a.value, &name_refs)),
                );
                None
            }
        }
    };

    if states.is_empty() {
        b.error(Diagnostic::error(root.name_span, "the machine has no <state>"));
    }
    let initial = match attrs.get("initial") {
        Some(a) => resolve(b, a, "the initial state"),
        None => (!states.is_empty()).then_some(0),
    };

    // Transitions.
    let mut transitions = Vec::new();
    for el in root.children.iter().filter(|c| c.name == "transition") {
        let attrs = b.attrs(el, &["origin", "destination"], &["origin", "destination"]);
        let all: Vec<&str> = Property::ALL.iter().map(|p| p.name()).collect();
        b.children(el, &all, false);
        let origin = attrs.get("origin").and_then(|a| resolve(b, a, "origin"));
        let destination = attrs.get("destination").and_then(|a| resolve(b, a, "destination"));
        let mut properties: Vec<PropertyUse> = Vec::new();
        for p in &el.children {
            let Some(property) = Property::from_name(&p.name) else { continue };
            b.attrs(p, &[], &[]);
            b.children(p, &[], property == Property::Timeout);
            let mut seconds = None;
            if property == Property::Timeout && !p.text.trim().is_empty() {
                let t = p.text.trim();
                match t.parse::<f64>() {
                    Ok(s) if s.is_finite() && s > 0.0 => seconds = Some(s),
                    _ => b.error(
                        Diagnostic::error(
                            p.text_or_tag_span(),
                            format!("a timeout of `{t}` seconds is not a positive number"),
                        )
                        .help("write the seconds, e.g. <timeout>5</timeout>, or <timeout/> for the manifest's default"),
                    ),
                }
            }
            if let Some(first) = properties.iter().find(|u| u.property == property) {
                let (l, c) = b.source.line_col(first.span.start);
                b.error(
                    Diagnostic::error(p.name_span, format!("<{}> is listed twice in one transition", p.name))
                        .label(format!("the first is at {l}:{c}")),
                );
                continue;
            }
            properties.push(PropertyUse { property, seconds, span: p.tag_span });
        }
        if el.children.is_empty() {
            b.error(
                Diagnostic::error(el.tag_span, "an empty transition: it names no property, so it never fires")
                    .help("add the properties that must hold, e.g. <success/>"),
            );
        }
        let origin_span = attrs.get("origin").map_or(el.tag_span, |a| a.value_span);
        transitions.push(DraftTransition { origin, destination, origin_span, properties, span: el.tag_span });
    }

    // The machine as a graph.
    let ty_of = |i: usize| states.get(i).and_then(|s| s.as_ref()).map(|s| s.ty);
    let state_elements: Vec<&Element> = root.children.iter().filter(|c| c.name == "state").collect();
    for t in &transitions {
        if let Some(o) = t.origin
            && ty_of(o).is_some_and(StateType::is_end)
        {
            b.error(
                Diagnostic::error(
                    t.origin_span,
                    format!(
                        "the end state `{}` has an outgoing transition",
                        state_names.get(o).map_or("?", |s| s.as_str())
                    ),
                )
                .label("an end state ends the machine"),
            );
        }
    }
    let mut outgoing = vec![0usize; states.len()];
    for t in &transitions {
        if let Some(o) = t.origin {
            outgoing[o] += 1;
        }
    }
    for (i, s) in states.iter().enumerate() {
        if let Some(s) = s
            && !s.ty.is_end()
            && outgoing[i] == 0
        {
            b.error(
                Diagnostic::error(
                    state_elements[i].name_span,
                    format!("state `{}` has no outgoing transition", s.name),
                )
                .label("the machine would stop here")
                .help("add a <transition origin=\"…\"> from it"),
            );
        }
    }
    let has_type = |t: StateType| states.iter().flatten().any(|s| s.ty == t);
    let types_known = states.iter().all(Option::is_some);
    if types_known && !has_type(StateType::Success) && !states.is_empty() {
        b.error(
            Diagnostic::error(root.name_span, "the machine has no success end state")
                .help("add <state name=\"success_end\" type=\"success\"/>"),
        );
    }
    if types_known && !has_type(StateType::Failure) && !states.is_empty() {
        b.diags.push(
            Diagnostic::warning(root.name_span, "the machine has no failure end state")
                .help("add <state name=\"fail_end\" type=\"failure\"/>: timeouts and hardware failures go there"),
        );
    }
    if object_element.is_none() {
        for span in &object_frames {
            b.error(
                Diagnostic::error(*span, "a trajectory in the object frame, but the action describes no <object>")
                    .help("add an <object> or use frame=\"world\""),
            );
        }
    }
    if let Some(initial) = initial {
        let resolved_edges = || transitions.iter().filter_map(|t| Some((t.origin?, t.destination?)));
        let reach = |blocked: &dyn Fn(usize) -> bool| {
            let mut seen = vec![false; states.len()];
            let mut queue = VecDeque::from([initial]);
            seen[initial] = true;
            while let Some(s) = queue.pop_front() {
                if blocked(s) {
                    continue;
                }
                for (o, d) in resolved_edges() {
                    if o == s && !seen[d] {
                        seen[d] = true;
                        queue.push_back(d);
                    }
                }
            }
            seen
        };
        let all_refs_resolved = transitions.iter().all(|t| t.origin.is_some() && t.destination.is_some());
        if all_refs_resolved {
            let reachable = reach(&|_| false);
            for (i, seen) in reachable.iter().enumerate() {
                if !seen {
                    b.error(
                        Diagnostic::error(
                            state_elements[i].name_span,
                            format!(
                                "state `{}` cannot be reached from the initial state `{}`",
                                state_names.get(i).map_or("?", |s| s.as_str()),
                                state_names.get(initial).map_or("?", |s| s.as_str())
                            ),
                        )
                        .help("add a transition into it, or remove it"),
                    );
                }
            }
            let before_grasp = reach(&|s| ty_of(s) == Some(StateType::Grasp));
            for (i, seen) in before_grasp.iter().enumerate() {
                if *seen && ty_of(i) == Some(StateType::Transport) && reachable[i] {
                    b.diags.push(
                        Diagnostic::warning(
                            state_elements[i].name_span,
                            format!(
                                "transport state `{}` can be entered before any grasp state",
                                state_names.get(i).map_or("?", |s| s.as_str())
                            ),
                        )
                        .label("transport moves the manipulator with an object")
                        .help("use type=\"move\" for motion without an object"),
                    );
                }
            }
        }
    }
    // Transitions that can never fire: an earlier one from the same state
    // needs a subset of their properties, so it always fires first.
    for (j, later) in transitions.iter().enumerate() {
        let Some(o) = later.origin else { continue };
        let props: HashSet<Property> = later.properties.iter().map(|p| p.property).collect();
        if props.is_empty() {
            continue;
        }
        if let Some(earlier) = transitions[..j].iter().find(|e| {
            e.origin == Some(o) && !e.properties.is_empty() && e.properties.iter().all(|p| props.contains(&p.property))
        }) {
            let (l, c) = b.source.line_col(earlier.span.start);
            b.diags.push(
                Diagnostic::warning(later.span, "this transition can never fire")
                    .label(format!("the transition at {l}:{c} needs no more and is checked first"))
                    .help("transitions are checked in document order; reorder them or make this one's properties distinct"),
            );
        }
    }

    let states: Vec<State> = states.into_iter().collect::<Option<_>>()?;
    let transitions: Vec<Transition> = transitions
        .into_iter()
        .map(|t| {
            Some(Transition { origin: t.origin?, destination: t.destination?, properties: t.properties, span: t.span })
        })
        .collect::<Option<_>>()?;
    Some(AbstractMachine {
        name: attrs.get("name").map(|a| a.value.clone()),
        initial: initial?,
        object,
        obstacles,
        states,
        transitions,
        span: root.tag_span,
    })
}
