//! The abstract machine: the paper's hardware-independent action, as data.
//! Every node keeps its source span so later stages (translation) can point
//! at it too.

use crate::diagnostic::Span;

/// A pose: position (m) and unit quaternion `[x, y, z, w]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Position, m.
    pub position: [f64; 3],
    /// Orientation, unit quaternion `[x, y, z, w]`.
    pub orientation: [f64; 4],
}

/// What the action believes of the object it manipulates.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectBelief {
    /// The object's name (a scenario's object of the same name is its truth).
    pub name: String,
    /// Its pose in the world; the `object` frame of trajectories.
    pub pose: Pose,
    /// Its believed mass, kg.
    pub mass: f64,
    /// Its bounding box, m.
    pub size: [f64; 3],
    /// The `<object>` element.
    pub span: Span,
}

/// An obstacle of the action's world (a box).
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacle {
    /// Its name.
    pub name: String,
    /// Its centre's pose.
    pub pose: Pose,
    /// Its size, m.
    pub size: [f64; 3],
    /// The `<obstacle>` element.
    pub span: Span,
}

/// The state types of the paper (§III-A): what the manipulator does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StateType {
    /// Move the manipulator without an object.
    Move,
    /// Move the manipulator with an object.
    Transport,
    /// Grasp the object.
    Grasp,
    /// Release the object.
    Release,
    /// The success end state.
    Success,
    /// The failure end state.
    Failure,
}

impl StateType {
    /// Every type, in the paper's order.
    pub const ALL: [StateType; 6] = [
        StateType::Move,
        StateType::Transport,
        StateType::Grasp,
        StateType::Release,
        StateType::Success,
        StateType::Failure,
    ];

    /// The XML name.
    pub fn name(self) -> &'static str {
        match self {
            StateType::Move => "move",
            StateType::Transport => "transport",
            StateType::Grasp => "grasp",
            StateType::Release => "release",
            StateType::Success => "success",
            StateType::Failure => "failure",
        }
    }

    /// The type named `s`.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == s)
    }

    /// Whether this is an end state (success or failure).
    pub fn is_end(self) -> bool {
        matches!(self, StateType::Success | StateType::Failure)
    }
}

/// Whether contact is expected during a motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Movement {
    /// No contact expected: contact is a collision.
    Free,
    /// Slower; stops on contact, which ends the motion as done.
    Guarded,
}

impl Movement {
    /// Both values.
    pub const ALL: [Movement; 2] = [Movement::Free, Movement::Guarded];

    /// The XML name.
    pub fn name(self) -> &'static str {
        match self {
            Movement::Free => "free",
            Movement::Guarded => "guarded",
        }
    }

    /// The movement named `s`.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == s)
    }
}

/// The frame trajectory positions are given in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Frame {
    /// World coordinates.
    #[default]
    World,
    /// Relative to the object's pose as the action states it (`0 0 0` is its centre).
    Object,
}

impl Frame {
    /// The XML name.
    pub fn name(self) -> &'static str {
        match self {
            Frame::World => "world",
            Frame::Object => "object",
        }
    }
}

/// One waypoint of a trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct Waypoint {
    /// Where the hand's grasp centre goes, m.
    pub position: [f64; 3],
    /// The hand's grasp-frame orientation; `None` keeps the current one.
    pub orientation: Option<[f64; 4]>,
    /// The waypoint's `<position>` (or `<waypoint>`) element.
    pub span: Span,
}

/// A trajectory: waypoints reached in straight lines.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// The frame of the waypoints.
    pub frame: Frame,
    /// The waypoints, at least one.
    pub waypoints: Vec<Waypoint>,
    /// The `<trajectory>` element.
    pub span: Span,
}

/// One state of the abstract machine.
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    /// Its unique name.
    pub name: String,
    /// Its type.
    pub ty: StateType,
    /// Free or guarded motion (`None` only for end states).
    pub movement: Option<Movement>,
    /// The abstract hand shape (`None` only for end states).
    pub hand_shape: Option<String>,
    /// Where the arm goes; `None` keeps it where it is.
    pub trajectory: Option<Trajectory>,
    /// The `<state>` start tag.
    pub span: Span,
}

/// The eight transition properties of the paper's Table I.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Property {
    /// The state's controllers reached their targets.
    Success,
    /// The grasp is stable.
    GraspStable,
    /// The grasp was lost (the object slips or fell).
    GraspLost,
    /// The fingers touch something.
    FingerContact,
    /// The fingers lost their contact.
    FingerContactLost,
    /// The state lasted too long.
    Timeout,
    /// Unexpected contact of the arm or hand.
    Collision,
    /// A device failed or went silent.
    HardwareFailure,
}

impl Property {
    /// All eight, in Table I's order.
    pub const ALL: [Property; 8] = [
        Property::Success,
        Property::GraspStable,
        Property::GraspLost,
        Property::FingerContact,
        Property::FingerContactLost,
        Property::Timeout,
        Property::Collision,
        Property::HardwareFailure,
    ];

