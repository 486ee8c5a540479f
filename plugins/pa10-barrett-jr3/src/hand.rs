//! The Barrett hand's primitive controllers. The hand command is
//! `[spread, θ₁, θ₂, θ₃, speed, f₁, f₂, f₃]`: the spread and each finger's
//! proximal joint move towards their targets at `speed` (rad/s), each finger
//! pushing with at most its force (N).

use eima_plugin_api::{
    ActuatorCommand, AttrSpec, AttrValue, AttributeSet, ChannelSlot, Component, ComponentDescriptor, PluginError,
    PrimitiveController, SensorFrame, StepStatus, TickContext,
};

use crate::spec::{FINGER_MAX_FORCE, FINGER_SPEED, STRAIN_COUNTS_PER_NM, STRAIN_LEVER, STRAIN_ZERO, centre_spread};

/// The fingers' proximal range, rad (0–140°).
const MAX_PROXIMAL: f64 = 140.0 * std::f64::consts::PI / 180.0;

/// Each finger's force from its strain gauge, N (the torque about the distal
/// joint over the lever to the fingertip pad).
pub fn finger_forces(strain: &[f64], lever: f64) -> [f64; 3] {
    let f = |i: usize| strain.get(i).map_or(0.0, |c| (c - STRAIN_ZERO) / STRAIN_COUNTS_PER_NM / lever);
    [f(0), f(1), f(2)]
}

/// Per-finger force targets for a vertical load `weight` (N) held by
/// friction `mu` with F1 and F2 at `spread` opposing F3: F1 = F2 = f and
/// F3 = 2 f cos(spread) balance across the object, and the three carry
/// μ (2 f + 2 f cos(spread)).
pub fn force_targets(weight: f64, mu: f64, spread: f64) -> [f64; 3] {
    let c = spread.cos().max(0.05);
    let f = weight / (2.0 * mu * (1.0 + c));
    [f, f, 2.0 * f * c]
}

fn slot(channels: &[ChannelSlot], i: usize, len: u32, name: &str) -> Result<ChannelSlot, PluginError> {
    match channels.get(i) {
        Some(s) if s.len == len => Ok(*s),
        _ => Err(PluginError::new(format!("{name} must have {len} values"))),
    }
}

/// Moves the spread and the fingers to a hand shape; done within `tolerance`.
#[derive(Debug, Clone)]
pub struct Preshape {
    command: [f64; 8],
    tolerance: f64,
    position: ChannelSlot,
}

impl Component for Preshape {
    const ID: &'static str = "barrett.preshape";
    fn descriptor() -> ComponentDescriptor {
        ComponentDescriptor::controller(Self::ID, "hand")
            .doc("Moves the spread and the three fingers to a hand shape; done within `tolerance`.")
            .requires("barrett.position")
            .attribute(
                AttrSpec::number("spread", "rad")
                    .doc(
                        "Spread of F1 and F2 (0: parallel; the default points them at the palm's centre, opposing F3).",
                    )
                    .range(0.0, std::f64::consts::PI)
                    .default_number(centre_spread()),
            )
            .attribute(
                AttrSpec::vector("fingers", "rad", 3).doc("Proximal angles of F1, F2, F3.").range(0.0, MAX_PROXIMAL),
            )
            .attribute(AttrSpec::number("speed", "rad/s").range(0.01, FINGER_SPEED).default_number(1.0))
            .attribute(
                AttrSpec::number("force", "N")
                    .doc("Largest fingertip force while moving.")
                    .range(0.0, FINGER_MAX_FORCE)
                    .default_number(5.0),
            )
            .attribute(AttrSpec::number("tolerance", "rad").range(1e-4, 0.5).default_number(0.02))
    }
}

