//! The stable-ABI trait objects the runtime holds, and the shims that wrap a
//! plugin author's implementation in them with every call panic-contained.

use std::{
    any::Any,
    cell::Cell,
    mem::ManuallyDrop,
    panic::{AssertUnwindSafe, catch_unwind},
    sync::Once,
};

use abi_stable::{
    sabi_trait,
    sabi_trait::TD_Opaque,
    std_types::{RBox, RResult, RResult::RErr},
};

use crate::{
    attr::AttrValue,
    command::Command,
    component::{DriverSetup, HardwareDriver, PrimitiveController, TransitionCondition, set_attribute},
    data::{ChannelWriter, SensorFrame, StepStatus, TickContext},
    error::{ErrorKind, PluginError},
};

/// A primitive controller behind the stable ABI.
#[sabi_trait]
pub trait ControllerFfi: Send {
    /// See [`PrimitiveController::enter`].
    fn enter(&mut self, ctx: &TickContext) -> RResult<(), PluginError>;
    /// See [`PrimitiveController::step`].
    fn step(
        &mut self,
        frame: &SensorFrame<'_>,
        ctx: &TickContext,
        out: &mut Command,
    ) -> RResult<StepStatus, PluginError>;
    /// Sets the attribute at `index` of the schema while running (see
    /// [`PrimitiveController::attributes_mut`]).
    #[sabi(last_prefix_field)]
    fn set_attribute(&mut self, index: u32, value: &AttrValue) -> RResult<(), PluginError>;
}

/// A transition condition behind the stable ABI.
#[sabi_trait]
pub trait ConditionFfi: Send {
    /// See [`TransitionCondition::enter`].
    fn enter(&mut self, ctx: &TickContext) -> RResult<(), PluginError>;
    /// See [`TransitionCondition::check`].
    fn check(&mut self, frame: &SensorFrame<'_>, ctx: &TickContext) -> RResult<bool, PluginError>;
    /// Sets the attribute at `index` of the schema while running (see
    /// [`TransitionCondition::attributes_mut`]).
    #[sabi(last_prefix_field)]
    fn set_attribute(&mut self, index: u32, value: &AttrValue) -> RResult<(), PluginError>;
}

/// A hardware driver behind the stable ABI.
#[sabi_trait]
pub trait DriverFfi: Send {
    /// See [`HardwareDriver::start`].
    fn start(&mut self, setup: &DriverSetup) -> RResult<(), PluginError>;
    /// See [`HardwareDriver::command`].
    fn command(&mut self, actuator: u32, command: &Command) -> RResult<(), PluginError>;
    /// See [`HardwareDriver::advance`].
    fn advance(&mut self, dt_s: f64) -> RResult<(), PluginError>;
    /// See [`HardwareDriver::publish`].
    fn publish(&mut self, time_s: f64, out: &mut ChannelWriter<'_>) -> RResult<(), PluginError>;
    /// See [`HardwareDriver::stop`].
    #[sabi(last_prefix_field)]
    fn stop(&mut self) -> RResult<(), PluginError>;
}

/// An owned primitive controller built by a bundle.
pub type ControllerBox = ControllerFfi_TO<'static, RBox<()>>;
/// An owned transition condition built by a bundle.
pub type ConditionBox = ConditionFfi_TO<'static, RBox<()>>;
/// An owned hardware driver built by a bundle.
pub type DriverBox = DriverFfi_TO<'static, RBox<()>>;

/// The text of a panic payload.
pub fn panic_message(payload: &(dyn Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_owned()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "a panic with a non-text payload".to_owned()
    }
}

/// Runs `f`, turning a panic into a [`PluginError`] of kind `Panicked`.
/// Every entry point of a bundle goes through this (or [`Contained`]), so no
/// panic ever unwinds across the ABI boundary.
pub fn contain<R>(f: impl FnOnce() -> Result<R, PluginError>) -> RResult<R, PluginError> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(result) => result.into(),
        Err(payload) => RErr(PluginError::with_kind(ErrorKind::Panicked, panic_message(&*payload))),
    }
}

thread_local! {
    /// The component whose call this thread is in, for the panic message.
    static CURRENT: Cell<Option<&'static str>> = const { Cell::new(None) };
}

/// Runs `f` as a call of component `id`: a panic inside it is printed
/// prefixed with the component (`eima plugin `x.y` panicked at …`), not as a
/// bare `thread '<unnamed>' panicked`, the bundle's own threads having no
/// names the runtime gave. The bundle's panic hook is installed on first use;
/// panics outside component calls go to the hook that was there before.
pub fn as_component<R>(id: &'static str, f: impl FnOnce() -> R) -> R {
    install_panic_hook();
    // One look-up of the thread-local for both the set and the restore (in
    // a shared library each costs a call into the dynamic loader).
    CURRENT.with(|c| {
        // Restored by a guard, so a panic in `f` (caught further out, in a
        // build) does not leave this component named on the thread.
        struct Restore<'a>(&'a Cell<Option<&'static str>>, Option<&'static str>);
        impl Drop for Restore<'_> {
            fn drop(&mut self) {
                self.0.set(self.1);
            }
        }
        let _restore = Restore(c, c.replace(Some(id)));
        f()
    })
}