    /// The XML element name.
    pub fn name(self) -> &'static str {
        match self {
            Property::Success => "success",
            Property::GraspStable => "grasp_stable",
            Property::GraspLost => "grasp_lost",
            Property::FingerContact => "finger_contact",
            Property::FingerContactLost => "finger_contact_lost",
            Property::Timeout => "timeout",
            Property::Collision => "collision",
            Property::HardwareFailure => "hardware_failure",
        }
    }

    /// The property named `s`.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == s)
    }
}

/// One property of a transition.
#[derive(Debug, Clone, PartialEq)]
pub struct PropertyUse {
    /// Which property.
    pub property: Property,
    /// For `timeout`: the seconds written, or `None` for the manifest's default.
    pub seconds: Option<f64>,
    /// The property's element.
    pub span: Span,
}

/// A transition: it fires when all its properties hold at once.
#[derive(Debug, Clone, PartialEq)]
pub struct Transition {
    /// Index of the origin state.
    pub origin: usize,
    /// Index of the destination state.
    pub destination: usize,
    /// Its properties, in document order (a conjunction).
    pub properties: Vec<PropertyUse>,
    /// The `<transition>` start tag.
    pub span: Span,
}

/// A validated abstract machine.
#[derive(Debug, Clone, PartialEq)]
pub struct AbstractMachine {
    /// The machine's name (`<statemachine name=…>`), if given.
    pub name: Option<String>,
    /// Index of the initial state.
    pub initial: usize,
    /// The object the action manipulates, if any.
    pub object: Option<ObjectBelief>,
    /// The action's obstacles.
    pub obstacles: Vec<Obstacle>,
    /// The states, in document order.
    pub states: Vec<State>,
    /// The transitions, in document order.
    pub transitions: Vec<Transition>,
    /// The `<statemachine>` start tag.
    pub span: Span,
}

impl AbstractMachine {
    /// The index of the state named `name`.
    pub fn state_index(&self, name: &str) -> Option<usize> {
        self.states.iter().position(|s| s.name == name)
    }

    /// The transitions leaving state `i`, in document (= checking) order.
    pub fn outgoing(&self, i: usize) -> impl Iterator<Item = &Transition> {
        self.transitions.iter().filter(move |t| t.origin == i)
    }

    /// Whether state `i` gets the implicit transition on `property`
    /// ([`Property::HardwareFailure`] or [`Property::Timeout`]) to
    /// [`Self::implicit_failure_end`]: it is a working state and has no
    /// transition of its own on that property alone. A conjunction of the
    /// property with others does not replace the implicit one, or the
    /// property alone would lead nowhere. Translation adds the implicit
    /// `hardware_failure` transition before the state's own and the implicit
    /// `timeout` after them (checked first and last); the SCXML export does
    /// the same.
    ///
    /// Each call looks at every transition; for all states at once, give
    /// [`Self::outgoing_by_state`]'s lists to [`gets_implicit_from`].
    pub fn gets_implicit(&self, i: usize, property: Property) -> bool {
        let outgoing: Vec<&Transition> = self.outgoing(i).collect();
        gets_implicit_from(&self.states[i], &outgoing, property)
    }

    /// Every state's outgoing transitions, in document order, in one pass.
    pub fn outgoing_by_state(&self) -> Vec<Vec<&Transition>> {
        let mut out = vec![Vec::new(); self.states.len()];
        for t in &self.transitions {
            out[t.origin].push(t);
        }
        out
    }

    /// The failure end state the implicit transitions lead to: the first
    /// failure end state of the document, or, when there is none, one that
    /// translation (and the SCXML export) adds, named [`IMPLICIT_FAILURE`]
    /// with `_` appended while a state has that name.
    pub fn implicit_failure_end(&self) -> FailureEnd {
        match self.states.iter().find(|s| s.ty == StateType::Failure) {
            Some(s) => FailureEnd { name: s.name.clone(), added: false },
            None => {
                let mut name = IMPLICIT_FAILURE.to_owned();
                while self.state_index(&name).is_some() {
                    name.push('_');
                }
                FailureEnd { name, added: true }
            }
        }
    }
}

/// [`AbstractMachine::gets_implicit`] for `state`, whose outgoing
/// transitions are `outgoing`.
pub fn gets_implicit_from(state: &State, outgoing: &[&Transition], property: Property) -> bool {
    !state.ty.is_end() && !outgoing.iter().any(|t| t.properties.len() == 1 && t.properties[0].property == property)
}

/// The name of the failure end state added for the implicit transitions of
/// an action that has none.
pub const IMPLICIT_FAILURE: &str = "implicit_failure_end";

/// Where the implicit `timeout` and `hardware_failure` transitions lead
/// ([`AbstractMachine::implicit_failure_end`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FailureEnd {
    /// The state's name.
    pub name: String,
    /// Whether it is added (the action has no failure end state of its own).
    pub added: bool,
}

/// The seed hand-shape vocabulary every seed platform maps (DESIGN.md).
pub const SEED_HAND_SHAPES: [&str; 6] =
    ["open", "closed", "pinch_grasp_preshape", "pinch_grasp", "power_grasp_preshape", "power_grasp"];
