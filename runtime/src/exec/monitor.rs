//! What a run shares with the threads that watch it: the supervisor
//! (the runtime watchdog), the control socket and the status view.
//!
//! The control loop and the driver threads only store atomics here:
//! before every plugin call, which call it is (one relaxed store), and idle
//! again after it (another); at each state entry, the state and the visit.
//! Nothing allocates, nothing locks. Everything the watchers need to act
//! while a plugin call is stuck — which call, in which state, the states
//! visited so far — is readable without the stuck thread's help.

use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};

use crossbeam_queue::ArrayQueue;

use super::control::AttrUpdate;

/// Which kind of component a call is to: each kind has its own deadline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum CallKind {
    Controller,
    Condition,
    Driver,
}

/// One kind of call to one component (`fixture.hang` in `step`).
#[derive(Debug, Clone)]
pub(crate) struct CallInfo {
    pub component: String,
    pub bundle: String,
    pub call: &'static str,
    pub kind: CallKind,
}

/// A call's index in the run's [`CallTable`] (0: no call).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) struct CallId(u32);

/// Every kind of call a run makes, built at start-up.
#[derive(Debug, Default)]
pub(crate) struct CallTable {
    entries: Vec<CallInfo>,
}

impl CallTable {
    /// The id of `call` to `component` (of `bundle`), added if new.
    pub fn id(&mut self, component: &str, bundle: &str, call: &'static str, kind: CallKind) -> CallId {
        let found = self.entries.iter().position(|e| e.component == component && e.call == call);
        let i = found.unwrap_or_else(|| {
            self.entries.push(CallInfo { component: component.to_owned(), bundle: bundle.to_owned(), call, kind });
            self.entries.len() - 1
        });
        CallId(i as u32 + 1)
    }

    /// What call `id` is.
    pub fn get(&self, id: CallId) -> Option<&CallInfo> {
        (id.0 as usize).checked_sub(1).and_then(|i| self.entries.get(i))
    }
}

/// One thread's call in progress: the thread's tick and the call's id,
/// packed, so a watcher tells a long call from the same call made again
/// each tick (and from no call: id 0).
#[derive(Debug, Default)]
struct CallSlot {
    now: AtomicU64,
    /// How long the call in progress has been seen running, ms (the
    /// supervisor's observation, for `status`).
    age_ms: AtomicU64,
}

/// A state entered, as the log keeps it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Visit {
    /// The state entered.
    pub state: usize,
    /// The transition that entered it: (state, transition index).
    pub via: Option<(usize, usize)>,
    /// When, s of simulated time.
    pub at: f64,
}

/// The most state visits a run keeps (those past it are counted).
pub(crate) const MAX_VISITS: usize = 1 << 14;

const NONE: u64 = (1 << 21) - 1;

/// The shared state of one run (see the module docs).
pub(crate) struct Monitor {
    /// The state executing (stored when it is entered, before its first call).
    pub state: AtomicUsize,
    /// The tick in progress.
    pub tick: AtomicU64,
    /// The simulated time of the tick in progress, s, as `f64` bits.
    pub time_bits: AtomicU64,
    /// Realtime ticks started more than one period late, so far.
    pub overruns: AtomicU64,
    /// Set by the control socket: end the run as a failure, safely.
    pub abort: AtomicBool,
    /// Set by the supervisor when it has ended a stuck run: the control loop
    /// sends nothing more and stops at its next tick boundary.
    pub taken_over: AtomicBool,
    /// Set by the control loop when its ticks are over (the teardown's
    /// calls are no longer an abort's to cut short).
    pub loop_ended: AtomicBool,
    /// Checked attribute changes from the control socket, applied by the tick.
    pub updates: ArrayQueue<AttrUpdate>,
    /// Slot 0: the control thread; slot 1 + k: driver thread k.
    calls: Box<[CallSlot]>,
    visits: Box<[[AtomicU64; 2]]>,
    visit_count: AtomicUsize,
}

impl Monitor {
    /// A monitor for a run with `driver_threads` driver threads.
    pub fn new(driver_threads: usize) -> Self {
        Self {
            state: AtomicUsize::new(0),
            tick: AtomicU64::new(0),
            time_bits: AtomicU64::new(0),
            overruns: AtomicU64::new(0),
            abort: AtomicBool::new(false),
            taken_over: AtomicBool::new(false),
            loop_ended: AtomicBool::new(false),
            updates: ArrayQueue::new(256),
            calls: (0..=driver_threads).map(|_| CallSlot::default()).collect(),
            visits: (0..MAX_VISITS).map(|_| [AtomicU64::new(0), AtomicU64::new(0)]).collect(),
            visit_count: AtomicUsize::new(0),
        }
    }

    /// How many call slots there are (1 + the driver threads).
    pub fn slots(&self) -> usize {
        self.calls.len()
    }

