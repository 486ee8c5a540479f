//! Running a prepared machine: the control loop on a thread of its own,
//! one [`Prepared::tick`] at a time, watched by the thread that called
//! [`Prepared::run`] (the runtime watchdog, [`super::watchdog`]).
//!
//! The recording, the status view and the control socket are observers
//! (`exec/observe.rs`): the tick only stores atomics for them (the
//! [`Monitor`]) and copies fixed-size records into the recorder's lock-free
//! queue.

use std::{
    sync::{Arc, Mutex, atomic::Ordering},
    time::{Duration, Instant},
};

use eima_plugin_api::{Command, SensorFrame, StepStatus, TickContext, Twist};

use super::{
    Clock, ExecState, Fault, Outcome, Prepared, RunOptions, RunReport,
    budget::Budgets,
    control,
    drivers::{self, DriverSet},
    monitor::{CallKind, CallTable, Monitor},
    observe::{Observer, Observers, PoseLog},
    report, safety, status,
    threads::SafeStop,
    watchdog::{Deadlines, Stuck, Watch},
};
use crate::{plugin::ComponentFault, record::RecorderEnd};

/// Lateness of tick starts against their deadlines, in 1 µs buckets up to
/// 100 ms (preallocated: recording a tick allocates nothing).
struct Lateness {
    buckets: Vec<u64>,
    max_ns: u64,
    overruns: u64,
    ticks: u64,
}

impl Lateness {
    const BUCKETS: usize = 100_000;

    fn new() -> Self {
        Self { buckets: vec![0; Self::BUCKETS + 1], max_ns: 0, overruns: 0, ticks: 0 }
    }

    #[inline]
    fn record(&mut self, late_ns: u64, period_ns: u64) {
        let us = (late_ns / 1000) as usize;
        self.buckets[us.min(Self::BUCKETS)] += 1;
        self.max_ns = self.max_ns.max(late_ns);
        self.overruns += u64::from(late_ns > period_ns);
        self.ticks += 1;
    }

    /// The lateness below which a fraction `q` of the ticks started, µs.
    fn quantile_us(&self, q: f64) -> f64 {
        let target = (q * self.ticks as f64).ceil().max(1.0) as u64;
        let mut seen = 0;
        for (us, n) in self.buckets.iter().enumerate() {
            seen += n;
            if seen >= target {
                return us as f64;
            }
        }
        Self::BUCKETS as f64
    }

    fn figures(&self, dt: f64, wall_time_s: f64) -> report::RealtimeFigures {
        report::RealtimeFigures {
            rate_hz: 1.0 / dt,
            overruns: self.overruns,
            lateness_p50_us: self.quantile_us(0.50),
            lateness_p99_us: self.quantile_us(0.99),
            lateness_p999_us: self.quantile_us(0.999),
            lateness_max_us: self.max_ns as f64 / 1000.0,
            wall_time_s,
        }
    }
}

/// Waits until `deadline`: sleeps while more than 200 µs remain, then spins.
#[inline]
fn wait_until(deadline: Instant) {
    const SPIN: Duration = Duration::from_micros(200);
    loop {
        let now = Instant::now();
        if now >= deadline {
            return;
        }
        let left = deadline - now;
        if left > SPIN {
            std::thread::sleep(left - SPIN);
        } else {
            std::hint::spin_loop();
        }
    }
}

/// Why the loop ends.
enum End {
    /// An end state was reached, or the time limit.
    Outcome(Outcome),
    /// A plugin faulted: safe stop.
    Fault(Fault),
    /// The control socket asked for it.
    Aborted,
    /// The watchdog ended the run (a call did not return): send nothing more.
    TakenOver,
    /// No end state within the run's simulated time.
    TimeLimit,
    /// The arm does not follow its commands (see [`super::stall`]).
    Stalled,
}

impl From<ComponentFault> for End {
    fn from(f: ComponentFault) -> Self {
        End::Fault(f.into())
    }
}

/// The loop's own state between ticks.
struct Loop {
    drivers: DriverSet,
    commands: Vec<Option<(i64, Command)>>,
    last: Vec<Command>,
    /// Each driver's own time at its latest samples.
    times: Vec<f64>,
    /// Each driver's time last seen, and the control time it last moved.
    progress: Vec<(f64, f64)>,
    /// A driver whose time stands still this long is stale, s (its
    /// watchdog deadline).
    frozen_after: f64,
    /// Allocations made by attribute changes (the slow interface): the
    /// runtime's, then each bundle's; and room to count them without
    /// allocating.
    slow_allocations: Vec<u64>,
    counting: Vec<u64>,
    current: usize,
    entered_at: f64,
    controllers_done: bool,
    /// Whether the current state still has to be entered (the initial one).
    fresh: bool,
    tick: u64,
    max_ticks: u64,
    budgets: Budgets,
    lateness: Option<Lateness>,
    start: Instant,
    period_ns: u64,
    /// The time of tick 0, s (0 but on a session's drivers, whose time goes on).
    time0: f64,
}

