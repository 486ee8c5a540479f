//! # A template eima bundle
//!
//! Two components that work on any platform, because they use only the
//! common arm interface (`arm.pose` in, a Cartesian twist out):
//!
//! - `template.dwell` (primitive controller, arm): holds the pose the arm
//!   had when the state was entered, with a proportional law, and reports
//!   done after `seconds` — a pause, e.g. to let an object settle after a
//!   release;
//! - `template.arm_settled` (transition condition): holds once the tool
//!   centre point has moved less than `tolerance` for `window_s` — the arm
//!   has come to rest;
//! - `template.sim` (hardware driver, arm): a minimal simulated arm — a
//!   tool centre point that follows the commanded twist — with the command
//!   watchdog every arm driver must have: no fresh command for
//!   `watchdog_cycles` command periods, and it brakes to a stop at
//!   `brake_deceleration`, then goes silent (its `arm.pose` goes stale, so
//!   the runtime raises `hardware_failure`).
//!
//! Replace them with your own; the rules for `build`, `enter`, `step` and
//! `check` are in docs/writing-plugins.md (no allocation, no blocking, no
//! panics on the hot path; everything a component needs is prepared in `build`).
//!
//! ```
//! use eima_plugin_api::{AttrValue, AttributeSet, ChannelSlot, Component, SensorFrame, TickContext, TransitionCondition};
//! use eima_template_bundle::ArmSettled;
//!
//! let attrs = AttributeSet::resolve(&ArmSettled::descriptor().attributes, &AttributeSet::new()).unwrap();
//! let mut settled = ArmSettled::build(&attrs, &[ChannelSlot { index: 0, offset: 0, len: 7 }]).unwrap();
//! let pose = [0.4, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0];
//! let mut held = false;
//! for k in 0..200 {
//!     let t = k as f64 * 0.001;
//!     let ctx = TickContext { time_s: t, state_time_s: t, dt_s: 0.001, ..TickContext::default() };
//!     held = settled.check(&SensorFrame::new(&pose, &[t]), &ctx).unwrap();
//! }
//! assert!(held, "a still arm has settled after the window");
//! ```

use eima_plugin_api::{
    ActuatorCommand, AttrSpec, AttributeSet, ChannelSlot, ChannelWriter, Component, ComponentDescriptor,
    DriverSetup, HardwareDriver, PluginError, Pose, PrimitiveController, SensorFrame, StepStatus, TickContext,
    TransitionCondition, Twist,
};

/// Holds the entry pose for `seconds`, then reports done (and keeps holding).
pub struct Dwell {
    seconds: f64,
    gain: f64,
    pose: ChannelSlot,
    hold: Option<[f64; 3]>,
}

impl Component for Dwell {
    const ID: &'static str = "template.dwell";

    fn descriptor() -> ComponentDescriptor {
        ComponentDescriptor::controller(Self::ID, "arm")
            .doc("Holds the pose the arm had on entry; done after `seconds`.")
            .requires("arm.pose")
            .attribute(
                AttrSpec::number("seconds", "s").doc("How long to dwell.").range(0.0, 600.0).default_number(0.5),
            )
            .attribute(
                AttrSpec::number("gain", "1/s").doc("Gain of the position hold.").range(0.0, 100.0).default_number(2.0),
            )
    }
}

impl PrimitiveController for Dwell {
    fn build(attributes: &AttributeSet, channels: &[ChannelSlot]) -> Result<Self, PluginError> {
        // `channels` holds one slot per `requires` entry, in order.
        let [pose] = channels else {
            return Err(PluginError::new("template.dwell needs exactly one channel, arm.pose"));
        };
        Ok(Self { seconds: attributes.number("seconds")?, gain: attributes.number("gain")?, pose: *pose, hold: None })
    }

    fn enter(&mut self, _ctx: &TickContext) -> Result<(), PluginError> {
        self.hold = None; // taken from the first sample of this visit
        Ok(())
    }

    fn step(
        &mut self,
        frame: &SensorFrame<'_>,
        ctx: &TickContext,
        out: &mut ActuatorCommand,
    ) -> Result<StepStatus, PluginError> {
        let Some(now) = Pose::from_slice(frame.read(self.pose)) else {
            out.set_twist(Twist::ZERO);
            return Ok(StepStatus::Running);
        };
        let hold = *self.hold.get_or_insert(now.position);
        let linear = [0, 1, 2].map(|i| self.gain * (hold[i] - now.position[i]));
        out.set_twist(Twist { linear, angular: [0.0; 3] });
        Ok(if ctx.state_time_s >= self.seconds { StepStatus::Done } else { StepStatus::Running })
    }
}

/// Holds once the tool centre point has stayed within `tolerance` of where
/// it was for `window_s`.
pub struct ArmSettled {
    tolerance: f64,
    window_s: f64,
    pose: ChannelSlot,
    anchor: Option<([f64; 3], f64)>,
}

