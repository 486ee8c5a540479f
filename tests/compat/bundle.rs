//! The compatibility fixture bundle (docs/writing-plugins.md, "Compatibility
//! policy"): the same source built against three plugin-api versions — the
//! frozen 0.1.0 snapshot (older than the runtime), the runtime's own, and a
//! 0.1.99 (newer) — by `runtime/tests/integration/compat.rs`.

use eima_plugin_api::{
    AttributeSet, ChannelSlot, Component, ComponentDescriptor, PluginError, SensorFrame, TickContext,
    TransitionCondition,
};

/// Holds once the state has lasted a second.
pub struct AfterOneSecond;

impl Component for AfterOneSecond {
    const ID: &'static str = "compat.after_one_second";
    fn descriptor() -> ComponentDescriptor {
        ComponentDescriptor::condition(Self::ID).doc("Holds once the state has lasted a second.")
    }
}

impl TransitionCondition for AfterOneSecond {
    fn build(_: &AttributeSet, _: &[ChannelSlot]) -> Result<Self, PluginError> {
        Ok(Self)
    }
    fn check(&mut self, _: &SensorFrame<'_>, ctx: &TickContext) -> Result<bool, PluginError> {
        Ok(ctx.state_time_s >= 1.0)
    }
}

eima_plugin_api::export_bundle! {
    conditions: [AfterOneSecond],
}