/// Calls `enter` of the state's controllers and conditions.
fn enter(state: &mut ExecState, ctx: &TickContext, budgets: &Budgets, monitor: &Monitor) -> Result<(), End> {
    for c in &mut state.controllers {
        let measured = budgets.controller.measure(|| monitor.call(0, ctx.tick, c.calls[0], || c.controller.enter(ctx)));
        budgets.controller.check(measured, c.controller.id(), "enter")?;
    }
    for t in &mut state.transitions {
        for c in &mut t.conditions {
            let measured =
                budgets.condition.measure(|| monitor.call(0, ctx.tick, c.calls[0], || c.condition.enter(ctx)));
            budgets.condition.check(measured, c.condition.id(), "enter")?;
        }
    }
    Ok(())
}

/// Checks every condition of the state (stateful conditions, debouncers
/// among them, see every sample); the first transition whose conditions
/// all hold fires — but while the hardware is faulty, a `hardware_failure`
/// transition that holds wins over any other (their sensor data is stale).
fn transition(
    state: &mut ExecState,
    frame: &SensorFrame<'_>,
    ctx: &TickContext,
    budgets: &Budgets,
    monitor: &Monitor,
) -> Result<Option<usize>, End> {
    let mut fired = None;
    let mut fired_hw = false;
    for (i, t) in state.transitions.iter_mut().enumerate() {
        let mut all = true;
        for c in &mut t.conditions {
            let measured =
                budgets.condition.measure(|| monitor.call(0, ctx.tick, c.calls[1], || c.condition.check(frame, ctx)));
            all &= budgets.condition.check(measured, c.condition.id(), "check")?;
        }
        if all && (fired.is_none() || (ctx.hardware_fault && t.hardware_failure && !fired_hw)) {
            fired = Some(i);
            fired_hw = t.hardware_failure;
        }
    }
    Ok(fired)
}

/// Steps the state's controllers; the arbitrator keeps the highest
/// priority's command per actuator. Whether all are done.
fn step(
    state: &mut ExecState,
    frame: &SensorFrame<'_>,
    ctx: &TickContext,
    budgets: &Budgets,
    monitor: &Monitor,
    commands: &mut [Option<(i64, Command)>],
    arm: Option<usize>,
) -> Result<bool, End> {
    commands.iter_mut().for_each(|c| *c = None);
    let mut all_done = true;
    for c in &mut state.controllers {
        // The actuator's stop command unless the controller writes another:
        // a step that returns early stops the arm.
        let mut out = if Some(c.actuator) == arm { Command::Twist(Twist::ZERO) } else { Command::None };
        let measured = budgets
            .controller
            .measure(|| monitor.call(0, ctx.tick, c.calls[1], || c.controller.step(frame, ctx, &mut out)));
        all_done &= budgets.controller.check(measured, c.controller.id(), "step")? == StepStatus::Done;
        let bad = if !out.is_finite() {
            Some(format!("commanded a non-finite value: {out:?}"))
        } else if Some(c.actuator) == arm && !matches!(out, Command::Twist(_) | Command::None) {
            Some(format!("wrote a {} command for the arm, which takes a twist", out.kind()))
        } else {
            None
        };
        if let Some(reason) = bad {
            let component = c.controller.id().to_owned();
            return Err(End::Fault(Fault {
                component,
                bundle: String::new(),
                during: "step".to_owned(),
                reason,
                stuck: false,
            }));
        }
        if out == Command::None {
            continue; // (no command from it this tick)
        }
        let slot = &mut commands[c.actuator];
        if slot.as_ref().is_none_or(|(p, _)| c.priority > *p) {
            *slot = Some((c.priority, out));
        }
    }
    Ok(all_done)
}

impl Prepared {
    /// Runs the machine on the chosen clock until an end state, a fault or
    /// the time limit. The control loop runs on a thread of its own; this
    /// thread watches every plugin call against its deadline (see
    /// `exec/watchdog.rs`) and, when one does not return in time, ends the
    /// run itself: the report it gives then says so ([`RunReport::stuck`]).
    pub fn run(self, options: &RunOptions) -> RunReport {
        self.run_on_rig(options).0
    }

