//! Generic transition conditions.

use eima_plugin_api::{
    AttrSpec, AttrValue, AttributeSet, ChannelSlot, Component, ComponentDescriptor, PluginError, SensorFrame,
    TickContext, TransitionCondition,
};

/// The abstract `timeout` property: holds once the state has lasted `seconds`.
#[derive(Debug, Clone)]
pub struct Timeout {
    seconds: f64,
}

impl Component for Timeout {
    const ID: &'static str = "common.timeout";

    fn descriptor() -> ComponentDescriptor {
        ComponentDescriptor::condition(Self::ID)
            .doc("Holds once the current state has lasted `seconds`.")
            .attribute(AttrSpec::number("seconds", "s").doc("How long the state may last.").range(1e-3, 1e6))
    }
}

impl TransitionCondition for Timeout {
    fn build(attributes: &AttributeSet, _channels: &[ChannelSlot]) -> Result<Self, PluginError> {
        Ok(Self { seconds: attributes.number("seconds")? })
    }

    fn check(&mut self, _frame: &SensorFrame<'_>, ctx: &TickContext) -> Result<bool, PluginError> {
        Ok(ctx.state_time_s >= self.seconds)
    }

    fn set_attribute(&mut self, index: usize, value: &AttrValue) -> Result<(), PluginError> {
        match (index, value) {
            (0, AttrValue::Number(s)) => {
                self.seconds = *s;
                Ok(())
            }
            _ => Err(PluginError::new("common.timeout has one number attribute, `seconds`")),
        }
    }
}

/// The abstract `success` property: holds once every controller of the state
/// reported that it reached its target.
#[derive(Debug, Clone, Default)]
pub struct ControllersDone;

impl Component for ControllersDone {
    const ID: &'static str = "common.controllers_done";

    fn descriptor() -> ComponentDescriptor {
        ComponentDescriptor::condition(Self::ID)
            .doc("Holds once every controller of the current state is done (the `success` property).")
    }
}

impl TransitionCondition for ControllersDone {
    fn build(_attributes: &AttributeSet, _channels: &[ChannelSlot]) -> Result<Self, PluginError> {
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

    fn descriptor() -> ComponentDescriptor {
        ComponentDescriptor::condition(Self::ID).doc(
            "Holds once a driver reported a fault or a sensor channel went stale (the `hardware_failure` property).",
        )
    }
}

impl TransitionCondition for HardwareFailure {
    fn build(_attributes: &AttributeSet, _channels: &[ChannelSlot]) -> Result<Self, PluginError> {
        Ok(Self)
    }

    fn check(&mut self, _frame: &SensorFrame<'_>, ctx: &TickContext) -> Result<bool, PluginError> {
        Ok(ctx.hardware_fault)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timeout_holds_from_its_duration_on() {
        let attrs = AttributeSet::new().with("seconds", AttrValue::Number(2.0));
        let mut t = Timeout::build(&attrs, &[]).unwrap();
        let frame = SensorFrame::new(&[], &[]);
        let at = |s| TickContext { state_time_s: s, ..Default::default() };
        assert!(!t.check(&frame, &at(1.999)).unwrap());
        assert!(t.check(&frame, &at(2.0)).unwrap());
        t.set_attribute(0, &AttrValue::Number(5.0)).unwrap();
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