impl PrimitiveController for Preshape {
    fn build(a: &AttributeSet, channels: &[ChannelSlot]) -> Result<Self, PluginError> {
        let fingers = a.vector("fingers")?;
        let force = a.number("force")?;
        Ok(Self {
            command: [a.number("spread")?, fingers[0], fingers[1], fingers[2], a.number("speed")?, force, force, force],
            tolerance: a.number("tolerance")?,
            position: slot(channels, 0, 4, "barrett.position")?,
        })
    }

    fn step(
        &mut self,
        frame: &SensorFrame<'_>,
        _: &TickContext,
        out: &mut ActuatorCommand,
    ) -> Result<StepStatus, PluginError> {
        out.set(&self.command);
        let p = frame.read(self.position);
        let there = p.len() == 4
            && (0..3).all(|i| (p[i] - self.command[i + 1]).abs() <= self.tolerance)
            && (p[3] - self.command[0]).abs() <= self.tolerance;
        Ok(if there { StepStatus::Done } else { StepStatus::Running })
    }

    fn set_attribute(&mut self, index: usize, value: &AttrValue) -> Result<(), PluginError> {
        match (index, value) {
            (0, AttrValue::Number(v)) => self.command[0] = *v,
            (1, AttrValue::Vector(v)) if v.len() == 3 => self.command[1..4].copy_from_slice(v),
            (2, AttrValue::Number(v)) => self.command[4] = *v,
            (3, AttrValue::Number(v)) => self.command[5..8].fill(*v),
            (4, AttrValue::Number(v)) => self.tolerance = *v,
            _ => return Err(PluginError::new("barrett.preshape: no such attribute, or the wrong type")),
        }
        Ok(())
    }
}

/// Opens the fingers to release the object; done when there and no strain
/// gauge feels it any more.
#[derive(Debug, Clone)]
pub struct Release {
    inner: Preshape,
    strain: ChannelSlot,
    contact_torque: f64,
}

impl Component for Release {
    const ID: &'static str = "barrett.release";
    fn descriptor() -> ComponentDescriptor {
        ComponentDescriptor::controller(Self::ID, "hand")
            .doc("Opens the fingers to a hand shape; done there, with no finger feeling the object.")
            .requires("barrett.position")
            .requires("barrett.strain")
            .attribute(
                AttrSpec::number("spread", "rad").range(0.0, std::f64::consts::PI).default_number(centre_spread()),
            )
            .attribute(AttrSpec::vector("fingers", "rad", 3).range(0.0, MAX_PROXIMAL).default_vector(&[0.0; 3]))
            .attribute(AttrSpec::number("speed", "rad/s").range(0.01, FINGER_SPEED).default_number(1.0))
            .attribute(AttrSpec::number("contact_torque", "N·m").range(0.001, 1.0).default_number(0.03))
    }
}

impl PrimitiveController for Release {
    fn build(a: &AttributeSet, channels: &[ChannelSlot]) -> Result<Self, PluginError> {
        let f = a.vector("fingers")?;
        Ok(Self {
            inner: Preshape {
                command: [a.number("spread")?, f[0], f[1], f[2], a.number("speed")?, 5.0, 5.0, 5.0],
                tolerance: 0.02,
                position: slot(channels, 0, 4, "barrett.position")?,
            },
            strain: slot(channels, 1, 3, "barrett.strain")?,
            contact_torque: a.number("contact_torque")?,
        })
    }

    fn step(
        &mut self,
        frame: &SensorFrame<'_>,
        ctx: &TickContext,
        out: &mut ActuatorCommand,
    ) -> Result<StepStatus, PluginError> {
        let open = self.inner.step(frame, ctx, out)?;
        let free =
            frame.read(self.strain).iter().all(|c| (c - STRAIN_ZERO) / STRAIN_COUNTS_PER_NM < self.contact_torque);
        Ok(if open == StepStatus::Done && free { StepStatus::Done } else { StepStatus::Running })
    }
}