    /// [`run`](Self::run), on a session's drivers ([`super::prepare_on`]):
    /// the report, and the drivers parked for the next run — unless the
    /// run was ended by the watchdog (a call did not return: the drivers'
    /// threads are stopped, and the process must exit) or its drivers
    /// could not be parked (their thread stuck).
    pub fn run_on_rig(mut self, options: &RunOptions) -> (RunReport, Option<super::Rig>) {
        let deadlines = Deadlines::new(options.clock, self.dt, self.manifest_budgets.as_ref());
        let watcher = Watcher {
            monitor: self.monitor.clone(),
            calls: self.calls.clone(),
            recording: self.recording.as_ref().map(|r| r.recorder.end()),
            safe_stops: Arc::new(Mutex::new(Vec::new())),
            report: self.report_head(),
            names: self.names.clone(),
            dt: self.dt,
            time0: self.time0(),
        };
        if deadlines.enabled {
            tracing::info!(
                "watchdog: controller calls within {} ms, condition calls {} ms, driver calls {} ms",
                deadlines.controller.as_millis(),
                deadlines.condition.as_millis(),
                deadlines.driver.as_millis()
            );
        } else {
            tracing::warn!(
                "the runtime watchdog is off (`[budgets] watchdog = false`): only the drivers' own watchdogs stop the arm"
            );
        }
        // The socket stays with this thread, which answers while the loop is stuck.
        let _control = self.control.take();
        let options = *options;
        let stops = watcher.safe_stops.clone();
        // The loop hands its report over as it ends: no wait for the next look.
        let (done, report) = std::sync::mpsc::sync_channel(1);
        let spawned = std::thread::Builder::new().name("eima-control-loop".to_owned()).spawn(move || {
            let mut prepared = self;
            let report = prepared.run_loop(&options, &stops);
            let _ = done.send((report, prepared.parked.take()));
            // The plugins' destructors after the report: one that hangs
            // delays nobody (the process may exit meanwhile).
            drop(prepared);
        });
        if let Err(e) = spawned {
            {
                let mut report = watcher.report.clone();
                report.stopped = Some(format!("cannot start the control loop's thread: {e}"));
                report.finish(Outcome::Failure, 0, 0.0);
                return (report, None);
            }
        }
        let mut watch = Watch::new(watcher.monitor.slots());
        let mut abort_at = None;
        loop {
            match report.recv_timeout(deadlines.poll()) {
                Ok(ended) => return ended,
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => return (watcher.panicked(), None),
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            }
            if abort_at.is_none() && watcher.monitor.abort.load(Ordering::Relaxed) {
                abort_at = Some(Instant::now());
            }
            if let Some(stuck) = watch.look(&watcher.monitor, &watcher.calls, &deadlines, abort_at) {
                // The loop may have ended meanwhile: its own report then stands.
                if let Ok(ended) = report.try_recv() {
                    return ended;
                }
                return (watcher.take_over(stuck, deadlines.of(CallKind::Driver, "stop")), None);
            }
        }
    }

    /// The pose log's first entries, as the report gives them.
    fn state_poses(&self, log: &PoseLog) -> Vec<report::StatePoses> {
        let names = self.setup.world.objects.iter().map(|o| o.name.as_str());
        let names: Vec<&str> = names.collect();
        let point = |v: &[f64]| [v[0], v[1], v[2]];
        (self.states.iter().zip(log.entries()))
            .filter_map(|(state, entry)| {
                let (entered_at, tool, objects) = entry?;
                Some(report::StatePoses {
                    state: state.name.clone(),
                    entered_at: entered_at - self.time0(),
                    tool: point(tool),
                    objects: (names.iter().zip(objects.chunks(3)))
                        .map(|(name, p)| report::ObjectPosition { name: (*name).to_owned(), position: point(p) })
                        .collect(),
                })
            })
            .collect()
    }

    /// The report's platform, action and scenario.
    fn report_head(&self) -> RunReport {
        let mut report = RunReport::new(self.platform.clone(), self.action.clone());
        report.scenario = self.scenario.clone();
        report
    }

