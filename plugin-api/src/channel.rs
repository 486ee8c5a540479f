//! Sensor channels by name and type. A [`Channel`] is declared once — name,
//! sample type, unit — as a constant: the well-known ones in [`channels`]
//! (crate::channels), a platform's own in its bundle. A driver lists the
//! channels it provides ([`Provided`], with their periods), a controller or
//! condition the ones it reads ([`ChannelId`]); at build time each gets
//! typed handles by name ([`Outputs::get`], [`Inputs::get`]), checked
//! against those lists, and the tick reads and writes through the handles:
//! no positions to keep in step, no lengths to check on the hot path.

use std::marker::PhantomData;

use crate::{data::Pose, error::PluginError};

/// The type of one sample of a channel: how many values it has and how
/// they read.
pub trait Sample: 'static {
    /// Values per sample (0: any length, fixed by the providing driver).
    const LEN: usize;
    /// What a reader gets from the sample's values.
    type Ref<'a>;
    /// Reads a sample from its values (exactly `LEN` of them, when `LEN` > 0).
    fn read(values: &[f64]) -> Self::Ref<'_>;
    /// Writes a sample into its values (exactly `LEN` of them).
    fn write(value: Self::Ref<'_>, out: &mut [f64]);
}

/// A pose channel: `x y z qx qy qz qw`.
impl Sample for Pose {
    const LEN: usize = 7;
    type Ref<'a> = Pose;
    #[inline]
    fn read(v: &[f64]) -> Pose {
        Pose { position: [v[0], v[1], v[2]], orientation: [v[3], v[4], v[5], v[6]] }
    }
    #[inline]
    fn write(value: Pose, out: &mut [f64]) {
        out.copy_from_slice(&value.to_array());
    }
}

/// A one-value channel.
impl Sample for f64 {
    const LEN: usize = 1;
    type Ref<'a> = f64;
    #[inline]
    fn read(v: &[f64]) -> f64 {
        v[0]
    }
    #[inline]
    fn write(value: f64, out: &mut [f64]) {
        out[0] = value;
    }
}

/// A channel of `N` values (a wrench: 6; a tactile pad: its cells).
impl<const N: usize> Sample for [f64; N] {
    const LEN: usize = N;
    type Ref<'a> = &'a [f64; N];
    #[inline]
    fn read(v: &[f64]) -> &[f64; N] {
        v.try_into().expect("the slot has the sample's length")
    }
    #[inline]
    fn write(value: &[f64; N], out: &mut [f64]) {
        out.copy_from_slice(value);
    }
}

/// A channel of any length, as the providing driver declares it (a reader
/// of `arm.joints` of whatever arm).
pub struct Values;

impl Sample for Values {
    const LEN: usize = 0;
    type Ref<'a> = &'a [f64];
    #[inline]
    fn read(v: &[f64]) -> &[f64] {
        v
    }
    #[inline]
    fn write(value: &[f64], out: &mut [f64]) {
        let n = value.len().min(out.len());
        out[..n].copy_from_slice(&value[..n]);
    }
}

/// A sensor channel: its name, its sample type and its unit, declared once.
pub struct Channel<T: Sample> {
    /// The name (`arm.pose`, `weiss.left`): `device.quantity`.
    pub name: &'static str,
    /// The unit and layout of the values, one phrase.
    pub unit: &'static str,
    /// Whether it is for display only (recordings draw the scene from it):
    /// no controller or condition may read it.
    pub display_only: bool,
    sample: PhantomData<fn() -> T>,
}

impl<T: Sample> Clone for Channel<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T: Sample> Copy for Channel<T> {}

impl<T: Sample> std::fmt::Debug for Channel<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Channel({}, {} values)", self.name, T::LEN)
    }
}

impl<T: Sample> Channel<T> {
    /// A channel named `name` whose values are in `unit`.
    #[must_use]
    pub const fn new(name: &'static str, unit: &'static str) -> Self {
        Self { name, unit, display_only: false, sample: PhantomData }
    }

    /// The same channel, for display only (see [`Channel::display_only`]).
    #[must_use]
    pub const fn for_display(mut self) -> Self {
        self.display_only = true;
        self
    }

    /// The channel as a reader lists it (`READS`).
    #[must_use]
    pub const fn id(self) -> ChannelId {
        ChannelId { name: self.name, len: T::LEN as u32 }
    }

