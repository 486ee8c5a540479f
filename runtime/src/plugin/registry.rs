//! Every component of every loaded bundle, by id, and the contained handles
//! the runtime builds from them.

use std::collections::HashMap;

use eima_plugin_api::{
    AttrValue, AttributeSet, ChannelSlot, ChannelWriter, Command, ComponentDescriptor, ComponentKind, ConditionBox,
    ControllerBox, DriverBox, DriverSetup, PluginError, SensorFrame, StepStatus, TickContext,
    abi_stable::std_types::{RResult, RSlice, RStr},
};

use super::{BuildError, BundleRequest, ComponentFault, LoadError, LoadErrors, LoadedBundle, SearchPath, load_bundle};

/// The loaded bundles of one manifest and an index of their components.
#[derive(Debug, Default)]
pub struct Registry {
    bundles: Vec<LoadedBundle>,
    by_id: HashMap<String, (usize, usize)>,
}

impl Registry {
    /// Loads every requested bundle. All failures are reported together; a
    /// component id provided by two bundles is a failure too.
    pub fn load(requests: &[BundleRequest], search: &SearchPath) -> Result<Self, LoadErrors> {
        let mut errors = Vec::new();
        let mut registry = Registry::default();
        for request in requests {
            let (path, found_in) = match search.locate(&request.source) {
                Ok(found) => found,
                Err((file, searched)) => {
                    let name = match &request.source {
                        super::BundleSource::Name(n) => n.clone(),
                        super::BundleSource::Path(p) => p.display().to_string(),
                    };
                    errors.push(LoadError::NotFound { name, file, searched });
                    continue;
                }
            };
            tracing::debug!(path = %path.display(), %found_in, "loading bundle");
            match load_bundle(&path, found_in, request.sha256.as_deref()) {
                Ok(bundle) => {
                    if let Err(e) = registry.add(bundle) {
                        errors.push(e);
                    }
                }
                Err(e) => errors.push(e),
            }
        }
        errors.extend(registry.display_channel_readers());
        if errors.is_empty() { Ok(registry) } else { Err(LoadErrors(errors)) }
    }

    /// Every controller or condition that reads a display-only channel: a
    /// well-known one ([`super::DISPLAY_ONLY_CHANNELS`]) or one a loaded
    /// driver marks so.
    fn display_channel_readers(&self) -> Vec<LoadError> {
        let marked: Vec<&str> = (self.bundles.iter().flat_map(|b| &b.components).flat_map(|d| &d.provides))
            .filter(|c| c.display_only)
            .map(|c| c.name.as_str())
            .collect();
        let display = |name: &str| super::DISPLAY_ONLY_CHANNELS.contains(&name) || marked.contains(&name);
        let mut errors = Vec::new();
        for bundle in &self.bundles {
            for d in &bundle.components {
                if let Some(channel) = d.requires.iter().find(|c| display(c.name.as_str())) {
                    errors.push(LoadError::ReadsDisplayChannel {
                        path: bundle.path.clone(),
                        component: d.id.to_string(),
                        kind: d.kind.name(),
                        channel: channel.name.to_string(),
                    });
                }
            }
        }
        errors
    }

    fn add(&mut self, bundle: LoadedBundle) -> Result<(), LoadError> {
        // Check every id before indexing any: a refused bundle leaves no trace.
        for d in &bundle.components {
            if let Some(&(ob, _)) = self.by_id.get(d.id.as_str()) {
                return Err(LoadError::DuplicateComponent {
                    id: d.id.to_string(),
                    first: self.bundles[ob].path.clone(),
                    second: bundle.path.clone(),
                });
            }
        }
        let b = self.bundles.len();
        for (c, d) in bundle.components.iter().enumerate() {
            self.by_id.insert(d.id.to_string(), (b, c));
        }
        self.bundles.push(bundle);
        Ok(())
    }

    /// The loaded bundles, in manifest order.
    pub fn bundles(&self) -> &[LoadedBundle] {
        &self.bundles
    }

    /// A component's descriptor and the bundle providing it.
    pub fn component(&self, id: &str) -> Option<(&LoadedBundle, &ComponentDescriptor)> {
        self.by_id.get(id).map(|&(b, c)| {
            let bundle = &self.bundles[b];
            (bundle, &bundle.components[c])
        })
    }

    fn prepare(
        &self,
        id: &str,
        kind: ComponentKind,
        attributes: &AttributeSet,
        channels: usize,
    ) -> Result<(&LoadedBundle, AttributeSet), BuildError> {
        let Some((bundle, d)) = self.component(id) else {
            return Err(BuildError::UnknownComponent {
                id: id.to_owned(),
                suggestion: crate::suggest::closest(id, self.by_id.keys().map(String::as_str)),
            });
        };
        if d.kind != kind {
            return Err(BuildError::WrongKind { id: id.to_owned(), expected: kind.name(), actual: d.kind.name() });
        }
        let resolved = AttributeSet::resolve(&d.attributes, attributes)
            .map_err(|problems| BuildError::Attributes { id: id.to_owned(), problems })?;
        let expected = if kind == ComponentKind::Driver { 0 } else { d.requires.len() };
        if channels != expected {
            return Err(BuildError::Channels { id: id.to_owned(), expected, given: channels });
        }
        Ok((bundle, resolved))
    }