    /// The control loop: drivers started, ticks until the end, safe stop,
    /// the report.
    fn run_loop(&mut self, options: &RunOptions, stops: &Mutex<Vec<SafeStop>>) -> RunReport {
        let mut report = self.report_head();
        // A session's drivers are running already.
        let started = if self.session.is_some() { &mut [][..] } else { &mut self.drivers[..] };
        for d in started {
            let (monitor, setup) = (&self.monitor, &self.setup);
            if let Err(f) = monitor.call(0, 0, d.calls.start, || d.driver.start(setup)) {
                let mut report = report.faulted(f, 0, 0.0, &self.states[self.initial].name);
                self.name_bundle(&mut report);
                return report;
            }
        }
        self.monitor.idle(0, 0);
        let mut lp = match self.start_loop(options) {
            Ok(lp) => lp,
            Err(e) => {
                report.stopped = Some(e);
                report.finish(Outcome::Failure, 0, 0.0);
                return report;
            }
        };
        if let Ok(mut s) = stops.lock() {
            *s = lp.drivers.safe_stops();
        }
        self.log_start(&lp, options);
        if self.log_poses {
            let objects = self.channels.iter().find(|c| c.name == crate::record::OBJECT_POSES).map(|c| c.slot);
            let mut log = PoseLog::new(self.states.len(), self.pose_slot, objects, self.setup.world.objects.len());
            // The first samples, for the initial state's entry.
            log.sensed(&self.channels, &self.data, &self.stamps);
            self.poses = Some(log);
        }
        Observers::new(&self.monitor, &mut self.recording, &mut self.poses).entered(lp.current, None, lp.time0);
        let view = self.start_status(options.clock);

        // Allocations counted from here to the end of the loop: every tick.
        let bundle_counts: Vec<u64> = self.counters.iter().map(|(_, f)| f()).collect();
        let runtime_count = eima_plugin_api::allocations();
        let loop_start = Instant::now();
        let end = loop {
            if let Err(end) = self.tick(&mut lp) {
                break end;
            }
        };
        self.monitor.idle(0, lp.tick);
        self.monitor.loop_ended.store(true, Ordering::Release);
        let wall = loop_start.elapsed().as_secs_f64();
        let simulated = lp.tick as f64 * self.dt;
        tracing::info!(
            "run loop: {} ticks, {simulated:.3} s simulated in {:.1} ms of wall time ({:.0}× real time)",
            lp.tick,
            wall * 1e3,
            simulated / wall.max(1e-9)
        );
        // The slow interface's attribute changes are not the tick's: they
        // may allocate (a component keeps its old attributes to undo a
        // refused change).
        let slow = &lp.slow_allocations;
        let runtime = eima_plugin_api::allocations() - runtime_count - slow[0];
        let bundles = (self.counters.iter().zip(&bundle_counts).zip(&slow[1..]))
            .map(|(((name, f), before), slow)| (name.clone(), f() - before - slow));
        report.tick_allocations = Some(report::TickAllocations { runtime, bundles: bundles.collect() });
        if let Some(l) = &lp.lateness {
            report.realtime = Some(l.figures(self.dt, lp.start.elapsed().as_secs_f64()));
        }
        if let Some(v) = view {
            v.finish();
        }
        self.finish(lp, end, report)
    }

    /// The loop's state, the driver threads started on the realtime clock.
    fn start_loop(&mut self, options: &RunOptions) -> Result<Loop, String> {
        let realtime = options.clock == Clock::Realtime;
        let budgets = if realtime { self.budgets } else { Budgets::default() };
        let start = Instant::now();
        let inline = std::mem::take(&mut self.drivers);
        let n = inline.len();
        let mut drivers = if realtime {
            let times = self.session.as_ref().map_or(&[][..], |s| &s.driver_times[..]);
            let frame = (times, (&self.data[..], &self.stamps[..]));
            let place = drivers::placement(start, self.dt, frame, budgets.driver, &self.monitor);
            match DriverSet::spawn(inline, &self.actuators, self.arm, place) {
                Ok(d) => d,
                Err((mut back, e)) => {
                    for d in &mut back {
                        let _ = self.monitor.call(0, 0, d.calls.stop, || d.driver.stop());
                    }
                    return Err(e);
                }
            }
        } else {
            DriverSet::Inline(inline)
        };
        // The first samples, before the first tick.
        drivers.wait_for_samples(&mut self.data, &mut self.stamps);
        if let Some(r) = &mut self.recording {
            r.wait = !realtime;
        }
        Ok(Loop {
            drivers,
            commands: vec![None; self.actuators.len()],
            last: vec![Command::None; self.actuators.len()],
            times: vec![0.0; n],
            progress: vec![(f64::NAN, 0.0); n],
            frozen_after: Deadlines::new(options.clock, self.dt, self.manifest_budgets.as_ref())
                .of(CallKind::Driver, "advance")
                .as_secs_f64(),
            slow_allocations: vec![0; 1 + self.counters.len()],
            counting: vec![0; 1 + self.counters.len()],
            current: self.initial,
            entered_at: self.time0(),
            time0: self.time0(),
            controllers_done: false,
            fresh: true,
            tick: 0,
            max_ticks: (options.max_sim_time_s / self.dt) as u64,
            budgets,
            lateness: realtime.then(Lateness::new),
            start,
            period_ns: (self.dt * 1e9) as u64,
        })
    }