impl Component for ArmSettled {
    const ID: &'static str = "template.arm_settled";

    fn descriptor() -> ComponentDescriptor {
        ComponentDescriptor::condition(Self::ID)
            .doc("Holds once the tool centre point has moved less than `tolerance` for `window_s`.")
            .requires("arm.pose")
            .attribute(
                AttrSpec::number("tolerance", "m")
                    .doc("How far the arm may move and still be at rest.")
                    .range(1e-6, 0.1)
                    .default_number(5e-4),
            )
            .attribute(
                AttrSpec::number("window_s", "s")
                    .doc("How long the arm must have been at rest.")
                    .range(0.0, 60.0)
                    .default_number(0.1),
            )
    }
}

impl TransitionCondition for ArmSettled {
    fn build(attributes: &AttributeSet, channels: &[ChannelSlot]) -> Result<Self, PluginError> {
        let [pose] = channels else {
            return Err(PluginError::new("template.arm_settled needs exactly one channel, arm.pose"));
        };
        Ok(Self {
            tolerance: attributes.number("tolerance")?,
            window_s: attributes.number("window_s")?,
            pose: *pose,
            anchor: None,
        })
    }

    fn enter(&mut self, _ctx: &TickContext) -> Result<(), PluginError> {
        self.anchor = None;
        Ok(())
    }

    fn check(&mut self, frame: &SensorFrame<'_>, ctx: &TickContext) -> Result<bool, PluginError> {
        let Some(now) = Pose::from_slice(frame.read(self.pose)) else { return Ok(false) };
        let (at, since) = *self.anchor.get_or_insert((now.position, ctx.time_s));
        let moved = (0..3).map(|i| (now.position[i] - at[i]).powi(2)).sum::<f64>().sqrt();
        if moved > self.tolerance {
            self.anchor = Some((now.position, ctx.time_s));
            return Ok(false);
        }
        Ok(ctx.time_s - since >= self.window_s)
    }
}

/// A minimal simulated arm: its tool centre point follows the commanded
/// twist (no joints), publishes `arm.pose` every command period, and stops
/// by its command watchdog when the commands stop.
pub struct TemplateSim {
    position: [f64; 3],
    velocity: [f64; 3],
    /// The device's command period, s (here: its `arm.pose` period).
    period_s: f64,
    watchdog_cycles: f64,
    brake_deceleration: f64,
    since_command_s: f64,
    /// Armed by the first command.
    armed: bool,
    tripped: bool,
    next_publish_s: f64,
}

impl TemplateSim {
    /// The device's command period (and `arm.pose`'s), s.
    pub const PERIOD_S: f64 = 0.004;
}

impl Component for TemplateSim {
    const ID: &'static str = "template.sim";

    fn descriptor() -> ComponentDescriptor {
        ComponentDescriptor::driver(Self::ID, &["arm"])
            .doc("A tool centre point that follows the commanded twist, with a command watchdog.")
            .provides("arm.pose", 7, Self::PERIOD_S, "m, quaternion (tool centre point, world)")
            .attribute(AttrSpec::vector("start_position", "m", 3).default_vector(&[0.4, 0.0, 0.3]))
            .attribute(
                AttrSpec::number("watchdog_cycles", "")
                    .doc("Command periods without a fresh arm command after which the arm brakes and goes silent.")
                    .range(1.0, 1000.0)
                    .default_number(3.0),
            )
            .attribute(
                AttrSpec::number("brake_deceleration", "m/s²")
                    .doc("How fast the tripped watchdog brakes the tool.")
                    .range(0.1, 100.0)
                    .default_number(5.0),
            )
    }
}

impl HardwareDriver for TemplateSim {
    fn build(a: &AttributeSet) -> Result<Self, PluginError> {
        let p = a.vector("start_position")?;
        Ok(Self {
            position: [p[0], p[1], p[2]],
            velocity: [0.0; 3],
            period_s: Self::PERIOD_S,
            watchdog_cycles: a.number("watchdog_cycles")?,
            brake_deceleration: a.number("brake_deceleration")?,
            since_command_s: 0.0,
            armed: false,
            tripped: false,
            next_publish_s: 0.0,
        })
    }

    fn start(&mut self, _setup: &DriverSetup) -> Result<(), PluginError> {
        Ok(())
    }

    fn command(&mut self, _actuator: usize, command: &ActuatorCommand) -> Result<(), PluginError> {
        // Once tripped the arm ignores commands until the driver is started again.
        if !self.tripped {
            self.velocity = command.twist().linear;
            self.since_command_s = 0.0;
            self.armed = true;
        }
        Ok(())
    }

