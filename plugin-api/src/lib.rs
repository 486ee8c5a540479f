//! # eima-plugin-api
//!
//! The stable plugin ABI of eima. A *bundle* is one `cdylib` (one per robot
//! platform, plus `eima_common` for the hardware-independent parts) that
//! provides three kinds of component:
//!
//! - **primitive controllers** ([`PrimitiveController`]): each tick, read the
//!   sensor frame and write one actuator's [`Command`] (the arm's Cartesian
//!   [`Twist`], a gripper's or a multi-finger hand's command);
//! - **transition conditions** ([`TransitionCondition`]): each tick, say
//!   whether an abstract transition property (`grasp_stable`, `timeout`, …)
//!   holds on this platform's sensors;
//! - **hardware drivers** ([`HardwareDriver`]): drive actuators and publish
//!   the sensor channels the real device has.
//!
//! Each thing is declared once. A component's id, documentation and
//! attributes (a struct with `#[derive(Attributes)]`: each field's doc
//! comment, unit, range and default) are on [`Component`]; a controller's
//! actuator and the channels it reads, a driver's actuators and the channels
//! it provides, are constants of its trait. From them the registration
//! writes each [`ComponentDescriptor`] (id, kind, actuators, channels,
//! attribute schema), so the runtime can check a translation before
//! anything runs. Sensor channels are typed constants ([`Channel`]; the
//! well-known ones in [`channels`]), bound by name to typed handles at build
//! time; commands are typed ([`Command`]).
//!
//! A bundle implements the plain Rust traits above and registers them with
//! one macro, [`export_bundle!`]. The macro exports
//! - a plain `extern "C"` info symbol ([`BundleInfo`]: bundle name and
//!   version, plugin-api version, rustc version) that the runtime reads first,
//!   so an incompatible bundle is refused with a sentence a person can act on;
//! - the abi_stable root module ([`BundleRoot`], a prefix type) whose
//!   functions list and build the components, checked by abi_stable for
//!   version and layout.
//!
//! Every entry point is panic-contained: a panic inside a plugin becomes a
//! [`PluginError`] of kind [`ErrorKind::Panicked`] and the runtime ends the run
//! in a safe stop; it never unwinds across the boundary (which would abort).
//!
//! Hot-path calls (`enter`, `step`, `check`, `command`, `publish`) take
//! `#[repr(C)]` plain data by reference and write outputs through `&mut`;
//! nothing on that path allocates.
//!
//! The guide for plugin authors is `docs/writing-plugins.md` in the
//! repository (components, the sensor channel contract, the hot-path rules,
//! testing, dropping a bundle into a manifest, and the compatibility policy:
//! a bundle loads in a runtime of its release line that is the same or
//! newer); `templates/bundle/` is a bundle to start from.
//!
//! ## A complete minimal bundle
//!
//! ```
//! use eima_plugin_api::{
//!     ARM, Attributes, Command, Component, Inputs, PluginError, PrimitiveController, SensorFrame,
//!     StepStatus, TickContext, TransitionCondition, Twist,
//! };
//!
//! /// Holds the arm still.
//! pub struct Hold;
//!
//! impl Component for Hold {
//!     const ID: &'static str = "example.hold";
//!     const DOC: &'static str = "Commands zero twist.";
//!     type Attributes = ();
//! }
//!
//! impl PrimitiveController for Hold {
//!     const ACTUATOR: &'static str = ARM;
//!     fn build(_: (), _: &Inputs<'_>) -> Result<Self, PluginError> {
//!         Ok(Hold)
//!     }
//!     fn step(&mut self, _: &SensorFrame<'_>, _: &TickContext, out: &mut Command) -> Result<StepStatus, PluginError> {
//!         *out = Command::Twist(Twist::ZERO);
//!         Ok(StepStatus::Done)
//!     }
//! }
//!
//! /// When the state has lasted long enough.
//! #[derive(Attributes, Clone)]
//! pub struct AfterAttributes {
//!     /// How long the state must last.
//!     #[attr(unit = "s", range = (0, 3600), default = 1.0)]
//!     seconds: f64,
//! }
//!
//! /// Holds once the state has lasted `seconds`.
//! pub struct After(AfterAttributes);
//!
//! impl Component for After {
//!     const ID: &'static str = "example.after";
//!     const DOC: &'static str = "Holds once the state has lasted `seconds`.";
//!     type Attributes = AfterAttributes;
//! }
//!
//! impl TransitionCondition for After {
//!     fn build(attributes: AfterAttributes, _: &Inputs<'_>) -> Result<Self, PluginError> {
//!         Ok(After(attributes))
//!     }
//!     fn check(&mut self, _: &SensorFrame<'_>, ctx: &TickContext) -> Result<bool, PluginError> {
//!         Ok(ctx.state_time_s >= self.0.seconds)
//!     }
//! }
//!
//! // One line registers everything (in a crate with `crate-type = ["cdylib", "rlib"]`).
//! eima_plugin_api::export_bundle! {
//!     controllers: [Hold],
//!     conditions: [After],
//! }
//!
//! # fn main() {
//! // In-process, the same components can be driven through their ABI shims:
//! let attributes = AfterAttributes::parse(
//!     &eima_plugin_api::AttributeSet::new().with("seconds", eima_plugin_api::AttrValue::Number(0.5)),
//! )
//! .unwrap();
//! let mut after = eima_plugin_api::condition_box(After::build(attributes, &Inputs::new(After::ID, &[], &[])).unwrap());
//! let frame = SensorFrame::new(&[], &[]);
//! let ctx = TickContext { state_time_s: 0.6, ..TickContext::default() };
//! assert_eq!(after.check(&frame, &ctx).unwrap(), true);
//! # }
//! ```