    fn log_start(&self, lp: &Loop, options: &RunOptions) {
        let realtime = options.clock == Clock::Realtime;
        tracing::info!(
            "running `{}` on `{}`: {} states, {} clock at {} Hz",
            self.action.as_deref().unwrap_or("(unnamed)"),
            self.platform,
            self.states.len(),
            if realtime { "realtime" } else { "lockstep" },
            1.0 / self.dt
        );
        let budgets = lp.budgets;
        if budgets.any() {
            let show = |b: super::budget::Budget| b.us().map_or_else(|| "none".to_owned(), |us| format!("{us} µs"));
            tracing::info!(
                "budgets of thread CPU time per call: controller {}, condition {}, driver {}",
                show(budgets.controller),
                show(budgets.condition),
                show(budgets.driver)
            );
        } else if self.budgets.any() {
            tracing::info!(
                "the manifest's CPU-time budgets are ignored on the lockstep clock (its watchdog deadlines hold)"
            );
        }
    }

    /// The status view (realtime, when asked for), on a thread of its own.
    fn start_status(&mut self, clock: Clock) -> Option<status::StatusView> {
        let out = self.status.take()?;
        if clock != Clock::Realtime {
            return None;
        }
        let names = self.states.iter().map(|s| s.name.clone()).collect();
        status::start(out, self.platform.clone(), names, self.monitor.clone())
    }

    /// One tick: sensors, transitions, controllers, arbitrator, safety
    /// filter, drivers. `Err` ends the run.
    fn tick(&mut self, lp: &mut Loop) -> Result<(), End> {
        let time = lp.time0 + lp.tick as f64 * self.dt;
        if let Some(l) = &mut lp.lateness {
            let deadline = lp.start + Duration::from_nanos(lp.tick * lp.period_ns);
            wait_until(deadline);
            l.record(Instant::now().saturating_duration_since(deadline).as_nanos() as u64, lp.period_ns);
        }
        self.apply_control(lp, time)?;
        let hardware_fault = self.sense(lp, time)?;
        let mut ctx = TickContext {
            tick: lp.tick,
            time_s: time,
            dt_s: self.dt,
            state_time_s: time - lp.entered_at,
            controllers_done: lp.controllers_done,
            hardware_fault,
        };
        if lp.fresh {
            enter(&mut self.states[lp.current], &ctx, &lp.budgets, &self.monitor)?;
            lp.fresh = false;
        }
        self.transition(lp, &mut ctx)?;
        self.control(lp, &ctx)?;
        if self.monitor.taken_over.load(Ordering::Relaxed) {
            return Err(End::TakenOver);
        }
        lp.drivers.command(lp.tick, &lp.commands, &lp.last, &self.actuators, &self.monitor)?;
        lp.drivers.advance(lp.tick, self.dt, &self.monitor)?;
        self.monitor.idle(0, lp.tick);
        lp.tick += 1;
        if lp.tick > lp.max_ticks {
            return Err(End::TimeLimit);
        }
        Ok(())
    }

    /// The drivers' samples into the frame, checked finite, watched; whether
    /// the hardware is faulty (a channel stale).
    fn sense(&mut self, lp: &mut Loop, time: f64) -> Result<bool, End> {
        lp.drivers.sense(lp.tick, time, &mut self.data, &mut self.stamps, &mut lp.times, &self.monitor)?;
        self.check_finite_samples().map_err(End::Fault)?;
        if let Some(j) = &mut self.joints {
            j.record(&SensorFrame::new(&self.data, &self.stamps));
        }
        // The plugin calls are over till the conditions' (what follows is
        // the runtime's own work, never a plugin's to be blamed for).
        self.monitor.idle(0, lp.tick);
        let hardware_fault = self.stale(&lp.times, time, &mut lp.progress, lp.frozen_after);
        Observers::new(&self.monitor, &mut self.recording, &mut self.poses).sensed(
            &self.channels,
            &self.data,
            &self.stamps,
        );
        Ok(hardware_fault)
    }

