//! The compatibility fixture bundle (docs/writing-plugins.md, "Compatibility
//! policy"): this source built against the runtime's own plugin-api and
//! against a newer one of its line (0.2.99), by
//! `runtime/tests/integration/compat.rs`. `bundle_0_1.rs` is the same
//! bundle written for plugin-api 0.1, built against the frozen 0.1.2
//! sources in `plugin-api-0.1.2/`.

use eima_plugin_api::{Component, Inputs, PluginError, SensorFrame, TickContext, TransitionCondition};

/// Holds once the state has lasted a second.
pub struct AfterOneSecond;

impl Component for AfterOneSecond {
    const ID: &'static str = "compat.after_one_second";
    const DOC: &'static str = "Holds once the state has lasted a second.";
    type Attributes = ();
}

impl TransitionCondition for AfterOneSecond {
    fn build(_: (), _: &Inputs<'_>) -> Result<Self, PluginError> {
        Ok(Self)
    }
    fn check(&mut self, _: &SensorFrame<'_>, ctx: &TickContext) -> Result<bool, PluginError> {
        Ok(ctx.state_time_s >= 1.0)
    }
}

eima_plugin_api::export_bundle! {
    conditions: [AfterOneSecond],
}
