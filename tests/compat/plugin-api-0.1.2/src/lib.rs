//! # eima-plugin-api
//!
//! The stable plugin ABI of eima. A *bundle* is one `cdylib` (one per robot
//! platform, plus `eima_common` for the hardware-independent parts) that
//! provides three kinds of component:
//!
//! - **primitive controllers** ([`PrimitiveController`]): each tick, read the
//!   sensor frame and write one actuator's command (the arm's Cartesian
//!   [`Twist`], a hand's platform command);
//! - **transition conditions** ([`TransitionCondition`]): each tick, say
//!   whether an abstract transition property (`grasp_stable`, `timeout`, …)
//!   holds on this platform's sensors;
//! - **hardware drivers** ([`HardwareDriver`]): drive actuators and publish
//!   the sensor channels the real device has.
//!
//! Every component has a [`ComponentDescriptor`]: id, kind, claimed actuator,
//! required sensor channels and attribute schema, so the runtime can check a
//! translation before anything runs.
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
//!     ActuatorCommand, AttrSpec, AttributeSet, ChannelSlot, Component, ComponentDescriptor,
//!     PluginError, PrimitiveController, SensorFrame, StepStatus, TickContext,
//!     TransitionCondition, Twist,
//! };
//!
//! /// Holds the arm still.
//! pub struct Hold;
//!
//! impl Component for Hold {
//!     const ID: &'static str = "example.hold";
//!     fn descriptor() -> ComponentDescriptor {
//!         ComponentDescriptor::controller(Self::ID, "arm").doc("Commands zero twist.")
//!     }
//! }
//!
//! impl PrimitiveController for Hold {
//!     fn build(_: &AttributeSet, _: &[ChannelSlot]) -> Result<Self, PluginError> {
//!         Ok(Hold)
//!     }
//!     fn step(
//!         &mut self,
//!         _: &SensorFrame<'_>,
//!         _: &TickContext,
//!         out: &mut ActuatorCommand,
//!     ) -> Result<StepStatus, PluginError> {
//!         out.set_twist(Twist::ZERO);
//!         Ok(StepStatus::Done)
//!     }
//! }
//!
//! /// Holds once the state has lasted `seconds`.
//! pub struct After {
//!     seconds: f64,
//! }
//!
//! impl Component for After {
//!     const ID: &'static str = "example.after";
//!     fn descriptor() -> ComponentDescriptor {
//!         ComponentDescriptor::condition(Self::ID)
//!             .attribute(AttrSpec::number("seconds", "s").range(0.0, 3600.0).default_number(1.0))
//!     }
//! }
//!
//! impl TransitionCondition for After {
//!     fn build(attributes: &AttributeSet, _: &[ChannelSlot]) -> Result<Self, PluginError> {
//!         Ok(After { seconds: attributes.number("seconds")? })
//!     }
//!     fn check(&mut self, _: &SensorFrame<'_>, ctx: &TickContext) -> Result<bool, PluginError> {
//!         Ok(ctx.state_time_s >= self.seconds)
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
//! let mut after = eima_plugin_api::condition_box(
//!     After::build(&AttributeSet::new().with("seconds", eima_plugin_api::AttrValue::Number(0.5)), &[])
//!         .unwrap(),
//! );
//! let frame = SensorFrame::new(&[], &[]);
//! let ctx = TickContext { state_time_s: 0.6, ..TickContext::default() };
//! assert_eq!(after.check(&frame, &ctx).unwrap(), true);
//! # }
//! ```

#![deny(missing_docs)]

mod alloc;
mod attr;
mod component;
mod data;
mod descriptor;
mod error;
// abi_stable 0.11's `#[sabi_trait]` expands to impls inside a const block.
#[allow(non_local_definitions)]
mod ffi;
mod info;
mod root;

