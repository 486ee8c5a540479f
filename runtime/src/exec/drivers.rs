//! A run's drivers behind one interface, whichever clock: on the lockstep
//! clock they are called inline by the control thread (publish, command,
//! advance, in the tick); on the realtime clock each runs on a thread of its
//! own ([`super::threads`]) and the tick only exchanges latest values with it.

use std::{sync::Arc, time::Duration};

use eima_plugin_api::{ChannelWriter, Command, Twist};

use super::{
    Actuator, ExecDriver,
    budget::Budget,
    monitor::Monitor,
    threads::{self, DriverThread, Placement, SafeStop},
};
use crate::plugin::ComponentFault;

/// How long the end of a run waits for a driver thread to stop.
const JOIN_WAIT: Duration = Duration::from_secs(2);

/// The drivers of a run.
pub(super) enum DriverSet {
    /// Called by the control thread (lockstep).
    Inline(Vec<ExecDriver>),
    /// Each on a thread of its own (realtime).
    Threads(Vec<DriverThread>),
}

impl DriverSet {
    /// Moves each driver onto a thread of its own, its calls on the
    /// monitor's slot 1 + its index. On failure every driver is back inline
    /// (started threads joined) and the error says why.
    pub fn spawn(
        drivers: Vec<ExecDriver>,
        actuators: &[Actuator],
        arm: Option<usize>,
        place: impl Fn(usize) -> Placement,
    ) -> Result<DriverSet, (Vec<ExecDriver>, String)> {
        let mut threads: Vec<DriverThread> = Vec::new();
        let mut rest = drivers.into_iter().enumerate();
        while let Some((i, d)) = rest.next() {
            let own: Vec<usize> = actuators.iter().enumerate().filter(|(_, a)| a.driver == i).map(|(k, _)| k).collect();
            let local_arm = arm.and_then(|a| own.iter().position(|&k| k == a));
            match threads::spawn(d, own, local_arm, place(i)) {
                Ok(t) => threads.push(t),
                Err(e) => {
                    let mut back: Vec<ExecDriver> = threads.into_iter().filter_map(|t| t.join(JOIN_WAIT)).collect();
                    back.extend(rest.map(|(_, d)| d));
                    return Err((back, e));
                }
            }
        }
        Ok(DriverSet::Threads(threads))
    }

    /// Handles that stop each driver thread safely (none inline: those
    /// drivers advance only when the control thread calls them).
    pub fn safe_stops(&self) -> Vec<SafeStop> {
        match self {
            DriverSet::Inline(_) => Vec::new(),
            DriverSet::Threads(t) => t.iter().map(DriverThread::safe_stop).collect(),
        }
    }

    /// Waits (at most a second) until every driver thread has published a
    /// sample, so channels are not stale before the first tick.
    pub fn wait_for_samples(&mut self, data: &mut [f64], stamps: &mut [f64]) {
        let DriverSet::Threads(threads) = self else { return };
        let from = std::time::Instant::now();
        while !threads.iter_mut().all(|t| t.read(data, stamps).0) && from.elapsed() < Duration::from_secs(1) {
            std::thread::sleep(Duration::from_micros(50));
        }
    }

    /// The tick's sensor samples into the frame, and each driver's own time
    /// (`times[d]`: the time of its latest samples; the tick's time inline).
    #[inline]
    pub fn sense(
        &mut self,
        tick: u64,
        time: f64,
        data: &mut [f64],
        stamps: &mut [f64],
        times: &mut [f64],
        monitor: &Monitor,
    ) -> Result<(), ComponentFault> {
        match self {
            DriverSet::Inline(drivers) => {
                for (d, t) in drivers.iter_mut().zip(times.iter_mut()) {
                    let mut writer = ChannelWriter::new(data, stamps, &d.slots);
                    monitor.call(0, tick, d.calls.publish, || d.driver.publish(time, &mut writer))?;
                    *t = time;
                }
            }
            DriverSet::Threads(threads) => {
                for (d, t) in threads.iter_mut().zip(times.iter_mut()) {
                    *t = d.read(data, stamps).1;
                    if let Some(f) = d.fault() {
                        return Err(f);
                    }
                    // Its time would stand still, and its channels never look stale.
                    if d.ended() {
                        return Err(ComponentFault {
                            component: d.id.clone(),
                            during: "its thread",
                            error: eima_plugin_api::PluginError::new("the driver's thread ended during the run"),
                        });
                    }
                }
            }
        }
        Ok(())
    }

    /// Sends the tick's commands: `commands[a]` to actuator `a` where a
    /// controller commanded it (`last[a]` is what was sent).
    #[inline]
    pub fn command(
        &mut self,
        tick: u64,
        commands: &[Option<(i64, Command)>],
        last: &[Command],
        actuators: &[Actuator],
        monitor: &Monitor,
    ) -> Result<(), ComponentFault> {
        match self {
            DriverSet::Inline(drivers) => {
                for (a, act) in actuators.iter().enumerate() {
                    if commands[a].is_none() {
                        continue;
                    }
                    let d = &mut drivers[act.driver];
                    monitor.call(0, tick, d.calls.command, || d.driver.command(act.index, &last[a]))?;
                }
            }
            DriverSet::Threads(threads) => {
                for t in threads {
                    t.send(|a| commands[a].map(|_| last[a]));
                }
            }
        }
        Ok(())
    }

