//! What watches the control loop: the recording, the run's [`Monitor`]
//! (whose atomics the status view and the control socket read from their
//! own threads), and the pose log of a run asked for it. Each is an
//! [`Observer`]; the tick tells them what happened and never waits for one
//! (but for a lockstep recording's full queue, which has no deadline to
//! miss). Nothing here allocates.

use eima_plugin_api::{ChannelSlot, Command, SensorFrame, channels::OBJECT_POSE_VALUES};

use super::{
    Channel,
    monitor::{Monitor, Visit},
};
use crate::record::{MAX_VALUES, Record, Recorder};

/// One watcher of the control loop. Every hook is defaulted: an observer
/// implements what it watches.
pub(super) trait Observer {
    /// A state was entered, through transition `via` (state, transition)
    /// of the one before (none for the initial state).
    fn entered(&mut self, _state: usize, _via: Option<(usize, usize)>, _time_s: f64) {}

    /// The tick's sensor frame, after the finite check.
    fn sensed(&mut self, _channels: &[Channel], _data: &[f64], _stamps: &[f64]) {}

    /// The arbitrated, safety-filtered command of `actuator`.
    fn commanded(&mut self, _actuator: usize, _time_s: f64, _command: &Command) {}

    /// A tick began: its number, its time, the realtime overruns so far.
    fn progressed(&mut self, _tick: u64, _time_s: f64, _overruns: u64) {}
}

/// The run's monitor: the visits for the report and the control socket, the
/// progress for the status view (atomics and a lock-free log: shared).
impl Observer for &Monitor {
    fn entered(&mut self, state: usize, via: Option<(usize, usize)>, time_s: f64) {
        self.enter(Visit { state, via, at: time_s });
    }

    fn progressed(&mut self, tick: u64, time_s: f64, overruns: u64) {
        self.progress(tick, time_s, overruns);
    }
}

/// The recording: the states, each channel's new samples, the commands,
/// into the recorder's lock-free queue.
pub(super) struct Recording {
    pub recorder: Recorder,
    /// Each channel's last sample recorded.
    recorded_stamps: Vec<f64>,
    /// Wait for room in the queue rather than drop a record (lockstep: no
    /// deadline to miss; realtime drops, and the report counts the drops).
    pub wait: bool,
}

impl Recording {
    pub fn new(recorder: Recorder, channels: usize) -> Self {
        Self { recorder, recorded_stamps: vec![f64::NAN; channels], wait: true }
    }
}

impl Observer for Recording {
    fn entered(&mut self, state: usize, via: Option<(usize, usize)>, time_s: f64) {
        let via = via.map(|(s, t)| (s as u16, t as u16));
        self.recorder.push(Record::State { state: state as u16, via, time_s }, self.wait);
    }

    fn sensed(&mut self, channels: &[Channel], data: &[f64], stamps: &[f64]) {
        for (i, c) in channels.iter().enumerate() {
            let stamp = stamps[c.slot.index as usize];
            if stamp.is_nan() || stamp == self.recorded_stamps[i] {
                continue; // no new sample since the last one recorded
            }
            self.recorded_stamps[i] = stamp;
            let start = c.slot.offset as usize;
            let len = (c.slot.len as usize).min(MAX_VALUES);
            let mut values = [0.0; MAX_VALUES];
            values[..len].copy_from_slice(&data[start..start + len]);
            let record = Record::Sample { channel: i as u16, time_s: stamp, len: len as u16, values };
            self.recorder.push(record, self.wait);
        }
    }

    fn commanded(&mut self, actuator: usize, time_s: f64, command: &Command) {
        let record = Record::Command { actuator: actuator as u16, time_s, command: *command };
        self.recorder.push(record, self.wait);
    }
}

/// Where the tool and the world's objects were as each state was first
/// entered (`eima run --poses`; a sweep's lag): the latest `arm.pose` and
/// `sim.object_poses` samples of the tick that entered it. Sized for every
/// state before the loop: nothing allocates in the tick.
pub(super) struct PoseLog {
    tool: Option<ChannelSlot>,
    objects: Option<ChannelSlot>,
    /// The latest tool position, then each object's, 3 values each.
    latest: Vec<f64>,
    /// Per state: when it was first entered, and `latest` then (NaN before).
    first: Vec<(f64, Vec<f64>)>,
    /// A state entered before any sample told where things were (the
    /// initial one, before the first tick's samples): its entry takes the
    /// first samples that arrive.
    waiting: Option<usize>,
}

