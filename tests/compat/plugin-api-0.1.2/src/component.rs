//! The traits a plugin author implements. They are plain Rust; the
//! registration macro ([`export_bundle!`](crate::export_bundle)) wraps each
//! implementation in a panic-containing shim and exports it over the stable ABI.

use abi_stable::std_types::RVec;

use crate::{
    attr::{AttrValue, AttributeSet},
    data::{ActuatorCommand, ChannelSlot, ChannelWriter, Pose, SensorFrame, StepStatus, TickContext},
    descriptor::ComponentDescriptor,
    error::PluginError,
};

/// What every component has: a unique id and a descriptor.
pub trait Component: Sized + Send + 'static {
    /// The component's globally unique id (`common.timeout`).
    const ID: &'static str;

    /// The component's descriptor. Its `id` and `kind` are filled in by the
    /// registration macro from [`Component::ID`] and the list it appears in.
    fn descriptor() -> ComponentDescriptor;
}

/// A primitive controller: the lowest level of control, one per actuator and
/// state (paper §III). Built once at start-up with its checked attributes and
/// its sensor channels resolved to slots; reset by [`enter`](Self::enter) on
/// every entry of its state; stepped every tick.
///
/// Hot-path rules: `enter` and `step` must not allocate, block or panic (a
/// panic is caught and ends the run in a safe stop).
pub trait PrimitiveController: Component {
    /// Builds the controller. `attributes` holds every attribute of the
    /// schema (defaults filled in, already range-checked); `channels` holds
    /// one slot per entry of the descriptor's `requires`, in that order.
    fn build(attributes: &AttributeSet, channels: &[ChannelSlot]) -> Result<Self, PluginError>;

    /// One control step: read the frame, write the actuator command into `out`.
    fn step(
        &mut self,
        frame: &SensorFrame<'_>,
        ctx: &TickContext,
        out: &mut ActuatorCommand,
    ) -> Result<StepStatus, PluginError>;

    /// Called when the controller's state is entered, before its first step.
    fn enter(&mut self, _ctx: &TickContext) -> Result<(), PluginError> {
        Ok(())
    }

    /// Changes the attribute at `index` of the schema while running (the slow
    /// interface). The value is already checked against the schema.
    fn set_attribute(&mut self, _index: usize, _value: &AttrValue) -> Result<(), PluginError> {
        Err(PluginError::new("this controller does not accept attribute changes while running"))
    }
}

/// A transition condition: the platform's way of telling whether an abstract
/// transition property (`grasp_stable`, `timeout`, …) holds.
///
/// The same hot-path rules as for [`PrimitiveController`] apply.
pub trait TransitionCondition: Component {
    /// Builds the condition (see [`PrimitiveController::build`]).
    fn build(attributes: &AttributeSet, channels: &[ChannelSlot]) -> Result<Self, PluginError>;

