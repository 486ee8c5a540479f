//! Realtime clock: each driver on a thread of its own, at the control rate,
//! talking to the control thread only through lock-free latest-value
//! channels ([`super::latest`]): sensor samples one way, commands the other.
//! With a driver budget (`[budgets] driver_us`), each `command`, `publish`
//! and `advance` is measured in the driver thread's CPU time; an overrun is
//! the thread's fault, as a failed call is.

use std::{
    ops::Range,
    sync::{
        Arc,
        atomic::{AtomicBool, Ordering},
    },
    thread::JoinHandle,
    time::{Duration, Instant},
};

use crossbeam_queue::ArrayQueue;
use eima_plugin_api::{ActuatorCommand, COMMAND_CAPACITY, ChannelWriter};

use super::{ExecDriver, budget::Budget, latest};
use crate::plugin::ComponentFault;

/// Numbers per actuator in a command block: the length, then the values.
const STRIDE: usize = 1 + COMMAND_CAPACITY;

/// The control thread's end of one driver thread.
pub(super) struct DriverThread {
    sensors: latest::Reader,
    commands: latest::Writer,
    faults: Arc<ArrayQueue<ComponentFault>>,
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<ExecDriver>>,
    data: Range<usize>,
    stamps: Range<usize>,
    /// The global actuator index of each of the driver's actuators.
    pub actuators: Vec<usize>,
    pub id: String,
}

fn ranges(d: &ExecDriver) -> (Range<usize>, Range<usize>) {
    let data_start = d.slots.iter().map(|s| s.offset as usize).min().unwrap_or(0);
    let data_end = d.slots.iter().map(|s| (s.offset + s.len) as usize).max().unwrap_or(0);
    let stamp_start = d.slots.iter().map(|s| s.index as usize).min().unwrap_or(0);
    let stamp_end = d.slots.iter().map(|s| s.index as usize + 1).max().unwrap_or(0);
    (data_start..data_end.max(data_start), stamp_start..stamp_end.max(stamp_start))
}

/// Moves `driver` onto its own thread, paced from `start` at `dt`, each of
/// its calls within `budget`.
pub(super) fn spawn(
    mut driver: ExecDriver,
    actuators: Vec<usize>,
    start: Instant,
    dt: f64,
    frame_len: (usize, usize),
    budget: Budget,
) -> Result<DriverThread, String> {
    let (data, stamps) = ranges(&driver);
    let (mut sensor_out, sensors) = latest::channel(data.len() + stamps.len());
    let (commands, mut command_in) = latest::channel(actuators.len() * STRIDE);
    let faults = Arc::new(ArrayQueue::new(1));
    let stop = Arc::new(AtomicBool::new(false));
    let id = driver.driver.id().to_owned();
    let (f, s, dr, sr, tid) = (faults.clone(), stop.clone(), data.clone(), stamps.clone(), id.clone());
    let count = actuators.len();
    let handle = std::thread::Builder::new()
        .name(format!("eima-driver-{id}"))
        .spawn(move || {
            let mut frame = vec![0.0; frame_len.0];
            let mut stamp = vec![f64::NAN; frame_len.1];
            let period = Duration::from_secs_f64(dt);
            let mut tick: u32 = 0;
            while !s.load(Ordering::Acquire) {
                let time = f64::from(tick) * dt;
                let (block, fresh) = command_in.latest();
                let mut result = Ok(());
                if fresh {
                    for k in 0..count {
                        let len = block[k * STRIDE] as usize;
                        if len > 0 && result.is_ok() {
                            let mut cmd = ActuatorCommand::default();
                            cmd.set(&block[k * STRIDE + 1..k * STRIDE + 1 + len.min(COMMAND_CAPACITY)]);
                            let measured = budget.measure(|| driver.driver.command(k as u32, &cmd));
                            result = budget.check(measured, &tid, "command");
                        }
                    }
                }
                if result.is_ok() {
                    let mut writer = ChannelWriter::new(&mut frame, &mut stamp, &driver.slots);
                    let measured = budget.measure(|| driver.driver.publish(time, &mut writer));
                    result = budget.check(measured, &tid, "publish");
                }
                if result.is_ok() {
                    let buf = sensor_out.buffer();
                    buf[..dr.len()].copy_from_slice(&frame[dr.clone()]);
                    buf[dr.len()..].copy_from_slice(&stamp[sr.clone()]);
                    sensor_out.publish();
                    let measured = budget.measure(|| driver.driver.advance(dt));
                    result = budget.check(measured, &tid, "advance");
                }
                if let Err(fault) = result {
                    let _ = f.push(fault);
                    break;
                }
                tick += 1;
                // Sleep only: the control thread spins for its own deadline,
                // and two spinning threads would take both cores of a small
                // machine. A driver a little late is fine; three periods
                // late is a stale channel.
                let deadline = start + period * tick;
                let now = Instant::now();
                if deadline > now {
                    std::thread::sleep(deadline - now);
                }
            }
            driver
        })
        .map_err(|e| format!("cannot start a thread for driver `{id}`: {e}"))?;
    Ok(DriverThread { sensors, commands, faults, stop, handle: Some(handle), data, stamps, actuators, id })
}

impl DriverThread {
    /// Copies the latest sample into the control thread's frame; whether one
    /// has ever arrived.
    #[inline]
    pub fn read(&mut self, data: &mut [f64], stamps: &mut [f64]) -> bool {
        let (block, _) = self.sensors.latest();
        let n = self.data.len();
        data[self.data.clone()].copy_from_slice(&block[..n]);
        stamps[self.stamps.clone()].copy_from_slice(&block[n..]);
        block[n..].iter().any(|s| !s.is_nan()) || self.stamps.is_empty()
    }

    /// A fault the driver thread reported, if any.
    #[inline]
    pub fn fault(&self) -> Option<ComponentFault> {
        self.faults.pop()
    }

    /// Sends this tick's commands: `commands[k]` for the driver's `k`-th
    /// actuator, `None` to leave it as it is.
    #[inline]
    pub fn send(&mut self, mut command: impl FnMut(usize) -> Option<ActuatorCommand>) {
        let buf = self.commands.buffer();
        for (k, &a) in self.actuators.iter().enumerate() {
            match command(a) {
                Some(c) => {
                    let n = (c.len as usize).min(COMMAND_CAPACITY);
                    buf[k * STRIDE] = n as f64;
                    buf[k * STRIDE + 1..k * STRIDE + 1 + n].copy_from_slice(&c.values[..n]);
                }
                None => buf[k * STRIDE] = 0.0,
            }
        }
        self.commands.publish();
    }

    /// Stops the thread and hands the driver back.
    pub fn join(mut self) -> Option<ExecDriver> {
        self.stop.store(true, Ordering::Release);
        self.handle.take().and_then(|h| h.join().ok())
    }
}