    fn advance(&mut self, dt: f64) -> Result<(), PluginError> {
        self.since_command_s += dt;
        if self.armed && self.since_command_s > self.watchdog_cycles * self.period_s + 1e-9 {
            self.tripped = true;
            // Brake: the speed falls by brake_deceleration·dt a step.
            let speed = self.velocity.iter().map(|v| v * v).sum::<f64>().sqrt();
            let scale = if speed <= self.brake_deceleration * dt { 0.0 } else { 1.0 - self.brake_deceleration * dt / speed };
            self.velocity.iter_mut().for_each(|v| *v *= scale);
        }
        for (p, v) in self.position.iter_mut().zip(self.velocity) {
            *p += v * dt;
        }
        Ok(())
    }

    fn publish(&mut self, time_s: f64, out: &mut ChannelWriter<'_>) -> Result<(), PluginError> {
        // Tripped and at rest: silent, so the channel goes stale.
        let stopped = self.tripped && self.velocity == [0.0; 3];
        if !stopped && time_s + 1e-9 >= self.next_publish_s {
            self.next_publish_s += self.period_s;
            let [x, y, z] = self.position;
            out.write(0, &[x, y, z, 0.0, 0.0, 0.0, 1.0], time_s);
        }
        Ok(())
    }

    fn stop(&mut self) -> Result<(), PluginError> {
        self.velocity = [0.0; 3];
        Ok(())
    }
}

// One line exports the components, the bundle's info symbol and its root
// module, and wraps every call in a panic-containing shim.
eima_plugin_api::export_bundle! {
    controllers: [Dwell],
    conditions: [ArmSettled],
    drivers: [TemplateSim],
}

#[cfg(test)]
mod tests {
    use super::*;

    fn attrs<T: Component>() -> AttributeSet {
        AttributeSet::resolve(&T::descriptor().attributes, &AttributeSet::new()).unwrap()
    }

    #[test]
    fn dwell_pulls_back_to_the_entry_pose_and_is_done_after_its_seconds() {
        let slot = ChannelSlot { index: 0, offset: 0, len: 7 };
        let mut d = Dwell::build(&attrs::<Dwell>(), &[slot]).unwrap();
        d.enter(&TickContext::default()).unwrap();
        let mut out = ActuatorCommand::default();
        let entry = [0.4, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0];
        let ctx = |t: f64| TickContext { state_time_s: t, ..TickContext::default() };
        assert_eq!(d.step(&SensorFrame::new(&entry, &[0.0]), &ctx(0.0), &mut out).unwrap(), StepStatus::Running);
        let drifted = [0.41, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0];
        d.step(&SensorFrame::new(&drifted, &[0.1]), &ctx(0.1), &mut out).unwrap();
        assert!(out.twist().linear[0] < 0.0, "back towards the entry pose");
        assert_eq!(d.step(&SensorFrame::new(&entry, &[0.6]), &ctx(0.6), &mut out).unwrap(), StepStatus::Done);
    }

    #[test]
    fn a_moving_arm_has_not_settled() {
        let slot = ChannelSlot { index: 0, offset: 0, len: 7 };
        let mut s = ArmSettled::build(&attrs::<ArmSettled>(), &[slot]).unwrap();
        for k in 0..1000 {
            let t = k as f64 * 0.001;
            let pose = [0.4 + 0.05 * t, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0];
            let ctx = TickContext { time_s: t, ..TickContext::default() };
            assert!(!s.check(&SensorFrame::new(&pose, &[t]), &ctx).unwrap(), "at {t} s");
        }
    }

    /// The driver contract's command watchdog: commands keep the arm moving;
    /// once they stop, it brakes within v·N·T + v²/(2a) and goes silent.
    #[test]
    fn the_sim_brakes_and_goes_silent_when_its_commands_stop() {
        let mut sim = TemplateSim::build(&attrs::<TemplateSim>()).unwrap();
        let go = ActuatorCommand::from_twist(Twist { linear: [0.2, 0.0, 0.0], angular: [0.0; 3] });
        let (mut data, mut stamps) = ([0.0; 7], [f64::NAN]);
        let slots = [ChannelSlot { index: 0, offset: 0, len: 7 }];
        let dt = 0.001;
        let mut t = 0.0;
        for _ in 0..100 {
            sim.command(0, &go).unwrap();
            sim.advance(dt).unwrap();
            t += dt;
        }
        let at_stall = sim.position[0];
        // The commands stop; the arm keeps being stepped, and published.
        for _ in 0..2000 {
            sim.advance(dt).unwrap();
            t += dt;
            sim.publish(t, &mut ChannelWriter::new(&mut data, &mut stamps, &slots)).unwrap();
        }
        let moved = sim.position[0] - at_stall;
        let bound = 0.2 * 3.0 * TemplateSim::PERIOD_S + 0.2 * 0.2 / (2.0 * 5.0);
        assert!(moved > 0.0 && moved <= bound, "moved {moved} m, bound {bound} m");
        assert!(t - stamps[0] > 1.0, "still publishing: last sample at {} s", stamps[0]);
        sim.command(0, &go).unwrap();
        sim.advance(dt).unwrap();
        assert_eq!(sim.velocity, [0.0; 3], "a tripped arm ignores commands");
    }
}
