//! The PG70's primitive controllers. The hand command is
//! `[opening m, force N, speed m/s]`: the jaws move towards `opening` at
//! `speed` and push with at most `force` when something stops them.

use eima_plugin_api::{
    ActuatorCommand, AttrSpec, AttrValue, AttributeSet, ChannelSlot, Component, ComponentDescriptor, PluginError,
    PrimitiveController, SensorFrame, StepStatus, TickContext,
};

use eima_sensing::PadReading;

use crate::spec::{PG70_MAX_FORCE, PG70_MAX_OPENING, PG70_MAX_SPEED, WEISS_PAD};

/// Cells at or below this many counts are taken as unloaded by the hand
/// controllers (ten times the pads' noise).
pub const CONTROL_THRESHOLD_COUNTS: f64 = 30.0;

fn opening_attr() -> AttrSpec {
    AttrSpec::number("opening", "m").doc("Jaw opening to move to.").range(0.0, PG70_MAX_OPENING)
}

fn speed_attr(default: f64) -> AttrSpec {
    AttrSpec::number("speed", "m/s").doc("Jaw speed.").range(1e-4, PG70_MAX_SPEED).default_number(default)
}

/// Moves the jaws to an opening (a preshape, or open); done within `tolerance`.
#[derive(Debug, Clone)]
pub struct MoveToOpening {
    command: [f64; 3],
    tolerance: f64,
    slot: ChannelSlot,
}

impl Component for MoveToOpening {
    const ID: &'static str = "pg70.move_to_opening";
    fn descriptor() -> ComponentDescriptor {
        ComponentDescriptor::controller(Self::ID, "hand")
            .doc("Moves the jaws to `opening` at `speed`, pushing with at most `force`; done within `tolerance`.")
            .requires("pg70.opening")
            .attribute(opening_attr())
            .attribute(speed_attr(PG70_MAX_SPEED))
            .attribute(
                AttrSpec::number("force", "N")
                    .doc("Largest jaw force while moving.")
                    .range(0.0, PG70_MAX_FORCE)
                    .default_number(30.0),
            )
            .attribute(AttrSpec::number("tolerance", "m").range(1e-5, 0.01).default_number(1e-3))
    }
}

impl PrimitiveController for MoveToOpening {
    fn build(a: &AttributeSet, channels: &[ChannelSlot]) -> Result<Self, PluginError> {
        Ok(Self {
            command: [a.number("opening")?, a.number("force")?, a.number("speed")?],
            tolerance: a.number("tolerance")?,
            slot: channels[0],
        })
    }

    fn step(
        &mut self,
        frame: &SensorFrame<'_>,
        _: &TickContext,
        out: &mut ActuatorCommand,
    ) -> Result<StepStatus, PluginError> {
        out.set(&self.command);
        let now = frame.read(self.slot).first().copied().unwrap_or(f64::NAN);
        Ok(if (now - self.command[0]).abs() <= self.tolerance { StepStatus::Done } else { StepStatus::Running })
    }

    fn set_attribute(&mut self, index: usize, value: &AttrValue) -> Result<(), PluginError> {
        let v = value.as_number().ok_or_else(|| PluginError::new("a number was expected"))?;
        match index {
            0 => self.command[0] = v,
            1 => self.command[2] = v,
            2 => self.command[1] = v,
            3 => self.tolerance = v,
            _ => return Err(PluginError::new("pg70.move_to_opening has four attributes")),
        }
        Ok(())
    }
}

/// Opens the jaws to release the object; done when open and both pads are free.
#[derive(Debug, Clone)]
pub struct Release {
    inner: MoveToOpening,
    pads: [ChannelSlot; 2],
    last_stamp: f64,
    free: bool,
}

impl Component for Release {
    const ID: &'static str = "pg70.release";
    fn descriptor() -> ComponentDescriptor {
        ComponentDescriptor::controller(Self::ID, "hand")
            .doc("Opens the jaws to `opening`; done when there and neither pad feels the object.")
            .requires("pg70.opening")
            .requires("weiss.left")
            .requires("weiss.right")
            .attribute(opening_attr().default_number(PG70_MAX_OPENING))
            .attribute(speed_attr(PG70_MAX_SPEED))
    }
}

impl PrimitiveController for Release {
    fn build(a: &AttributeSet, channels: &[ChannelSlot]) -> Result<Self, PluginError> {
        Ok(Self {
            inner: MoveToOpening {
                command: [a.number("opening")?, 30.0, a.number("speed")?],
                tolerance: 1e-3,
                slot: channels[0],
            },
            pads: crate::conditions::pad_slots(&channels[1..])?,
            last_stamp: f64::NAN,
            free: false,
        })
    }

    fn enter(&mut self, _: &TickContext) -> Result<(), PluginError> {
        self.last_stamp = f64::NAN;
        self.free = false;
        Ok(())
    }