    /// The channel as a driver provides it, a sample every `period_s`
    /// (`PROVIDES`).
    #[must_use]
    pub const fn every(self, period_s: f64) -> Provided {
        Provided { name: self.name, len: T::LEN as u32, period_s, unit: self.unit, display_only: self.display_only }
    }
}

/// A channel a controller or condition reads: its name and the values it
/// expects (0: any number).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelId {
    /// The channel's name.
    pub name: &'static str,
    /// Values per sample (0: any).
    pub len: u32,
}

/// A channel a driver provides.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Provided {
    /// The channel's name.
    pub name: &'static str,
    /// Values per sample.
    pub len: u32,
    /// Publication period, s. A channel older than three periods is stale.
    pub period_s: f64,
    /// Unit and layout of the values.
    pub unit: &'static str,
    /// For display only.
    pub display_only: bool,
}

/// Where one sensor channel lives in the sensor frame. The runtime resolves a
/// component's channel names to slots once, at start-up; the tick indexes by slot.
#[repr(C)]
#[derive(abi_stable::StableAbi, Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ChannelSlot {
    /// Index of the channel (into the frame's per-channel stamps).
    pub index: u32,
    /// Offset of the channel's first value in the frame's data.
    pub offset: u32,
    /// Number of values in the channel.
    pub len: u32,
}

/// A typed handle on a channel a component reads, resolved at build time
/// ([`Inputs::get`]); read it with [`SensorFrame::get`](crate::SensorFrame::get).
pub struct Input<T: Sample> {
    pub(crate) slot: ChannelSlot,
    sample: PhantomData<fn() -> T>,
}

impl<T: Sample> Clone for Input<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T: Sample> Copy for Input<T> {}
impl<T: Sample> std::fmt::Debug for Input<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Input({:?})", self.slot)
    }
}

impl<T: Sample> Input<T> {
    /// A handle on `slot` (tests; the runtime's slots come through [`Inputs`]).
    /// `None` if the slot's length is not the sample's.
    #[must_use]
    pub fn at(slot: ChannelSlot) -> Option<Self> {
        (T::LEN == 0 || slot.len as usize == T::LEN).then_some(Self { slot, sample: PhantomData })
    }

    /// Its slot in the frame.
    #[must_use]
    pub fn slot(&self) -> ChannelSlot {
        self.slot
    }
}

/// A typed handle on a channel a driver provides, resolved at build time
/// ([`Outputs::get`]); write it with [`ChannelWriter::write`](crate::ChannelWriter::write).
pub struct Output<T: Sample> {
    pub(crate) index: u32,
    sample: PhantomData<fn() -> T>,
}

impl<T: Sample> Clone for Output<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T: Sample> Copy for Output<T> {}
impl<T: Sample> std::fmt::Debug for Output<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Output({})", self.index)
    }
}

/// The channels a controller or condition is built with: its `READS`,
/// each resolved to its slot in the frame.
#[derive(Debug, Clone, Copy)]
pub struct Inputs<'a> {
    component: &'static str,
    reads: &'static [ChannelId],
    slots: &'a [ChannelSlot],
}

impl<'a> Inputs<'a> {
    /// The inputs of `component`, one slot per entry of `reads`, in order
    /// (built by the registration shims; in tests, by hand).
    #[must_use]
    pub fn new(component: &'static str, reads: &'static [ChannelId], slots: &'a [ChannelSlot]) -> Self {
        Self { component, reads, slots }
    }

    /// The handle on `channel`. An error if the component does not list it
    /// in `READS`, or if the frame's channel has another length.
    pub fn get<T: Sample>(&self, channel: Channel<T>) -> Result<Input<T>, PluginError> {
        let position = self.reads.iter().position(|c| c.name == channel.name).ok_or_else(|| {
            PluginError::new(format!("{} reads `{}` but does not list it in READS", self.component, channel.name))
        })?;
        let slot = *self.slots.get(position).ok_or_else(|| {
            PluginError::new(format!(
                "{} was given {} channel slots for {} READS",
                self.component,
                self.slots.len(),
                self.reads.len()
            ))
        })?;
        Input::at(slot).ok_or_else(|| {
            PluginError::new(format!(
                "{} reads `{}` as {} values; the platform's has {}",
                self.component,
                channel.name,
                T::LEN,
                slot.len
            ))
        })
    }
}

