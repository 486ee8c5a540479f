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
        atomic::{AtomicBool, AtomicU64, Ordering},
    },
    thread::JoinHandle,
    time::{Duration, Instant},
};

use crossbeam_queue::ArrayQueue;
use eima_plugin_api::{ChannelWriter, Command, Twist};

use super::{ExecDriver, budget::Budget, latest, monitor::Monitor};
use crate::plugin::ComponentFault;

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
    commands: latest::Writer<Command>,
    faults: Arc<ArrayQueue<ComponentFault>>,
    stop: Arc<AtomicBool>,
    safe_stop: SafeStop,
    handle: Option<JoinHandle<ExecDriver>>,
    /// The time of the driver's next tick, s (`f64` bits).
    next_time: Arc<AtomicU64>,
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
    /// The driver's time at its first tick, s (a session's time goes on
    /// from run to run).
    pub time0: f64,
    /// The frame as the last run left it (a session's), or empty.
    pub frame0: (Vec<f64>, Vec<f64>),
}

/// What runs on a driver's thread: the driver, its ends of the channels,
/// its pace.
struct DriverLoop {
    driver: ExecDriver,
    sensor_out: latest::Writer,
    command_in: latest::Reader<Command>,
    faults: Arc<ArrayQueue<ComponentFault>>,
    stop: Arc<AtomicBool>,
    safe: Arc<AtomicBool>,
    ended: Arc<AtomicBool>,
    data: Range<usize>,
    stamps: Range<usize>,
    id: String,
    /// Which of its actuators is the arm.
    arm: Option<usize>,
    next_time: Arc<AtomicU64>,
    at: Placement,
}