fn install_panic_hook() {
    static HOOK: Once = Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| match CURRENT.with(Cell::get) {
            Some(id) => {
                let message = info.payload_as_str().unwrap_or("a panic with a non-text payload");
                let at = info.location().map(|l| format!(" at {}:{}:{}", l.file(), l.line(), l.column()));
                eprintln!("eima plugin `{id}` panicked{}: {message}", at.unwrap_or_default());
            }
            None => previous(info),
        }));
    });
}

/// A component wrapped for the ABI: every call is panic-contained, and after a
/// panic every further call is refused (the component's state may be torn).
/// Dropping it is contained too: a panicking `Drop` of the component is
/// caught (the rest of its drop is skipped), never unwound into abi_stable's
/// shim, which would abort the process.
pub struct Contained<T> {
    inner: ManuallyDrop<T>,
    poisoned: bool,
    /// The component's id, which a panic message is prefixed with.
    id: &'static str,
}

impl<T> Drop for Contained<T> {
    fn drop(&mut self) {
        let inner = &mut self.inner;
        // SAFETY: `inner` is dropped exactly once, here, and never used after.
        let _ = catch_unwind(AssertUnwindSafe(|| unsafe { ManuallyDrop::drop(inner) }));
    }
}

impl<T> Contained<T> {
    /// Wraps `inner` (its panics are printed without a component's name:
    /// prefer [`Contained::named`]).
    pub fn new(inner: T) -> Self {
        Self::named("(unnamed component)", inner)
    }

    /// Wraps `inner`, component `id`.
    pub fn named(id: &'static str, inner: T) -> Self {
        install_panic_hook();
        Self { inner: ManuallyDrop::new(inner), poisoned: false, id }
    }

    #[inline]
    fn call<R>(&mut self, f: impl FnOnce(&mut T) -> Result<R, PluginError>) -> RResult<R, PluginError> {
        if self.poisoned {
            return RErr(PluginError::with_kind(ErrorKind::Poisoned, "the component panicked earlier"));
        }
        let inner: &mut T = &mut self.inner;
        // The hook was installed when this was built (`named`).
        let result = CURRENT.with(|c| {
            let before = c.replace(Some(self.id));
            let result = contain(move || f(inner));
            c.set(before);
            result
        });
        if let RErr(PluginError { kind: ErrorKind::Panicked, .. }) = &result {
            self.poisoned = true;
        }
        result
    }
}

impl<T: PrimitiveController> ControllerFfi for Contained<T> {
    fn enter(&mut self, ctx: &TickContext) -> RResult<(), PluginError> {
        self.call(|c| c.enter(ctx))
    }

    #[inline]
    fn step(
        &mut self,
        frame: &SensorFrame<'_>,
        ctx: &TickContext,
        out: &mut Command,
    ) -> RResult<StepStatus, PluginError> {
        self.call(|c| c.step(frame, ctx, out))
    }

    fn set_attribute(&mut self, index: u32, value: &AttrValue) -> RResult<(), PluginError> {
        self.call(|c| set_attribute(c, index as usize, value, T::attributes_mut, T::attributes_changed))
    }
}

impl<T: TransitionCondition> ConditionFfi for Contained<T> {
    fn enter(&mut self, ctx: &TickContext) -> RResult<(), PluginError> {
        self.call(|c| c.enter(ctx))
    }

    #[inline]
    fn check(&mut self, frame: &SensorFrame<'_>, ctx: &TickContext) -> RResult<bool, PluginError> {
        self.call(|c| c.check(frame, ctx))
    }

    fn set_attribute(&mut self, index: u32, value: &AttrValue) -> RResult<(), PluginError> {
        self.call(|c| set_attribute(c, index as usize, value, T::attributes_mut, T::attributes_changed))
    }
}

impl<T: HardwareDriver> DriverFfi for Contained<T> {
    fn start(&mut self, setup: &DriverSetup) -> RResult<(), PluginError> {
        self.call(|d| d.start(setup))
    }

    fn command(&mut self, actuator: u32, command: &Command) -> RResult<(), PluginError> {
        self.call(|d| d.command(actuator as usize, command))
    }

    fn advance(&mut self, dt_s: f64) -> RResult<(), PluginError> {
        self.call(|d| d.advance(dt_s))
    }

    fn publish(&mut self, time_s: f64, out: &mut ChannelWriter<'_>) -> RResult<(), PluginError> {
        self.call(|d| d.publish(time_s, out))
    }

    fn stop(&mut self) -> RResult<(), PluginError> {
        self.call(|d| d.stop())
    }
}

/// Wraps a controller for the ABI.
pub fn controller_box<T: PrimitiveController>(c: T) -> ControllerBox {
    ControllerFfi_TO::from_value(Contained::named(T::ID, c), TD_Opaque)
}

/// Wraps a condition for the ABI.
pub fn condition_box<T: TransitionCondition>(c: T) -> ConditionBox {
    ConditionFfi_TO::from_value(Contained::named(T::ID, c), TD_Opaque)
}

/// Wraps a driver for the ABI.
pub fn driver_box<T: HardwareDriver>(d: T) -> DriverBox {
    DriverFfi_TO::from_value(Contained::named(T::ID, d), TD_Opaque)
}
