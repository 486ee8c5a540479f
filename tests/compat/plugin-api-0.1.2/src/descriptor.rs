//! Component descriptors: what a bundle tells the runtime about each component
//! before anything is built.

use std::fmt;

use abi_stable::{
    StableAbi,
    std_types::{RString, RVec},
};

use crate::attr::AttrSpec;

/// The three kinds of component a bundle provides.
#[repr(u8)]
#[derive(StableAbi, Debug, Clone, Copy, PartialEq, Eq)]
pub enum ComponentKind {
    /// A primitive controller: writes one actuator's command each tick.
    Controller,
    /// A transition condition: says each tick whether its property holds.
    Condition,
    /// A hardware driver: drives actuators and publishes sensor channels.
    Driver,
}

impl ComponentKind {
    /// The lower-case name used in listings.
    pub fn name(self) -> &'static str {
        match self {
            ComponentKind::Controller => "controller",
            ComponentKind::Condition => "condition",
            ComponentKind::Driver => "driver",
        }
    }
}

impl fmt::Display for ComponentKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A sensor channel a driver publishes.
#[repr(C)]
#[derive(StableAbi, Debug, Clone, PartialEq)]
pub struct ChannelSpec {
    /// Channel name (`arm.pose`, `pg70.opening`, `weiss.left`, …).
    pub name: RString,
    /// Number of values per sample.
    pub len: u32,
    /// Publication period, s. A channel older than three periods is stale.
    pub period_s: f64,
    /// Unit of the values.
    pub unit: RString,
}

/// What one component is, claims and needs.
#[repr(C)]
#[derive(StableAbi, Debug, Clone, PartialEq)]
pub struct ComponentDescriptor {
    /// Globally unique id, `bundle_prefix.name` (`pg70.tactile_force_grasp`).
    pub id: RString,
    /// Its kind.
    pub kind: ComponentKind,
    /// One sentence on what it does.
    pub doc: RString,
    /// Controllers: the one actuator they claim (`arm`, `hand`). Drivers: the
    /// actuators they drive. Conditions: none.
    pub actuators: RVec<RString>,
    /// Controllers and conditions: the sensor channels they read, in the order
    /// of the slots they are bound to.
    pub requires: RVec<RString>,
    /// Drivers: the sensor channels they publish, in the order they write them.
    pub provides: RVec<ChannelSpec>,
    /// The attributes it accepts.
    pub attributes: RVec<AttrSpec>,
}

impl ComponentDescriptor {
    fn new(id: &str, kind: ComponentKind) -> Self {
        Self {
            id: id.into(),
            kind,
            doc: RString::new(),
            actuators: RVec::new(),
            requires: RVec::new(),
            provides: RVec::new(),
            attributes: RVec::new(),
        }
    }

    /// A primitive controller claiming `actuator`.
    pub fn controller(id: &str, actuator: &str) -> Self {
        let mut d = Self::new(id, ComponentKind::Controller);
        d.actuators.push(actuator.into());
        d
    }

    /// A transition condition.
    pub fn condition(id: &str) -> Self {
        Self::new(id, ComponentKind::Condition)
    }

    /// A hardware driver of the given actuators.
    pub fn driver(id: &str, actuators: &[&str]) -> Self {
        let mut d = Self::new(id, ComponentKind::Driver);
        d.actuators = actuators.iter().map(|a| RString::from(*a)).collect();
        d
    }

    /// Sets the documentation sentence.
    pub fn doc(mut self, doc: &str) -> Self {
        self.doc = doc.into();
        self
    }

    /// Adds a sensor channel this component reads.
    pub fn requires(mut self, channel: &str) -> Self {
        self.requires.push(channel.into());
        self
    }

    /// Adds a sensor channel this driver publishes.
    pub fn provides(mut self, channel: &str, len: u32, period_s: f64, unit: &str) -> Self {
        self.provides.push(ChannelSpec { name: channel.into(), len, period_s, unit: unit.into() });
        self
    }

    /// Adds an attribute.
    pub fn attribute(mut self, spec: AttrSpec) -> Self {
        self.attributes.push(spec);
        self
    }

    /// The index of the attribute `name` in the schema.
    pub fn attribute_index(&self, name: &str) -> Option<usize> {
        self.attributes.iter().position(|a| a.name == name)
    }
}