#![deny(missing_docs)]
// Ignoring what a pure function returns, or the changed value a builder
// method returns, is always a bug in the caller.
#![warn(clippy::must_use_candidate, clippy::return_self_not_must_use)]

// The derive names this crate by its absolute path, from inside it too.
#[cfg(test)]
extern crate self as eima_plugin_api;

mod alloc;
mod attr;
mod attr_serde;
mod channel;
mod command;
mod component;
mod data;
mod descriptor;
mod error;
// abi_stable 0.11's `#[sabi_trait]` expands to impls inside a const block.
#[allow(non_local_definitions)]
mod ffi;
mod info;
// abi_stable generates accessors for the root module's prefix fields.
#[allow(clippy::must_use_candidate)]
mod root;

pub use alloc::{BUNDLE_ALLOCATIONS_SYMBOL, BundleAllocationsFn, CountingAllocator, allocations};
pub use attr::{AttrField, AttrRange, AttrSpec, AttrType, AttrValue, Attribute, AttributeSet, Attributes, Choice};
pub use channel::{
    Channel, ChannelId, ChannelSlot, Input, Inputs, Output, Outputs, Provided, Sample, Values, channels,
};
pub use command::{ARM, Command, FingersCommand, GripperCommand, HAND, Twist};
pub use component::{Component, DriverSetup, HardwareDriver, PrimitiveController, TransitionCondition};
pub use data::{ChannelWriter, Pose, SensorFrame, StepStatus, TickContext};
pub use descriptor::{ChannelRequirement, ChannelSpec, ComponentDescriptor, ComponentKind};
/// Declares a component's attributes once, on a struct (see the trait [`Attributes`]).
///
/// Each named field is one attribute: its type the attribute's type
/// (`f64`, an integer, `bool`, `String`, `Vec<f64>`, `[f64; N]`, or a
/// [`choices!`] enum), its doc comment the attribute's documentation, and
/// `#[attr(…)]` its `unit = "m/s"`, `range = (min, max)` (inclusive, of a
/// number or integer, or of each element of a vector), `tuple = 3` (a
/// vector's length a multiple of 3), `default = value` (without it the
/// attribute is required), `choices = ["a", "b"]` (a `String` from a closed
/// set), and `name = "…"` (when it is not the field's name).
pub use eima_plugin_api_derive::Attributes;
/// The world a run starts in, as drivers receive it ([`DriverSetup::world`]).
pub use eima_world as world;
pub use error::{ErrorKind, PluginError};
pub use ffi::{
    ConditionBox, ConditionFfi, ConditionFfi_TO, Contained, ControllerBox, ControllerFfi, ControllerFfi_TO, DriverBox,
    DriverFfi, DriverFfi_TO, as_component, condition_box, contain, controller_box, driver_box, panic_message,
};
pub use info::{
    API_VERSION, API_VERSION_MAJOR, API_VERSION_MINOR, API_VERSION_PATCH, ApiVersion, BUNDLE_INFO_MAGIC,
    BUNDLE_INFO_SYMBOL, BUNDLE_INFO_VERSION, BundleInfo, BundleInfoFn, RUSTC_VERSION, RUSTC_VERSION_NUL, info_str,
};
pub use root::{BuildConditionFn, BuildControllerFn, BuildDriverFn, BundleRoot, BundleRootRef, ComponentsFn};

