//! Lockstep simulation speed of each platform: simulated time over wall
//! time for the paper's ~10–15 s pick-and-place, measured in one run.
//!
//! - **run loop**: `Prepared::run` only (the ticks: sensors, conditions,
//!   controllers, arbitrator, safety filter, the platform's physics);
//!   bundle loading, parsing and translation excluded; median and best of
//!   11 runs;
//! - **whole process**: the built `eima run` from exec to exit (loading,
//!   parsing, translating, running, the report), median of 11 runs.
//!
//! The two platforms' runs alternate, so that a slow spell of a shared
//! machine falls on both. The target (platform issues): the run loop ≥ 500×
//! real time. The last line gives the two platforms' ratio in the same run.
//! Run with `cargo bench -p eima-runtime --bench platform_speed`.

use std::{path::Path, process::Command, time::Instant};

use eima_runtime::{
    Manifest, Registry, SearchPath,
    action::{ActionOptions, check_file},
    exec::{RunOptions, prepare},
    scenario::Scenario,
    translate::translate,
};

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Runs of each kind (run loop, whole process) per platform.
const RUNS: usize = 11;

/// One platform, loaded and translated once.
struct Platform {
    manifest_file: &'static str,
    scenario_file: &'static str,
    manifest: Manifest,
    registry: Registry,
    machine: eima_runtime::translate::EmbodiedMachine,
    scenario: Scenario,
    /// Run-loop speeds (× real time) and whole-process wall times (s).
    loops: Vec<f64>,
    processes: Vec<f64>,
    sim_time: f64,
    result: String,
}

impl Platform {
    fn new(repo: &Path, manifest_file: &'static str, scenario_file: &'static str) -> Self {
        let manifest = Manifest::from_path(&repo.join(manifest_file)).expect("manifest");
        let exe = std::env::current_exe().expect("exe");
        let search = SearchPath::with(None, &manifest.dir, Some(exe));
        let registry = Registry::load(&manifest.bundles, &search).expect("bundles");
        let checked = check_file(&repo.join(ACTION), &ActionOptions::default()).expect("action");
        let machine = translate(checked.machine.as_ref().expect("valid"), &checked.source, &manifest, &registry)
            .expect("translates");
        let scenario = Scenario::from_path(&repo.join(scenario_file), &machine.world).expect("scenario");
        Platform {
            manifest_file,
            scenario_file,
            manifest,
            registry,
            machine,
            scenario,
            loops: Vec::new(),
            processes: Vec::new(),
            sim_time: 0.0,
            result: String::new(),
        }
    }

    /// One run of the run loop alone, and one whole `eima run` process.
    fn measure(&mut self, repo: &Path) {
        let mut prepared = prepare(&self.machine, &self.manifest, &self.registry).expect("prepare");
        prepared.use_scenario(&self.scenario);
        let t0 = Instant::now();
        let report = prepared.run(&RunOptions::default());
        let wall = t0.elapsed().as_secs_f64();
        self.sim_time = report.sim_time_s;
        self.result = format!("{:?} in {}", report.result, report.final_state);
        self.loops.push(self.sim_time / wall);

        let t0 = Instant::now();
        let out = Command::new(env!("CARGO_BIN_EXE_eima"))
            .args(["run", "--manifest"])
            .arg(repo.join(self.manifest_file))
            .arg(repo.join(ACTION))
            .arg("--scenario")
            .arg(repo.join(self.scenario_file))
            .output()
            .expect("eima runs");
        self.processes.push(t0.elapsed().as_secs_f64());
        assert!(out.status.code().is_some(), "eima exited by a signal");
    }

    /// Prints the platform's line; returns its run loop's (median, best) speed.
    fn report(&mut self) -> (f64, f64) {
        let best = self.loops.iter().copied().fold(0.0, f64::max);
        let loop_ratio = median(&mut self.loops);
        let process_s = median(&mut self.processes);
        println!(
            "{} + {}: pick_and_place {}, {:.3} s simulated; run loop {loop_ratio:.0}× real time, best {best:.0}× \
             (target ≥ 500×: {}); whole process {:.0}× ({:.1} ms)",
            self.manifest_file,
            self.scenario_file,
            self.result,
            self.sim_time,
            if loop_ratio >= 500.0 { "met" } else { "NOT met" },
            self.sim_time / process_s,
            process_s * 1e3
        );
        (loop_ratio, best)
    }
}

const ACTION: &str = "actions/pick_and_place.xml";

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("repo").to_path_buf();
    let mut melfa = Platform::new(&repo, "manifests/melfa_rv3sb_pg70.toml", "scenarios/bottle.toml");
    let mut pa10 = Platform::new(&repo, "manifests/pa10_barrett_jr3.toml", "scenarios/bottle.toml");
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
