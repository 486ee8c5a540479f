//! Realtime clock: each driver on a thread of its own, at the control rate,
//! talking to the control thread only through lock-free latest-value
//! channels ([`super::latest`]): sensor samples (with the driver's own time)
//! one way, commands the other. With a driver budget (`[budgets]
//! driver_us`), each `command`, `publish` and `advance` is measured in the
//! driver thread's CPU time; an overrun is the thread's fault, as a failed
//! call is. Every call is marked on the thread's slot of the run's
//! [`Monitor`], where the runtime watchdog sees it.
//!
//! A driver thread can be told to stop safely from any thread (the
//! watchdog's, when the control thread is stuck): it commands its arm a
//! zero twist, stops its driver and ends.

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
use eima_plugin_api::{ActuatorCommand, COMMAND_CAPACITY, ChannelWriter, Twist};

use super::{ExecDriver, budget::Budget, latest, monitor::Monitor};
use crate::plugin::ComponentFault;

/// Numbers per actuator in a command block: the length, then the values.
const STRIDE: usize = 1 + COMMAND_CAPACITY;

/// Tells one driver thread to stop safely; cloned for whoever may have to.
#[derive(Clone)]
pub(super) struct SafeStop {
    asked: Arc<AtomicBool>,
    ended: Arc<AtomicBool>,
    /// The driver's id.
    pub id: String,
}

impl SafeStop {
    /// Asks the thread to command its arm a zero twist, stop its driver and end.
    pub fn request(&self) {
        self.asked.store(true, Ordering::Release);
    }

    /// Whether the thread has ended (stopped safely, or otherwise).
    pub fn ended(&self) -> bool {
        self.ended.load(Ordering::Acquire)
    }
}