pub use alloc::{BUNDLE_ALLOCATIONS_SYMBOL, BundleAllocationsFn, CountingAllocator, allocations};
pub use attr::{AttrRange, AttrSpec, AttrType, AttrValue, Attribute, AttributeSet};
pub use component::{Component, DriverSetup, HardwareDriver, PrimitiveController, TransitionCondition};
pub use data::{
    ActuatorCommand, COMMAND_CAPACITY, ChannelSlot, ChannelWriter, Pose, SensorFrame, StepStatus, TickContext, Twist,
};
pub use descriptor::{ChannelSpec, ComponentDescriptor, ComponentKind};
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
        AttributeSet, ChannelSlot, Component, ComponentDescriptor, ComponentKind, ConditionBox, ControllerBox,
        DriverBox, ErrorKind, HardwareDriver, PluginError, PrimitiveController, TransitionCondition,
    };

    /// The descriptor of `T`, with the id and kind the registration says.
    pub fn describe<T: Component>(kind: ComponentKind) -> ComponentDescriptor {
        let mut d = T::descriptor();
        d.id = T::ID.into();
        d.kind = kind;
        d
    }

    /// Builds a controller of type `T`.
    pub fn build_controller<T: PrimitiveController>(
        attributes: &AttributeSet,
        channels: &[ChannelSlot],
    ) -> Result<ControllerBox, PluginError> {
        Ok(crate::controller_box(crate::as_component(T::ID, || T::build(attributes, channels))?))
    }

    /// Builds a condition of type `T`.
    pub fn build_condition<T: TransitionCondition>(
        attributes: &AttributeSet,
        channels: &[ChannelSlot],
    ) -> Result<ConditionBox, PluginError> {
        Ok(crate::condition_box(crate::as_component(T::ID, || T::build(attributes, channels))?))
    }

    /// Builds a driver of type `T`.
    pub fn build_driver<T: HardwareDriver>(attributes: &AttributeSet) -> Result<DriverBox, PluginError> {
        Ok(crate::driver_box(crate::as_component(T::ID, || T::build(attributes))?))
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
        #[cfg(eima_api_snapshot_0_1_0)]
        let _ = description;
        PrefixTypeTrait::leak_into_prefix(crate::BundleRoot {
            components,
            build_controller,
            build_condition,
            build_driver,
            #[cfg(not(eima_api_snapshot_0_1_0))]
            description,
        })
    }

    /// The error for an id this bundle does not provide.
    pub fn unknown(id: &str, kind: &str) -> PluginError {
        PluginError::with_kind(ErrorKind::Unknown, format!("this bundle provides no {kind} `{id}`"))
    }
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
                    $($(list.push(__p::describe::<$controller>($crate::ComponentKind::Controller));)*)?
                    $($(list.push(__p::describe::<$condition>($crate::ComponentKind::Condition));)*)?
                    $($(list.push(__p::describe::<$driver>($crate::ComponentKind::Driver));)*)?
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
    fn channel_writer_refuses_wrong_lengths() {
        let mut data = [0.0; 5];
        let mut stamps = [f64::NAN; 2];
        let slots = [ChannelSlot { index: 0, offset: 0, len: 3 }, ChannelSlot { index: 1, offset: 3, len: 2 }];
        let mut w = ChannelWriter::new(&mut data, &mut stamps, &slots);
        assert!(w.write(1, &[7.0, 8.0], 0.5));
        assert!(!w.write(0, &[1.0], 0.5));
        assert!(!w.write(2, &[1.0], 0.5));
        let frame = SensorFrame::new(&data, &stamps);
        assert_eq!(frame.read(slots[1]), &[7.0, 8.0]);
        assert_eq!(frame.stamp(slots[1]), 0.5);
        assert!(frame.stamp(slots[0]).is_nan());
        assert!(frame.read(ChannelSlot { index: 9, offset: 4, len: 3 }).is_empty());
    }

    struct Panicky;
    impl Component for Panicky {
        const ID: &'static str = "test.panicky";
        fn descriptor() -> ComponentDescriptor {
            ComponentDescriptor::controller(Self::ID, "arm")
        }
    }
    impl PrimitiveController for Panicky {
        fn build(_: &AttributeSet, _: &[ChannelSlot]) -> Result<Self, PluginError> {
            Ok(Panicky)
        }
        fn step(
            &mut self,
            _: &SensorFrame<'_>,
            _: &TickContext,
            _: &mut ActuatorCommand,
        ) -> Result<StepStatus, PluginError> {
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
        fn descriptor() -> ComponentDescriptor {
            ComponentDescriptor::condition(Self::ID)
        }
    }
    impl TransitionCondition for PanicOnDrop {
        fn build(_: &AttributeSet, _: &[ChannelSlot]) -> Result<Self, PluginError> {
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
        let mut out = ActuatorCommand::default();
        let e = c.step(&frame, &TickContext::default(), &mut out).unwrap_err();
        assert_eq!(e.kind, ErrorKind::Panicked);
        assert_eq!(e.message.as_str(), "boom at step");
        let e = c.step(&frame, &TickContext::default(), &mut out).unwrap_err();
        assert_eq!(e.kind, ErrorKind::Poisoned);
    }
}
