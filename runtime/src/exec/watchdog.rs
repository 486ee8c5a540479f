//! The runtime watchdog: a wall-clock deadline on every plugin call, on
//! both clocks, watched from the thread that started the run (the control
//! loop and the driver threads run on threads of their own).
//!
//! Each thread marks the call it is in on its slot of the [`Monitor`]; the
//! watchdog looks at every slot a few tens of times per deadline. A call
//! seen in progress, the same call (the same sequence number), for longer
//! than its kind's deadline did not return in time: the watchdog ends the
//! run (see `Prepared::run`). Only time the watchdog itself was running to
//! see counts: when it was not scheduled for a while (a loaded machine),
//! the observation starts again, so a starved watcher never accuses a call.
//!
//! Defaults: on the lockstep clock a hang guard of 1 s for every kind (no
//! tick has a wall-clock budget there; a call that takes a second is hung,
//! not slow); on the realtime clock max(200 ms, 50 control periods). The
//! manifest's `[budgets]` overrides each (`controller_deadline_ms`,
//! `condition_deadline_ms`, `driver_deadline_ms`) or switches the watchdog
//! off (`watchdog = false`, for testing the drivers' own watchdogs). A
//! driver's `start` and `stop` get [`START_DEADLINE`].

use std::time::{Duration, Instant};

use super::{
    Clock,
    monitor::{CallId, CallKind, CallTable, Monitor},
};

/// The deadline of a driver's `start` and `stop`: a real device may take
/// seconds to connect or to come to rest.
pub(crate) const START_DEADLINE: Duration = Duration::from_secs(10);

/// The lockstep clock's hang guard.
pub(crate) const LOCKSTEP_DEADLINE: Duration = Duration::from_secs(1);

/// After an `abort`, how long a call in progress may go on before the run
/// is ended without it. Long enough that a call merely preempted on a busy
/// machine (an `abort` that SIGTERM sends to `eima serve`, say) is not taken
/// for stuck.
pub(crate) const ABORT_GRACE: Duration = Duration::from_millis(250);

/// The deadline of each kind of call.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Deadlines {
    pub controller: Duration,
    pub condition: Duration,
    pub driver: Duration,
    /// `false`: no runtime watchdog (the manifest's `watchdog = false`).
    pub enabled: bool,
}

impl Deadlines {
    /// The defaults of `clock` at control period `dt` s, with the manifest's
    /// `[budgets]` overrides.
    pub fn new(clock: Clock, dt: f64, budgets: Option<&crate::manifest::Budgets>) -> Self {
        let default = match clock {
            Clock::Lockstep => LOCKSTEP_DEADLINE,
            Clock::Realtime => Duration::from_millis(200).max(Duration::from_secs_f64(50.0 * dt)),
        };
        let ms = |v: Option<f64>| v.map_or(default, |ms| Duration::from_secs_f64(ms / 1000.0));
        Self {
            controller: ms(budgets.and_then(|b| b.controller_deadline_ms)),
            condition: ms(budgets.and_then(|b| b.condition_deadline_ms)),
            driver: ms(budgets.and_then(|b| b.driver_deadline_ms)),
            enabled: budgets.is_none_or(|b| b.watchdog),
        }
    }

    /// The deadline of a call of `kind` (`start`/`stop` get [`START_DEADLINE`]).
    pub fn of(&self, kind: CallKind, call: &str) -> Duration {
        match (kind, call) {
            (CallKind::Driver, "start" | "stop") => START_DEADLINE.max(self.driver),
            (CallKind::Controller, _) => self.controller,
            (CallKind::Condition, _) => self.condition,
            (CallKind::Driver, _) => self.driver,
        }
    }

    /// How often the watchdog looks: a twentieth of the shortest deadline,
    /// within 1–20 ms.
    pub fn poll(&self) -> Duration {
        (self.controller.min(self.condition).min(self.driver) / 20)
            .clamp(Duration::from_millis(1), Duration::from_millis(20))
    }
}

/// A call that did not return in time.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Stuck {
    /// The thread's slot (0: the control thread).
    pub slot: usize,
    pub call: CallId,
    /// How long it was seen running.
    pub running: Duration,
    /// The deadline it missed (`None`: it was ended by an `abort`).
    pub deadline: Option<Duration>,
}

/// The watchdog's memory between looks.
pub(crate) struct Watch {
    seen: Vec<Option<(u32, CallId, Instant)>>,
    last_look: Instant,
}

impl Watch {
    pub fn new(slots: usize) -> Self {
        Self { seen: vec![None; slots], last_look: Instant::now() }
    }