/// The result of a plugin call: `Result<StepStatus>` is
/// `Result<StepStatus, PluginError>`.
pub type Result<T, E = PluginError> = std::result::Result<T, E>;

/// The abi_stable crate this ABI is built on, for the runtime's loader.
pub use abi_stable;

/// The symbol name of abi_stable's root-module loader (its `LibHeader`
/// static). [`export_bundle!`] exports it under this exact name; a unit test
/// checks it against abi_stable's own constant.
pub const ROOT_MODULE_LOADER_SYMBOL: &str = "_1as_0lib_1header_0root_bmodule_bloader";

/// Items the registration macro expands to. Not part of the public API.
#[doc(hidden)]
pub mod __private {
    pub use abi_stable::{
        library::{__call_root_module_loader, CheckTypeLayout, LibHeader, RootModuleResult},
        prefix_type::PrefixTypeTrait,
        std_types::{RResult, RSlice, RStr, RVec},
    };

    use crate::{
        AttrField, AttrValue, AttributeSet, Attributes, ChannelSlot, Component, ConditionBox, ControllerBox, DriverBox,
        ErrorKind, HardwareDriver, Inputs, Outputs, PluginError, PrimitiveController, TransitionCondition,
    };

    /// The attribute `name` of a resolved set, as the field's type (what
    /// `#[derive(Attributes)]` writes in `from_set`).
    pub fn attribute<T: AttrField>(set: &AttributeSet, name: &str) -> Result<T, PluginError> {
        let given = set.get(name).ok_or_else(|| PluginError::new(format!("missing attribute `{name}`")))?;
        value::<T>(name, given)
    }

    /// A value as the field's type (what `#[derive(Attributes)]` writes in `set`).
    pub fn value<T: AttrField>(name: &str, value: &AttrValue) -> Result<T, PluginError> {
        T::from_value(value).ok_or_else(|| {
            PluginError::new(format!("attribute `{name}` must be a {}, found {value} ({})", T::TYPE, value.ty()))
        })
    }

    /// What a `default = …` may be for a field of type `T`: a `T`, or a
    /// string for a `String`, or an array for a `Vec<f64>`.
    pub trait AttrDefault<T> {
        /// The default as the field's type.
        fn into_default(self) -> T;
    }

    impl<T: AttrField> AttrDefault<T> for T {
        fn into_default(self) -> T {
            self
        }
    }

    impl AttrDefault<String> for &str {
        fn into_default(self) -> String {
            self.to_owned()
        }
    }

    impl<const N: usize> AttrDefault<Vec<f64>> for [f64; N] {
        fn into_default(self) -> Vec<f64> {
            self.to_vec()
        }
    }

    /// The default value of a field of type `T` (what `#[derive(Attributes)]`
    /// writes for `default = …`).
    pub fn default_of<T: AttrField, D: AttrDefault<T>>(default: D) -> AttrValue {
        default.into_default().to_value()
    }

    /// Builds a controller of type `T`.
    pub fn build_controller<T: PrimitiveController>(
        attributes: &AttributeSet,
        channels: &[ChannelSlot],
    ) -> Result<ControllerBox, PluginError> {
        let built = crate::as_component(T::ID, || {
            T::build(T::Attributes::from_set(attributes)?, &Inputs::new(T::ID, T::READS, channels))
        })?;
        Ok(crate::controller_box(built))
    }

    /// Builds a condition of type `T`.
    pub fn build_condition<T: TransitionCondition>(
        attributes: &AttributeSet,
        channels: &[ChannelSlot],
    ) -> Result<ConditionBox, PluginError> {
        let built = crate::as_component(T::ID, || {
            T::build(T::Attributes::from_set(attributes)?, &Inputs::new(T::ID, T::READS, channels))
        })?;
        Ok(crate::condition_box(built))
    }