impl PoseLog {
    /// A log of `states` states' first entries, reading the tool's pose
    /// from `tool` and `objects` objects' poses from `object_poses`.
    pub fn new(states: usize, tool: Option<ChannelSlot>, object_poses: Option<ChannelSlot>, objects: usize) -> Self {
        let len = 3 * (1 + objects);
        Self {
            tool,
            objects: object_poses,
            latest: vec![f64::NAN; len],
            first: vec![(f64::NAN, vec![f64::NAN; len]); states],
            waiting: None,
        }
    }

    /// Each state's first entry: its time, the tool's position, each
    /// object's (NaN where no sample told); `None` for a state never entered.
    pub fn entries(&self) -> impl Iterator<Item = Option<(f64, &[f64], &[f64])>> {
        self.first.iter().map(|(t, v)| (!t.is_nan()).then(|| (*t, &v[..3], &v[3..])))
    }
}

impl Observer for PoseLog {
    fn entered(&mut self, state: usize, _via: Option<(usize, usize)>, time_s: f64) {
        if let Some((t, v)) = self.first.get_mut(state)
            && t.is_nan()
        {
            *t = time_s;
            v.copy_from_slice(&self.latest);
            if self.latest.iter().any(|x| x.is_nan()) {
                self.waiting = Some(state);
            }
        }
    }

    fn sensed(&mut self, _channels: &[Channel], data: &[f64], stamps: &[f64]) {
        let frame = SensorFrame::new(data, stamps);
        let sample = |slot: ChannelSlot| (!frame.stamp(slot).is_nan()).then(|| frame.read(slot));
        if let Some(values) = self.tool.and_then(sample) {
            self.latest[..3].copy_from_slice(&values[..3]);
        }
        if let Some(values) = self.objects.and_then(sample) {
            let n = (self.latest.len() / 3 - 1).min(values.len() / OBJECT_POSE_VALUES);
            for k in 0..n {
                let from = k * OBJECT_POSE_VALUES;
                self.latest[3 + 3 * k..6 + 3 * k].copy_from_slice(&values[from..from + 3]);
            }
        }
        if let Some(state) = self.waiting.take() {
            let v = &mut self.first[state].1;
            for (x, latest) in v.iter_mut().zip(&self.latest) {
                if x.is_nan() {
                    *x = *latest;
                }
            }
        }
    }
}

/// Every observer of a run, told in turn.
pub(super) struct Observers<'a> {
    monitor: &'a Monitor,
    recording: Option<&'a mut Recording>,
    poses: Option<&'a mut PoseLog>,
}

impl<'a> Observers<'a> {
    /// The run's observers: its monitor, its recording and its pose log if it has them.
    pub fn new(monitor: &'a Monitor, recording: &'a mut Option<Recording>, poses: &'a mut Option<PoseLog>) -> Self {
        Self { monitor, recording: recording.as_mut(), poses: poses.as_mut() }
    }
}

impl Observer for Observers<'_> {
    fn entered(&mut self, state: usize, via: Option<(usize, usize)>, time_s: f64) {
        self.monitor.entered(state, via, time_s);
        if let Some(r) = &mut self.recording {
            r.entered(state, via, time_s);
        }
        if let Some(p) = &mut self.poses {
            p.entered(state, via, time_s);
        }
    }

    fn sensed(&mut self, channels: &[Channel], data: &[f64], stamps: &[f64]) {
        if let Some(r) = &mut self.recording {
            r.sensed(channels, data, stamps);
        }
        if let Some(p) = &mut self.poses {
            p.sensed(channels, data, stamps);
        }
    }

    fn commanded(&mut self, actuator: usize, time_s: f64, command: &Command) {
        if let Some(r) = &mut self.recording {
            r.commanded(actuator, time_s, command);
        }
    }

    fn progressed(&mut self, tick: u64, time_s: f64, overruns: u64) {
        self.monitor.progressed(tick, time_s, overruns);
    }
}
