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
//!   has come to rest.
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
    ActuatorCommand, AttrSpec, AttributeSet, ChannelSlot, Component, ComponentDescriptor, PluginError, Pose,
    PrimitiveController, SensorFrame, StepStatus, TickContext, TransitionCondition, Twist,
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

// One line exports both components, the bundle's info symbol and its root
// module, and wraps every call in a panic-containing shim.
eima_plugin_api::export_bundle! {
    controllers: [Dwell],
    conditions: [ArmSettled],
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
}
