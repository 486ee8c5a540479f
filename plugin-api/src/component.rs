//! The traits a plugin author implements. They are plain Rust; the
//! registration macro ([`export_bundle!`](crate::export_bundle)) wraps each
//! implementation in a panic-containing shim and exports it over the stable ABI.

use abi_stable::std_types::RVec;

use crate::{
    attr::{AttrValue, Attributes},
    channel::{ChannelId, Inputs, Outputs, Provided},
    command::Command,
    data::{ChannelWriter, Pose, SensorFrame, StepStatus, TickContext},
    descriptor::{ComponentDescriptor, ComponentKind},
    error::PluginError,
    world::WorldSpec,
};

/// What every component has: a unique id, a sentence on what it does, and
/// its attributes — each declared once, here.
pub trait Component: Sized + Send + 'static {
    /// The component's globally unique id, `bundle_prefix.name`
    /// (`common.timeout`).
    const ID: &'static str;
    /// One sentence on what it does (listings, `eima plugins`).
    const DOC: &'static str;
    /// Its attributes: a struct with `#[derive(Attributes)]`, or `()`.
    type Attributes: Attributes;
}

/// A primitive controller: the lowest level of control, one per actuator and
/// state (paper §III). Built once at start-up with its checked attributes and
/// its sensor channels resolved to typed handles; reset by
/// [`enter`](Self::enter) on every entry of its state; stepped every tick.
///
/// Hot-path rules: `enter` and `step` must not allocate, block or panic (a
/// panic is caught and ends the run in a safe stop).
pub trait PrimitiveController: Component {
    /// The one actuator it commands: [`ARM`](crate::ARM) (it writes a
    /// [`Command::Twist`]) or [`HAND`](crate::HAND).
    const ACTUATOR: &'static str;
    /// The sensor channels it reads (`&[ARM_POSE.id()]`).
    const READS: &'static [ChannelId] = &[];

    /// Builds the controller from its attributes (checked against their
    /// schema, defaults filled in) and its inputs: `inputs.get(ARM_POSE)?`
    /// for each channel of `READS`.
    fn build(attributes: Self::Attributes, inputs: &Inputs<'_>) -> Result<Self, PluginError>;

    /// One control step: read the frame, write the actuator's command.
    /// `out` holds the actuator's stop command when `step` is called — for
    /// the arm a zero twist, for a hand [`Command::None`] (which keeps its
    /// last command) — so a step that writes nothing stops the arm.
    fn step(
        &mut self,
        frame: &SensorFrame<'_>,
        ctx: &TickContext,
        out: &mut Command,
    ) -> Result<StepStatus, PluginError>;

    /// Called when the controller's state is entered, before its first step.
    fn enter(&mut self, _ctx: &TickContext) -> Result<(), PluginError> {
        Ok(())
    }

    /// Its attributes, for changes while running (the slow interface):
    /// return them to accept changes, and apply them in
    /// [`attributes_changed`](Self::attributes_changed).
    fn attributes_mut(&mut self) -> Option<&mut Self::Attributes> {
        None
    }

    /// Called after an attribute changed while running. An error undoes
    /// the change.
    fn attributes_changed(&mut self) -> Result<(), PluginError> {
        Ok(())
    }

    /// Its descriptor, from the declarations above.
    fn descriptor() -> ComponentDescriptor {
        let mut d = ComponentDescriptor::new(Self::ID, ComponentKind::Controller, Self::DOC);
        d.actuators.push(Self::ACTUATOR.into());
        d.requires = Self::READS.iter().map(Into::into).collect();
        d.attributes = Self::Attributes::schema().into();
        d
    }
}

/// A transition condition: the platform's way of telling whether an abstract
/// transition property (`grasp_stable`, `timeout`, …) holds.
///
/// The same hot-path rules as for [`PrimitiveController`] apply.
pub trait TransitionCondition: Component {
    /// The sensor channels it reads.
    const READS: &'static [ChannelId] = &[];

    /// Builds the condition (see [`PrimitiveController::build`]).
    fn build(attributes: Self::Attributes, inputs: &Inputs<'_>) -> Result<Self, PluginError>;

    /// Whether the property holds on this tick.
    fn check(&mut self, frame: &SensorFrame<'_>, ctx: &TickContext) -> Result<bool, PluginError>;

    /// Called when the condition's state is entered, before its first check.
    fn enter(&mut self, _ctx: &TickContext) -> Result<(), PluginError> {
        Ok(())
    }

    /// See [`PrimitiveController::attributes_mut`].
    fn attributes_mut(&mut self) -> Option<&mut Self::Attributes> {
        None
    }

    /// See [`PrimitiveController::attributes_changed`].
    fn attributes_changed(&mut self) -> Result<(), PluginError> {
        Ok(())
    }

    /// Its descriptor, from the declarations above.
    fn descriptor() -> ComponentDescriptor {
        let mut d = ComponentDescriptor::new(Self::ID, ComponentKind::Condition, Self::DOC);
        d.requires = Self::READS.iter().map(Into::into).collect();
        d.attributes = Self::Attributes::schema().into();
        d
    }
}

/// Sets attribute `index` of a running component to `value`, through its
/// [`attributes_mut`](PrimitiveController::attributes_mut) and
/// [`attributes_changed`](PrimitiveController::attributes_changed): an error
/// restores the attributes it had.
pub(crate) fn set_attribute<T: Component>(
    component: &mut T,
    index: usize,
    value: &AttrValue,
    attributes_mut: fn(&mut T) -> Option<&mut T::Attributes>,
    changed: fn(&mut T) -> Result<(), PluginError>,
) -> Result<(), PluginError> {
    let Some(attributes) = attributes_mut(component) else {
        return Err(PluginError::new(format!("{} does not accept attribute changes while running", T::ID)));
    };
    let before = attributes.clone();
    let result = attributes.set(index, value).and_then(|()| changed(component));
    if result.is_err()
        && let Some(attributes) = attributes_mut(component)
    {
        *attributes = before;
        let _ = changed(component);
    }
    result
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
    /// The world the run starts in (the scenario's truth, or the action's
    /// beliefs), for `sim` backends; hardware ignores it.
    pub world: WorldSpec,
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
    /// The actuators it drives, in the order of [`command`](Self::command)'s
    /// `actuator` index.
    const ACTUATORS: &'static [&'static str];
    /// The channels it publishes, each with its period
    /// (`ARM_POSE.every(0.004)`), no others than the device has.
    const PROVIDES: &'static [Provided];

    /// Builds the driver from its attributes (backend, device settings) and
    /// its outputs: `outputs.get(ARM_POSE)?` for each channel of `PROVIDES`.
    fn build(attributes: Self::Attributes, outputs: &Outputs) -> Result<Self, PluginError>;

    /// Sends the arbitrated command for the `actuator`-th entry of
    /// `ACTUATORS`. An arm command feeds the command watchdog (see the
    /// trait's docs); once it has tripped, arm commands are ignored.
    fn command(&mut self, actuator: usize, command: &Command) -> Result<(), PluginError>;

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

    /// Its descriptor, from the declarations above.
    fn descriptor() -> ComponentDescriptor {
        let mut d = ComponentDescriptor::new(Self::ID, ComponentKind::Driver, Self::DOC);
        d.actuators = Self::ACTUATORS.iter().map(|a| (*a).into()).collect();
        d.provides = Self::PROVIDES.iter().map(Into::into).collect();
        d.attributes = Self::Attributes::schema().into();
        d
    }
}
