//! # A template eima bundle
//!
//! Three components that work on any platform, because they use only the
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
//! Each is written the plugin-api 0.2 way, every thing declared once:
//!
//! - **attributes**: a struct with `#[derive(Attributes)]`, one field per
//!   attribute, its doc comment the attribute's documentation and
//!   `#[attr(…)]` its unit, range and default (without a default it is
//!   required). The runtime checks a manifest's values against it before
//!   anything runs; `build` receives the struct, typed and complete;
//! - **channels**: typed constants, by name (the well-known ones in
//!   `eima_plugin_api::channels`). A controller or condition lists what it
//!   reads in `READS` and gets a typed handle for each in `build`
//!   (`inputs.get(ARM_POSE)?`), which `frame.get(&handle)` reads each tick;
//!   a driver lists what it provides in `PROVIDES`, with periods, and writes
//!   through `outputs.get(ARM_POSE)?` handles;
//! - **commands**: typed — a controller of the arm writes
//!   `*out = Command::Twist(…)`, a driver matches on the `Command` it gets.
//!
//! Replace them with your own; the rules for `build`, `enter`, `step` and
//! `check` are in docs/writing-plugins.md (no allocation, no blocking, no
//! panics on the hot path; everything a component needs is prepared in `build`).
//!
//! ```
//! use eima_plugin_api::{Attributes, Inputs, SensorFrame, TickContext, TransitionCondition};
//! use eima_plugin_api::{ChannelSlot, Component};
//! use eima_template_bundle::{ArmSettled, ArmSettledAttributes};
//!
//! // Every attribute at its default, checked as the runtime checks a manifest's.
//! let attributes = ArmSettledAttributes::defaults().unwrap();
//! // `arm.pose`, the one channel it reads, alone in a hand-made frame.
//! let slots = [ChannelSlot { index: 0, offset: 0, len: 7 }];
//! let mut settled = ArmSettled::build(attributes, &Inputs::new(ArmSettled::ID, ArmSettled::READS, &slots)).unwrap();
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
    ARM, Attributes, ChannelId, ChannelWriter, Command, Component, HardwareDriver, Input, Inputs, Output, Outputs,
    PluginError, Pose, PrimitiveController, Provided, Result, SensorFrame, StepStatus, TickContext,
    TransitionCondition, Twist, channels::ARM_POSE,
};

/// The attributes of [`Dwell`]. Each field is one attribute, as manifests
/// and actions write it (`attributes = { seconds = 1.0 }`); its doc comment
/// is the attribute's documentation in `eima plugins`.
#[derive(Attributes, Clone, Debug)]
pub struct DwellAttributes {
    /// How long to dwell.
    #[attr(unit = "s", range = (0, 600), default = 0.5)]
    pub seconds: f64,
    /// Gain of the position hold.
    #[attr(unit = "1/s", range = (0, 100), default = 2.0)]
    pub gain: f64,
}

/// Holds the entry pose for `seconds`, then reports done (and keeps holding).
pub struct Dwell {
    attributes: DwellAttributes,
    /// The handle on `arm.pose`, bound by name when the controller is built.
    pose: Input<Pose>,
    /// The position to hold, taken from the first sample of each visit.
    hold: Option<[f64; 3]>,
}

impl Component for Dwell {
    const ID: &'static str = "template.dwell";
    const DOC: &'static str = "Holds the pose the arm had on entry; done after `seconds`.";
    type Attributes = DwellAttributes;
}

// The controller: the actuator it claims, the channels it reads (checked
// against what the platform's drivers provide before anything runs), and
// the calls. Its attributes do not change while it runs; to accept changes,
// return `Some(&mut self.attributes)` from `attributes_mut` (and recompute
// what depends on them in `attributes_changed`).
impl PrimitiveController for Dwell {
    const ACTUATOR: &'static str = ARM;
    const READS: &'static [ChannelId] = &[ARM_POSE.id()];

    fn build(attributes: DwellAttributes, inputs: &Inputs<'_>) -> Result<Self> {
        Ok(Self { attributes, pose: inputs.get(ARM_POSE)?, hold: None })
    }

    fn enter(&mut self, _ctx: &TickContext) -> Result<()> {
        self.hold = None;
        Ok(())
    }