    /// One look at every slot: the first call past its deadline, or, once
    /// `abort_at` is given and [`ABORT_GRACE`] has passed since, a call
    /// still in progress on the control thread.
    pub fn look(
        &mut self,
        monitor: &Monitor,
        calls: &CallTable,
        deadlines: &Deadlines,
        abort_at: Option<Instant>,
    ) -> Option<Stuck> {
        let now = Instant::now();
        // Time the watchdog was not scheduled for is not charged to anyone.
        let starved = now.duration_since(self.last_look) > 4 * deadlines.poll();
        self.last_look = now;
        for slot in 0..self.seen.len() {
            let (seq, call) = monitor.in_progress(slot);
            let Some(info) = calls.get(call) else {
                self.seen[slot] = None;
                monitor.set_age_ms(slot, 0);
                continue;
            };
            let since = match self.seen[slot] {
                Some((s, c, since)) if s == seq && c == call && !starved => since,
                _ => {
                    self.seen[slot] = Some((seq, call, now));
                    now
                }
            };
            let running = now.duration_since(since);
            monitor.set_age_ms(slot, running.as_millis() as u64);
            let deadline = deadlines.of(info.kind, info.call);
            if deadlines.enabled && running >= deadline {
                return Some(Stuck { slot, call, running, deadline: Some(deadline) });
            }
            let aborted = abort_at.is_some_and(|at| now.duration_since(at) >= ABORT_GRACE)
                && !monitor.loop_ended.load(std::sync::atomic::Ordering::Acquire);
            if slot == 0 && aborted && running >= ABORT_GRACE {
                return Some(Stuck { slot, call, running, deadline: None });
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn deadlines(ms: u64) -> Deadlines {
        let d = Duration::from_millis(ms);
        Deadlines { controller: d, condition: d, driver: d, enabled: true }
    }

    #[test]
    fn the_defaults_are_a_hang_guard_on_lockstep_and_at_least_200_ms_or_50_periods_on_realtime() {
        assert_eq!(Deadlines::new(Clock::Lockstep, 0.001, None).controller, LOCKSTEP_DEADLINE);
        assert_eq!(Deadlines::new(Clock::Realtime, 0.001, None).driver, Duration::from_millis(200));
        assert_eq!(Deadlines::new(Clock::Realtime, 0.01, None).condition, Duration::from_millis(500));
        assert!(Deadlines::new(Clock::Realtime, 0.001, None).enabled);
    }

    #[test]
    fn a_call_running_past_its_deadline_is_stuck_and_the_same_call_each_tick_is_not() {
        let m = Monitor::new(0);
        let mut table = CallTable::default();
        let id = table.id("x.c", "b", "step", CallKind::Controller);
        // Generous for a loaded machine: looks 5 ms apart, starved past 20 ms.
        let d = deadlines(100);
        let mut w = Watch::new(1);
        // The same call every tick, never idle in between as the watchdog
        // looks (a tight lockstep loop): never stuck.
        let until = Instant::now() + Duration::from_millis(80);
        let mut tick = 0;
        while Instant::now() < until {
            tick += 1;
            m.call(0, tick, id, || std::thread::sleep(Duration::from_millis(1)));
            assert!(w.look(&m, &table, &d, None).is_none());
        }
        // One long call: stuck once past the deadline, and not before.
        let stuck = std::thread::scope(|s| {
            s.spawn(|| m.call(0, 1000, id, || std::thread::sleep(Duration::from_millis(2000))));
            std::thread::sleep(Duration::from_millis(5));
            let start = Instant::now();
            loop {
                if let Some(stuck) = w.look(&m, &table, &d, None) {
                    break (stuck, start.elapsed());
                }
                std::thread::sleep(d.poll());
                assert!(start.elapsed() < Duration::from_millis(1900), "never seen stuck");
            }
        });
        assert_eq!((stuck.0.slot, stuck.0.call), (0, id));
        assert!(stuck.0.running >= Duration::from_millis(100) && stuck.1 >= Duration::from_millis(95), "{stuck:?}");
    }

    #[test]
    fn a_watchdog_that_was_not_scheduled_accuses_nobody() {
        let m = Monitor::new(0);
        let mut table = CallTable::default();
        let id = table.id("x.c", "b", "step", CallKind::Controller);
        let d = deadlines(100);
        let mut w = Watch::new(1);
        std::thread::scope(|s| {
            s.spawn(|| m.call(0, 1000, id, || std::thread::sleep(Duration::from_millis(400))));
            std::thread::sleep(Duration::from_millis(5));
            assert!(w.look(&m, &table, &d, None).is_none());
            // The watchdog "starved" for 150 ms, past the deadline: that time
            // is not charged.
            std::thread::sleep(Duration::from_millis(150));
            assert!(w.look(&m, &table, &d, None).is_none());
        });
    }
}