    fn step(
        &mut self,
        frame: &SensorFrame<'_>,
        ctx: &TickContext,
        out: &mut ActuatorCommand,
    ) -> Result<StepStatus, PluginError> {
        let open = self.inner.step(frame, ctx, out)?;
        // The pads' images change only with a new frame.
        let stamp = frame.stamp(self.pads[0]);
        if stamp != self.last_stamp {
            self.last_stamp = stamp;
            self.free = self.pads.iter().all(|p| WEISS_PAD.read(frame.read(*p), CONTROL_THRESHOLD_COUNTS).active == 0);
        }
        let free = self.free;
        Ok(if open == StepStatus::Done && free { StepStatus::Done } else { StepStatus::Running })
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
#[derive(Debug, Clone)]
pub struct TactileGrasp {
    target: f64,
    tolerance: f64,
    hold_s: f64,
    close_speed: f64,
    max_force: f64,
    gain: f64,
    contact_force: f64,
    pads: [ChannelSlot; 2],
    // Run state.
    limit: f64,
    in_contact: bool,
    within_since: Option<f64>,
    last_stamp: f64,
    readings: [PadReading; 2],
}

impl Component for TactileGrasp {
    const ID: &'static str = "pg70.tactile_grasp";
    fn descriptor() -> ComponentDescriptor {
        ComponentDescriptor::controller(Self::ID, "hand")
            .doc("Closes until both Weiss pads touch, then holds the pad force at mass·g·safety/(2μ) (PI on the jaw current limit).")
            .requires("weiss.left")
            .requires("weiss.right")
            .attribute(AttrSpec::number("object_mass", "kg").doc("The object's believed mass (from the action).").range(0.0, 20.0))
            .attribute(
                AttrSpec::number("friction", "")
                    .doc("The friction coefficient assumed between pads and object (an estimate, below the usual).")
                    .range(0.05, 2.0)
                    .default_number(0.5),
            )
            .attribute(AttrSpec::number("safety_factor", "").range(1.0, 10.0).default_number(2.0))
            .attribute(AttrSpec::number("tolerance", "").doc("Relative force tolerance of `done`.").range(0.01, 0.5).default_number(0.1))
            .attribute(AttrSpec::number("hold_s", "s").doc("How long the force must stay within tolerance.").range(0.0, 5.0).default_number(0.1))
            .attribute(AttrSpec::number("close_speed", "m/s").doc("Jaw speed while closing.").range(1e-4, PG70_MAX_SPEED).default_number(0.04))
            .attribute(AttrSpec::number("max_force", "N").doc("Largest jaw force ever commanded.").range(1.0, PG70_MAX_FORCE).default_number(100.0))
            .attribute(AttrSpec::number("gain", "1/s").doc("Integral gain of the force loop.").range(0.0, 1000.0).default_number(20.0))
            .attribute(
                AttrSpec::number("contact_force", "N")
                    .doc("Pad force that counts as contact.")
                    .range(0.01, 20.0)
                    .default_number(0.3),
            )
    }
}

impl PrimitiveController for TactileGrasp {
    fn build(a: &AttributeSet, channels: &[ChannelSlot]) -> Result<Self, PluginError> {
        let target = a.number("object_mass")? * 9.81 * a.number("safety_factor")? / (2.0 * a.number("friction")?);
        let max_force = a.number("max_force")?;
        if target > max_force {
            return Err(PluginError::new(format!(
                "the grasp needs {target:.1} N per jaw for the believed mass, above max_force {max_force} N"
            )));
        }
        Ok(Self {
            target,
            tolerance: a.number("tolerance")?,
            hold_s: a.number("hold_s")?,
            close_speed: a.number("close_speed")?,
            max_force,
            gain: a.number("gain")?,
            contact_force: a.number("contact_force")?,
            pads: crate::conditions::pad_slots(channels)?,
            limit: target,
            in_contact: false,
            within_since: None,
            last_stamp: f64::NAN,
            readings: [PadReading::default(); 2],
        })
    }

    fn enter(&mut self, _: &TickContext) -> Result<(), PluginError> {
        self.limit = self.target;
        self.in_contact = false;
        self.within_since = None;
        self.last_stamp = f64::NAN;
        self.readings = [PadReading::default(); 2];
        Ok(())
    }

    fn step(
        &mut self,
        frame: &SensorFrame<'_>,
        ctx: &TickContext,
        out: &mut ActuatorCommand,
    ) -> Result<StepStatus, PluginError> {
        let stamp = frame.stamp(self.pads[0]);
        let fresh = stamp != self.last_stamp && stamp.is_finite();
        let dt = if self.last_stamp.is_finite() && fresh { stamp - self.last_stamp } else { 0.0 };
        if fresh {
            self.last_stamp = stamp;
            self.readings = self.pads.map(|p| WEISS_PAD.read(frame.read(p), CONTROL_THRESHOLD_COUNTS));
        }
        let [left, right] = self.readings;
        let both = left.force >= self.contact_force && right.force >= self.contact_force;
        self.in_contact = both;
        let mut status = StepStatus::Running;
        if both {
            // Integral action on the current limit, on each new tactile frame.
            let measured = 0.5 * (left.force + right.force);
            let error = self.target - measured;
            self.limit = (self.limit + self.gain * error * dt).clamp(0.0, self.max_force);
            if error.abs() <= self.tolerance * self.target {
                let since = *self.within_since.get_or_insert(ctx.time_s);
                if ctx.time_s - since >= self.hold_s {
                    status = StepStatus::Done;
                }
            } else {
                self.within_since = None;
            }
        } else {
            self.within_since = None;
        }
        // Close fully: the object stops the jaws, the current limit sets the force.
        out.set(&[0.0, self.limit, self.close_speed]);
        Ok(status)
    }

    fn set_attribute(&mut self, index: usize, value: &AttrValue) -> Result<(), PluginError> {
        let v = value.as_number().ok_or_else(|| PluginError::new("a number was expected"))?;
        match index {
            3 => self.tolerance = v,
            4 => self.hold_s = v,
            7 => self.gain = v,
            _ => {
                return Err(PluginError::new(
                    "while running, pg70.tactile_grasp accepts changes of tolerance, hold_s and gain only",
                ));
            }
        }
        Ok(())
    }
}