    /// Advances inline drivers by one tick (driver threads keep their own pace).
    #[inline]
    pub fn advance(&mut self, tick: u64, dt: f64, monitor: &Monitor) -> Result<(), ComponentFault> {
        if let DriverSet::Inline(drivers) = self {
            for d in drivers {
                monitor.call(0, tick, d.calls.advance, || d.driver.advance(dt))?;
            }
        }
        Ok(())
    }

    /// The end of a run: the arm stopped (zero twist; the hand keeps its last
    /// command), then every driver stopped: [`park`](Self::park), then `stop`.
    /// A driver thread that does not stop in time (stuck in a call) is left
    /// behind and named in the error. `arm` is the arm's actuator index.
    pub fn shut_down(
        self,
        arm: Option<usize>,
        actuators: &[Actuator],
        dt: f64,
        monitor: &Monitor,
    ) -> Result<(), String> {
        let (mut drivers, _) = self.park(arm, actuators, (u64::MAX, 0.0, dt), monitor)?;
        for d in &mut drivers {
            let _ = monitor.call(0, u64::MAX, d.calls.stop, || d.driver.stop());
        }
        monitor.idle(0, u64::MAX);
        Ok(())
    }

    /// The end of a session's run: the arm commanded still (zero twist; the
    /// hand keeps its last command), the drivers back inline, not stopped —
    /// the next run goes on with them. Driver threads get the zero twist
    /// and three ticks to apply it, then are joined. The drivers, and each
    /// one's time at its next tick (`time` inline: the control thread's; a
    /// thread's own, which lags when the machine skipped its ticks); or
    /// the drivers whose threads did not stop (stuck in a call).
    pub fn park(
        self,
        arm: Option<usize>,
        actuators: &[Actuator],
        (tick, time, dt): (u64, f64, f64),
        monitor: &Monitor,
    ) -> Result<(Vec<ExecDriver>, Vec<f64>), String> {
        let zero = Command::Twist(Twist::ZERO);
        // The arm's zero twist from this thread, the drivers inline.
        let still = |drivers: &mut [ExecDriver]| {
            if let Some(a) = arm.map(|a| &actuators[a])
                && let Some(d) = drivers.get_mut(a.driver)
            {
                let _ = monitor.call(0, tick, d.calls.command, || d.driver.command(a.index, &zero));
            }
            monitor.idle(0, tick);
        };
        match self {
            DriverSet::Inline(mut drivers) => {
                still(&mut drivers);
                let n = drivers.len();
                Ok((drivers, vec![time; n]))
            }
            DriverSet::Threads(mut threads) => {
                for t in &mut threads {
                    t.send(|a| (Some(a) == arm).then_some(zero));
                }
                std::thread::sleep(Duration::from_secs_f64(3.0 * dt));
                let (mut back, mut lost, mut next) = (Vec::new(), Vec::new(), Vec::new());
                for t in threads {
                    let id = t.id.clone();
                    let clock = t.clock();
                    match t.join(JOIN_WAIT) {
                        Some(d) => {
                            next.push(f64::from_bits(clock.load(std::sync::atomic::Ordering::Acquire)));
                            back.push(d);
                        }
                        None => lost.push(id),
                    }
                }
                if !lost.is_empty() {
                    // The run's or the server's end: the drivers that came back are stopped.
                    for d in &mut back {
                        let _ = monitor.call(0, u64::MAX, d.calls.stop, || d.driver.stop());
                    }
                    monitor.idle(0, u64::MAX);
                    return Err(lost.join(", "));
                }
                // Again inline (driver indices hold, as every driver came
                // back): an arm thread that ended on a fault never read the
                // zero twist sent to it.
                still(&mut back);
                Ok((back, next))
            }
        }
    }
}

/// Builds the placement of driver thread `i`: its clock starts at
/// `times[i]` s (0 if none), its frame as `frame0` (a session's), or empty.
pub(super) fn placement<'a>(
    start: std::time::Instant,
    dt: f64,
    (times, frame0): (&'a [f64], (&'a [f64], &'a [f64])),
    budget: Budget,
    monitor: &Arc<Monitor>,
) -> impl Fn(usize) -> Placement + 'a {
    let monitor = monitor.clone();
    let frame_len = (frame0.0.len(), frame0.1.len());
    move |i| Placement {
        start,
        dt,
        frame_len,
        budget,
        monitor: monitor.clone(),
        slot: 1 + i,
        time0: times.get(i).copied().unwrap_or(0.0),
        frame0: (frame0.0.to_vec(), frame0.1.to_vec()),
    }
}
