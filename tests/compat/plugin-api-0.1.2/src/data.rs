//! Plain `#[repr(C)]` data passed on the hot path: poses, twists, the sensor
//! frame, the tick context and actuator commands. Nothing here allocates.

use abi_stable::{
    StableAbi,
    std_types::{RSlice, RSliceMut},
};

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
    pub fn from_slice(values: &[f64]) -> Option<Pose> {
        let v: &[f64; 7] = values.get(..7)?.try_into().ok()?;
        Some(Pose { position: [v[0], v[1], v[2]], orientation: [v[3], v[4], v[5], v[6]] })
    }

    /// The seven numbers of a pose channel (`x y z qx qy qz qw`).
    pub fn to_array(&self) -> [f64; 7] {
        let [x, y, z] = self.position;
        let [qx, qy, qz, qw] = self.orientation;
        [x, y, z, qx, qy, qz, qw]
    }
}

/// A Cartesian velocity: linear (m/s) and angular (rad/s), in the world frame.
/// The one arm interface every arm speaks (paper §III-B).
#[repr(C)]
#[derive(StableAbi, Debug, Clone, Copy, PartialEq, Default)]
pub struct Twist {
    /// Linear velocity, m/s.
    pub linear: [f64; 3],
    /// Angular velocity, rad/s.
    pub angular: [f64; 3],
}

impl Twist {
    /// No motion.
    pub const ZERO: Twist = Twist { linear: [0.0; 3], angular: [0.0; 3] };
}

/// Where one sensor channel lives in the sensor frame. The runtime resolves a
/// component's channel names to slots once, at start-up; the tick indexes by slot.
#[repr(C)]
#[derive(StableAbi, Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ChannelSlot {
    /// Index of the channel (into the frame's per-channel stamps).
    pub index: u32,
    /// Offset of the channel's first value in the frame's data.
    pub offset: u32,
    /// Number of values in the channel.
    pub len: u32,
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
    pub fn new(data: &'a [f64], stamps: &'a [f64]) -> Self {
        Self { data: RSlice::from_slice(data), stamps: RSlice::from_slice(stamps) }
    }

    /// The values of a channel; empty if the slot lies outside this frame.
    #[inline]
    pub fn read(&self, slot: ChannelSlot) -> &'a [f64] {
        let start = slot.offset as usize;
        let end = start + slot.len as usize;
        self.data.as_slice().get(start..end).unwrap_or(&[])
    }

    /// The time, s, of a channel's latest sample; NaN if it never published.
    #[inline]
    pub fn stamp(&self, slot: ChannelSlot) -> f64 {
        self.stamps.as_slice().get(slot.index as usize).copied().unwrap_or(f64::NAN)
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

    /// Publishes the `i`-th provided channel's sample taken at `time_s`.
    /// Returns false (and writes nothing) if `i` is not a provided channel or
    /// `values` does not have the channel's length.
    #[inline]
    pub fn write(&mut self, i: usize, values: &[f64], time_s: f64) -> bool {
        let Some(slot) = self.slots.as_slice().get(i).copied() else {
            return false;
        };
        let start = slot.offset as usize;
        let end = start + slot.len as usize;
        if values.len() != slot.len as usize {
            return false;
        }
        let (Some(dst), true) =
            (self.data.as_mut_slice().get_mut(start..end), (slot.index as usize) < self.stamps.len())
        else {
            return false;
        };
        dst.copy_from_slice(values);
        self.stamps.as_mut_slice()[slot.index as usize] = time_s;
        true
    }
}

/// What a component knows about time, passed to every hot-path call.
#[repr(C)]
#[derive(StableAbi, Debug, Clone, Copy, PartialEq, Default)]
pub struct TickContext {
    /// Tick number since the run started.
    pub tick: u64,
    /// Time since the run started, s.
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

/// Most values one actuator command carries.
pub const COMMAND_CAPACITY: usize = 16;

/// One command for one actuator. For the arm it is a [`Twist`] (values 0–5:
/// linear then angular velocity); a hand's layout is its platform's own.
#[repr(C)]
#[derive(StableAbi, Debug, Clone, Copy, PartialEq)]
pub struct ActuatorCommand {
    /// The values; only the first `len` are meaningful.
    pub values: [f64; COMMAND_CAPACITY],
    /// How many values are set.
    pub len: u32,
}

impl Default for ActuatorCommand {
    fn default() -> Self {
        Self { values: [0.0; COMMAND_CAPACITY], len: 0 }
    }
}

impl ActuatorCommand {
    /// An arm command.
    pub fn from_twist(twist: Twist) -> Self {
        let mut cmd = Self::default();
        cmd.set_twist(twist);
        cmd
    }

    /// Overwrites this command with an arm twist.
    #[inline]
    pub fn set_twist(&mut self, twist: Twist) {
        self.values[..3].copy_from_slice(&twist.linear);
        self.values[3..6].copy_from_slice(&twist.angular);
        self.len = 6;
    }

    /// Reads this command as an arm twist (zero where fewer than six values are set).
    pub fn twist(&self) -> Twist {
        if self.len < 6 {
            return Twist::ZERO;
        }
        Twist {
            linear: [self.values[0], self.values[1], self.values[2]],
            angular: [self.values[3], self.values[4], self.values[5]],
        }
    }

    /// Overwrites this command with `values` (truncated to the capacity).
    #[inline]
    pub fn set(&mut self, values: &[f64]) {
        let n = values.len().min(COMMAND_CAPACITY);
        self.values[..n].copy_from_slice(&values[..n]);
        self.len = n as u32;
    }

    /// The meaningful values.
    pub fn as_slice(&self) -> &[f64] {
        &self.values[..(self.len as usize).min(COMMAND_CAPACITY)]
    }

    /// Whether every meaningful value is finite.
    pub fn is_finite(&self) -> bool {
        self.as_slice().iter().all(|v| v.is_finite())
    }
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
