//! Component descriptors: what a bundle tells the runtime about each component
//! before anything is built.

use std::fmt;

use abi_stable::{
    StableAbi,
    std_types::{RString, RVec},
};

use crate::{
    attr::AttrSpec,
    channel::{ChannelId, Provided},
};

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
    #[must_use]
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
    /// For display only: recordings draw the scene from it; no controller
    /// or condition may read it.
    pub display_only: bool,
}

impl From<&Provided> for ChannelSpec {
    fn from(p: &Provided) -> Self {
        Self {
            name: p.name.into(),
            len: p.len,
            period_s: p.period_s,
            unit: p.unit.into(),
            display_only: p.display_only,
        }
    }
}

/// A sensor channel a controller or condition reads.
#[repr(C)]
#[derive(StableAbi, Debug, Clone, PartialEq, Eq)]
pub struct ChannelRequirement {
    /// Channel name.
    pub name: RString,
    /// The values per sample it reads them as (0: any number).
    pub len: u32,
}

impl From<&ChannelId> for ChannelRequirement {
    fn from(c: &ChannelId) -> Self {
        Self { name: c.name.into(), len: c.len }
    }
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
    pub requires: RVec<ChannelRequirement>,
    /// Drivers: the sensor channels they publish, in the order they write them.
    pub provides: RVec<ChannelSpec>,
    /// The attributes it accepts.
    pub attributes: RVec<AttrSpec>,
}

impl ComponentDescriptor {
    /// A descriptor of `kind` with nothing declared yet.
    #[must_use]
    pub fn new(id: &str, kind: ComponentKind, doc: &str) -> Self {
        Self {
            id: id.into(),
            kind,
            doc: doc.into(),
            actuators: RVec::new(),
            requires: RVec::new(),
            provides: RVec::new(),
            attributes: RVec::new(),
        }
    }

    /// The index of the attribute `name` in the schema.
    #[must_use]
    pub fn attribute_index(&self, name: &str) -> Option<usize> {
        self.attributes.iter().position(|a| a.name == name)
    }
}
