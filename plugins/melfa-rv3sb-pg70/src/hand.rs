//! The PG70's primitive controllers. Each writes the gripper's command
//! ([`GripperCommand`]): the jaws move towards `width` at `speed` and push
//! with at most `force` when something stops them.

use eima_plugin_api::{
    AttrSpec, AttrValue, AttributeSet, Attributes, ChannelId, Command, Component, GripperCommand, HAND, Input, Inputs,
    PluginError, PrimitiveController, SensorFrame, StepStatus, TickContext,
};

use eima_sensing::PadReading;

use crate::{
    Flattened,
    conditions::Pads,
    spec::{PG70_MAX_FORCE, PG70_MAX_OPENING, PG70_MAX_SPEED, PG70_OPENING, WEISS_LEFT, WEISS_RIGHT},
};

/// Cells at or below this many counts are taken as unloaded by the hand
/// controllers (ten times the pads' noise).
pub const CONTROL_THRESHOLD_COUNTS: f64 = 30.0;

/// Where the jaws go and how fast: the first attributes of
/// `pg70.move_to_opening`, and those of `pg70.release`, which opens fully
/// unless told ([`ReleaseAttributes`]).
#[derive(Attributes, Debug, Clone, PartialEq)]
pub struct JawMove {
    /// Jaw opening to move to.
    #[attr(unit = "m", range = (0, PG70_MAX_OPENING))]
    pub opening: f64,
    /// Jaw speed.
    #[attr(unit = "m/s", range = (1e-4, PG70_MAX_SPEED), default = PG70_MAX_SPEED)]
    pub speed: f64,
}

/// How `pg70.move_to_opening` pushes, and when it is there.
#[derive(Attributes, Debug, Clone, PartialEq)]
pub struct MoveSettings {
    /// Largest jaw force while moving.
    #[attr(unit = "N", range = (0, PG70_MAX_FORCE), default = 30.0)]
    pub force: f64,
    /// How near the opening counts as there (`done`).
    #[attr(unit = "m", range = (1e-5, 0.01), default = 1e-3)]
    pub tolerance: f64,
}

/// `pg70.move_to_opening`'s attributes.
pub type MoveToOpeningAttributes = Flattened<JawMove, MoveSettings>;

/// Moves the jaws to an opening (a preshape, or open); done within
/// `tolerance`. Every attribute may change while it runs.
#[derive(Debug, Clone)]
pub struct MoveToOpening {
    a: MoveToOpeningAttributes,
    opening: Input<f64>,
}

impl Component for MoveToOpening {
    const ID: &'static str = "pg70.move_to_opening";
    const DOC: &'static str =
        "Moves the jaws to `opening` at `speed`, pushing with at most `force`; done within `tolerance`.";
    type Attributes = MoveToOpeningAttributes;
}

impl PrimitiveController for MoveToOpening {
    const ACTUATOR: &'static str = HAND;
    const READS: &'static [ChannelId] = &[PG70_OPENING.id()];

    fn build(a: MoveToOpeningAttributes, inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        Ok(Self { a, opening: inputs.get(PG70_OPENING)? })
    }

    fn step(&mut self, frame: &SensorFrame<'_>, _: &TickContext, out: &mut Command) -> Result<StepStatus, PluginError> {
        let Flattened { shared: jaws, own } = &self.a;
        *out = GripperCommand { width: jaws.opening, speed: jaws.speed, force: own.force }.into();
        let now = frame.get(&self.opening).unwrap_or(f64::NAN);
        Ok(StepStatus::done_if((now - jaws.opening).abs() <= own.tolerance))
    }

    fn attributes_mut(&mut self) -> Option<&mut MoveToOpeningAttributes> {
        Some(&mut self.a)
    }
}

/// `pg70.release`'s attributes: a [`JawMove`] whose opening is the full
/// one unless told.
#[derive(Debug, Clone, PartialEq)]
pub struct ReleaseAttributes(pub JawMove);

