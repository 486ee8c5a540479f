//! Generic transition conditions.

use eima_plugin_api::{Attributes, Component, Inputs, PluginError, SensorFrame, TickContext, TransitionCondition};

/// The attributes of [`Timeout`].
#[derive(Attributes, Debug, Clone)]
pub struct TimeoutAttributes {
    /// How long the state may last.
    #[attr(unit = "s", range = (1e-3, 1e6))]
    pub seconds: f64,
}

/// The abstract `timeout` property: holds once the state has lasted
/// `seconds`. `seconds` may change while the state runs.
#[derive(Debug, Clone)]
pub struct Timeout {
    attributes: TimeoutAttributes,
}

impl Component for Timeout {
    const ID: &'static str = "common.timeout";
    const DOC: &'static str = "Holds once the current state has lasted `seconds`.";
    type Attributes = TimeoutAttributes;
}

impl TransitionCondition for Timeout {
    fn build(attributes: TimeoutAttributes, _inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        Ok(Self { attributes })
    }

    fn check(&mut self, _frame: &SensorFrame<'_>, ctx: &TickContext) -> Result<bool, PluginError> {
        Ok(ctx.state_time_s >= self.attributes.seconds)
    }

    fn attributes_mut(&mut self) -> Option<&mut TimeoutAttributes> {
        Some(&mut self.attributes)
    }
}

/// The abstract `success` property: holds once every controller of the state
/// reported that it reached its target.
#[derive(Debug, Clone, Default)]
pub struct ControllersDone;

impl Component for ControllersDone {
    const ID: &'static str = "common.controllers_done";
    const DOC: &'static str = "Holds once every controller of the current state is done (the `success` property).";
    type Attributes = ();
}

impl TransitionCondition for ControllersDone {
    fn build(_attributes: (), _inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        Ok(Self)
    }

    fn check(&mut self, _frame: &SensorFrame<'_>, ctx: &TickContext) -> Result<bool, PluginError> {
        Ok(ctx.controllers_done)
    }
}

/// The abstract `hardware_failure` property: holds once the runtime has seen
/// a hardware fault (a driver's fault, or a stale sensor channel).
#[derive(Debug, Clone, Default)]
pub struct HardwareFailure;

impl Component for HardwareFailure {
    const ID: &'static str = "common.hardware_failure";
    const DOC: &'static str =
        "Holds once a driver reported a fault or a sensor channel went stale (the `hardware_failure` property).";
    type Attributes = ();
}

impl TransitionCondition for HardwareFailure {
    fn build(_attributes: (), _inputs: &Inputs<'_>) -> Result<Self, PluginError> {
        Ok(Self)
    }

    fn check(&mut self, _frame: &SensorFrame<'_>, ctx: &TickContext) -> Result<bool, PluginError> {
        Ok(ctx.hardware_fault)
    }
}

#[cfg(test)]
mod tests {
    use eima_plugin_api::{AttrValue, AttributeSet, condition_box};

    use super::*;

    #[test]
    fn timeout_holds_from_its_duration_on() {
        let attrs = TimeoutAttributes::parse(&AttributeSet::new().with("seconds", AttrValue::Number(2.0))).unwrap();
        let t = Timeout::build(attrs, &Inputs::new(Timeout::ID, Timeout::READS, &[])).unwrap();
        // Through the ABI shim, as the runtime's slow interface changes it.
        let mut t = condition_box(t);
        let frame = SensorFrame::new(&[], &[]);
        let at = |s| TickContext { state_time_s: s, ..Default::default() };
        assert!(!t.check(&frame, &at(1.999)).unwrap());
        assert!(t.check(&frame, &at(2.0)).unwrap());
        let seconds = Timeout::descriptor().attribute_index("seconds").unwrap() as u32;
        t.set_attribute(seconds, &AttrValue::Number(5.0)).unwrap();
        assert!(!t.check(&frame, &at(4.0)).unwrap());
    }

    #[test]
    fn timeout_schema_refuses_zero_and_negative() {
        let schema = Timeout::descriptor().attributes;
        for bad in [0.0, -1.0, f64::INFINITY] {
            let given = AttributeSet::new().with("seconds", AttrValue::Number(bad));
            assert!(AttributeSet::resolve(&schema, &given).is_err(), "{bad} accepted");
        }
    }
}