    fn step(&mut self, frame: &SensorFrame<'_>, ctx: &TickContext, out: &mut Command) -> Result<StepStatus> {
        // The latest sample, typed (a `Pose`); `None` until the channel first
        // publishes. `out` holds a zero twist until the step writes another.
        let Some(now) = frame.get(&self.pose) else { return Ok(StepStatus::Running) };
        let hold = *self.hold.get_or_insert(now.position);
        *out = Twist::linear([0, 1, 2].map(|i| self.attributes.gain * (hold[i] - now.position[i]))).into();
        Ok(StepStatus::done_if(ctx.state_time_s >= self.attributes.seconds))
    }
}

/// The attributes of [`ArmSettled`].
#[derive(Attributes, Clone, Debug)]
pub struct ArmSettledAttributes {
    /// How far the arm may move and still be at rest.
    #[attr(unit = "m", range = (1e-6, 0.1), default = 5e-4)]
    pub tolerance: f64,
    /// How long the arm must have been at rest.
    #[attr(unit = "s", range = (0, 60), default = 0.1)]
    pub window_s: f64,
}

/// Holds once the tool centre point has stayed within `tolerance` of where
/// it was for `window_s`.
pub struct ArmSettled {
    attributes: ArmSettledAttributes,
    pose: Input<Pose>,
    /// Where the arm came to rest, and when.
    anchor: Option<([f64; 3], f64)>,
}

impl Component for ArmSettled {
    const ID: &'static str = "template.arm_settled";
    const DOC: &'static str = "Holds once the tool centre point has moved less than `tolerance` for `window_s`.";
    type Attributes = ArmSettledAttributes;
}

impl TransitionCondition for ArmSettled {
    const READS: &'static [ChannelId] = &[ARM_POSE.id()];

    fn build(attributes: ArmSettledAttributes, inputs: &Inputs<'_>) -> Result<Self> {
        Ok(Self { attributes, pose: inputs.get(ARM_POSE)?, anchor: None })
    }

    fn enter(&mut self, _ctx: &TickContext) -> Result<()> {
        self.anchor = None;
        Ok(())
    }

    fn check(&mut self, frame: &SensorFrame<'_>, ctx: &TickContext) -> Result<bool> {
        let Some(now) = frame.get(&self.pose) else { return Ok(false) };
        let (at, since) = *self.anchor.get_or_insert((now.position, ctx.time_s));
        let moved = (0..3).map(|i| (now.position[i] - at[i]).powi(2)).sum::<f64>().sqrt();
        if moved > self.attributes.tolerance {
            self.anchor = Some((now.position, ctx.time_s));
            return Ok(false);
        }
        Ok(ctx.time_s - since >= self.attributes.window_s)
    }
}

/// The attributes of [`TemplateSim`]: the device's settings, the command
/// watchdog's among them (so a person and a test can read them from
/// `eima plugins --json`).
#[derive(Attributes, Clone, Debug)]
pub struct TemplateSimAttributes {
    /// Where the tool centre point starts, world frame.
    #[attr(unit = "m", default = [0.4, 0.0, 0.3])]
    pub start_position: [f64; 3],
    /// Command periods without a fresh arm command after which the arm brakes and goes silent.
    #[attr(range = (1, 1000), default = 3.0)]
    pub watchdog_cycles: f64,
    /// How fast the tripped watchdog brakes the tool.
    #[attr(unit = "m/s²", range = (0.1, 100), default = 5.0)]
    pub brake_deceleration: f64,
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
    /// The handle `arm.pose` is written through.
    pose: Output<Pose>,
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
    const DOC: &'static str = "A tool centre point that follows the commanded twist, with a command watchdog.";
    type Attributes = TemplateSimAttributes;
}