impl Attributes for ReleaseAttributes {
    fn schema() -> Vec<AttrSpec> {
        let mut schema = JawMove::schema();
        // `opening`, the first: fully open by default.
        schema[0] = schema[0].clone().default_number(PG70_MAX_OPENING);
        schema
    }

    fn from_set(set: &AttributeSet) -> Result<Self, PluginError> {
        JawMove::from_set(set).map(Self)
    }

    fn set(&mut self, index: usize, value: &AttrValue) -> Result<(), PluginError> {
        self.0.set(index, value)
    }
}

/// Opens the jaws to release the object (as `pg70.move_to_opening` with
/// its default force and tolerance); done when open and both pads are free.
#[derive(Debug, Clone)]
pub struct Release {
    inner: MoveToOpening,
    pads: Pads,
    free: bool,
}

impl Component for Release {
    const ID: &'static str = "pg70.release";
    const DOC: &'static str = "Opens the jaws to `opening`; done when there and neither pad feels the object.";
    type Attributes = ReleaseAttributes;
}

impl PrimitiveController for Release {
    const ACTUATOR: &'static str = HAND;
    const READS: &'static [ChannelId] = &[PG70_OPENING.id(), WEISS_LEFT.id(), WEISS_RIGHT.id()];

    fn build(a: ReleaseAttributes, inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        let settings = MoveSettings::defaults()?;
        Ok(Self {
            inner: MoveToOpening::build(Flattened { shared: a.0, own: settings }, inputs)?,
            pads: Pads::new(inputs)?,
            free: false,
        })
    }

    fn enter(&mut self, _: &TickContext) -> Result<(), PluginError> {
        self.pads.last = f64::NAN;
        self.free = false;
        Ok(())
    }

    fn step(
        &mut self,
        frame: &SensorFrame<'_>,
        ctx: &TickContext,
        out: &mut Command,
    ) -> Result<StepStatus, PluginError> {
        let open = self.inner.step(frame, ctx, out)?;
        // The pads' images change only with a new frame.
        if let Some((readings, _)) = self.pads.fresh(frame, CONTROL_THRESHOLD_COUNTS) {
            self.free = readings.iter().all(|r| r.active == 0);
        }
        Ok(StepStatus::done_if(open == StepStatus::Done && self.free))
    }
}

/// `pg70.tactile_grasp`'s attributes.
#[derive(Attributes, Debug, Clone, PartialEq)]
pub struct TactileGraspAttributes {
    /// The object's believed mass (from the action).
    #[attr(unit = "kg", range = (0, 20))]
    pub object_mass: f64,
    /// The friction coefficient assumed between pads and object (an
    /// estimate, below the usual).
    #[attr(range = (0.05, 2), default = 0.5)]
    pub friction: f64,
    /// The margin over the force that would just hold the believed mass.
    #[attr(range = (1, 10), default = 2.0)]
    pub safety_factor: f64,
    /// Relative force tolerance of `done`.
    #[attr(range = (0.01, 0.5), default = 0.1)]
    pub tolerance: f64,
    /// How long the force must stay within tolerance.
    #[attr(unit = "s", range = (0, 5), default = 0.1)]
    pub hold_s: f64,
    /// Jaw speed while closing.
    #[attr(unit = "m/s", range = (1e-4, PG70_MAX_SPEED), default = 0.04)]
    pub close_speed: f64,
    /// Largest jaw force ever commanded.
    #[attr(unit = "N", range = (1, PG70_MAX_FORCE), default = 100.0)]
    pub max_force: f64,
    /// Integral gain of the force loop.
    #[attr(unit = "1/s", range = (0, 1000), default = 20.0)]
    pub gain: f64,
    /// Pad force that counts as contact.
    #[attr(unit = "N", range = (0.01, 20), default = 0.3)]
    pub contact_force: f64,
}