    /// Runs `f` as call `id` of tick `tick` on slot `slot`: one relaxed store
    /// marks it in progress. The slot's thread marks itself [`idle`](Self::idle)
    /// at the end of each tick.
    #[inline]
    pub fn call<T>(&self, slot: usize, tick: u64, id: CallId, f: impl FnOnce() -> T) -> T {
        self.calls[slot].now.store((tick & 0xffff_ffff) << 32 | u64::from(id.0), Ordering::Relaxed);
        f()
    }

    /// Marks slot `slot` in no call (the end of its thread's tick `tick`).
    #[inline]
    pub fn idle(&self, slot: usize, tick: u64) {
        self.calls[slot].now.store((tick & 0xffff_ffff) << 32, Ordering::Relaxed);
    }

    /// The slot's call in progress: its tick and id (id 0: idle).
    pub fn in_progress(&self, slot: usize) -> (u32, CallId) {
        let v = self.calls[slot].now.load(Ordering::Relaxed);
        ((v >> 32) as u32, CallId(v as u32))
    }

    /// Publishes how long the slot's call has been seen running.
    pub fn set_age_ms(&self, slot: usize, ms: u64) {
        self.calls[slot].age_ms.store(ms, Ordering::Relaxed);
    }

    /// How long the slot's call in progress has been seen running, ms.
    pub fn age_ms(&self, slot: usize) -> u64 {
        self.calls[slot].age_ms.load(Ordering::Relaxed)
    }

    /// Logs a state entry and makes it the state executing.
    #[inline]
    pub fn enter(&self, v: Visit) {
        self.state.store(v.state, Ordering::Relaxed);
        let n = self.visit_count.load(Ordering::Relaxed);
        if let Some([a, b]) = self.visits.get(n) {
            let (from, t) = v.via.map_or((NONE, NONE), |(f, t)| (f as u64 & NONE, t as u64 & NONE));
            a.store((v.state as u64 & NONE) << 42 | from << 21 | t, Ordering::Relaxed);
            b.store(v.at.to_bits(), Ordering::Relaxed);
        }
        self.visit_count.store(n + 1, Ordering::Release);
    }

    /// The states entered so far (at most [`MAX_VISITS`]), and how many more
    /// were entered than kept.
    pub fn visits(&self) -> (Vec<Visit>, usize) {
        let n = self.visit_count.load(Ordering::Acquire);
        let kept = self.visits[..n.min(MAX_VISITS)]
            .iter()
            .map(|[a, b]| {
                let a = a.load(Ordering::Relaxed);
                let (state, from, t) = ((a >> 42) & NONE, (a >> 21) & NONE, a & NONE);
                let via = (from != NONE).then_some((from as usize, t as usize));
                Visit { state: state as usize, via, at: f64::from_bits(b.load(Ordering::Relaxed)) }
            })
            .collect();
        (kept, n.saturating_sub(MAX_VISITS))
    }

    /// Stores one tick's progress (relaxed stores).
    #[inline]
    pub fn progress(&self, tick: u64, time_s: f64, overruns: u64) {
        self.tick.store(tick, Ordering::Relaxed);
        self.time_bits.store(time_s.to_bits(), Ordering::Relaxed);
        self.overruns.store(overruns, Ordering::Relaxed);
    }

    /// The simulated time of the tick in progress, s.
    pub fn time_s(&self) -> f64 {
        f64::from_bits(self.time_bits.load(Ordering::Relaxed))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_call_is_in_progress_until_its_thread_is_idle_and_each_tick_is_told_apart() {
        let m = Monitor::new(1);
        let mut table = CallTable::default();
        let step = table.id("x.c", "b", "step", CallKind::Controller);
        assert_eq!(table.id("x.c", "b", "step", CallKind::Controller), step);
        assert_eq!(table.get(step).unwrap().call, "step");
        assert_eq!(m.in_progress(0).1, CallId::default());
        let seen = m.call(0, 1, step, || m.in_progress(0));
        assert_eq!(seen.1, step);
        m.idle(0, 1);
        assert_eq!(m.in_progress(0).1, CallId::default());
        let again = m.call(0, 2, step, || m.in_progress(0));
        assert_ne!(seen.0, again.0, "the same call in two ticks is told apart");
        assert_eq!(m.in_progress(1).1, CallId::default());
    }

    #[test]
    fn the_visit_log_reads_back_what_was_entered() {
        let m = Monitor::new(0);
        m.enter(Visit { state: 0, via: None, at: 0.0 });
        m.enter(Visit { state: 7, via: Some((0, 2)), at: 1.25 });
        let (v, dropped) = m.visits();
        assert_eq!(dropped, 0);
        assert_eq!(v, [Visit { state: 0, via: None, at: 0.0 }, Visit { state: 7, via: Some((0, 2)), at: 1.25 }]);
        assert_eq!(m.state.load(Ordering::Relaxed), 7);
    }
}
