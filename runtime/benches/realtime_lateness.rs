//! Realtime lateness at 1 kHz over 60 s of wall-clock time (issue 5's
//! target: p99 ≤ 50 µs on the 2-core test machine).
//!
//! The action is the seed pick-and-place, translated for the test platform
//! (`tests/fixtures/manifests/test_platform.toml`: the common arm controllers
//! and conditions, the kinematic test-hand sim on its own driver thread) and
//! run at 1 kHz on the realtime clock, looped: every transition into an end
//! state goes back to the initial state instead, so the machine keeps
//! cycling through its states (and their `enter`s) until the run is stopped
//! after the chosen time. The figures are the run report's: the lateness of
//! each tick's start against its deadline (p50, p99, p99.9, max) and the
//! overruns (ticks starting more than a period late).
//!
//! ```sh
//! cargo bench -p eima-runtime --bench realtime_lateness                 # 60 s
//! cargo bench -p eima-runtime --bench realtime_lateness -- --seconds 10
//! cargo bench -p eima-runtime --bench realtime_lateness -- --fifo   # SCHED_FIFO, if permitted
//! ```
//!
//! `eima run` itself asks for no scheduling priority: the default figures
//! are those of `eima run --clock realtime` at normal priority, sharing the
//! machine. `--fifo` (Linux) first puts the thread that runs the loop under
//! `SCHED_FIFO` priority 50 (the driver threads it starts inherit it), to
//! show what a real-time scheduling class adds; it needs `CAP_SYS_NICE`
//! (or root) and says so when it is refused.
//!
//! Without `--bench` (as `cargo test --benches` runs it) it runs 1 s, a
//! smoke test.

use eima_runtime::{
    Manifest, Registry, SearchPath,
    action::{ActionOptions, check_file},
    exec::{Clock, RunOptions, prepare},
    translate::translate,
};

/// The target: p99 lateness, µs.
const TARGET_P99_US: f64 = 50.0;
/// The control rate, Hz.
const RATE_HZ: f64 = 1000.0;

fn seconds() -> Result<f64, String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut seconds = None;
    let mut i = 0;
    while i < args.len() {
        let a = &args[i];
        let value = if let Some(v) = a.strip_prefix("--seconds=") {
            Some(v.to_owned())
        } else if a == "--seconds" {
            i += 1;
            Some(args.get(i).cloned().ok_or("--seconds needs a number of seconds")?)
        } else {
            None
        };
        if let Some(v) = value {
            let s: f64 = v.parse().map_err(|_| format!("--seconds {v}: not a number"))?;
            if !(s.is_finite() && s > 0.0) {
                return Err(format!("--seconds {v}: a positive number of seconds is needed"));
            }
            seconds = Some(s);
        }
        i += 1;
    }
    let bench = args.iter().any(|a| a == "--bench");
    Ok(seconds.unwrap_or(if bench { 60.0 } else { 1.0 }))
}

/// Puts the calling thread under `SCHED_FIFO` at `priority`.
#[cfg(target_os = "linux")]
fn sched_fifo(priority: i32) -> Result<(), String> {
    /// `struct sched_param`: one int.
    #[repr(C)]
    struct SchedParam {
        sched_priority: std::ffi::c_int,
    }
    unsafe extern "C" {
        fn sched_setscheduler(
            pid: std::ffi::c_int,
            policy: std::ffi::c_int,
            param: *const SchedParam,
        ) -> std::ffi::c_int;
    }
    const SCHED_FIFO: std::ffi::c_int = 1;
    let param = SchedParam { sched_priority: priority };
    // SAFETY: the C library's `sched_setscheduler` with its Linux signature;
    // pid 0 is the calling thread, `param` is a valid `struct sched_param`
    // that outlives the call, which only reads it.
    let rc = unsafe { sched_setscheduler(0, SCHED_FIFO, &param) };
    if rc == 0 { Ok(()) } else { Err(std::io::Error::last_os_error().to_string()) }
}

#[cfg(not(target_os = "linux"))]
fn sched_fifo(_: i32) -> Result<(), String> {
    Err("SCHED_FIFO is set here on Linux only".to_owned())
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let fifo = std::env::args().any(|a| a == "--fifo");
    let seconds = match seconds() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(2);
        }
    };
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("repo").to_path_buf();
    let manifest = Manifest::from_path(&repo.join("tests/fixtures/manifests/test_platform.toml")).expect("manifest");
    let exe = std::env::current_exe().expect("exe");
    let search = SearchPath::with(None, &manifest.dir, Some(exe));
    let registry = Registry::load(&manifest.bundles, &search).expect("bundles");
    let checked = check_file(&repo.join("actions/pick_and_place.xml"), &ActionOptions::default()).expect("action");
    let mut machine =
        translate(checked.machine.as_ref().expect("valid"), &checked.source, &manifest, &registry).expect("translates");

    // 1 kHz, and looped: end states are never reached.
    machine.control_rate_hz = RATE_HZ;
    let ends: Vec<String> = machine.states.iter().filter(|s| s.ty.is_end()).map(|s| s.name.clone()).collect();
    let initial = machine.initial.clone();
    for s in &mut machine.states {
        for t in &mut s.transitions {
            if ends.contains(&t.destination) {
                t.destination = initial.clone();
            }
        }
    }

    let prepared = prepare(&machine, &manifest, &registry).expect("prepare");
    let mut scheduling = "normal priority";
    if fifo {
        match sched_fifo(50) {
            Ok(()) => scheduling = "SCHED_FIFO 50",
            Err(e) => eprintln!("warning: --fifo: SCHED_FIFO refused ({e}); running at normal priority"),
        }
    }
    println!(
        "realtime lateness: pick_and_place looped on the test platform at {RATE_HZ} Hz for {seconds} s of wall-clock time, {scheduling}…"
    );
    let report = prepared.run(&RunOptions { clock: Clock::Realtime, max_sim_time_s: seconds });
    if let Some(f) = &report.fault {
        eprintln!("error: the run faulted: `{}` in `{}`: {}", f.component, f.during, f.reason);
        std::process::exit(1);
    }
    let rt = report.realtime.as_ref().expect("a realtime run reports its figures");
    let allocations =
        report.tick_allocations.as_ref().map_or(0, |a| a.runtime + a.bundles.iter().map(|(_, n)| n).sum::<u64>());
    println!(
        "  {} ticks in {:.2} s of wall-clock time, {} states entered, {} allocations on the ticks",
        report.ticks,
        rt.wall_time_s,
        report.states.len(),
        allocations
    );
    println!(
        "  lateness of a tick's start: p50 {} µs, p99 {} µs, p99.9 {} µs, max {:.0} µs; {} overruns (ticks more than one period late)",
        rt.lateness_p50_us, rt.lateness_p99_us, rt.lateness_p999_us, rt.lateness_max_us, rt.overruns
    );
    let met = rt.lateness_p99_us <= TARGET_P99_US;
    println!(
        "  target p99 ≤ {TARGET_P99_US} µs: {} (p99 {} µs)",
        if met { "met" } else { "not met" },
        rt.lateness_p99_us
    );
}