/// The strain-gauge grasp of the paper (§IV): each finger closes until its
/// own strain gauge reports contact and stops there; once all three touch,
/// they squeeze to per-finger force targets from the object's believed mass,
/// a friction estimate and a safety factor (F1 = F2 = f, F3 = 2 f cos(spread),
/// so they balance and carry `object_mass` · g · `safety_factor`), each
/// regulated from its strain gauge by adjusting its force limit (integral
/// action). Done once every finger's force has stayed within `tolerance`
/// (relative) of its target for `hold_s`. Entered while already holding (a
/// transport state), it squeezes from its first step.
#[derive(Debug, Clone)]
pub struct StrainGrasp {
    weight: f64,
    friction: f64,
    tolerance: f64,
    hold_s: f64,
    close_speed: f64,
    contact_torque: f64,
    gain: f64,
    lever: f64,
    strain: ChannelSlot,
    position: ChannelSlot,
    // Run state.
    stopped_at: [Option<f64>; 3],
    limits: [f64; 3],
    within_since: Option<f64>,
    last_stamp: f64,
}

impl Component for StrainGrasp {
    const ID: &'static str = "barrett.strain_grasp";
    fn descriptor() -> ComponentDescriptor {
        ComponentDescriptor::controller(Self::ID, "hand")
            .doc("Each finger closes until its strain gauge feels contact; then all squeeze to force targets from the believed mass.")
            .requires("barrett.strain")
            .requires("barrett.position")
            .attribute(AttrSpec::number("object_mass", "kg").doc("The object's believed mass (from the action).").range(0.0, 6.0))
            .attribute(
                AttrSpec::number("friction", "")
                    .doc("The friction coefficient assumed at the fingertips (an estimate, below the usual).")
                    .range(0.05, 2.0)
                    .default_number(0.5),
            )
            .attribute(AttrSpec::number("safety_factor", "").range(1.0, 10.0).default_number(2.0))
            .attribute(AttrSpec::number("tolerance", "").doc("Relative force tolerance of `done`.").range(0.01, 0.5).default_number(0.1))
            .attribute(AttrSpec::number("hold_s", "s").range(0.0, 5.0).default_number(0.1))
            .attribute(AttrSpec::number("close_speed", "rad/s").doc("Finger speed while closing.").range(0.01, FINGER_SPEED).default_number(0.5))
            .attribute(
                AttrSpec::number("contact_torque", "N·m")
                    .doc("Strain that counts as contact (the gauges' noise is about 0.002 N·m).")
                    .range(0.001, 1.0)
                    .default_number(0.03),
            )
            .attribute(AttrSpec::number("gain", "1/s").doc("Integral gain of the force loops.").range(0.0, 1000.0).default_number(10.0))
            .attribute(
                AttrSpec::number("lever", "m")
                    .doc("Strain gauge calibration: the lever from the distal joint to the fingertip pad.")
                    .range(0.005, 0.1)
                    .default_number(STRAIN_LEVER),
            )
            .attribute(
                AttrSpec::number("spread", "rad")
                    .doc("Spread to hold while grasping (the hand shape's).")
                    .range(0.0, std::f64::consts::PI)
                    .default_number(centre_spread()),
            )
    }
}

impl PrimitiveController for StrainGrasp {
    fn build(a: &AttributeSet, channels: &[ChannelSlot]) -> Result<Self, PluginError> {
        let weight = a.number("object_mass")? * 9.81 * a.number("safety_factor")?;
        let friction = a.number("friction")?;
        let spread = a.number("spread")?;
        let targets = force_targets(weight, friction, spread);
        if targets.iter().any(|t| *t > FINGER_MAX_FORCE) {
            return Err(PluginError::new(format!(
                "the grasp needs {targets:.1?} N per finger for the believed mass, above the fingers' {FINGER_MAX_FORCE} N"
            )));
        }
        Ok(Self {
            weight,
            friction,
            tolerance: a.number("tolerance")?,
            hold_s: a.number("hold_s")?,
            close_speed: a.number("close_speed")?,
            contact_torque: a.number("contact_torque")?,
            gain: a.number("gain")?,
            lever: a.number("lever")?,
            strain: slot(channels, 0, 3, "barrett.strain")?,
            position: slot(channels, 1, 4, "barrett.position")?,
            stopped_at: [None; 3],
            limits: targets,
            within_since: None,
            last_stamp: f64::NAN,
        })
    }