    /// Builds a driver of type `T`.
    pub fn build_driver<T: HardwareDriver>(attributes: &AttributeSet) -> Result<DriverBox, PluginError> {
        let built = crate::as_component(T::ID, || {
            T::build(T::Attributes::from_set(attributes)?, &Outputs::new(T::ID, T::PROVIDES))
        })?;
        Ok(crate::driver_box(built))
    }

    /// The root module of a bundle from its functions. Built here, not in
    /// the macro's expansion, so the root's fields are the ones of the
    /// plugin-api the bundle is compiled against.
    pub fn root(
        components: crate::ComponentsFn,
        build_controller: crate::BuildControllerFn,
        build_condition: crate::BuildConditionFn,
        build_driver: crate::BuildDriverFn,
        description: extern "C" fn() -> RStr<'static>,
    ) -> crate::BundleRootRef {
        PrefixTypeTrait::leak_into_prefix(crate::BundleRoot {
            components,
            build_controller,
            build_condition,
            build_driver,
            description,
        })
    }

    /// The error for an id this bundle does not provide.
    #[must_use]
    pub fn unknown(id: &str, kind: &str) -> PluginError {
        PluginError::with_kind(ErrorKind::Unknown, format!("this bundle provides no {kind} `{id}`"))
    }

    /// Checks that `T` is a component (the registration macro's type check
    /// for a list entry).
    pub fn is_component<T: Component>() {}
}