    /// Builds a primitive controller. `attributes` are checked against the
    /// component's schema and completed with defaults; `channels` holds one
    /// slot per entry of its `requires`.
    pub fn build_controller(
        &self,
        id: &str,
        attributes: &AttributeSet,
        channels: &[ChannelSlot],
    ) -> Result<Controller, BuildError> {
        let (bundle, attrs) = self.prepare(id, ComponentKind::Controller, attributes, channels.len())?;
        let built = (bundle.root.build_controller())(RStr::from_str(id), &attrs, RSlice::from_slice(channels));
        plugin_result(built, id, bundle).map(|inner| Controller { id: id.to_owned(), inner })
    }

    /// Builds a transition condition (see [`Registry::build_controller`]).
    pub fn build_condition(
        &self,
        id: &str,
        attributes: &AttributeSet,
        channels: &[ChannelSlot],
    ) -> Result<Condition, BuildError> {
        let (bundle, attrs) = self.prepare(id, ComponentKind::Condition, attributes, channels.len())?;
        let built = (bundle.root.build_condition())(RStr::from_str(id), &attrs, RSlice::from_slice(channels));
        plugin_result(built, id, bundle).map(|inner| Condition { id: id.to_owned(), inner })
    }

    /// Builds a hardware driver.
    pub fn build_driver(&self, id: &str, attributes: &AttributeSet) -> Result<Driver, BuildError> {
        let (bundle, attrs) = self.prepare(id, ComponentKind::Driver, attributes, 0)?;
        let built = (bundle.root.build_driver())(RStr::from_str(id), &attrs);
        plugin_result(built, id, bundle).map(|inner| Driver { id: id.to_owned(), inner })
    }
}

fn plugin_result<T>(r: RResult<T, PluginError>, id: &str, bundle: &LoadedBundle) -> Result<T, BuildError> {
    r.into_result().map_err(|error| BuildError::Plugin { id: id.to_owned(), bundle: bundle.name.clone(), error })
}

#[inline]
fn fault<T>(r: RResult<T, PluginError>, id: &str, during: &'static str) -> Result<T, ComponentFault> {
    match r {
        RResult::ROk(v) => Ok(v),
        RResult::RErr(error) => Err(ComponentFault { component: id.to_owned(), during, error }),
    }
}

/// A primitive controller built by a bundle. Every call is contained: a
/// failure or panic in the plugin comes back as a [`ComponentFault`].
pub struct Controller {
    id: String,
    inner: ControllerBox,
}

impl Controller {
    /// The component id.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// Resets the controller on entry of its state.
    pub fn enter(&mut self, ctx: &TickContext) -> Result<(), ComponentFault> {
        fault(self.inner.enter(ctx), &self.id, "enter")
    }

    /// One control step.
    #[inline]
    pub fn step(
        &mut self,
        frame: &SensorFrame<'_>,
        ctx: &TickContext,
        out: &mut Command,
    ) -> Result<StepStatus, ComponentFault> {
        fault(self.inner.step(frame, ctx, out), &self.id, "step")
    }

    /// Sets the attribute at `index` of its schema (already checked).
    pub fn set_attribute(&mut self, index: u32, value: &AttrValue) -> Result<(), ComponentFault> {
        fault(self.inner.set_attribute(index, value), &self.id, "set_attribute")
    }
}

/// A transition condition built by a bundle, contained like [`Controller`].
pub struct Condition {
    id: String,
    inner: ConditionBox,
}

impl Condition {
    /// The component id.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// Resets the condition on entry of its state.
    pub fn enter(&mut self, ctx: &TickContext) -> Result<(), ComponentFault> {
        fault(self.inner.enter(ctx), &self.id, "enter")
    }

    /// Whether the property holds on this tick.
    #[inline]
    pub fn check(&mut self, frame: &SensorFrame<'_>, ctx: &TickContext) -> Result<bool, ComponentFault> {
        fault(self.inner.check(frame, ctx), &self.id, "check")
    }

    /// Sets the attribute at `index` of its schema (already checked).
    pub fn set_attribute(&mut self, index: u32, value: &AttrValue) -> Result<(), ComponentFault> {
        fault(self.inner.set_attribute(index, value), &self.id, "set_attribute")
    }
}

/// A hardware driver built by a bundle, contained like [`Controller`].
pub struct Driver {
    id: String,
    inner: DriverBox,
}

impl Driver {
    /// The component id.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// Starts the device or simulation.
    pub fn start(&mut self, setup: &DriverSetup) -> Result<(), ComponentFault> {
        fault(self.inner.start(setup), &self.id, "start")
    }

    /// Sends the `actuator`-th actuator's command.
    #[inline]
    pub fn command(&mut self, actuator: u32, command: &Command) -> Result<(), ComponentFault> {
        fault(self.inner.command(actuator, command), &self.id, "command")
    }

    /// Advances the device by `dt_s`.
    #[inline]
    pub fn advance(&mut self, dt_s: f64) -> Result<(), ComponentFault> {
        fault(self.inner.advance(dt_s), &self.id, "advance")
    }

    /// Publishes the latest samples.
    #[inline]
    pub fn publish(&mut self, time_s: f64, out: &mut ChannelWriter<'_>) -> Result<(), ComponentFault> {
        fault(self.inner.publish(time_s, out), &self.id, "publish")
    }

    /// Brings the device to a safe stop.
    pub fn stop(&mut self) -> Result<(), ComponentFault> {
        fault(self.inner.stop(), &self.id, "stop")
    }
}
