//! The Barrett hand's primitive controllers. They write the hand's
//! [`FingersCommand`]: the spread and each finger's proximal joint move
//! towards their targets at `speed` (rad/s), each finger pushing with at
//! most its force (N).

use eima_plugin_api::{
    Attributes, ChannelId, Command, Component, FingersCommand, HAND, Input, Inputs, PluginError, PrimitiveController,
    SensorFrame, StepStatus, TickContext,
};

use crate::{
    Both,
    spec::{
        BARRETT_POSITION, BARRETT_STRAIN, FINGER_MAX_FORCE, FINGER_SPEED, STRAIN_COUNTS_PER_NM, STRAIN_LEVER,
        STRAIN_ZERO, centre_spread,
    },
};

/// The fingers' proximal range, rad (0–140°).
const MAX_PROXIMAL: f64 = 140.0 * std::f64::consts::PI / 180.0;

/// Each finger's force from its strain gauge, N (the torque about the distal
/// joint over the lever to the fingertip pad).
pub fn finger_forces(strain: &[f64; 3], lever: f64) -> [f64; 3] {
    strain.map(|c| (c - STRAIN_ZERO) / STRAIN_COUNTS_PER_NM / lever)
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

/// What a strain gauge reading counts as a finger's contact: one
/// declaration for every component that asks (the grasp, the release and
/// the strain-gauge conditions).
#[derive(Attributes, Clone, Debug)]
pub struct ContactAttributes {
    /// Strain that counts as contact (the gauges' noise is about 0.002 N·m).
    #[attr(unit = "N·m", range = (0.001, 1.0), default = 0.03)]
    pub contact_torque: f64,
}

/// The attributes of `barrett.preshape`.
#[derive(Attributes, Clone, Debug)]
pub struct PreshapeAttributes {
    /// Spread of F1 and F2 (0: parallel; the default points them at the palm's centre, opposing F3).
    #[attr(unit = "rad", range = (0, std::f64::consts::PI), default = centre_spread())]
    pub spread: f64,
    /// Proximal angles of F1, F2, F3.
    #[attr(unit = "rad", range = (0, MAX_PROXIMAL))]
    pub fingers: [f64; 3],
    /// Finger speed.
    #[attr(unit = "rad/s", range = (0.01, FINGER_SPEED), default = 1.0)]
    pub speed: f64,
    /// Largest fingertip force while moving.
    #[attr(unit = "N", range = (0, FINGER_MAX_FORCE), default = 5.0)]
    pub force: f64,
    /// How close to the shape each joint must be for `done`.
    #[attr(unit = "rad", range = (1e-4, 0.5), default = 0.02)]
    pub tolerance: f64,
}

/// A hand shape to move to, and whether the hand is there.
#[derive(Debug, Clone, Copy)]
struct Shape {
    command: FingersCommand,
    tolerance: f64,
    position: Input<[f64; 4]>,
}

impl Shape {
    fn step(&self, frame: &SensorFrame<'_>, out: &mut Command) -> StepStatus {
        *out = Command::Fingers(self.command);
        let c = &self.command;
        StepStatus::done_if(frame.get(&self.position).is_some_and(|p| {
            (0..3).all(|i| (p[i] - c.angles[i]).abs() <= self.tolerance) && (p[3] - c.spread).abs() <= self.tolerance
        }))
    }
}

/// Moves the spread and the fingers to a hand shape; done within
/// `tolerance`. Every attribute may change while it runs.
#[derive(Debug, Clone)]
pub struct Preshape {
    a: PreshapeAttributes,
    shape: Shape,
}

impl Preshape {
    fn command(a: &PreshapeAttributes) -> FingersCommand {
        FingersCommand { spread: a.spread, angles: a.fingers, speed: a.speed, forces: [a.force; 3] }
    }
}

impl Component for Preshape {
    const ID: &'static str = "barrett.preshape";
    const DOC: &'static str = "Moves the spread and the three fingers to a hand shape; done within `tolerance`.";
    type Attributes = PreshapeAttributes;
}

impl PrimitiveController for Preshape {
    const ACTUATOR: &'static str = HAND;
    const READS: &'static [ChannelId] = &[BARRETT_POSITION.id()];

    fn build(a: PreshapeAttributes, inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        let shape =
            Shape { command: Self::command(&a), tolerance: a.tolerance, position: inputs.get(BARRETT_POSITION)? };
        Ok(Self { a, shape })
    }

    fn step(&mut self, frame: &SensorFrame<'_>, _: &TickContext, out: &mut Command) -> Result<StepStatus, PluginError> {
        Ok(self.shape.step(frame, out))
    }

    fn attributes_mut(&mut self) -> Option<&mut PreshapeAttributes> {
        Some(&mut self.a)
    }

    fn attributes_changed(&mut self) -> Result<(), PluginError> {
        self.shape.command = Self::command(&self.a);
        self.shape.tolerance = self.a.tolerance;
        Ok(())
    }
}

/// The attributes of `barrett.release` (besides [`ContactAttributes`]).
#[derive(Attributes, Clone, Debug)]
pub struct ReleaseAttributes {
    /// Spread of F1 and F2 to open to.
    #[attr(unit = "rad", range = (0, std::f64::consts::PI), default = centre_spread())]
    pub spread: f64,
    /// Proximal angles of F1, F2, F3 to open to.
    #[attr(unit = "rad", range = (0, MAX_PROXIMAL), default = [0.0; 3])]
    pub fingers: [f64; 3],
    /// Finger speed.
    #[attr(unit = "rad/s", range = (0.01, FINGER_SPEED), default = 1.0)]
    pub speed: f64,
}

/// Opens the fingers to release the object; done when there and no strain
/// gauge feels it any more.
#[derive(Debug, Clone)]
pub struct Release {
    shape: Shape,
    strain: Input<[f64; 3]>,
    contact_torque: f64,
}

impl Component for Release {
    const ID: &'static str = "barrett.release";
    const DOC: &'static str = "Opens the fingers to a hand shape; done there, with no finger feeling the object.";
    type Attributes = Both<ReleaseAttributes, ContactAttributes>;
}

impl PrimitiveController for Release {
    const ACTUATOR: &'static str = HAND;
    const READS: &'static [ChannelId] = &[BARRETT_POSITION.id(), BARRETT_STRAIN.id()];

    fn build(Both(a, contact): Self::Attributes, inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        Ok(Self {
            shape: Shape {
                command: FingersCommand { spread: a.spread, angles: a.fingers, speed: a.speed, forces: [5.0; 3] },
                tolerance: 0.02,
                position: inputs.get(BARRETT_POSITION)?,
            },
            strain: inputs.get(BARRETT_STRAIN)?,
            contact_torque: contact.contact_torque,
        })
    }

    fn step(&mut self, frame: &SensorFrame<'_>, _: &TickContext, out: &mut Command) -> Result<StepStatus, PluginError> {
        let open = self.shape.step(frame, out);
        let free = frame
            .get(&self.strain)
            .is_none_or(|s| s.iter().all(|c| (c - STRAIN_ZERO) / STRAIN_COUNTS_PER_NM < self.contact_torque));
        Ok(StepStatus::done_if(open == StepStatus::Done && free))
    }
}

/// The attributes of `barrett.strain_grasp` (besides [`ContactAttributes`]).
#[derive(Attributes, Clone, Debug)]
pub struct StrainGraspAttributes {
    /// The object's believed mass (from the action).
    #[attr(unit = "kg", range = (0, 6))]
    pub object_mass: f64,
    /// The friction coefficient assumed at the fingertips (an estimate, below the usual).
    #[attr(range = (0.05, 2.0), default = 0.5)]
    pub friction: f64,
    /// How many times the believed weight the fingers' friction is to carry.
    #[attr(range = (1, 10), default = 2.0)]
    pub safety_factor: f64,
    /// Relative force tolerance of `done`.
    #[attr(range = (0.01, 0.5), default = 0.1)]
    pub tolerance: f64,
    /// How long every force must stay within `tolerance` for `done`.
    #[attr(unit = "s", range = (0, 5), default = 0.1)]
    pub hold_s: f64,
    /// Finger speed while closing.
    #[attr(unit = "rad/s", range = (0.01, FINGER_SPEED), default = 0.5)]
    pub close_speed: f64,
    /// Integral gain of the force loops.
    #[attr(unit = "1/s", range = (0, 1000), default = 10.0)]
    pub gain: f64,
    /// Strain gauge calibration: the lever from the distal joint to the fingertip pad.
    #[attr(unit = "m", range = (0.005, 0.1), default = STRAIN_LEVER)]
    pub lever: f64,
    /// Spread to hold while grasping (the hand shape's).
    #[attr(unit = "rad", range = (0, std::f64::consts::PI), default = centre_spread())]
    pub spread: f64,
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
    a: StrainGraspAttributes,
    weight: f64,
    contact_torque: f64,
    strain: Input<[f64; 3]>,
    position: Input<[f64; 4]>,
    // Run state.
    stopped_at: [Option<f64>; 3],
    limits: [f64; 3],
    within_since: Option<f64>,
    last_stamp: f64,
}

impl Component for StrainGrasp {
    const ID: &'static str = "barrett.strain_grasp";
    const DOC: &'static str = "Each finger closes until its strain gauge feels contact; then all squeeze to force targets from the believed mass.";
    type Attributes = Both<StrainGraspAttributes, ContactAttributes>;
}

impl PrimitiveController for StrainGrasp {
    const ACTUATOR: &'static str = HAND;
    const READS: &'static [ChannelId] = &[BARRETT_STRAIN.id(), BARRETT_POSITION.id()];

    fn build(Both(a, contact): Self::Attributes, inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        let weight = a.object_mass * 9.81 * a.safety_factor;
        let targets = force_targets(weight, a.friction, a.spread);
        if targets.iter().any(|t| *t > FINGER_MAX_FORCE) {
            return Err(PluginError::new(format!(
                "the grasp needs {targets:.1?} N per finger for the believed mass, above the fingers' {FINGER_MAX_FORCE} N"
            )));
        }
        Ok(Self {
            a,
            weight,
            contact_torque: contact.contact_torque,
            strain: inputs.get(BARRETT_STRAIN)?,
            position: inputs.get(BARRETT_POSITION)?,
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
        out: &mut Command,
    ) -> Result<StepStatus, PluginError> {
        let a = &self.a;
        let position = frame.get(&self.position);
        let spread = position.map_or(centre_spread(), |p| p[3]);
        let forces = frame.get(&self.strain).map_or([0.0; 3], |s| finger_forces(s, a.lever));
        let stamp = frame.stamp_of(&self.strain);
        let fresh = stamp.is_finite() && stamp != self.last_stamp;
        let dt = if fresh && self.last_stamp.is_finite() { stamp - self.last_stamp } else { 0.0 };
        if fresh {
            self.last_stamp = stamp;
        }
        let contact_force = self.contact_torque / a.lever;
        for (i, stop) in self.stopped_at.iter_mut().enumerate() {
            if stop.is_none() && forces[i] > contact_force {
                *stop = Some(position.map_or(0.0, |p| p[i]));
            }
        }
        let targets = force_targets(self.weight, a.friction, spread);
        let mut command = FingersCommand { spread, angles: [0.0; 3], speed: a.close_speed, forces: [0.0; 3] };
        let mut status = StepStatus::Running;
        if self.stopped_at.iter().all(Option::is_some) {
            // Squeeze: every finger presses on, its force limit regulated.
            let mut within = true;
            for i in 0..3 {
                let error = targets[i] - forces[i];
                self.limits[i] = (self.limits[i] + a.gain * error * dt).clamp(0.0, FINGER_MAX_FORCE);
                within &= error.abs() <= a.tolerance * targets[i];
                command.angles[i] = MAX_PROXIMAL;
                command.forces[i] = self.limits[i];
            }
            if within {
                let since = *self.within_since.get_or_insert(ctx.time_s);
                if ctx.time_s - since >= a.hold_s {
                    status = StepStatus::Done;
                }
            } else {
                self.within_since = None;
            }
        } else {
            // Close each finger until its own gauge feels the object, then hold it there.
            for (i, stop) in self.stopped_at.iter().enumerate() {
                (command.angles[i], command.forces[i]) = match stop {
                    Some(at) => (*at, contact_force),
                    None => (MAX_PROXIMAL, 2.0 * contact_force),
                };
            }
            self.limits = targets;
        }
        *out = Command::Fingers(command);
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
