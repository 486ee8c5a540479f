//! Per-call time budgets, in the calling thread's CPU time (the manifest's
//! `[budgets]`; realtime clock only).
//!
//! A budgeted call is bracketed by two readings of
//! `clock_gettime(CLOCK_THREAD_CPUTIME_ID)`: only the time the thread spent
//! on a CPU counts, so a call preempted by another process on a loaded
//! machine is not charged for the wait, while a plugin that computes (or
//! spins) too long is. Measuring allocates nothing; only an overrun's fault
//! message does, and that ends the run.

use eima_plugin_api::PluginError;

use crate::plugin::ComponentFault;

#[cfg(any(target_os = "linux", target_os = "android", target_vendor = "apple"))]
mod clock {
    /// The calling thread's CPU time, ns (0 if the clock cannot be read).
    #[inline]
    pub fn thread_cpu_ns() -> u64 {
        let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: `libc::clock_gettime` is the C library's own declaration
        // of the POSIX function and `libc::timespec` its `struct timespec`
        // on this target; `ts` is valid and writable for the whole call, and
        // the function writes nothing else.
        let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
        if rc != 0 {
            return 0;
        }
        let (s, ns) = (u64::try_from(ts.tv_sec).unwrap_or(0), u64::try_from(ts.tv_nsec).unwrap_or(0));
        s.saturating_mul(1_000_000_000).saturating_add(ns)
    }
}

#[cfg(not(any(target_os = "linux", target_os = "android", target_vendor = "apple")))]
mod clock {
    /// No thread CPU clock is read on this target: budgets never trip.
    #[inline]
    pub fn thread_cpu_ns() -> u64 {
        0
    }
}

pub use clock::thread_cpu_ns;

/// The budget of one kind of call: none, or so many µs of thread CPU time.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Budget {
    /// The budget, ns; `None`: unmeasured.
    ns: Option<u64>,
    /// The budget as the manifest gives it, µs (for the message).
    us: f64,
}

impl Budget {
    /// A budget of `us` µs, or none.
    pub fn new(us: Option<f64>) -> Self {
        match us {
            Some(us) if us.is_finite() && us > 0.0 => Self { ns: Some((us * 1000.0).round() as u64), us },
            _ => Self::default(),
        }
    }

    /// Whether calls are measured.
    pub fn is_set(self) -> bool {
        self.ns.is_some()
    }

    /// The budget, µs, if there is one.
    pub fn us(self) -> Option<f64> {
        self.is_set().then_some(self.us)
    }

    /// Runs `f`; with a budget, also says how much thread CPU time it took,
    /// ns, if that exceeds the budget.
    #[inline]
    pub fn measure<T>(self, f: impl FnOnce() -> T) -> (T, Option<u64>) {
        let Some(budget) = self.ns else { return (f(), None) };
        let t0 = thread_cpu_ns();
        let value = f();
        let took = thread_cpu_ns().saturating_sub(t0);
        (value, (took > budget).then_some(took))
    }

    /// The call's own result if it failed, else the overrun `measure`
    /// found, as a fault of `component` in `during`.
    #[inline]
    pub fn check<T>(
        self,
        (result, over): (Result<T, ComponentFault>, Option<u64>),
        component: &str,
        during: &'static str,
    ) -> Result<T, ComponentFault> {
        let value = result?;
        match over {
            None => Ok(value),
            Some(took_ns) => Err(self.fault(component, during, took_ns)),
        }
    }

    /// The fault of a call of `component` in `during` that took `took_ns`.
    #[cold]
    pub fn fault(self, component: &str, during: &'static str, took_ns: u64) -> ComponentFault {
        ComponentFault {
            component: component.to_owned(),
            during,
            error: PluginError::new(overrun_message(self.us, took_ns)),
        }
    }
}

/// "exceeded its budget of N µs of CPU time (took M µs)"; M is rounded up,
/// so it never reads as within the budget.
pub(crate) fn overrun_message(budget_us: f64, took_ns: u64) -> String {
    let took_us = took_ns.div_ceil(1000);
    format!("exceeded its budget of {budget_us} µs of CPU time (took {took_us} µs)")
}

/// The budgets of a run, by kind of call.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Budgets {
    /// Controllers' `enter` and `step`.
    pub controller: Budget,
    /// Conditions' `enter` and `check`.
    pub condition: Budget,
    /// Drivers' `command`, `publish` and `advance` (on their threads).
    pub driver: Budget,
}

impl Budgets {
    /// The manifest's `[budgets]`, if any.
    pub fn from_manifest(b: Option<&crate::manifest::Budgets>) -> Self {
        b.map_or_else(Self::default, |b| Self {
            controller: Budget::new(b.controller_us),
            condition: Budget::new(b.condition_us),
            driver: Budget::new(b.driver_us),
        })
    }

    /// Whether any budget is set.
    pub fn any(&self) -> bool {
        self.controller.is_set() || self.condition.is_set() || self.driver.is_set()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_thread_clock_counts_work_not_sleep() {
        let t0 = thread_cpu_ns();
        std::thread::sleep(std::time::Duration::from_millis(30));
        let slept = thread_cpu_ns() - t0;
        let t1 = thread_cpu_ns();
        let wall = std::time::Instant::now();
        while wall.elapsed() < std::time::Duration::from_millis(30) {
            std::hint::spin_loop();
        }
        let spun = thread_cpu_ns() - t1;
        assert!(slept < 10_000_000, "sleeping 30 ms took {slept} ns of CPU");
        // On a loaded machine the spinning thread may be preempted, but it
        // gets some CPU time.
        assert!(spun > 1_000_000, "spinning 30 ms took {spun} ns of CPU");
        assert!(spun > slept);
    }

    #[test]
    fn an_overrun_is_a_fault_naming_the_budget_and_the_time() {
        let b = Budget::new(Some(200.0));
        assert!(b.is_set() && !Budget::new(None).is_set());
        let ok: (Result<u32, ComponentFault>, Option<u64>) = (Ok(1), None);
        assert_eq!(b.check(ok, "x.c", "step").unwrap(), 1);
        let f = b.check::<u32>((Ok(1), Some(1_503_200)), "x.c", "step").unwrap_err();
        assert_eq!((f.component.as_str(), f.during), ("x.c", "step"));
        assert_eq!(f.error.to_string(), "exceeded its budget of 200 µs of CPU time (took 1504 µs)");
        // The call's own failure comes first.
        let own = ComponentFault { component: "x.c".into(), during: "step", error: PluginError::new("own") };
        assert_eq!(b.check::<u32>((Err(own), Some(1_000_000)), "x.c", "step").unwrap_err().error.to_string(), "own");
        // Just over an integer budget never reads as within it.
        assert!(overrun_message(200.0, 200_001).ends_with("(took 201 µs)"));
    }

    #[test]
    fn an_overrun_is_found_only_with_a_budget() {
        let (v, over) = Budget::default().measure(|| 7);
        assert_eq!((v, over), (7, None));
        let (_, over) = Budget::new(Some(1.0)).measure(|| {
            let t = thread_cpu_ns();
            while thread_cpu_ns() - t < 2_000_000 {
                std::hint::spin_loop();
            }
        });
        assert!(over.is_some_and(|ns| ns >= 2_000_000), "{over:?}");
    }
}