/// The control thread's end of one driver thread.
pub(super) struct DriverThread {
    sensors: latest::Reader,
    commands: latest::Writer,
    faults: Arc<ArrayQueue<ComponentFault>>,
    stop: Arc<AtomicBool>,
    safe_stop: SafeStop,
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

/// Where a driver thread runs: its pace, its frame, its budget, its slot.
pub(super) struct Placement {
    pub start: Instant,
    pub dt: f64,
    pub frame_len: (usize, usize),
    pub budget: Budget,
    pub monitor: Arc<Monitor>,
    pub slot: usize,
}

/// Moves `driver` onto its own thread. `actuators` are the global indices
/// of its actuators; `arm` is which of them (its own index) is the arm.
pub(super) fn spawn(
    mut driver: ExecDriver,
    actuators: Vec<usize>,
    arm: Option<usize>,
    at: Placement,
) -> Result<DriverThread, String> {
    let (data, stamps) = ranges(&driver);
    // The block: the samples, their stamps, then the driver's own time.
    let (mut sensor_out, sensors) = latest::channel(data.len() + stamps.len() + 1);
    let (commands, mut command_in) = latest::channel(actuators.len() * STRIDE);
    let faults = Arc::new(ArrayQueue::new(1));
    let stop = Arc::new(AtomicBool::new(false));
    let id = driver.driver.id().to_owned();
    let safe_stop =
        SafeStop { asked: Arc::new(AtomicBool::new(false)), ended: Arc::new(AtomicBool::new(false)), id: id.clone() };
    let (f, s, safe, ended, dr, sr, tid) = (
        faults.clone(),
        stop.clone(),
        safe_stop.asked.clone(),
        safe_stop.ended.clone(),
        data.clone(),
        stamps.clone(),
        id.clone(),
    );
    let count = actuators.len();
    let Placement { start, dt, frame_len, budget, monitor, slot } = at;
    let handle = std::thread::Builder::new()
        .name(format!("eima-driver-{id}"))
        .spawn(move || {
            let mut frame = vec![0.0; frame_len.0];
            let mut stamp = vec![f64::NAN; frame_len.1];
            let period = Duration::from_secs_f64(dt);
            let calls = driver.calls;
            let mut tick: u32 = 0;
            let mut next = start;
            while !s.load(Ordering::Acquire) {
                if safe.load(Ordering::Acquire) {
                    if let Some(a) = arm {
                        let zero = ActuatorCommand::from_twist(Twist::ZERO);
                        let _ = monitor
                            .call(slot, u64::from(tick), calls.command, || driver.driver.command(a as u32, &zero));
                    }
                    let _ = monitor.call(slot, u64::from(tick), calls.stop, || driver.driver.stop());
                    monitor.idle(slot, u64::from(tick));
                    break;
                }
                let time = f64::from(tick) * dt;
                let (block, fresh) = command_in.latest();
                let mut result = Ok(());
                if fresh {
                    for k in 0..count {
                        let len = block[k * STRIDE] as usize;
                        if len > 0 && result.is_ok() {
                            let mut cmd = ActuatorCommand::default();
                            cmd.set(&block[k * STRIDE + 1..k * STRIDE + 1 + len.min(COMMAND_CAPACITY)]);
                            let measured = budget.measure(|| {
                                monitor.call(slot, u64::from(tick), calls.command, || {
                                    driver.driver.command(k as u32, &cmd)
                                })
                            });
                            result = budget.check(measured, &tid, "command");
                        }
                    }
                }
                if result.is_ok() {
                    let mut writer = ChannelWriter::new(&mut frame, &mut stamp, &driver.slots);
                    let measured = budget.measure(|| {
                        monitor.call(slot, u64::from(tick), calls.publish, || driver.driver.publish(time, &mut writer))
                    });
                    result = budget.check(measured, &tid, "publish");
                }
                if result.is_ok() {
                    let buf = sensor_out.buffer();
                    buf[..dr.len()].copy_from_slice(&frame[dr.clone()]);
                    buf[dr.len()..dr.len() + sr.len()].copy_from_slice(&stamp[sr.clone()]);
                    buf[dr.len() + sr.len()] = time;
                    sensor_out.publish();
                    let measured = budget
                        .measure(|| monitor.call(slot, u64::from(tick), calls.advance, || driver.driver.advance(dt)));
                    result = budget.check(measured, &tid, "advance");
                }
                monitor.idle(slot, u64::from(tick));
                if let Err(fault) = result {
                    let _ = f.push(fault);
                    break;
                }
                tick += 1;
                // Sleep only: the control thread spins for its own deadline,
                // and two spinning threads would take both cores of a small
                // machine. A thread the machine did not schedule for more than
                // a period does not replay the ticks it missed in a burst (its
                // device's time pauses instead): a burst would advance the
                // device with no chance for a command to arrive, and its
                // command watchdog would trip on the driver's own lateness.
                // Staleness is judged in the driver's own time.
                next += period;
                let now = Instant::now();
                if next + period < now {
                    next = now;
                } else if next > now {
                    std::thread::sleep(next - now);
                }
            }
            ended.store(true, Ordering::Release);
            driver
        })
        .map_err(|e| format!("cannot start a thread for driver `{id}`: {e}"))?;
    Ok(DriverThread { sensors, commands, faults, stop, safe_stop, handle: Some(handle), data, stamps, actuators, id })
}

impl DriverThread {
    /// Copies the latest sample into the control thread's frame: whether
    /// one has ever arrived, and the driver's time when it published it.
    #[inline]
    pub fn read(&mut self, data: &mut [f64], stamps: &mut [f64]) -> (bool, f64) {
        let (block, _) = self.sensors.latest();
        let (n, m) = (self.data.len(), self.stamps.len());
        data[self.data.clone()].copy_from_slice(&block[..n]);
        stamps[self.stamps.clone()].copy_from_slice(&block[n..n + m]);
        let arrived = block[n..n + m].iter().any(|s| !s.is_nan()) || self.stamps.is_empty();
        (arrived, block[n + m])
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

    /// Whether the thread has ended (it runs until told to stop).
    #[inline]
    pub fn ended(&self) -> bool {
        self.handle.as_ref().is_none_or(JoinHandle::is_finished)
    }

    /// A handle that stops this thread safely from any thread.
    pub fn safe_stop(&self) -> SafeStop {
        self.safe_stop.clone()
    }

    /// Stops the thread and hands the driver back, waiting at most `wait`:
    /// `None` if the thread panicked, or is stuck in a call (it is left).
    pub fn join(mut self, wait: Duration) -> Option<ExecDriver> {
        self.stop.store(true, Ordering::Release);
        let handle = self.handle.take()?;
        let until = Instant::now() + wait;
        while !handle.is_finished() {
            if Instant::now() >= until {
                return None;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        handle.join().ok()
    }
}