    fn enter(&mut self, _: &TickContext) -> Result<(), PluginError> {
        self.stopped_at = [None; 3];
        self.within_since = None;
        self.last_stamp = f64::NAN;
        Ok(())
    }

    fn step(
        &mut self,
        frame: &SensorFrame<'_>,
        ctx: &TickContext,
        out: &mut ActuatorCommand,
    ) -> Result<StepStatus, PluginError> {
        let position = frame.read(self.position);
        let spread = position.get(3).copied().unwrap_or(centre_spread());
        let forces = finger_forces(frame.read(self.strain), self.lever);
        let stamp = frame.stamp(self.strain);
        let fresh = stamp.is_finite() && stamp != self.last_stamp;
        let dt = if fresh && self.last_stamp.is_finite() { stamp - self.last_stamp } else { 0.0 };
        if fresh {
            self.last_stamp = stamp;
        }
        let contact_force = self.contact_torque / self.lever;
        for (i, stop) in self.stopped_at.iter_mut().enumerate() {
            if stop.is_none() && forces[i] > contact_force {
                *stop = Some(position.get(i).copied().unwrap_or(0.0));
            }
        }
        let targets = force_targets(self.weight, self.friction, spread);
        let mut command = [spread, 0.0, 0.0, 0.0, self.close_speed, 0.0, 0.0, 0.0];
        let mut status = StepStatus::Running;
        if self.stopped_at.iter().all(Option::is_some) {
            // Squeeze: every finger presses on, its force limit regulated.
            let mut within = true;
            for i in 0..3 {
                let error = targets[i] - forces[i];
                self.limits[i] = (self.limits[i] + self.gain * error * dt).clamp(0.0, FINGER_MAX_FORCE);
                within &= error.abs() <= self.tolerance * targets[i];
                command[i + 1] = MAX_PROXIMAL;
                command[i + 5] = self.limits[i];
            }
            if within {
                let since = *self.within_since.get_or_insert(ctx.time_s);
                if ctx.time_s - since >= self.hold_s {
                    status = StepStatus::Done;
                }
            } else {
                self.within_since = None;
            }
        } else {
            // Close each finger until its own gauge feels the object, then hold it there.
            for i in 0..3 {
                match self.stopped_at[i] {
                    Some(at) => {
                        command[i + 1] = at;
                        command[i + 5] = contact_force;
                    }
                    None => {
                        command[i + 1] = MAX_PROXIMAL;
                        command[i + 5] = 2.0 * contact_force;
                    }
                }
                self.limits[i] = targets[i];
            }
        }
        out.set(&command);
        Ok(status)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_force_targets_balance_and_carry_the_weight() {
        let spread = centre_spread();
        let t = force_targets(10.0, 0.5, spread);
        let d = [(-spread.sin(), -spread.cos()), (spread.sin(), -spread.cos()), (0.0, 1.0)];
        let sum = (0..3).fold((0.0, 0.0), |s, i| (s.0 + t[i] * d[i].0, s.1 + t[i] * d[i].1));
        assert!(sum.0.abs() < 1e-12 && sum.1.abs() < 1e-12, "{sum:?}");
        assert!((0.5 * t.iter().sum::<f64>() - 10.0).abs() < 1e-12);
    }

    #[test]
    fn strain_counts_are_forces_at_the_fingertip() {
        let f = finger_forces(&[2000.0, 2080.0, 1990.0], 0.04);
        assert!(f[0].abs() < 1e-12 && (f[1] - 1.0).abs() < 1e-12 && f[2] < 0.0);
    }
}