impl DriverLoop {
    /// Ticks the driver at the control rate until told to stop, to stop
    /// safely, or until a call fails; hands the driver back.
    fn run(mut self) -> ExecDriver {
        let mut frame = std::mem::take(&mut self.at.frame0.0);
        let mut stamp = std::mem::take(&mut self.at.frame0.1);
        frame.resize(self.at.frame_len.0, 0.0);
        stamp.resize(self.at.frame_len.1, f64::NAN);
        let period = Duration::from_secs_f64(self.at.dt);
        let mut tick: u64 = 0;
        let mut next = self.at.start;
        while !self.stop.load(Ordering::Acquire) {
            if self.safe.load(Ordering::Acquire) {
                self.stop_safely(tick);
                break;
            }
            let result = self.tick(tick, &mut frame, &mut stamp);
            self.at.monitor.idle(self.at.slot, tick);
            if let Err(fault) = result {
                let _ = self.faults.push(fault);
                break;
            }
            tick += 1;
            self.next_time.store(self.time_of(tick).to_bits(), Ordering::Release);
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
        self.ended.store(true, Ordering::Release);
        self.driver
    }

    /// The driver's time at its tick `tick`, s.
    #[inline]
    fn time_of(&self, tick: u64) -> f64 {
        self.at.time0 + tick as f64 * self.at.dt
    }

    /// The arm commanded a zero twist, the driver stopped.
    fn stop_safely(&mut self, tick: u64) {
        let (monitor, slot, calls, driver) = (&self.at.monitor, self.at.slot, self.driver.calls, &mut self.driver);
        if let Some(a) = self.arm {
            let zero = Command::Twist(Twist::ZERO);
            let _ = monitor.call(slot, tick, calls.command, || driver.driver.command(a as u32, &zero));
        }
        let _ = monitor.call(slot, tick, calls.stop, || driver.driver.stop());
        monitor.idle(slot, tick);
    }

    /// One tick of the driver: the latest commands, a publish (handed to
    /// the control thread), an advance; each call measured and watched.
    fn tick(&mut self, tick: u64, frame: &mut [f64], stamp: &mut [f64]) -> Result<(), ComponentFault> {
        let (monitor, slot, budget, calls) = (&self.at.monitor, self.at.slot, self.at.budget, self.driver.calls);
        let (t, time) = (tick, self.time_of(tick));
        let driver = &mut self.driver;
        let (block, fresh) = self.command_in.latest();
        if fresh {
            for (k, cmd) in block.iter().enumerate() {
                if *cmd != Command::None {
                    let measured = budget
                        .measure(|| monitor.call(slot, t, calls.command, || driver.driver.command(k as u32, cmd)));
                    budget.check(measured, &self.id, "command")?;
                }
            }
        }
        let mut writer = ChannelWriter::new(frame, stamp, &driver.slots);
        let measured =
            budget.measure(|| monitor.call(slot, t, calls.publish, || driver.driver.publish(time, &mut writer)));
        budget.check(measured, &self.id, "publish")?;
        let (dr, sr) = (&self.data, &self.stamps);
        let buf = self.sensor_out.buffer();
        buf[..dr.len()].copy_from_slice(&frame[dr.clone()]);
        buf[dr.len()..dr.len() + sr.len()].copy_from_slice(&stamp[sr.clone()]);
        buf[dr.len() + sr.len()] = time;
        self.sensor_out.publish();
        let measured = budget.measure(|| monitor.call(slot, t, calls.advance, || driver.driver.advance(self.at.dt)));
        budget.check(measured, &self.id, "advance")
    }
}

/// Moves `driver` onto its own thread. `actuators` are the global indices
/// of its actuators; `arm` is which of them (its own index) is the arm.
pub(super) fn spawn(
    driver: ExecDriver,
    actuators: Vec<usize>,
    arm: Option<usize>,
    at: Placement,
) -> Result<DriverThread, String> {
    let (data, stamps) = ranges(&driver);
    // The block: the samples, their stamps, then the driver's own time.
    let (sensor_out, sensors) = latest::channel(data.len() + stamps.len() + 1, f64::NAN);
    let (commands, command_in) = latest::channel(actuators.len(), Command::None);
    let faults = Arc::new(ArrayQueue::new(1));
    let stop = Arc::new(AtomicBool::new(false));
    let id = driver.driver.id().to_owned();
    let next_time = Arc::new(AtomicU64::new(at.time0.to_bits()));
    let safe_stop =
        SafeStop { asked: Arc::new(AtomicBool::new(false)), ended: Arc::new(AtomicBool::new(false)), id: id.clone() };
    let body = DriverLoop {
        driver,
        sensor_out,
        command_in,
        faults: faults.clone(),
        stop: stop.clone(),
        safe: safe_stop.asked.clone(),
        ended: safe_stop.ended.clone(),
        data: data.clone(),
        stamps: stamps.clone(),
        id: id.clone(),
        arm,
        next_time: next_time.clone(),
        at,
    };
    let handle = std::thread::Builder::new()
        .name(format!("eima-driver-{id}"))
        .spawn(move || body.run())
        .map_err(|e| format!("cannot start a thread for driver `{id}`: {e}"))?;
    Ok(DriverThread {
        sensors,
        commands,
        faults,
        stop,
        safe_stop,
        handle: Some(handle),
        next_time,
        data,
        stamps,
        actuators,
        id,
    })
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
    pub fn send(&mut self, mut command: impl FnMut(usize) -> Option<Command>) {
        let buf = self.commands.buffer();
        for (slot, &a) in buf.iter_mut().zip(&self.actuators) {
            *slot = command(a).unwrap_or(Command::None);
        }
        self.commands.publish();
    }

    /// Whether the thread has ended (it runs until told to stop).
    #[inline]
    pub fn ended(&self) -> bool {
        self.handle.as_ref().is_none_or(JoinHandle::is_finished)
    }

    /// The time of the driver's next tick, s of its own time (`f64` bits),
    /// readable after the thread is joined.
    pub fn clock(&self) -> Arc<AtomicU64> {
        self.next_time.clone()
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