/// The channels a driver is built to publish: its `PROVIDES`.
#[derive(Debug, Clone, Copy)]
pub struct Outputs {
    component: &'static str,
    provides: &'static [Provided],
}

impl Outputs {
    /// The outputs of `component` (built by the registration shims; in
    /// tests, by hand).
    #[must_use]
    pub fn new(component: &'static str, provides: &'static [Provided]) -> Self {
        Self { component, provides }
    }

    /// The handle on `channel`. An error if the driver does not list it in
    /// `PROVIDES` with the sample's length.
    pub fn get<T: Sample>(&self, channel: Channel<T>) -> Result<Output<T>, PluginError> {
        let index = self.provides.iter().position(|c| c.name == channel.name).ok_or_else(|| {
            PluginError::new(format!("{} writes `{}` but does not list it in PROVIDES", self.component, channel.name))
        })?;
        let listed = self.provides[index].len;
        if T::LEN != 0 && listed as usize != T::LEN {
            return Err(PluginError::new(format!(
                "{} writes `{}` as {} values but lists it with {listed}",
                self.component,
                channel.name,
                T::LEN
            )));
        }
        Ok(Output { index: index as u32, sample: PhantomData })
    }
}

impl Channel<Values> {
    /// This channel with `N` values per sample, as one platform provides it
    /// (`ARM_JOINTS.with_len::<6>()`).
    #[must_use]
    pub const fn with_len<const N: usize>(self) -> Channel<[f64; N]> {
        Channel { name: self.name, unit: self.unit, display_only: self.display_only, sample: PhantomData }
    }
}

/// The well-known channels: the names, shapes and units every driver of an
/// arm provides and the runtime, the recorder and the common bundle read.
/// A platform's own channels (`pg70.opening`, `weiss.left`) are declared the
/// same way, in its bundle.
pub mod channels {
    use super::{Channel, Values};
    use crate::data::Pose;

    /// The tool centre point's pose in the world: `x y z qx qy qz qw`.
    pub const ARM_POSE: Channel<Pose> = Channel::new("arm.pose", "m, quaternion (tool centre point, world)");

    /// The joint positions, in joint order (the runtime names them `J1` …
    /// `JN`); one value per joint, so a driver gives its length:
    /// `ARM_JOINTS.with_len::<6>()`.
    pub const ARM_JOINTS: Channel<Values> = Channel::new("arm.joints", "rad");

    /// The flange in the robot's base frame, as the joints put it by the
    /// arm's kinematics: `x y z qx qy qz qw`.
    pub const ARM_FLANGE_POSE: Channel<Pose> = Channel::new("arm.flange_pose", "m, quaternion (flange, base frame)");

    /// The external wrench at the flange, estimated by the arm (force, then
    /// torque, world axes).
    pub const ARM_WRENCH: Channel<[f64; 6]> =
        Channel::new("arm.wrench", "N, N·m (external, at the flange, world axes)");

    /// For display: the base, the joint frames 1…N (the last the flange)
    /// and the tool centre point, world frame, seven values each
    /// ([`link_pose_values`]); `ARM_LINK_POSES.with_len::<{ link_pose_values(6) }>()`.
    pub const ARM_LINK_POSES: Channel<Values> = Channel::new(
        "arm.link_poses",
        "m, quaternion per frame: base, joints 1…N (the last the flange), tool centre point; world",
    )
    .for_display();

    /// The most objects [`SIM_OBJECT_POSES`] shows.
    pub const MAX_DISPLAYED_OBJECTS: usize = 8;

    /// The length of [`SIM_OBJECT_POSES`]: seven values per object.
    pub const OBJECT_POSE_VALUES: usize = 7 * MAX_DISPLAYED_OBJECTS;

    /// For display: each simulated object's pose in the world's order (the
    /// simulation's truth; NaN past the last). Only a simulation has it.
    pub const SIM_OBJECT_POSES: Channel<[f64; OBJECT_POSE_VALUES]> = Channel::new(
        "sim.object_poses",
        "m, quaternion per object in the world's order (the simulation's truth, for display; NaN past the last)",
    )
    .for_display();

    /// The length of [`ARM_LINK_POSES`] for an arm of `joints` joints.
    #[must_use]
    pub const fn link_pose_values(joints: usize) -> usize {
        7 * (joints + 2)
    }
}
