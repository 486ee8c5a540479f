//! The Franka Hand's primitive controllers. Each writes a
//! [`GripperCommand`]: with `force` 0 libfranka's `move(width, speed)`, with a
//! force its `grasp(width, speed, force, ε)` (`panda.sim`'s module docs).
//!
//! **The grasp's width and ε window.** The action believes the object's
//! bounding box; the fingers close along the grasp frame's y, so the grasp's
//! `width` is the belief's y size. A bounding box is an upper bound on what
//! the fingers meet (the salt container, 40 mm, stands for a believed 50 mm
//! bottle), so the window reaches far below the width and a little above
//! it: ε_inner = half the believed width, ε_outer = 5 mm (libfranka's
//! default; an object wider than believed would not fit the preshape
//! anyway). The command cannot carry ε (a kit gap: `GripperCommand` has no
//! field for it), so the window is `panda.sim`'s `epsilon_inner` /
//! `epsilon_outer`, set in the manifest to this rule for the seed objects'
//! 50 mm belief (25 mm and 5 mm); [`epsilon_window`] is the rule, and
//! `franka_hand.grasp` refuses a belief whose window the manifest's does not
//! cover (its `epsilon_inner` attribute is the driver's).

use eima_plugin_api::{
    Attributes, ChannelId, Command, Component, GripperCommand, HAND, Input, Inputs, PluginError, PrimitiveController,
    SensorFrame, StepStatus, TickContext,
};

use crate::spec::{DEFAULT_EPSILON, HAND_IS_GRASPED, HAND_MAX_FORCE, HAND_MAX_SPEED, HAND_MAX_WIDTH, HAND_WIDTH};

/// The ε window (inner, outer) of a grasp of an object believed `width` wide, m.
pub fn epsilon_window(width: f64) -> (f64, f64) {
    (0.5 * width, DEFAULT_EPSILON)
}

/// The grasp force for a believed mass: `mass · g · safety / (2 μ)` per finger, N.
pub fn grasp_force(mass: f64, friction: f64, safety: f64) -> f64 {
    mass * crate::spec::GRAVITY * safety / (2.0 * friction)
}

/// `franka_hand.move`'s attributes.
#[derive(Attributes, Debug, Clone, PartialEq)]
pub struct MoveAttributes {
    /// The opening to move to.
    #[attr(unit = "m", range = (0, HAND_MAX_WIDTH), default = HAND_MAX_WIDTH)]
    pub width: f64,
    /// Finger speed (on the opening).
    #[attr(unit = "m/s", range = (1e-3, HAND_MAX_SPEED), default = HAND_MAX_SPEED)]
    pub speed: f64,
    /// How near the opening counts as there (`done`).
    #[attr(unit = "m", range = (1e-5, 0.01), default = 1e-3)]
    pub tolerance: f64,
}

/// `move(width, speed)`: done when the reported width is within `tolerance`.
/// Every attribute may change while it runs.
#[derive(Debug, Clone)]
pub struct Move {
    a: MoveAttributes,
    width: Input<f64>,
}

impl Component for Move {
    const ID: &'static str = "franka_hand.move";
    const DOC: &'static str = "Moves the fingers to `width` at `speed` (libfranka move); done within `tolerance`.";
    type Attributes = MoveAttributes;
}

impl PrimitiveController for Move {
    const ACTUATOR: &'static str = HAND;
    const READS: &'static [ChannelId] = &[HAND_WIDTH.id()];

    fn build(a: MoveAttributes, inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        Ok(Self { a, width: inputs.get(HAND_WIDTH)? })
    }

    fn step(&mut self, frame: &SensorFrame<'_>, _: &TickContext, out: &mut Command) -> Result<StepStatus, PluginError> {
        *out = GripperCommand { width: self.a.width, speed: self.a.speed, force: 0.0 }.into();
        let now = frame.get(&self.width).unwrap_or(f64::NAN);
        Ok(StepStatus::done_if((now - self.a.width).abs() <= self.a.tolerance))
    }

    fn attributes_mut(&mut self) -> Option<&mut MoveAttributes> {
        Some(&mut self.a)
    }
}

/// `franka_hand.release`: opens fully (a move); done when open.
#[derive(Debug, Clone)]
pub struct Release(Move);

impl Component for Release {
    const ID: &'static str = "franka_hand.release";
    const DOC: &'static str = "Opens the fingers to `width` (fully, by default); done when there.";
    type Attributes = MoveAttributes;
}

impl PrimitiveController for Release {
    const ACTUATOR: &'static str = HAND;
    const READS: &'static [ChannelId] = &[HAND_WIDTH.id()];

    fn build(a: MoveAttributes, inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        Move::build(a, inputs).map(Self)
    }

