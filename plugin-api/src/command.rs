//! Actuator commands, typed: what a primitive controller writes each tick
//! and the arbitrator sends to the driver of its actuator. The arm speaks
//! one interface on every platform, the Cartesian [`Twist`] (paper
//! §III-B); a hand speaks its kind's: a parallel gripper's
//! [`GripperCommand`], a multi-finger hand's [`FingersCommand`].

use abi_stable::StableAbi;

/// The arm: it takes [`Command::Twist`].
pub const ARM: &str = "arm";
/// The hand: it takes [`Command::Gripper`] or [`Command::Fingers`], as its
/// kind is.
pub const HAND: &str = "hand";

/// A Cartesian velocity: linear (m/s) and angular (rad/s), in the world frame.
/// The one arm interface every arm speaks (paper §III-B).
#[repr(C)]
#[derive(StableAbi, Debug, Clone, Copy, PartialEq, Default)]
pub struct Twist {
    /// Linear velocity, m/s.
    pub linear: [f64; 3],
    /// Angular velocity, rad/s.
    pub angular: [f64; 3],
}

impl Twist {
    /// No motion.
    pub const ZERO: Twist = Twist { linear: [0.0; 3], angular: [0.0; 3] };

    /// A translation only.
    #[must_use]
    pub const fn linear(linear: [f64; 3]) -> Twist {
        Twist { linear, angular: [0.0; 3] }
    }
}

/// A parallel gripper's command: the jaws move towards `width` at `speed`
/// and push with at most `force` when something stops them.
#[repr(C)]
#[derive(StableAbi, Debug, Clone, Copy, PartialEq, Default)]
pub struct GripperCommand {
    /// The opening between the jaws to move to, m.
    pub width: f64,
    /// Jaw speed, m/s.
    pub speed: f64,
    /// The largest force the jaws push with, N (0: a move without force
    /// control, which stops at whatever blocks it).
    pub force: f64,
}

/// A multi-finger hand's command (a Barrett hand's): the spread and each
/// finger's proximal joint move towards their targets at `speed`, each
/// finger pushing with at most its force.
#[repr(C)]
#[derive(StableAbi, Debug, Clone, Copy, PartialEq, Default)]
pub struct FingersCommand {
    /// The spread of the fingers that turn, rad.
    pub spread: f64,
    /// Each finger's proximal angle, rad.
    pub angles: [f64; 3],
    /// Joint speed, rad/s.
    pub speed: f64,
    /// Each finger's largest force, N.
    pub forces: [f64; 3],
}

/// One command for one actuator.
#[repr(C, u8)]
#[derive(StableAbi, Debug, Clone, Copy, PartialEq, Default)]
pub enum Command {
    /// Nothing new: the actuator keeps its last command (the arbitrator
    /// sends the arm a zero twist instead when no controller moves it).
    #[default]
    None,
    /// The arm's Cartesian velocity.
    Twist(Twist),
    /// A parallel gripper's command.
    Gripper(GripperCommand),
    /// A multi-finger hand's command.
    Fingers(FingersCommand),
}

impl Command {
    /// The twist, if this is one.
    #[inline]
    #[must_use]
    pub fn twist(&self) -> Option<&Twist> {
        match self {
            Command::Twist(t) => Some(t),
            _ => None,
        }
    }

    /// The gripper command, if this is one.
    #[inline]
    #[must_use]
    pub fn gripper(&self) -> Option<&GripperCommand> {
        match self {
            Command::Gripper(g) => Some(g),
            _ => None,
        }
    }

    /// The fingers' command, if this is one.
    #[inline]
    #[must_use]
    pub fn fingers(&self) -> Option<&FingersCommand> {
        match self {
            Command::Fingers(f) => Some(f),
            _ => None,
        }
    }

    /// The variant's name, for messages.
    #[must_use]
    pub fn kind(&self) -> &'static str {
        match self {
            Command::None => "none",
            Command::Twist(_) => "twist",
            Command::Gripper(_) => "gripper",
            Command::Fingers(_) => "fingers",
        }
    }

    /// Whether every number in it is finite.
    #[must_use]
    pub fn is_finite(&self) -> bool {
        let all = |v: &[f64]| v.iter().all(|x| x.is_finite());
        match self {
            Command::None => true,
            Command::Twist(t) => all(&t.linear) && all(&t.angular),
            Command::Gripper(g) => all(&[g.width, g.speed, g.force]),
            Command::Fingers(f) => all(&[f.spread, f.speed]) && all(&f.angles) && all(&f.forces),
        }
    }
}

impl From<Twist> for Command {
    fn from(t: Twist) -> Self {
        Command::Twist(t)
    }
}

impl From<GripperCommand> for Command {
    fn from(g: GripperCommand) -> Self {
        Command::Gripper(g)
    }
}

impl From<FingersCommand> for Command {
    fn from(f: FingersCommand) -> Self {
        Command::Fingers(f)
    }
}