    /// The current state's transitions: the first that holds is taken, and
    /// the state it leads to entered (an end state ends the run).
    fn transition(&mut self, lp: &mut Loop, ctx: &mut TickContext) -> Result<(), End> {
        let frame = SensorFrame::new(&self.data, &self.stamps);
        let Some(i) = transition(&mut self.states[lp.current], &frame, ctx, &lp.budgets, &self.monitor)? else {
            return Ok(());
        };
        self.monitor.idle(0, lp.tick);
        let next = self.states[lp.current].transitions[i].destination;
        Observers::new(&self.monitor, &mut self.recording, &mut self.poses).entered(
            next,
            Some((lp.current, i)),
            ctx.time_s,
        );
        lp.current = next;
        lp.entered_at = ctx.time_s;
        if let Some(end) = self.states[next].end {
            return Err(End::Outcome(end));
        }
        ctx.state_time_s = 0.0;
        ctx.controllers_done = false;
        enter(&mut self.states[next], ctx, &lp.budgets, &self.monitor)?;
        if let Some(w) = &mut self.stall {
            w.restart(ctx.time_s);
        }
        Ok(())
    }

    /// The state's controllers, the arbitrator, the safety filter: the
    /// tick's command of each actuator in `lp.commands`. An arm no
    /// controller of this state claims holds still (drivers keep their last
    /// command, which may be the last state's motion).
    fn control(&mut self, lp: &mut Loop, ctx: &TickContext) -> Result<(), End> {
        let frame = SensorFrame::new(&self.data, &self.stamps);
        let state = &mut self.states[lp.current];
        lp.controllers_done = step(state, &frame, ctx, &lp.budgets, &self.monitor, &mut lp.commands, self.arm)?;
        self.monitor.idle(0, lp.tick);
        if let Some(a) = self.arm
            && lp.commands[a].is_none()
        {
            lp.commands[a] = Some((i64::MIN, Command::Twist(Twist::ZERO)));
        }
        let mut observers = Observers::new(&self.monitor, &mut self.recording, &mut self.poses);
        for (a, cmd) in lp.commands.iter_mut().enumerate() {
            let Some((_, cmd)) = cmd else { continue };
            if Some(a) == self.arm {
                safety(cmd, &frame, self.limits.as_ref(), self.pose_slot, self.dt);
                if let Some(w) = &mut self.stall
                    && w.tick(ctx.time_s, self.dt, cmd.twist().unwrap_or(&Twist::ZERO), &frame)
                {
                    return Err(End::Stalled);
                }
            }
            lp.last[a] = *cmd;
            observers.commanded(a, ctx.time_s, cmd);
        }
        Ok(())
    }

    /// The slow interface and the watchers: an abort, attribute changes, the
    /// tick's progress. Atomics and a lock-free queue, nothing else.
    fn apply_control(&mut self, lp: &mut Loop, time: f64) -> Result<(), End> {
        let m = &self.monitor;
        if m.taken_over.load(Ordering::Relaxed) {
            return Err(End::TakenOver);
        }
        if m.abort.load(Ordering::Relaxed) {
            return Err(End::Aborted);
        }
        let counters = &self.counters;
        let count = |into: &mut [u64]| {
            into[0] = eima_plugin_api::allocations();
            into[1..].iter_mut().zip(counters).for_each(|(n, (_, f))| *n = f());
        };
        let counted = !m.updates.is_empty();
        if counted {
            count(&mut lp.counting);
        }
        while let Some(u) = m.updates.pop() {
            let state = &mut self.states[u.state];
            let applied = match u.target {
                control::Target::Controller(i) => state
                    .controllers
                    .get_mut(i)
                    .map(|c| m.call(0, lp.tick, c.calls[2], || c.controller.set_attribute(u.index, &u.value))),
                control::Target::Condition(t, c) => state
                    .transitions
                    .get_mut(t)
                    .and_then(|t| t.conditions.get_mut(c))
                    .map(|c| m.call(0, lp.tick, c.calls[2], || c.condition.set_attribute(u.index, &u.value))),
            };
            m.idle(0, lp.tick);
            if let Some(Err(f)) = applied {
                tracing::warn!("attribute change refused: {f}");
            }
        }
        if counted {
            // (no allocation: the counts go into room made at start-up)
            let now = |i: usize| if i == 0 { eima_plugin_api::allocations() } else { (counters[i - 1].1)() };
            for (i, (slow, before)) in lp.slow_allocations.iter_mut().zip(&lp.counting).enumerate() {
                *slow += now(i) - before;
            }
        }
        let overruns = lp.lateness.as_ref().map_or(0, |l| l.overruns);
        Observers::new(&self.monitor, &mut self.recording, &mut self.poses).progressed(lp.tick, time, overruns);
        Ok(())
    }

