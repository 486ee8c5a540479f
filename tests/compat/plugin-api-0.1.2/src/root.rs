//! The root module: the one value a bundle exports through abi_stable. It is a
//! prefix type, so later plugin-api versions can append fields.

use abi_stable::{
    StableAbi, declare_root_module_statics,
    library::RootModule,
    package_version_strings,
    sabi_types::VersionStrings,
    std_types::{RResult, RSlice, RStr, RVec},
};

use crate::{
    attr::AttributeSet,
    data::ChannelSlot,
    descriptor::ComponentDescriptor,
    error::PluginError,
    ffi::{ConditionBox, ControllerBox, DriverBox},
};

/// Lists a bundle's components.
pub type ComponentsFn = extern "C" fn() -> RResult<RVec<ComponentDescriptor>, PluginError>;
/// Builds a controller or condition: component id, checked attributes, one
/// channel slot per entry of the descriptor's `requires`.
pub type BuildControllerFn =
    extern "C" fn(RStr<'_>, &AttributeSet, RSlice<'_, ChannelSlot>) -> RResult<ControllerBox, PluginError>;
/// Builds a transition condition (arguments as for [`BuildControllerFn`]).
pub type BuildConditionFn =
    extern "C" fn(RStr<'_>, &AttributeSet, RSlice<'_, ChannelSlot>) -> RResult<ConditionBox, PluginError>;
/// Builds a hardware driver: component id and checked attributes.
pub type BuildDriverFn = extern "C" fn(RStr<'_>, &AttributeSet) -> RResult<DriverBox, PluginError>;

/// The root module of a bundle (its fields have the types of [`ComponentsFn`],
/// [`BuildControllerFn`], [`BuildConditionFn`] and [`BuildDriverFn`]). Written by [`export_bundle!`](crate::export_bundle);
/// every function is panic-contained.
#[repr(C)]
#[derive(StableAbi)]
#[sabi(kind(Prefix(prefix_ref = BundleRootRef)))]
#[sabi(missing_field(panic))]
pub struct BundleRoot {
    /// Lists the bundle's components.
    pub components: extern "C" fn() -> RResult<RVec<ComponentDescriptor>, PluginError>,
    /// Builds one of its primitive controllers.
    pub build_controller:
        extern "C" fn(RStr<'_>, &AttributeSet, RSlice<'_, ChannelSlot>) -> RResult<ControllerBox, PluginError>,
    /// Builds one of its transition conditions.
    pub build_condition:
        extern "C" fn(RStr<'_>, &AttributeSet, RSlice<'_, ChannelSlot>) -> RResult<ConditionBox, PluginError>,
    /// Builds one of its hardware drivers.
    #[sabi(last_prefix_field)]
    pub build_driver: extern "C" fn(RStr<'_>, &AttributeSet) -> RResult<DriverBox, PluginError>,
    /// The bundle's one-line description (its package's `description`).
    /// Since plugin-api 0.1.1: a bundle built against 0.1.0 does not have it,
    /// and the runtime reads it as absent (`missing_field(option)`). Fields
    /// appended after `build_driver` are how a compatible release adds to
    /// the root module (docs/writing-plugins.md, "Compatibility policy").
    #[cfg(not(eima_api_snapshot_0_1_0))]
    #[sabi(missing_field(option))]
    pub description: extern "C" fn() -> RStr<'static>,
}

impl RootModule for BundleRootRef {
    declare_root_module_statics! {BundleRootRef}
    const BASE_NAME: &'static str = "eima_bundle";
    const NAME: &'static str = "eima bundle";
    const VERSION_STRINGS: VersionStrings = package_version_strings!();
}