impl TactileGraspAttributes {
    /// The pad force to hold, N; an error if it is above `max_force`.
    fn target(&self) -> Result<f64, PluginError> {
        let target = self.object_mass * 9.81 * self.safety_factor / (2.0 * self.friction);
        if target > self.max_force {
            return Err(PluginError::new(format!(
                "the grasp needs {target:.1} N per jaw for the believed mass, above max_force {} N",
                self.max_force
            )));
        }
        Ok(target)
    }
}

/// The tactile force-controlled grasp (paper §IV): close until both pads
/// report contact, then regulate the pad force to a target derived from the
/// object's believed mass, a friction estimate and a safety factor,
///
/// target per pad = `object_mass` · g · `safety_factor` / (2 · `friction`),
///
/// by adjusting the jaws' current limit (a PI law on the mean pad force
/// the Weiss pads measure). Done once the force has stayed within
/// `tolerance` (relative) of the target for `hold_s`. Entered while already
/// holding (a transport state), it regulates from its first step.
///
/// Every attribute may change while it runs: the target is recomputed (a
/// new one restarts the `hold_s` wait, and one above `max_force` is
/// refused, as at build), and the current limit never exceeds `max_force`.
#[derive(Debug, Clone)]
pub struct TactileGrasp {
    a: TactileGraspAttributes,
    target: f64,
    pads: Pads,
    // Run state.
    limit: f64,
    in_contact: bool,
    within_since: Option<f64>,
    readings: [PadReading; 2],
}

impl Component for TactileGrasp {
    const ID: &'static str = "pg70.tactile_grasp";
    const DOC: &'static str = "Closes until both Weiss pads touch, then holds the pad force at mass·g·safety/(2μ) (PI on the jaw current limit).";
    type Attributes = TactileGraspAttributes;
}

impl PrimitiveController for TactileGrasp {
    const ACTUATOR: &'static str = HAND;
    const READS: &'static [ChannelId] = &[WEISS_LEFT.id(), WEISS_RIGHT.id()];

    fn build(a: TactileGraspAttributes, inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        let target = a.target()?;
        Ok(Self {
            a,
            target,
            pads: Pads::new(inputs)?,
            limit: target,
            in_contact: false,
            within_since: None,
            readings: [PadReading::default(); 2],
        })
    }

    fn enter(&mut self, _: &TickContext) -> Result<(), PluginError> {
        self.limit = self.target;
        self.in_contact = false;
        self.within_since = None;
        self.pads.last = f64::NAN;
        self.readings = [PadReading::default(); 2];
        Ok(())
    }

    fn step(
        &mut self,
        frame: &SensorFrame<'_>,
        ctx: &TickContext,
        out: &mut Command,
    ) -> Result<StepStatus, PluginError> {
        let a = &self.a;
        let last = self.pads.last;
        let mut dt = 0.0;
        if let Some((readings, _)) = self.pads.fresh(frame, CONTROL_THRESHOLD_COUNTS) {
            if last.is_finite() {
                dt = self.pads.last - last;
            }
            self.readings = readings;
        }
        let [left, right] = self.readings;
        let both = left.force >= a.contact_force && right.force >= a.contact_force;
        self.in_contact = both;
        let mut status = StepStatus::Running;
        if both {
            // Integral action on the current limit, on each new tactile frame.
            let measured = 0.5 * (left.force + right.force);
            let error = self.target - measured;
            self.limit = (self.limit + a.gain * error * dt).clamp(0.0, a.max_force);
            if error.abs() <= a.tolerance * self.target {
                let since = *self.within_since.get_or_insert(ctx.time_s);
                if ctx.time_s - since >= a.hold_s {
                    status = StepStatus::Done;
                }
            } else {
                self.within_since = None;
            }
        } else {
            self.within_since = None;
        }
        // Close fully: the object stops the jaws, the current limit sets the force.
        *out = GripperCommand { width: 0.0, speed: a.close_speed, force: self.limit }.into();
        Ok(status)
    }

    fn attributes_mut(&mut self) -> Option<&mut TactileGraspAttributes> {
        Some(&mut self.a)
    }