/// Registers a bundle's components and exports the bundle: the info symbol
/// and the abi_stable root module. Use it once, in the bundle's crate root.
///
/// ```ignore
/// eima_plugin_api::export_bundle! {
///     controllers: [CartesianMoveToPose, HoldPosition],
///     conditions: [Timeout],
///     drivers: [SimArm],
/// }
/// ```
///
/// The macro also installs [`CountingAllocator`] (the system allocator,
/// counting) as the bundle's global allocator, and exports its count, so the
/// runtime can check that nothing allocates inside a tick; a bundle cannot
/// have another global allocator.
///
/// Each list is optional but they come in this order. A type in `controllers`
/// must implement [`PrimitiveController`], in `conditions`
/// [`TransitionCondition`], in `drivers` [`HardwareDriver`]; the macro does
/// not compile otherwise. The bundle's name is its library's crate name, its
/// version the package version.
#[macro_export]
macro_rules! export_bundle {
    (
        $(controllers: [$($controller:ty),* $(,)?] $(,)?)?
        $(conditions: [$($condition:ty),* $(,)?] $(,)?)?
        $(drivers: [$($driver:ty),* $(,)?] $(,)?)?
    ) => {
        const _: () = {
            use $crate::__private as __p;

            static __EIMA_BUNDLE_INFO: $crate::BundleInfo = $crate::BundleInfo {
                magic: $crate::BUNDLE_INFO_MAGIC,
                info_version: $crate::BUNDLE_INFO_VERSION,
                api_major: $crate::API_VERSION_MAJOR,
                api_minor: $crate::API_VERSION_MINOR,
                api_patch: $crate::API_VERSION_PATCH,
                bundle_name: concat!(env!("CARGO_CRATE_NAME"), "\0").as_ptr().cast(),
                bundle_version: concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr().cast(),
                rustc_version: $crate::RUSTC_VERSION_NUL.as_ptr().cast(),
                panic_unwind: if cfg!(panic = "unwind") { 1 } else { 0 },
            };

            #[unsafe(no_mangle)]
            extern "C" fn eima_bundle_info() -> *const $crate::BundleInfo {
                &__EIMA_BUNDLE_INFO
            }

            // The bundle's allocations are counted, so the runtime can audit
            // that nothing allocates inside a tick.
            #[global_allocator]
            static __EIMA_ALLOCATOR: $crate::CountingAllocator = $crate::CountingAllocator;

            #[unsafe(no_mangle)]
            extern "C" fn eima_bundle_allocations() -> u64 {
                $crate::allocations()
            }

            extern "C" fn __components()
            -> __p::RResult<__p::RVec<$crate::ComponentDescriptor>, $crate::PluginError> {
                $crate::contain(|| {
                    #[allow(unused_mut)]
                    let mut list = __p::RVec::new();
                    $($(list.push(<$controller as $crate::PrimitiveController>::descriptor());)*)?
                    $($(list.push(<$condition as $crate::TransitionCondition>::descriptor());)*)?
                    $($(list.push(<$driver as $crate::HardwareDriver>::descriptor());)*)?
                    Ok(list)
                })
            }

            extern "C" fn __build_controller(
                id: __p::RStr<'_>,
                attributes: &$crate::AttributeSet,
                channels: __p::RSlice<'_, $crate::ChannelSlot>,
            ) -> __p::RResult<$crate::ControllerBox, $crate::PluginError> {
                $crate::contain(|| {
                    let _ = (&attributes, &channels);
                    $($(if id.as_str() == <$controller as $crate::Component>::ID {
                        return __p::build_controller::<$controller>(attributes, channels.as_slice());
                    })*)?
                    Err(__p::unknown(id.as_str(), "controller"))
                })
            }

            extern "C" fn __build_condition(
                id: __p::RStr<'_>,
                attributes: &$crate::AttributeSet,
                channels: __p::RSlice<'_, $crate::ChannelSlot>,
            ) -> __p::RResult<$crate::ConditionBox, $crate::PluginError> {
                $crate::contain(|| {
                    let _ = (&attributes, &channels);
                    $($(if id.as_str() == <$condition as $crate::Component>::ID {
                        return __p::build_condition::<$condition>(attributes, channels.as_slice());
                    })*)?
                    Err(__p::unknown(id.as_str(), "condition"))
                })
            }

            extern "C" fn __build_driver(
                id: __p::RStr<'_>,
                attributes: &$crate::AttributeSet,
            ) -> __p::RResult<$crate::DriverBox, $crate::PluginError> {
                $crate::contain(|| {
                    let _ = &attributes;
                    $($(if id.as_str() == <$driver as $crate::Component>::ID {
                        return __p::build_driver::<$driver>(attributes);
                    })*)?
                    Err(__p::unknown(id.as_str(), "driver"))
                })
            }

            extern "C" fn __description() -> __p::RStr<'static> {
                __p::RStr::from_str(env!("CARGO_PKG_DESCRIPTION"))
            }

            fn __root() -> $crate::BundleRootRef {
                __p::root(__components, __build_controller, __build_condition, __build_driver, __description)
            }

            extern "C" fn __erased_root() -> __p::RootModuleResult {
                __p::__call_root_module_loader(__root)
            }

            // The name is abi_stable 0.11's `ROOT_MODULE_LOADER_NAME`
            // (`eima_plugin_api::ROOT_MODULE_LOADER_SYMBOL`, checked by a test).
            #[unsafe(export_name = "_1as_0lib_1header_0root_bmodule_bloader")]
            pub static __EIMA_LIB_HEADER: __p::LibHeader = {
                // SAFETY: `__erased_root` returns the root module of type
                // `BundleRootRef`, the type the header is declared for.
                unsafe {
                    __p::LibHeader::from_constructor::<$crate::BundleRootRef>(
                        __erased_root,
                        __p::CheckTypeLayout::Yes,
                    )
                }
            };
        };
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loader_symbol_matches_abi_stable() {
        assert_eq!(ROOT_MODULE_LOADER_SYMBOL, abi_stable::library::ROOT_MODULE_LOADER_NAME);
    }

    #[test]
    fn api_version_matches_package() {
        assert_eq!(ApiVersion::CURRENT.to_string(), API_VERSION);
    }

    #[test]
    fn same_line_follows_cargo_rules() {
        let v = |major, minor, patch| ApiVersion { major, minor, patch };
        assert!(v(0, 1, 0).same_line(&v(0, 1, 7)));
        assert!(!v(0, 1, 0).same_line(&v(0, 2, 0)));
        assert!(v(1, 3, 0).same_line(&v(1, 0, 0)));
        assert!(!v(2, 0, 0).same_line(&v(1, 9, 9)));
        assert!(!v(1, 0, 0).same_line(&v(0, 1, 0)));
    }

    #[test]
    fn attribute_resolution_reports_every_problem() {
        let schema = [
            AttrSpec::number("speed", "m/s").range(0.0, 1.0),
            AttrSpec::vector("target", "m", 3),
            AttrSpec::number("gain", "1/s").default_number(2.0),
        ];
        let given = AttributeSet::new()
            .with("speed", AttrValue::Number(f64::NAN))
            .with("target", AttrValue::Vector(vec![1.0, 2.0].into()))
            .with("sped", AttrValue::Number(0.5));
        let problems = AttributeSet::resolve(&schema, &given).unwrap_err();
        assert_eq!(problems.len(), 3, "{problems:?}");
        assert!(problems.iter().any(|p| p.contains("unknown attribute `sped`")));
        assert!(problems.iter().any(|p| p.contains("`speed` must be finite")));
        assert!(problems.iter().any(|p| p.contains("exactly 3 numbers, found 2")));

        let ok = AttributeSet::new()
            .with("speed", AttrValue::Number(0.5))
            .with("target", AttrValue::Vector(vec![1.0, 2.0, 3.0].into()));
        let resolved = AttributeSet::resolve(&schema, &ok).unwrap();
        assert_eq!(resolved.number("gain").unwrap(), 2.0);
        assert_eq!(resolved.entries[0].name, "speed");
    }

    #[test]
    fn range_check_rejects_out_of_range_and_nan() {
        let spec = AttrSpec::number("force", "N").range(0.0, 200.0);
        assert!(spec.check(&AttrValue::Number(100.0)).is_ok());
        let e = spec.check(&AttrValue::Number(250.0)).unwrap_err();
        assert!(e.contains("250 N is outside its range [0, 200] N"), "{e}");
        assert!(spec.check(&AttrValue::Number(f64::NAN)).is_err());
        assert!(spec.check(&AttrValue::Bool(true)).is_err());
    }

    #[test]
    fn handles_bind_by_name_and_length_and_write_where_they_point() {
        const PAD: Channel<[f64; 2]> = Channel::new("test.pad", "counts");
        const PROVIDES: &[Provided] = &[channels::ARM_POSE.every(0.01), PAD.every(0.02)];
        let outputs = Outputs::new("test.sim", PROVIDES);
        outputs.get(channels::ARM_POSE).unwrap();
        let pad = outputs.get(PAD).unwrap();
        let e = outputs.get(channels::ARM_WRENCH).unwrap_err();
        assert!(e.message.contains("does not list it in PROVIDES"), "{e}");
        let e = outputs.get(Channel::<[f64; 3]>::new("test.pad", "")).unwrap_err();
        assert!(e.message.contains("as 3 values but lists it with 2"), "{e}");

        let mut data = [0.0; 9];
        let mut stamps = [f64::NAN; 2];
        let slots = [ChannelSlot { index: 0, offset: 0, len: 7 }, ChannelSlot { index: 1, offset: 7, len: 2 }];
        let mut w = ChannelWriter::new(&mut data, &mut stamps, &slots);
        w.write(pad, &[7.0, 8.0], 0.5);
        let frame = SensorFrame::new(&data, &stamps);

        const READS: &[ChannelId] = &[channels::ARM_POSE.id(), PAD.id()];
        let inputs = Inputs::new("test.reader", READS, &slots);
        let read_pad = inputs.get(PAD).unwrap();
        let read_pose = inputs.get(channels::ARM_POSE).unwrap();
        assert_eq!(frame.get(&read_pad), Some(&[7.0, 8.0]));
        assert_eq!(frame.stamp_of(&read_pad), 0.5);
        assert_eq!(frame.get(&read_pose), None, "never published");
        let e = inputs.get(channels::ARM_WRENCH).unwrap_err();
        assert!(e.message.contains("does not list it in READS"), "{e}");
        let short = [ChannelSlot { index: 0, offset: 0, len: 6 }, slots[1]];
        let e = Inputs::new("test.reader", READS, &short).get(channels::ARM_POSE).unwrap_err();
        assert!(e.message.contains("as 7 values; the platform's has 6"), "{e}");
    }

    #[derive(Attributes, Clone, Debug, PartialEq)]
    struct Gains {
        /// Proportional gain.
        #[attr(unit = "1/s", range = (0, 10), default = 2.0)]
        gain: f64,
        /// Samples averaged.
        #[attr(range = (1, 100), default = 8)]
        samples: u32,
        /// Waypoints.
        #[attr(unit = "m", tuple = 3, default = [])]
        positions: Vec<f64>,
        /// Where.
        target: [f64; 3],
        /// How.
        #[attr(choices = ["fast", "gentle"], default = "gentle")]
        mode: String,
    }

    #[test]
    fn the_derive_declares_parses_and_sets_each_attribute_once() {
        let schema = Gains::schema();
        let names: Vec<&str> = schema.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(names, ["gain", "samples", "positions", "target", "mode"]);
        assert_eq!(schema[0].doc, "Proportional gain.");
        assert_eq!((schema[0].unit.as_str(), schema[0].ty), ("1/s", AttrType::Number));
        assert_eq!(schema[1].ty, AttrType::Integer);
        assert_eq!((schema[2].len, schema[2].len_is_multiple), (3, true));
        assert_eq!((schema[3].len, schema[3].len_is_multiple), (3, false));
        assert!(schema[3].default.is_none(), "no default: required");
        assert_eq!(schema[4].choices.len(), 2);

        let e = Gains::defaults().unwrap_err();
        assert!(e.message.contains("missing required attribute `target`"), "{e}");
        let given = AttributeSet::new()
            .with("target", AttrValue::Vector(vec![1.0, 2.0, 3.0].into()))
            .with("samples", AttrValue::Integer(4));
        let mut g = Gains::parse(&given).unwrap();
        let expected =
            Gains { gain: 2.0, samples: 4, positions: vec![], target: [1.0, 2.0, 3.0], mode: "gentle".into() };
        assert_eq!(g, expected);
        g.set(1, &AttrValue::Integer(9)).unwrap();
        assert_eq!(g.samples, 9);
        assert!(g.set(1, &AttrValue::Number(9.0)).is_err(), "an integer attribute refuses a number");
        assert!(g.set(1, &AttrValue::Integer(-1)).is_err(), "u32 refuses a negative");
        let bad = given.clone().with("samples", AttrValue::Integer(500)).with("mode", AttrValue::Text("slow".into()));
        let e = Gains::parse(&bad).unwrap_err();
        assert!(e.message.contains("`samples` = 500 is outside its range [1, 100]"), "{e}");
        assert!(e.message.contains("\"slow\" is not one of: fast, gentle"), "{e}");
    }

    struct Panicky;
    impl Component for Panicky {
        const ID: &'static str = "test.panicky";
        const DOC: &'static str = "Panics.";
        type Attributes = ();
    }
    impl PrimitiveController for Panicky {
        const ACTUATOR: &'static str = ARM;
        fn build(_: (), _: &Inputs<'_>) -> Result<Self, PluginError> {
            Ok(Panicky)
        }
        fn step(&mut self, _: &SensorFrame<'_>, _: &TickContext, _: &mut Command) -> Result<StepStatus, PluginError> {
            panic!("boom at step")
        }
    }

    struct PanicOnDrop;
    impl Drop for PanicOnDrop {
        fn drop(&mut self) {
            panic!("boom in drop")
        }
    }
    impl Component for PanicOnDrop {
        const ID: &'static str = "test.panic_on_drop";
        const DOC: &'static str = "Panics when dropped.";
        type Attributes = ();
    }
    impl TransitionCondition for PanicOnDrop {
        fn build(_: (), _: &Inputs<'_>) -> Result<Self, PluginError> {
            Ok(PanicOnDrop)
        }
        fn check(&mut self, _: &SensorFrame<'_>, _: &TickContext) -> Result<bool, PluginError> {
            Ok(true)
        }
    }

    /// A panicking `Drop` would abort in abi_stable's box destructor; it is contained.
    #[test]
    fn a_panicking_drop_is_contained() {
        let c = condition_box(PanicOnDrop);
        drop(c);
    }

    #[test]
    fn contained_controller_turns_panic_into_error_and_poisons() {
        let mut c = controller_box(Panicky);
        let frame = SensorFrame::new(&[], &[]);
        let mut out = Command::None;
        let e = c.step(&frame, &TickContext::default(), &mut out).unwrap_err();
        assert_eq!(e.kind, ErrorKind::Panicked);
        assert_eq!(e.message.as_str(), "boom at step");
        let e = c.step(&frame, &TickContext::default(), &mut out).unwrap_err();
        assert_eq!(e.kind, ErrorKind::Poisoned);
    }
}