    /// The end of a run: the safe stop first, before anything slow (the arm
    /// stops whatever the outcome: an end state runs nothing, and the last
    /// twist of the state before would otherwise stay commanded), then the
    /// recording, the report.
    fn finish(&mut self, lp: Loop, end: End, mut report: RunReport) -> RunReport {
        let time = lp.tick as f64 * self.dt;
        let outcome = match end {
            End::Outcome(o) => o,
            End::Fault(f) => {
                report.fault = Some(f);
                Outcome::Fault
            }
            End::Aborted => {
                report.stopped = Some("aborted through the control socket".to_owned());
                Outcome::Failure
            }
            End::TakenOver => {
                // The watchdog writes the report; stop sending, stop the drivers.
                let _ = lp.drivers.shut_down(self.arm, &self.actuators, self.dt, &self.monitor);
                return report;
            }
            End::TimeLimit => {
                report.stopped =
                    Some(format!("no end state after {} s of simulated time", lp.max_ticks as f64 * self.dt));
                Outcome::Failure
            }
            End::Stalled => {
                let frame = SensorFrame::new(&self.data, &self.stamps);
                let reason = super::stall::what_blocks(self.joints.as_ref(), &frame);
                let state = self.states[lp.current].name.clone();
                let stopped = format!("the arm stalled in `{state}` at {time:.3} s: {reason}");
                tracing::warn!("{stopped}");
                report.stopped = Some(stopped);
                report.stalled = Some(super::Stalled { state, at_s: time, reason });
                Outcome::Failure
            }
        };
        let mut outcome = outcome;
        let time0 = lp.time0;
        let ended = match &self.session {
            Some(_) => {
                let clock = (lp.tick, time0 + time, self.dt);
                lp.drivers.park(self.arm, &self.actuators, clock, &self.monitor).map(|(drivers, driver_times)| {
                    // The control's clock goes on from the furthest driver's.
                    let next = driver_times.iter().copied().fold(time0 + time, f64::max);
                    self.parked = Some(super::Rig {
                        drivers,
                        data: self.data.clone(),
                        stamps: self.stamps.clone(),
                        time_s: next,
                        driver_times,
                        world: self.setup.world.clone(),
                        dt: self.dt,
                    });
                })
            }
            None => lp.drivers.shut_down(self.arm, &self.actuators, self.dt, &self.monitor),
        };
        if let Err(lost) = ended {
            // Its thread is stuck in a call: the process must exit.
            tracing::error!("driver thread(s) did not stop: {lost}");
            report.fault.get_or_insert(Fault {
                component: lost,
                bundle: String::new(),
                during: "its thread".to_owned(),
                reason: "its thread did not end at the run's end (stuck in a call)".to_owned(),
                stuck: true,
            });
            outcome = Outcome::Fault;
        }
        if let Some(r) = self.recording.take().map(|r| r.recorder) {
            let dropped = r.dropped;
            if let Err(e) = r.finish() {
                report.recording_error = Some(e);
            } else if dropped > 0 {
                report.recording_error =
                    Some(format!("{dropped} records were dropped: the recorder could not keep up"));
            }
        }
        self.names.visits_into(&mut report, &self.monitor.visits().0, time0);
        if let Some(log) = &self.poses {
            report.state_poses = Some(self.state_poses(log));
        }
        let frame = SensorFrame::new(&self.data, &self.stamps);
        if let Some(slot) = self.pose_slot {
            report.final_tool_pose = eima_plugin_api::Pose::from_slice(frame.read(slot))
                .map(|p| report::ReportPose::new(report::PoseFrame::World, p));
        }
        if let Some(j) = &self.joints {
            let (joints, arm) = j.summary(&frame);
            report.joints = Some(joints);
            report.arm = arm;
        }
        report.finish(outcome, lp.tick, time);
        self.name_bundle(&mut report);
        log_end(&report);
        report
    }

    /// Names the faulty component's bundle.
    fn name_bundle(&self, report: &mut RunReport) {
        if let Some(f) = &mut report.fault
            && let Some(b) = self.bundle_of.get(&f.component)
        {
            f.bundle.clone_from(b);
        }
    }
}

fn log_end(report: &RunReport) {
    for v in &report.states {
        match &v.via {
            Some(via) => tracing::debug!("entered `{}` at {:.3} s via {}", v.name, v.entered_at, via.join(" ∧ ")),
            None => tracing::debug!("entered `{}` at {:.3} s", v.name, v.entered_at),
        }
    }
    if let Some(f) = &report.fault {
        tracing::info!("{}", f.summary());
    }
    tracing::info!(
        "{} in `{}` after {} ticks ({:.3} s)",
        report.result.name(),
        report.final_state,
        report.ticks,
        report.sim_time_s
    );
}