    /// Whether the property holds on this tick.
    fn check(&mut self, frame: &SensorFrame<'_>, ctx: &TickContext) -> Result<bool, PluginError>;

    /// Called when the condition's state is entered, before its first check.
    fn enter(&mut self, _ctx: &TickContext) -> Result<(), PluginError> {
        Ok(())
    }

    /// Changes the attribute at `index` of the schema while running.
    fn set_attribute(&mut self, _index: usize, _value: &AttrValue) -> Result<(), PluginError> {
        Err(PluginError::new("this condition does not accept attribute changes while running"))
    }
}

/// What a driver is told when the run starts.
#[repr(C)]
#[derive(abi_stable::StableAbi, Debug, Clone, PartialEq)]
pub struct DriverSetup {
    /// The control period, s.
    pub control_dt_s: f64,
    /// The robot's base pose in the world.
    pub base_pose: Pose,
    /// The arm's home joint configuration, rad.
    pub home_joints: RVec<f64>,
    /// The simulated world (objects, obstacles) as JSON, for `sim` backends;
    /// empty for hardware.
    pub world_json: abi_stable::std_types::RString,
}

/// A hardware driver (arm, hand or sensors), with a `sim` or a hardware
/// backend. It receives one command per actuator it drives and publishes the
/// channels its real device has, no others.
///
/// # The arm convention
///
/// A driver of an arm with N joints provides, besides `arm.pose` (the tool
/// pose in the world, 7 values `x y z qx qy qz qw`):
///
/// - the channel `arm.joints`: N values, the joint positions, rad, in joint
///   order (the runtime names them `J1` … `JN`);
/// - the channel `arm.flange_pose`: 7 values `x y z qx qy qz qw`, the
///   flange in the robot's **base** frame (m, unit quaternion), as the
///   joints put it by the arm's kinematics;
/// - in its descriptor's attribute schema, the vector attributes
///   `joint_min` and `joint_max` (rad) and `joint_max_speed` (rad/s), each N
///   long, with defaults (the arm's real limits). The runtime reads their
///   values — defaults filled in, as the driver was built with them — and
///   reports them beside what the run did (`eima run` report: `joints`
///   with each joint's `min`, `max` and `max_speed` over the run against
///   `limit_min`, `limit_max` and `speed_limit`; `arm` with the last
///   `final_joints` and `final_flange_pose`). Speeds are finite differences
///   of consecutive `arm.joints` samples with distinct stamps, so stamp each
///   sample with the time it was taken.
///
/// The runtime summarises the first driver of the manifest that provides
/// `arm.joints`; without one, the report has neither field.
///
/// # The command watchdog
///
/// A robot controller never trusts its client: a driver of an arm must stop
/// it when the commands stop. The runtime sends the arm a command every
/// control tick (zero twist when no controller moves it); when a driver has
/// received no fresh arm command for N of its device's command periods T,
/// it brakes the arm to a stop (at a deceleration a it documents) and holds
/// the hand at its last command, and then stops publishing the arm's
/// channels, which go stale: the runtime raises `hardware_failure`. It
/// ignores arm commands from then on (the real devices need their error
/// cleared; a new run starts the driver again). Document N, T and a per
/// device (as attributes with defaults, where they are the device's
/// settings): the tool then moves at most `v·N·T + v²/(2a)` from speed `v`
/// once its commands stop, whatever the control thread is doing. On the
/// lockstep clock every tick commands the arm, so it never trips; on the
/// realtime clock it is what stops the arm while the control thread is
/// stalled, before the runtime's own watchdog (a deadline on every plugin
/// call) ends the run. The PA-10's real servo brakes after 3 missed 2 ms
/// cycles; the Panda stops after about 20 lost 1 ms packets.
pub trait HardwareDriver: Component {
    /// Builds the driver from its attributes (backend, device settings).
    fn build(attributes: &AttributeSet) -> Result<Self, PluginError>;

    /// Sends the arbitrated command for the `actuator`-th actuator of the
    /// descriptor. An arm command feeds the command watchdog (see the
    /// trait's docs); once it has tripped, arm commands are ignored.
    fn command(&mut self, actuator: usize, command: &ActuatorCommand) -> Result<(), PluginError>;

    /// Publishes the latest samples of the provided channels.
    fn publish(&mut self, time_s: f64, out: &mut ChannelWriter<'_>) -> Result<(), PluginError>;

    /// Starts the device (or the simulation) before the first tick.
    fn start(&mut self, _setup: &DriverSetup) -> Result<(), PluginError> {
        Ok(())
    }

    /// Advances the device by `dt_s` (the simulation's step; hardware polls).
    fn advance(&mut self, _dt_s: f64) -> Result<(), PluginError> {
        Ok(())
    }

    /// Brings the device to a safe stop. Called at the end of every run,
    /// and from the driver's own thread when the runtime's watchdog ends a
    /// run whose control thread is stuck (after a zero twist to the arm) —
    /// so possibly twice: make it idempotent.
    fn stop(&mut self) -> Result<(), PluginError> {
        Ok(())
    }
}