// The driver: the actuators it drives, the channels it provides with their
// periods (`eima plugins` lists them; controllers' `READS` are checked
// against them), a typed handle for each from `outputs.get` in `build`, and
// the calls: `command` gets the arbitrated `Command` of each actuator, and
// `publish` writes each channel through its handle.
impl HardwareDriver for TemplateSim {
    const ACTUATORS: &'static [&'static str] = &[ARM];
    const PROVIDES: &'static [Provided] = &[ARM_POSE.every(Self::PERIOD_S)];

    fn build(a: TemplateSimAttributes, outputs: &Outputs) -> Result<Self> {
        Ok(Self {
            position: a.start_position,
            velocity: [0.0; 3],
            period_s: Self::PERIOD_S,
            watchdog_cycles: a.watchdog_cycles,
            brake_deceleration: a.brake_deceleration,
            pose: outputs.get(ARM_POSE)?,
            since_command_s: 0.0,
            armed: false,
            tripped: false,
            next_publish_s: 0.0,
        })
    }

    fn command(&mut self, _actuator: usize, command: &Command) -> Result<()> {
        let velocity = match command {
            Command::Twist(twist) => twist.linear,
            // Nothing new: keep the last (a command all the same, for the watchdog).
            Command::None => self.velocity,
            other => {
                let kind = other.kind();
                return Err(PluginError::new(format!(
                    "template.sim: the arm takes a twist command, not a {kind} command"
                )));
            }
        };
        // Once tripped the arm ignores commands until the driver is started again.
        if !self.tripped {
            self.velocity = velocity;
            self.since_command_s = 0.0;
            self.armed = true;
        }
        Ok(())
    }

    fn advance(&mut self, dt: f64) -> Result<()> {
        self.since_command_s += dt;
        if self.armed && self.since_command_s > self.watchdog_cycles * self.period_s + 1e-9 {
            self.tripped = true;
            // Brake: the speed falls by brake_deceleration·dt a step.
            let speed = self.velocity.iter().map(|v| v * v).sum::<f64>().sqrt();
            let scale =
                if speed <= self.brake_deceleration * dt { 0.0 } else { 1.0 - self.brake_deceleration * dt / speed };
            self.velocity.iter_mut().for_each(|v| *v *= scale);
        }
        for (p, v) in self.position.iter_mut().zip(self.velocity) {
            *p += v * dt;
        }
        Ok(())
    }

    fn publish(&mut self, time_s: f64, out: &mut ChannelWriter<'_>) -> Result<()> {
        // Tripped and at rest: silent, so the channel goes stale.
        let stopped = self.tripped && self.velocity == [0.0; 3];
        if !stopped && time_s + 1e-9 >= self.next_publish_s {
            self.next_publish_s += self.period_s;
            out.write(self.pose, Pose { position: self.position, ..Pose::IDENTITY }, time_s);
        }
        Ok(())
    }

    fn stop(&mut self) -> Result<()> {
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
    use eima_plugin_api::ChannelSlot;

    use super::*;

    /// `arm.pose`, alone in a hand-made frame.
    const POSE_SLOT: [ChannelSlot; 1] = [ChannelSlot { index: 0, offset: 0, len: 7 }];

    #[test]
    fn dwell_pulls_back_to_the_entry_pose_and_is_done_after_its_seconds() {
        let inputs = Inputs::new(Dwell::ID, Dwell::READS, &POSE_SLOT);
        let mut d = Dwell::build(DwellAttributes::defaults().unwrap(), &inputs).unwrap();
        d.enter(&TickContext::default()).unwrap();
        let mut out = Command::None;
        let entry = [0.4, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0];
        let ctx = |t: f64| TickContext { state_time_s: t, ..TickContext::default() };
        assert_eq!(d.step(&SensorFrame::new(&entry, &[0.0]), &ctx(0.0), &mut out).unwrap(), StepStatus::Running);
        let drifted = [0.41, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0];
        d.step(&SensorFrame::new(&drifted, &[0.1]), &ctx(0.1), &mut out).unwrap();
        assert!(out.twist().unwrap().linear[0] < 0.0, "back towards the entry pose");
        assert_eq!(d.step(&SensorFrame::new(&entry, &[0.6]), &ctx(0.6), &mut out).unwrap(), StepStatus::Done);
    }

    #[test]
    fn a_moving_arm_has_not_settled() {
        let inputs = Inputs::new(ArmSettled::ID, ArmSettled::READS, &POSE_SLOT);
        let mut s = ArmSettled::build(ArmSettledAttributes::defaults().unwrap(), &inputs).unwrap();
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
        let outputs = Outputs::new(TemplateSim::ID, TemplateSim::PROVIDES);
        let mut sim = TemplateSim::build(TemplateSimAttributes::defaults().unwrap(), &outputs).unwrap();
        let go = Command::Twist(Twist::linear([0.2, 0.0, 0.0]));
        let (mut data, mut stamps) = ([0.0; 7], [f64::NAN]);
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
            sim.publish(t, &mut ChannelWriter::new(&mut data, &mut stamps, &POSE_SLOT)).unwrap();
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
