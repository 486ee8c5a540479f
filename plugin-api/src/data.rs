//! Plain `#[repr(C)]` data passed on the hot path: poses, the sensor frame,
//! the channel writer and the tick context. Nothing here allocates.

use abi_stable::{
    StableAbi,
    std_types::{RSlice, RSliceMut},
};

use crate::channel::{ChannelSlot, Input, Output, Sample};

/// A pose: position in metres and orientation as a unit quaternion `[x, y, z, w]`.
#[repr(C)]
#[derive(StableAbi, Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Position, m.
    pub position: [f64; 3],
    /// Orientation quaternion `[x, y, z, w]`.
    pub orientation: [f64; 4],
}

impl Pose {
    /// The identity pose at the origin.
    pub const IDENTITY: Pose = Pose { position: [0.0; 3], orientation: [0.0, 0.0, 0.0, 1.0] };

    /// Reads a pose from the seven numbers of a pose channel
    /// (`x y z qx qy qz qw`); `None` if the slice is shorter.
    #[must_use]
    pub fn from_slice(values: &[f64]) -> Option<Pose> {
        let v: &[f64; 7] = values.get(..7)?.try_into().ok()?;
        Some(Pose { position: [v[0], v[1], v[2]], orientation: [v[3], v[4], v[5], v[6]] })
    }

    /// The seven numbers of a pose channel (`x y z qx qy qz qw`).
    #[must_use]
    pub fn to_array(&self) -> [f64; 7] {
        let [x, y, z] = self.position;
        let [qx, qy, qz, qw] = self.orientation;
        [x, y, z, qx, qy, qz, qw]
    }
}

/// The latest sample of every sensor channel, drained into one preallocated
/// buffer at the start of a tick.
#[repr(C)]
#[derive(StableAbi, Debug, Clone, Copy)]
pub struct SensorFrame<'a> {
    data: RSlice<'a, f64>,
    stamps: RSlice<'a, f64>,
}

impl<'a> SensorFrame<'a> {
    /// A frame over `data` (all channels' values, back to back) and `stamps`
    /// (the time, s, of each channel's latest sample).
    #[must_use]
    pub fn new(data: &'a [f64], stamps: &'a [f64]) -> Self {
        Self { data: RSlice::from_slice(data), stamps: RSlice::from_slice(stamps) }
    }

    /// The values of a channel; empty if the slot lies outside this frame.
    #[inline]
    #[must_use]
    pub fn read(&self, slot: ChannelSlot) -> &'a [f64] {
        let start = slot.offset as usize;
        let end = start + slot.len as usize;
        self.data.as_slice().get(start..end).unwrap_or(&[])
    }

    /// The time, s, of a channel's latest sample; NaN if it never published.
    #[inline]
    #[must_use]
    pub fn stamp(&self, slot: ChannelSlot) -> f64 {
        self.stamps.as_slice().get(slot.index as usize).copied().unwrap_or(f64::NAN)
    }

    /// The latest sample of an input; `None` if the channel has never
    /// published (or, in a test's hand-made frame, lies outside it).
    #[inline]
    #[must_use]
    pub fn get<T: Sample>(&self, input: &Input<T>) -> Option<T::Ref<'a>> {
        let values = self.read(input.slot);
        let whole = values.len() == input.slot.len as usize;
        (whole && !self.stamp(input.slot).is_nan()).then(|| T::read(values))
    }

    /// The time, s, of an input's latest sample; NaN if it never published.
    #[inline]
    #[must_use]
    pub fn stamp_of<T: Sample>(&self, input: &Input<T>) -> f64 {
        self.stamp(input.slot)
    }
}

/// Where a driver writes the channels it provides, in the order of its
/// descriptor's `provides` list.
#[repr(C)]
#[derive(StableAbi, Debug)]
pub struct ChannelWriter<'a> {
    data: RSliceMut<'a, f64>,
    stamps: RSliceMut<'a, f64>,
    slots: RSlice<'a, ChannelSlot>,
}

impl<'a> ChannelWriter<'a> {
    /// A writer over a driver's part of the frame.
    pub fn new(data: &'a mut [f64], stamps: &'a mut [f64], slots: &'a [ChannelSlot]) -> Self {
        Self {
            data: RSliceMut::from_mut_slice(data),
            stamps: RSliceMut::from_mut_slice(stamps),
            slots: RSlice::from_slice(slots),
        }
    }

    /// Publishes a sample of `channel` taken at `time_s`. The handle was
    /// checked against the driver's `PROVIDES` when it was built, so the
    /// sample fits its slot.
    #[inline]
    pub fn write<T: Sample>(&mut self, channel: Output<T>, value: T::Ref<'_>, time_s: f64) {
        let Some(slot) = self.slots.as_slice().get(channel.index as usize).copied() else {
            return;
        };
        if T::LEN != 0 && slot.len as usize != T::LEN {
            return; // (a test's hand-made writer; the runtime's slots fit)
        }
        let start = slot.offset as usize;
        let end = start + slot.len as usize;
        let (Some(dst), Some(stamp)) =
            (self.data.as_mut_slice().get_mut(start..end), self.stamps.as_mut_slice().get_mut(slot.index as usize))
        else {
            return;
        };
        T::write(value, dst);
        *stamp = time_s;
    }
}

/// What a component knows about time, passed to every hot-path call.
#[repr(C)]
#[derive(StableAbi, Debug, Clone, Copy, PartialEq, Default)]
pub struct TickContext {
    /// Tick number since the run started.
    pub tick: u64,
    /// The run's clock, s: 0 at the start of an `eima run`; under `eima serve` the
    /// session's clock, which goes on across actions (take differences, or
    /// `state_time_s`).
    pub time_s: f64,
    /// Control period, s.
    pub dt_s: f64,
    /// Time since the current state was entered, s.
    pub state_time_s: f64,
    /// Whether every controller of the current state reported `Done` on the
    /// previous tick (the abstract `success` property).
    pub controllers_done: bool,
    /// Whether the runtime has seen a hardware fault: a driver reported one,
    /// or a sensor channel went stale (older than three of its periods).
    pub hardware_fault: bool,
}

/// What a primitive controller reports after a step.
#[repr(u8)]
#[derive(StableAbi, Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepStatus {
    /// Still working towards its target.
    Running,
    /// Target reached (the abstract `success` property).
    Done,
}

impl StepStatus {
    /// `Done` if `done`, else `Running`.
    #[inline]
    #[must_use]
    pub fn done_if(done: bool) -> Self {
        if done { StepStatus::Done } else { StepStatus::Running }
    }
}