    fn attributes_changed(&mut self) -> Result<(), PluginError> {
        let target = self.a.target()?;
        if target != self.target {
            self.target = target;
            self.within_since = None;
        }
        self.limit = self.limit.min(self.a.max_force);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use eima_plugin_api::{ChannelSlot, controller_box};

    use super::*;
    use crate::spec::WEISS_CELLS;

    const PADS: [ChannelSlot; 2] = [
        ChannelSlot { index: 0, offset: 0, len: WEISS_CELLS as u32 },
        ChannelSlot { index: 1, offset: WEISS_CELLS as u32, len: WEISS_CELLS as u32 },
    ];

    #[test]
    fn release_opens_fully_unless_told_and_move_to_opening_must_be_told() {
        let (moving, releasing) = (MoveToOpeningAttributes::schema(), ReleaseAttributes::schema());
        assert!(moving[0].default.is_none(), "pg70.move_to_opening needs an opening");
        assert_eq!(releasing[0].default.as_ref().into_option(), Some(&AttrValue::Number(PG70_MAX_OPENING)));
        assert_eq!((releasing[0].name.as_str(), &releasing[0].range), (moving[0].name.as_str(), &moving[0].range));
        assert_eq!(releasing[1], moving[1], "the same speed");
    }

    #[test]
    fn move_to_opening_takes_changes_of_its_shared_and_own_attributes() {
        let a = MoveToOpeningAttributes::parse(&AttributeSet::new().with("opening", AttrValue::Number(0.05))).unwrap();
        let slot = [ChannelSlot { index: 0, offset: 0, len: 1 }];
        let mut jaws = controller_box(
            MoveToOpening::build(a, &Inputs::new(MoveToOpening::ID, MoveToOpening::READS, &slot)).unwrap(),
        );
        assert!(jaws.set_attribute(0, &AttrValue::Number(0.02)).is_ok(), "opening");
        assert!(jaws.set_attribute(2, &AttrValue::Number(10.0)).is_ok(), "force");
        let mut out = Command::None;
        let status = jaws.step(&SensorFrame::new(&[0.0205], &[0.0]), &TickContext::default(), &mut out).unwrap();
        assert_eq!(out, Command::Gripper(GripperCommand { width: 0.02, speed: PG70_MAX_SPEED, force: 10.0 }));
        assert_eq!(status, StepStatus::Done, "within the 1 mm tolerance");
    }

    #[test]
    fn the_grasp_takes_any_change_while_running_but_a_target_above_max_force() {
        let a =
            TactileGraspAttributes::parse(&AttributeSet::new().with("object_mass", AttrValue::Number(0.5))).unwrap();
        let inputs = Inputs::new(TactileGrasp::ID, TactileGrasp::READS, &PADS);
        let mut grasp = controller_box(TactileGrasp::build(a, &inputs).unwrap());
        // gain, then object_mass: 0.5 → 2 kg needs 39 N per jaw, within max_force.
        assert!(grasp.set_attribute(7, &AttrValue::Number(25.0)).is_ok());
        assert!(grasp.set_attribute(0, &AttrValue::Number(2.0)).is_ok());
        // 20 kg needs 392 N: refused, as at build.
        let e = grasp.set_attribute(0, &AttrValue::Number(20.0)).unwrap_err();
        assert!(e.message.contains("needs 392.4 N per jaw for the believed mass, above max_force 100 N"), "{e}");
        // The 2 kg target is kept: entered, the jaws squeeze with it.
        let (data, stamps) = ([0.0; 2 * WEISS_CELLS], [0.0; 2]);
        let mut out = Command::None;
        grasp.enter(&TickContext::default()).unwrap();
        grasp.step(&SensorFrame::new(&data, &stamps), &TickContext::default(), &mut out).unwrap();
        let force = 2.0 * 9.81 * 2.0 / (2.0 * 0.5);
        assert_eq!(out, Command::Gripper(GripperCommand { width: 0.0, speed: 0.04, force }));
    }
}
