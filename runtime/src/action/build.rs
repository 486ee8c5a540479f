//! From the XML tree to the abstract machine, checking every element,
//! attribute and value, then the machine as a graph. Every problem is
//! collected; nothing stops at the first.

use std::collections::{HashMap, HashSet, VecDeque};

use super::{
    model::*,
    xml::{Attr, Element},
};
use crate::{
    diagnostic::{Diagnostic, Source, Span},
    suggest::did_you_mean,
};

/// How far from unit length a quaternion may be before it is normalised
/// with a warning (below: silently, as rounding; a hand-typed
/// `0 0 0.7071 0.7071` is 1.5e-5 short).
const QUATERNION_TOLERANCE: f64 = 1e-3;

struct Builder<'a> {
    source: &'a Source,
    diags: Vec<Diagnostic>,
}

/// Whether `s` is a name: ASCII letters, digits, `_`, `-` and `.`, starting
/// with a letter or `_`. Every such name is an XML NCName, so the SCXML
/// export writes it as it is wherever SCXML wants an ID, IDREF or NMTOKEN.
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
    fn attrs<'e, 'a>(
        &mut self,
        el: &'e Element<'a>,
        allowed: &'static [&'static str],
        required: &[&str],
    ) -> Attrs<'e, 'a> {
        let mut found = Attrs { allowed, found: [None; MAX_ATTRS] };
        for a in &el.attrs {
            match allowed.iter().position(|&n| n == a.name) {
                Some(i) => found.found[i] = Some(a),
                None => {
                    let help = did_you_mean(a.name, allowed).unwrap_or_else(|| {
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
            if found.get(r).is_none() {
                self.error(
                    Diagnostic::error(el.name_span, format!("<{}> needs a `{r}` attribute", el.name))
                        .help(format!("write <{} {r}=\"…\">", el.name)),
                );
            }
        }
        found
    }

    /// Reports child elements not in `allowed`, and text where none belongs.
    fn children(&mut self, el: &Element<'_>, allowed: &[&str], text_allowed: bool) {
        for c in &el.children {
            if !allowed.contains(&c.name) {
                let help = did_you_mean(c.name, allowed).unwrap_or_else(|| {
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
    fn one<'e, 'a>(&mut self, el: &'e Element<'a>, name: &str, required: bool) -> Option<&'e Element<'a>> {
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
    fn numbers<const N: usize>(&mut self, el: &Element<'_>, what: &str) -> Option<[f64; N]> {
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

    fn quaternion(&mut self, el: &Element<'_>) -> Option<[f64; 4]> {
        let q = self.numbers::<4>(el, "an orientation")?;
        // Scaled first, so that huge components do not overflow the norm.
        let scale = q.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let norm = if scale > 0.0 { scale * q.iter().map(|v| (v / scale).powi(2)).sum::<f64>().sqrt() } else { 0.0 };
        if scale == 0.0 || !norm.is_finite() {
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

    fn positive<const N: usize>(&mut self, el: &Element<'_>, what: &str) -> Option<[f64; N]> {
        let v = self.numbers::<N>(el, what)?;
        if v.iter().any(|&x| x <= 0.0) {
            self.error(Diagnostic::error(el.text_or_tag_span(), format!("{what} must be positive")));
            return None;
        }
        Some(v)
    }

    fn pose(&mut self, el: &Element<'_>) -> Option<Pose> {
        self.attrs(el, &[], &[]);
        self.children(el, &["position", "orientation"], false);
        let position = self.one(el, "position", true).and_then(|p| self.numbers::<3>(p, "a position"));
        let orientation = match self.one(el, "orientation", false) {
            Some(o) => Some(self.quaternion(o)?),
            None => None,
        };
        Some(Pose { position: position?, orientation: orientation.unwrap_or([0.0, 0.0, 0.0, 1.0]) })
    }

    fn named(&mut self, el: &Element<'_>, attrs: &Attrs<'_, '_>, what: &str) -> Option<String> {
        let a = attrs.get("name")?;
        if !is_identifier(&a.value) {
            let fixed: String = a.value.trim().chars().map(|c| if c.is_whitespace() { '_' } else { c }).collect();
            self.error(
                Diagnostic::error(a.value_span, format!("{what} name `{}` is not a valid name", a.value))
                    .label("names are letters, digits, `_`, `-` and `.`, starting with a letter or `_`")
                    .maybe_help(is_identifier(&fixed).then(|| format!("write `{fixed}`"))),
            );
            let _ = el;
            return Some(a.value.to_string());
        }
        Some(a.value.to_string())
    }

    fn object(&mut self, el: &Element<'_>) -> Option<ObjectBelief> {
        let attrs = self.attrs(el, &["name"], &["name"]);
        self.children(el, &["pose", "mass", "size"], false);
        let name = self.named(el, &attrs, "object");
        let pose = self.one(el, "pose", true).and_then(|p| self.pose(p));
        let mass = self.one(el, "mass", true).and_then(|m| self.positive::<1>(m, "the object's mass (kg)"));
        let size = self.one(el, "size", true).and_then(|s| self.positive::<3>(s, "the object's size (m)"));
        Some(ObjectBelief { name: name?, pose: pose?, mass: mass?[0], size: size?, span: el.tag_span })
    }

    fn obstacle(&mut self, el: &Element<'_>) -> Option<Obstacle> {
        let attrs = self.attrs(el, &["name"], &["name"]);
        self.children(el, &["pose", "size"], false);
        let name = self.named(el, &attrs, "obstacle");
        let pose = self.one(el, "pose", true).and_then(|p| self.pose(p));
        let size = self.one(el, "size", true).and_then(|s| self.positive::<3>(s, "an obstacle's size (m)"));
        Some(Obstacle { name: name?, pose: pose?, size: size?, span: el.tag_span })
    }

    /// A state's `type`, one of the six.
    fn state_type(&mut self, attrs: &Attrs<'_, '_>) -> Option<StateType> {
        let a = attrs.get("type")?;
        let found = StateType::from_name(&a.value);
        if found.is_none() {
            let all: Vec<&str> = StateType::ALL.iter().map(|t| t.name()).collect();
            self.error(
                Diagnostic::error(a.value_span, format!("unknown state type `{}`", a.value))
                    .help(did_you_mean(&a.value, &all).unwrap_or_else(|| format!("the types are {}", all.join(", ")))),
            );
        }
        found
    }

    /// A `<movement>`: `free` or `guarded`.
    fn movement(&mut self, m: &Element<'_>) -> Option<Movement> {
        self.attrs(m, &[], &[]);
        self.children(m, &[], true);
        let v = m.text.trim();
        let found = Movement::from_name(v);
        if found.is_none() {
            self.error(Diagnostic::error(m.text_or_tag_span(), format!("unknown movement `{v}`")).help(
                did_you_mean(v, ["free", "guarded"]).unwrap_or_else(|| "movement is `free` or `guarded`".to_owned()),
            ));
        }
        found
    }

    /// A `<hand_shape>`: a name (the manifest maps it); a near miss of a
    /// seed hand shape is a warning.
    fn hand_shape(&mut self, h: &Element<'_>) -> Option<String> {
        self.attrs(h, &[], &[]);
        self.children(h, &[], true);
        let v = h.text.trim();
        if !is_identifier(v) {
            self.error(
                Diagnostic::error(h.text_or_tag_span(), format!("`{v}` is not a hand shape name"))
                    .help(format!("the seed hand shapes are {}", SEED_HAND_SHAPES.join(", "))),
            );
            return None;
        }
        if !SEED_HAND_SHAPES.contains(&v)
            && let Some(help) = did_you_mean(v, SEED_HAND_SHAPES)
        {
            self.diags.push(
                Diagnostic::warning(h.text_or_tag_span(), format!("hand shape `{v}` is not in the seed vocabulary"))
                    .help(help),
            );
        }
        Some(v.to_owned())
    }

    /// An end state has no movement, hand shape or trajectory; a working
    /// state has a movement and a hand shape. Whether `el` (`shown`) does.
    fn state_has_the_parts_of_its_type(&mut self, el: &Element<'_>, ty: StateType, shown: &str) -> bool {
        let mut ok = true;
        if ty.is_end() {
            for part in ["movement", "hand_shape", "trajectory"] {
                if let Some(p) = el.children.iter().find(|c| c.name == part) {
                    ok = false;
                    self.error(
                        Diagnostic::error(p.name_span, format!("the end state `{shown}` has a <{part}>"))
                            .label("an end state runs nothing")
                            .help("remove it"),
                    );
                }
            }
        } else {
            for (part, what) in [("movement", "free or guarded"), ("hand_shape", "e.g. open, pinch_grasp")] {
                if !el.children.iter().any(|c| c.name == part) {
                    ok = false;
                    self.error(Diagnostic::error(
                        el.name_span,
                        format!("state `{shown}` ({}) needs a <{part}> ({what})", ty.name()),
                    ));
                }
            }
        }
        ok
    }

    fn trajectory(&mut self, el: &Element<'_>) -> (Option<Trajectory>, Option<Span>) {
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
                        did_you_mean(&a.value, ["world", "object"])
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
            match c.name {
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

/// Most attributes an element of the format has.
const MAX_ATTRS: usize = 4;

/// The known attributes of one element, looked up by name (no allocation).
struct Attrs<'e, 'a> {
    allowed: &'static [&'static str],
    found: [Option<&'e Attr<'a>>; MAX_ATTRS],
}

impl<'e, 'a> Attrs<'e, 'a> {
    fn get(&self, name: &str) -> Option<&'e Attr<'a>> {
        self.allowed.iter().position(|&n| n == name).and_then(|i| self.found[i])
    }
}

/// Reference to a state by name, resolved once every state is known.
struct NameRef {
    name: String,
    span: Span,
}

struct DraftTransition {
    origin: Option<NameRef>,
    destination: Option<NameRef>,
    properties: Vec<PropertyUse>,
    span: Span,
}

/// Builds the machine while the XML is read: each top-level element is
/// checked as soon as it closes, then dropped, so the working set stays one
/// state's worth of tree however long the file (the checks scale linearly).
/// The graph checks run at the end, on the compact model.
pub struct MachineBuilder<'s> {
    b: Builder<'s>,
    root_ok: bool,
    root_span: Span,
    root_name_span: Span,
    name: Option<String>,
    initial: Option<NameRef>,
    object_span: Option<Span>,
    object: Option<ObjectBelief>,
    world_names: HashMap<String, Span>,
    obstacles: Vec<Obstacle>,
    states: Vec<Option<State>>,
    names: Vec<Option<String>>,
    /// Each state's start tag and name span.
    state_spans: Vec<(Span, Span)>,
    index: HashMap<String, usize>,
    object_frames: Vec<Span>,
    transitions: Vec<DraftTransition>,
}

impl<'s> MachineBuilder<'s> {
    /// A builder reporting against `source`.
    pub fn new(source: &'s Source) -> Self {
        Self {
            b: Builder { source, diags: Vec::new() },
            root_ok: false,
            root_span: Span::at(0),
            root_name_span: Span::at(0),
            name: None,
            initial: None,
            object_span: None,
            object: None,
            world_names: HashMap::new(),
            obstacles: Vec::new(),
            states: Vec::new(),
            names: Vec::new(),
            state_spans: Vec::new(),
            index: HashMap::new(),
            object_frames: Vec::new(),
            transitions: Vec::new(),
        }
    }

    /// The root element's start tag (its children come through [`Self::child`]).
    pub fn root(&mut self, root: &Element<'_>) {
        let b = &mut self.b;
        self.root_span = root.tag_span;
        self.root_name_span = root.name_span;
        if root.name != "statemachine" {
            b.error(
                Diagnostic::error(root.name_span, format!("the root element is <{}>, not <statemachine>", root.name))
                    .maybe_help(did_you_mean(root.name, ["statemachine"])),
            );
            return;
        }
        self.root_ok = true;
        let attrs = b.attrs(root, &["name", "initial"], &[]);
        // The action's name follows the rule of state names (`grasp_and_lift`,
        // not `grasp and lift`): it is an identifier, and it stays one name
        // everywhere it appears (the SCXML export's `name`, an NMTOKEN; the
        // embodied machine's `action`). Exporting a mangled token beside the
        // original would give the action a second name that statechart tools
        // show and nobody wrote, and map `grasp and lift` and `grasp_and_lift`
        // to the same one; one error with the fix, once, is simpler.
        self.name = b.named(root, &attrs, "action");
        self.initial = attrs.get("initial").map(|a| NameRef { name: a.value.to_string(), span: a.value_span });
    }

    /// One closed child element of the root.
    pub fn child(&mut self, el: Element<'_>) {
        if !self.root_ok {
            return;
        }
        const TOP: [&str; 4] = ["object", "obstacle", "state", "transition"];
        match el.name {
            "object" => self.object(&el),
            "obstacle" => self.obstacle(&el),
            "state" => self.state(&el),
            "transition" => self.transition(&el),
            other => {
                let help = did_you_mean(other, TOP)
                    .unwrap_or_else(|| format!("<statemachine> holds: {}", TOP.map(|t| format!("<{t}>")).join(", ")));
                self.b.error(
                    Diagnostic::error(el.name_span, format!("unknown element <{other}> in <statemachine>")).help(help),
                );
            }
        }
    }

    fn object(&mut self, el: &Element<'_>) {
        if let Some(first) = self.object_span {
            let (l, c) = self.b.source.line_col(first.start);
            self.b.error(
                Diagnostic::error(el.name_span, "a second <object> in <statemachine>")
                    .label(format!("the first is at {l}:{c}"))
                    .help("an action describes the one object it manipulates"),
            );
            return;
        }
        self.object_span = Some(el.tag_span);
        if let Some(o) = self.b.object(el) {
            self.world_name(&o.name, o.span);
            self.object = Some(o);
        }
    }

    fn world_name(&mut self, name: &str, span: Span) {
        if let Some(first) = self.world_names.get(name) {
            let (l, c) = self.b.source.line_col(first.start);
            self.b.error(
                Diagnostic::error(span, format!("a second thing named `{name}` in the world"))
                    .label(format!("the first is at {l}:{c}")),
            );
        } else {
            self.world_names.insert(name.to_owned(), span);
        }
    }

    fn obstacle(&mut self, el: &Element<'_>) {
        if let Some(o) = self.b.obstacle(el) {
            self.world_name(&o.name, o.span);
            self.obstacles.push(o);
        }
    }

    fn state(&mut self, el: &Element<'_>) {
        let b = &mut self.b;
        let attrs = b.attrs(el, &["name", "type"], &["name", "type"]);
        b.children(el, &["movement", "hand_shape", "trajectory"], false);
        let name = b.named(el, &attrs, "state");
        let ty = b.state_type(&attrs);
        let movement = b.one(el, "movement", false).and_then(|m| b.movement(m));
        let hand_shape = b.one(el, "hand_shape", false).and_then(|h| b.hand_shape(h));
        let trajectory = match b.one(el, "trajectory", false) {
            Some(t) => {
                let (traj, object_frame) = b.trajectory(t);
                self.object_frames.extend(object_frame);
                traj.map(Some)
            }
            None => Some(None),
        };
        let state_ok = ty.is_none_or(|t| b.state_has_the_parts_of_its_type(el, t, name.as_deref().unwrap_or("?")));
        if let Some(n) = &name {
            self.index_state_name(n, &attrs, el);
        }
        let state = match (name.clone(), ty, trajectory) {
            (Some(name), Some(ty), Some(trajectory)) if state_ok => {
                Some(State { name, ty, movement, hand_shape, trajectory, span: el.tag_span })
            }
            _ => None,
        };
        self.names.push(name);
        self.states.push(state);
        self.state_spans.push((el.tag_span, el.name_span));
    }

    /// Makes state `n` (the next one) known by its name; a second state of
    /// one name is an error.
    fn index_state_name(&mut self, n: &str, attrs: &Attrs<'_, '_>, el: &Element<'_>) {
        let i = self.states.len();
        if let Some(&first) = self.index.get(n) {
            let (l, c) = self.b.source.line_col(self.state_spans[first].0.start);
            let at = attrs.get("name").map_or(el.name_span, |a| a.value_span);
            self.b.error(
                Diagnostic::error(at, format!("a second state named `{n}`"))
                    .label(format!("the first is at {l}:{c}"))
                    .help("state names are unique"),
            );
        } else {
            // A name with blanks is reported above; let references to its
            // underscored form resolve, so one typo gives one error.
            if n.contains(char::is_whitespace) {
                let fixed: String = n.chars().map(|c| if c.is_whitespace() { '_' } else { c }).collect();
                self.index.entry(fixed).or_insert(i);
            }
            self.index.insert(n.to_owned(), i);
        }
    }

    fn transition(&mut self, el: &Element<'_>) {
        let b = &mut self.b;
        let attrs = b.attrs(el, &["origin", "destination"], &["origin", "destination"]);
        b.children(el, &Property::ALL.map(Property::name), false);
        let reference = |name: &str| attrs.get(name).map(|a| NameRef { name: a.value.to_string(), span: a.value_span });
        let (origin, destination) = (reference("origin"), reference("destination"));
        let mut properties: Vec<PropertyUse> = Vec::new();
        for p in &el.children {
            let Some(property) = Property::from_name(p.name) else { continue };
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
        self.transitions.push(DraftTransition { origin, destination, properties, span: el.tag_span });
    }

    fn resolve(&mut self, r: &NameRef, role: &str) -> Option<usize> {
        if let Some(&i) = self.index.get(&r.name) {
            return Some(i);
        }
        let names: Vec<&str> = self.names.iter().flatten().map(String::as_str).collect();
        let help = did_you_mean(&r.name, &names);
        self.b.error(Diagnostic::error(r.span, format!("{role} `{}` names no state", r.name)).maybe_help(help));
        None
    }

    /// Ends the build with the root element (its own text; its children have
    /// all been given): runs the graph checks and returns the machine when
    /// there is no error, with every diagnostic in source order.
    pub fn finish(mut self, root: &Element<'_>) -> (Option<AbstractMachine>, Vec<Diagnostic>) {
        let machine = if self.root_ok {
            self.b.children(root, &[], false);
            self.graph()
        } else {
            None
        };
        let mut diags = self.b.diags;
        diags.sort_by_key(|d| (d.span.start, d.severity));
        let machine = if diags.iter().any(|d| d.severity == super::Severity::Error) { None } else { machine };
        (machine, diags)
    }

    fn graph(&mut self) -> Option<AbstractMachine> {
        let n = self.states.len();
        if n == 0 {
            self.b.error(Diagnostic::error(self.root_name_span, "the machine has no <state>"));
        }
        let initial = match self.initial.take() {
            Some(r) => self.resolve(&r, "the initial state"),
            None => (n > 0).then_some(0),
        };
        let drafts = std::mem::take(&mut self.transitions);
        let edges: Vec<Edge> = drafts
            .iter()
            .map(|t| {
                let o = t.origin.as_ref().and_then(|r| self.resolve(r, "origin"));
                let d = t.destination.as_ref().and_then(|r| self.resolve(r, "destination"));
                (o, d)
            })
            .collect();
        self.check_every_state_has_the_right_way_out(&drafts, &edges);
        self.check_end_states_exist();
        if self.object_span.is_none() {
            self.check_object_free_states();
        }
        if let Some(initial) = initial
            && edges.iter().all(|(o, d)| o.is_some() && d.is_some())
        {
            self.check_reachability(initial, &edges);
        }
        self.check_every_transition_can_fire(&drafts, &edges);

        let states: Vec<State> = std::mem::take(&mut self.states).into_iter().collect::<Option<_>>()?;
        let transitions: Vec<Transition> = drafts
            .into_iter()
            .zip(edges)
            .map(|(t, (o, d))| Some(Transition { origin: o?, destination: d?, properties: t.properties, span: t.span }))
            .collect::<Option<_>>()?;
        Some(AbstractMachine {
            name: self.name.take(),
            initial: initial?,
            object: self.object.take(),
            obstacles: std::mem::take(&mut self.obstacles),
            states,
            transitions,
            span: self.root_span,
        })
    }

    /// The name of state `i` (`?` if it has none).
    fn name_of(&self, i: usize) -> &str {
        self.names.get(i).and_then(|n| n.as_deref()).unwrap_or("?")
    }

    /// The type of state `i`, if it is known.
    fn ty_of(&self, i: usize) -> Option<StateType> {
        self.states.get(i).and_then(|s| s.as_ref()).map(|s| s.ty)
    }

    /// An end state has no outgoing transition; every other state has one.
    fn check_every_state_has_the_right_way_out(&mut self, drafts: &[DraftTransition], edges: &[Edge]) {
        let mut outgoing = vec![0usize; self.states.len()];
        for (t, &(o, _)) in drafts.iter().zip(edges) {
            let Some(o) = o else { continue };
            outgoing[o] += 1;
            if self.ty_of(o).is_some_and(StateType::is_end) {
                let span = t.origin.as_ref().map_or(t.span, |r| r.span);
                let message = format!("the end state `{}` has an outgoing transition", self.name_of(o));
                self.b.error(Diagnostic::error(span, message).label("an end state ends the machine"));
            }
        }
        for (i, s) in self.states.iter().enumerate() {
            if let Some(s) = s
                && !s.ty.is_end()
                && outgoing[i] == 0
            {
                self.b.error(
                    Diagnostic::error(self.state_spans[i].1, format!("state `{}` has no outgoing transition", s.name))
                        .label("the machine would stop here")
                        .help("add a <transition origin=\"…\"> from it"),
                );
            }
        }
    }

    /// A success end state is needed; a missing failure end state is a warning.
    fn check_end_states_exist(&mut self) {
        let types_known = self.states.iter().all(Option::is_some);
        if !types_known || self.states.is_empty() {
            return;
        }
        let has_type = |t: StateType| self.states.iter().flatten().any(|s| s.ty == t);
        let (success, failure) = (has_type(StateType::Success), has_type(StateType::Failure));
        if !success {
            self.b.error(
                Diagnostic::error(self.root_name_span, "the machine has no success end state")
                    .help("add <state name=\"success_end\" type=\"success\"/>"),
            );
        }
        if !failure {
            self.b.diags.push(
                Diagnostic::warning(self.root_name_span, "the machine has no failure end state")
                    .help("add <state name=\"fail_end\" type=\"failure\"/>: timeouts and hardware failures go there"),
            );
        }
    }

    /// In an action without an `<object>`: grasp and transport states are
    /// warned about, trajectories in the object frame refused.
    fn check_object_free_states(&mut self) {
        for (i, s) in self.states.iter().enumerate() {
            if let Some(s) = s
                && matches!(s.ty, StateType::Grasp | StateType::Transport)
            {
                self.b.diags.push(
                    Diagnostic::warning(
                        self.state_spans[i].1,
                        format!("{} state `{}` in an action without an <object>", s.ty.name(), s.name),
                    )
                    .label("platforms derive grip forces from the object's believed mass")
                    .help("describe the object: <object name=\"…\"> with its pose, mass and size"),
                );
            }
        }
        for span in &self.object_frames {
            self.b.error(
                Diagnostic::error(*span, "a trajectory in the object frame, but the action describes no <object>")
                    .help("add an <object> or use frame=\"world\""),
            );
        }
    }

    /// Every state can be reached from `initial`, and no transport state
    /// before a grasp state (a warning). `edges` are all resolved.
    fn check_reachability(&mut self, initial: usize, edges: &[Edge]) {
        let n = self.states.len();
        let mut successors: Vec<Vec<usize>> = vec![Vec::new(); n];
        for &(o, d) in edges {
            if let (Some(o), Some(d)) = (o, d) {
                successors[o].push(d);
            }
        }
        // The implicit timeout and hardware_failure transitions lead every
        // working state to the (first) failure end state.
        if let Some(failure) = (0..n).find(|&i| self.ty_of(i) == Some(StateType::Failure)) {
            for (i, next) in successors.iter_mut().enumerate() {
                if self.ty_of(i).is_some_and(|t| !t.is_end()) {
                    next.push(failure);
                }
            }
        }
        let reachable = reach(&successors, initial, |_| false);
        for (i, seen) in reachable.iter().enumerate() {
            if !seen {
                let message = format!(
                    "state `{}` cannot be reached from the initial state `{}`",
                    self.name_of(i),
                    self.name_of(initial)
                );
                self.b.error(
                    Diagnostic::error(self.state_spans[i].1, message).help("add a transition into it, or remove it"),
                );
            }
        }
        let before_grasp = reach(&successors, initial, |s| self.ty_of(s) == Some(StateType::Grasp));
        for (i, seen) in before_grasp.iter().enumerate() {
            if *seen && self.ty_of(i) == Some(StateType::Transport) {
                let message = format!("transport state `{}` can be entered before any grasp state", self.name_of(i));
                self.b.diags.push(
                    Diagnostic::warning(self.state_spans[i].1, message)
                        .label("transport moves the manipulator with an object")
                        .help("use type=\"move\" for motion without an object"),
                );
            }
        }
    }

    /// Transitions that can never fire: an earlier one from the same state
    /// needs a subset of their properties, so it always fires first (warnings).
    fn check_every_transition_can_fire(&mut self, drafts: &[DraftTransition], edges: &[Edge]) {
        let mut by_origin: Vec<Vec<&DraftTransition>> = vec![Vec::new(); self.states.len()];
        for (t, &(o, _)) in drafts.iter().zip(edges) {
            if let Some(o) = o {
                by_origin[o].push(t);
            }
        }
        for from_one_state in &by_origin {
            for (j, later) in from_one_state.iter().enumerate() {
                let Some(earlier) = shadowing(&from_one_state[..j], later) else { continue };
                let (l, c) = self.b.source.line_col(earlier.span.start);
                self.b.diags.push(
                    Diagnostic::warning(later.span, "this transition can never fire")
                        .label(format!("the transition at {l}:{c} needs no more and is checked first"))
                        .help("transitions are checked in document order; reorder them or make this one's properties distinct"),
                );
            }
        }
    }
}

/// A transition's origin and destination, where they resolve.
type Edge = (Option<usize>, Option<usize>);

/// Which states a breadth-first walk from `initial` reaches, not leaving
/// the states that are `blocked`.
fn reach(successors: &[Vec<usize>], initial: usize, blocked: impl Fn(usize) -> bool) -> Vec<bool> {
    let mut seen = vec![false; successors.len()];
    let mut queue = VecDeque::from([initial]);
    seen[initial] = true;
    while let Some(s) = queue.pop_front() {
        if blocked(s) {
            continue;
        }
        for &d in &successors[s] {
            if !seen[d] {
                seen[d] = true;
                queue.push_back(d);
            }
        }
    }
    seen
}

/// The first of `earlier` (transitions from one state, in document order)
/// that always fires before `later`: it needs no property `later` does not,
/// and, if both wait for a timeout, waits no longer.
fn shadowing<'t>(earlier: &[&'t DraftTransition], later: &DraftTransition) -> Option<&'t DraftTransition> {
    let props: HashSet<Property> = later.properties.iter().map(|p| p.property).collect();
    if props.is_empty() {
        return None;
    }
    let timeout_of =
        |t: &DraftTransition| t.properties.iter().find(|p| p.property == Property::Timeout).map(|p| p.seconds);
    // An earlier timeout only shadows a later one that waits at least as long.
    let waits_no_longer = |e: &DraftTransition| match (timeout_of(e), timeout_of(later)) {
        (Some(a), Some(b)) => a == b || matches!((a, b), (Some(a), Some(b)) if a <= b),
        _ => true,
    };
    earlier.iter().copied().find(|e| {
        !e.properties.is_empty() && e.properties.iter().all(|p| props.contains(&p.property)) && waits_no_longer(e)
    })
}

impl<'a> super::xml::Sink<'a> for MachineBuilder<'_> {
    fn root(&mut self, root: &Element<'a>) {
        MachineBuilder::root(self, root);
    }

    fn child(&mut self, child: Element<'a>) {
        MachineBuilder::child(self, child);
    }
}

#[cfg(test)]
mod tests {
    use super::is_identifier;

    /// XML 1.0 (5th edition) `NameStartChar` without `:`, i.e. an NCName's first character.
    fn ncname_start(c: char) -> bool {
        matches!(c, 'A'..='Z' | '_' | 'a'..='z' | '\u{C0}'..='\u{D6}' | '\u{D8}'..='\u{F6}' | '\u{F8}'..='\u{2FF}'
            | '\u{370}'..='\u{37D}' | '\u{37F}'..='\u{1FFF}' | '\u{200C}'..='\u{200D}' | '\u{2070}'..='\u{218F}'
            | '\u{2C00}'..='\u{2FEF}' | '\u{3001}'..='\u{D7FF}' | '\u{F900}'..='\u{FDCF}' | '\u{FDF0}'..='\u{FFFD}'
            | '\u{10000}'..='\u{EFFFF}')
    }

    /// XML 1.0 `NameChar` without `:`.
    fn ncname_char(c: char) -> bool {
        ncname_start(c)
            || matches!(c, '-' | '.' | '0'..='9' | '\u{B7}' | '\u{300}'..='\u{36F}' | '\u{203F}'..='\u{2040}')
    }

    /// Every name validation accepts is an NCName, so valid as an SCXML
    /// `id`, in `initial`/`target` and as the document's `name` (an
    /// NMTOKEN, which NCNames are too): checked for every character, first
    /// and later.
    #[test]
    fn every_accepted_name_is_an_xml_ncname() {
        for c in (0..=0x10FFFF).filter_map(char::from_u32) {
            if is_identifier(&c.to_string()) {
                assert!(ncname_start(c), "{c:?} starts a name but not an NCName");
            }
            if is_identifier(&format!("a{c}")) {
                assert!(ncname_char(c), "{c:?} is in a name but not in an NCName");
            }
        }
        assert!(!is_identifier("grasp and lift"));
    }
}
