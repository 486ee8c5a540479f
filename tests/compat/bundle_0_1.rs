//! The compatibility fixture bundle as a plugin-api 0.1 bundle was written,
//! built against the frozen plugin-api 0.1.2 sources in
//! `plugin-api-0.1.2/` (a copy of `plugin-api/` at the last 0.1 release, kept
//! only for this test) by `runtime/tests/integration/compat.rs`: a runtime
//! of the 0.2 line must refuse it, saying what to rebuild.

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