/// What the watching thread needs to end a stuck run itself.
struct Watcher {
    monitor: Arc<Monitor>,
    calls: Arc<CallTable>,
    recording: Option<RecorderEnd>,
    safe_stops: Arc<Mutex<Vec<SafeStop>>>,
    report: RunReport,
    names: Arc<super::Names>,
    dt: f64,
    /// The run's start on the session's clock, s.
    time0: f64,
}

impl Watcher {
    /// Tells every driver thread to stop safely and waits, at most `wait`,
    /// for those that can (not the one of slot `stuck`, if a driver's):
    /// the drivers it waited for in vain.
    fn stop_drivers(&self, stuck: Option<usize>, wait: Duration) -> Vec<String> {
        let Ok(stops) = self.safe_stops.lock() else { return Vec::new() };
        stops.iter().for_each(SafeStop::request);
        let until = Instant::now() + wait;
        let waited: Vec<&SafeStop> =
            stops.iter().enumerate().filter(|(k, _)| stuck != Some(1 + k)).map(|(_, s)| s).collect();
        while !waited.iter().all(|s| s.ended()) && Instant::now() < until {
            std::thread::sleep(Duration::from_millis(1));
        }
        waited.iter().filter(|s| !s.ended()).map(|s| s.id.clone()).collect()
    }

    /// Closes the recording (whichever thread gets there first).
    fn close_recording(&self, report: &mut RunReport) {
        if let Some(end) = &self.recording
            && let Err(e) = end.finish()
        {
            report.recording_error = Some(e);
        }
    }

    /// A call did not return: the drivers stop the arm safely (each
    /// from its own thread; the watcher waits for them, up to `stop_wait`),
    /// the recording is closed, and the report names the call. The stuck
    /// thread is left; the process must exit once the report is written.
    fn take_over(self, stuck: Stuck, stop_wait: Duration) -> RunReport {
        self.monitor.taken_over.store(true, Ordering::Release);
        let unstopped = self.stop_drivers(Some(stuck.slot), stop_wait.max(Duration::from_secs_f64(5.0 * self.dt)));
        let info = self.calls.get(stuck.call).cloned();
        let (component, bundle, call) =
            info.map_or_else(|| ("?".to_owned(), String::new(), "?"), |i| (i.component, i.bundle, i.call));
        let reason = match stuck.deadline {
            Some(d) => format!("did not return within {} ms", d.as_millis()),
            None => format!(
                "did not return: the run was aborted through the control socket while the call had run for {} ms",
                stuck.running.as_millis()
            ),
        };
        let mut report = self.report.clone();
        report.fault = Some(Fault { component, bundle, during: call.to_owned(), reason, stuck: true });
        if stuck.deadline.is_none() {
            report.stopped = Some("aborted through the control socket".to_owned());
        }
        if !unstopped.is_empty() {
            report.stopped = Some(format!("driver(s) {} did not stop when told to", unstopped.join(", ")));
        }
        let (visits, dropped) = self.monitor.visits();
        self.names.visits_into(&mut report, &visits, self.time0);
        if dropped > 0 {
            tracing::warn!("{dropped} state visits past the first {} are not in the report", visits.len());
        }
        self.close_recording(&mut report);
        let tick = self.monitor.tick.load(Ordering::Relaxed);
        report.finish(Outcome::Fault, tick, self.monitor.time_s() - self.time0);
        if let Some(f) = &report.fault {
            let thread = if stuck.slot == 0 {
                "the control thread".to_owned()
            } else {
                format!("driver thread {}", stuck.slot - 1)
            };
            tracing::error!("{} (on {thread}): the run was ended by the watchdog", f.summary());
        }
        report
    }

    /// The control loop's thread panicked (a runtime defect, not a plugin's):
    /// the drivers stop safely, the recording is closed.
    fn panicked(self) -> RunReport {
        let _ = self.stop_drivers(None, Duration::from_secs(1));
        let mut report = self.report.clone();
        report.stopped = Some("the runtime's control loop panicked: a defect of eima, please report it".to_owned());
        self.close_recording(&mut report);
        let tick = self.monitor.tick.load(Ordering::Relaxed);
        report.finish(Outcome::Failure, tick, self.monitor.time_s() - self.time0);
        report
    }
}