    fn step(
        &mut self,
        frame: &SensorFrame<'_>,
        ctx: &TickContext,
        out: &mut Command,
    ) -> Result<StepStatus, PluginError> {
        self.0.step(frame, ctx, out)
    }
}

/// `franka_hand.grasp`'s attributes.
#[derive(Attributes, Debug, Clone, PartialEq)]
pub struct GraspAttributes {
    /// The object's believed mass (from the action).
    #[attr(unit = "kg", range = (0, 20))]
    pub object_mass: f64,
    /// The object's believed size, x y z (from the action); the fingers close along y.
    #[attr(unit = "m", range = (0, 10))]
    pub object_size: [f64; 3],
    /// The friction coefficient assumed between fingers and object (an estimate, below the usual).
    #[attr(range = (0.05, 2), default = 0.5)]
    pub friction: f64,
    /// The margin over the force that would just hold the believed mass.
    #[attr(range = (1, 10), default = 2.0)]
    pub safety_factor: f64,
    /// Finger speed while closing.
    #[attr(unit = "m/s", range = (1e-3, HAND_MAX_SPEED), default = 0.05)]
    pub speed: f64,
    /// The driver's ε_inner (panda.sim `epsilon_inner`): the belief's window must fit in it.
    #[attr(unit = "m", range = (0, 0.08), default = DEFAULT_EPSILON)]
    pub epsilon_inner: f64,
    /// How many consecutive hand states must say grasped (`done`).
    #[attr(range = (1, 30), default = 2)]
    pub samples: u32,
}

impl GraspAttributes {
    fn force(&self) -> Result<f64, PluginError> {
        let force = grasp_force(self.object_mass, self.friction, self.safety_factor);
        if force > HAND_MAX_FORCE {
            return Err(PluginError::new(format!(
                "the grasp needs {force:.1} N for the believed mass, above the Franka Hand's {HAND_MAX_FORCE} N"
            )));
        }
        let width = self.object_size[1];
        if width > HAND_MAX_WIDTH {
            return Err(PluginError::new(format!(
                "the believed object is {:.0} mm wide, more than the hand opens ({:.0} mm)",
                width * 1e3,
                HAND_MAX_WIDTH * 1e3
            )));
        }
        let (inner, _) = epsilon_window(width);
        if self.epsilon_inner + 1e-12 < inner {
            return Err(PluginError::new(format!(
                "a {:.0} mm belief wants an ε_inner of {:.1} mm; the driver's is {:.1} mm (set panda.sim epsilon_inner)",
                width * 1e3,
                inner * 1e3,
                self.epsilon_inner * 1e3
            )));
        }
        Ok(force.max(1.0))
    }
}

/// `grasp(width, speed, force, ε)` with width the belief's size across the
/// fingers and force `object_mass · g · safety_factor / (2 friction)` (as on
/// the other platforms); done once `samples` hand states say grasped. Entered
/// while holding (a transport state) it keeps the same grasp.
#[derive(Debug, Clone)]
pub struct Grasp {
    a: GraspAttributes,
    force: f64,
    grasped: Input<f64>,
    last: f64,
    run: u32,
}

impl Component for Grasp {
    const ID: &'static str = "franka_hand.grasp";
    const DOC: &'static str =
        "Grasps the believed object: width from its size, force mass·g·safety/(2μ); done when the hand says grasped.";
    type Attributes = GraspAttributes;
}

impl PrimitiveController for Grasp {
    const ACTUATOR: &'static str = HAND;
    const READS: &'static [ChannelId] = &[HAND_IS_GRASPED.id()];

    fn build(a: GraspAttributes, inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        Ok(Self { force: a.force()?, a, grasped: inputs.get(HAND_IS_GRASPED)?, last: f64::NAN, run: 0 })
    }

    fn enter(&mut self, _: &TickContext) -> Result<(), PluginError> {
        self.run = 0;
        self.last = f64::NAN;
        Ok(())
    }

    fn step(&mut self, frame: &SensorFrame<'_>, _: &TickContext, out: &mut Command) -> Result<StepStatus, PluginError> {
        *out = GripperCommand { width: self.a.object_size[1], speed: self.a.speed, force: self.force }.into();
        let stamp = frame.stamp_of(&self.grasped);
        if stamp.is_finite() && stamp != self.last {
            self.last = stamp;
            let yes = frame.get(&self.grasped).is_some_and(|g| g > 0.5);
            self.run = if yes { self.run.saturating_add(1) } else { 0 };
        }
        Ok(StepStatus::done_if(self.run >= self.a.samples))
    }

    fn attributes_mut(&mut self) -> Option<&mut GraspAttributes> {
        Some(&mut self.a)
    }

    fn attributes_changed(&mut self) -> Result<(), PluginError> {
        self.force = self.a.force()?;
        Ok(())
    }
}
