//! Lockstep simulation speed of each platform: simulated time over wall
//! time for the paper's ~14 s pick-and-place, measured in one run.
//!
//! Both figures come from the same `eima -v run` process, 11 runs a
//! platform:
//! - **run loop**: the ticks alone (sensors, conditions, controllers,
//!   arbitrator, safety filter, the platform's physics), as the process
//!   itself times them and logs (`run loop: … ms of wall time`); median and
//!   best;
//! - **whole process**: from exec to exit (loading, parsing, translating,
//!   running, the report), median.
//!
//! (Round 1 timed the run loop in this benchmark's own process instead:
//! the same instructions as in `eima run` — callgrind counts them equal —
//! but 20–25 % more wall time in a long-lived process whose heap had
//! served other runs, and a median drawn from another distribution than the
//! process's, so the "run loop" came out slower than the whole process
//! around it.)
//!
//! The two platforms' runs alternate, so that a slow spell of a shared
//! machine falls on both. The last line gives the two platforms' ratio in
//! the same run. Run with `cargo bench -p eima-runtime --bench platform_speed`.

use std::{path::Path, process::Command, time::Instant};

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Runs of each platform.
const RUNS: usize = 11;

const ACTION: &str = "actions/pick_and_place.xml";

/// One platform's runs.
struct Platform {
    manifest_file: &'static str,
    scenario_file: &'static str,
    /// Run-loop speeds (× real time) and whole-process wall times (s).
    loops: Vec<f64>,
    processes: Vec<f64>,
    sim_time: f64,
}

/// The run loop's simulated and wall time, s, from `eima -v run`'s log line
/// `run loop: N ticks, S s simulated in W ms of wall time (…)`.
fn run_loop_of(stderr: &str) -> Option<(f64, f64)> {
    let line = stderr.lines().find(|l| l.contains("run loop: "))?;
    let rest = &line[line.find("run loop: ")? + "run loop: ".len()..];
    let simulated: f64 = rest.split(", ").nth(1)?.split(" s simulated").next()?.parse().ok()?;
    let wall_ms: f64 = rest.split(" in ").nth(1)?.split(" ms").next()?.parse().ok()?;
    Some((simulated, wall_ms / 1e3))
}

impl Platform {
    fn new(manifest_file: &'static str, scenario_file: &'static str) -> Self {
        Platform { manifest_file, scenario_file, loops: Vec::new(), processes: Vec::new(), sim_time: 0.0 }
    }

    /// One whole `eima -v run` process: its wall time, and its run loop's.
    fn measure(&mut self, repo: &Path) {
        let t0 = Instant::now();
        let out = Command::new(env!("CARGO_BIN_EXE_eima"))
            .args(["-v", "run", "--manifest"])
            .arg(repo.join(self.manifest_file))
            .arg(repo.join(ACTION))
            .arg("--scenario")
            .arg(repo.join(self.scenario_file))
            .output()
            .expect("eima runs");
        self.processes.push(t0.elapsed().as_secs_f64());
        assert_eq!(out.status.code(), Some(0), "{}: {}", self.manifest_file, String::from_utf8_lossy(&out.stderr));
        let stderr = String::from_utf8_lossy(&out.stderr);
        let (simulated, wall) = run_loop_of(&stderr).unwrap_or_else(|| panic!("no run loop line in:\n{stderr}"));
        self.sim_time = simulated;
        self.loops.push(simulated / wall);
    }

    /// Prints the platform's line; returns its run loop's (median, best) speed.
    fn report(&mut self) -> (f64, f64) {
        let best = self.loops.iter().copied().fold(0.0, f64::max);
        let loop_ratio = median(&mut self.loops);
        let process_s = median(&mut self.processes);
        println!(
            "{} + {}: pick_and_place, {:.3} s simulated; run loop {loop_ratio:.0}× real time ({:.1} ms), best {best:.0}×; whole process {:.0}× ({:.1} ms)",
            self.manifest_file,
            self.scenario_file,
            self.sim_time,
            self.sim_time / loop_ratio * 1e3,
            self.sim_time / process_s,
            process_s * 1e3
        );
        (loop_ratio, best)
    }
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("repo").to_path_buf();
    let mut melfa = Platform::new("manifests/melfa_rv3sb_pg70.toml", "scenarios/bottle.toml");
    let mut pa10 = Platform::new("manifests/pa10_barrett_jr3.toml", "scenarios/bottle.toml");
    // Alternated, so that a slow spell of the machine falls on both.
    for _ in 0..RUNS {
        melfa.measure(&repo);
        pa10.measure(&repo);
    }
    let (melfa_median, melfa_best) = melfa.report();
    let (pa10_median, pa10_best) = pa10.report();
    // The same run's ratio: the machine's speed (which varies between VMs
    // and sessions by 2× and more) cancels.
    println!(
        "run loop real time, PA-10 over Melfa in this run: {:.2} (medians), {:.2} (best runs)",
        pa10_median / melfa_median,
        pa10_best / melfa_best
    );
}
