//! Lockstep simulation speed of each platform: simulated time over wall
//! time for the paper's ~10–15 s pick-and-place, measured in one run.
//!
//! - **run loop**: `Prepared::run` only (the ticks: sensors, conditions,
//!   controllers, arbitrator, safety filter, the platform's physics);
//!   bundle loading, parsing and translation excluded; median of 9 runs;
//! - **whole process**: the built `eima run` from exec to exit (loading,
//!   parsing, translating, running, the report), median of 9 runs.
//!
//! The target (platform issues): the run loop ≥ 500× real time. The last
//! line gives the two platforms' ratio in the same run.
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

/// Measures one platform, prints its line and returns its run-loop speed (× real time).
fn platform(repo: &Path, manifest_file: &str, scenario_file: &str) -> f64 {
    let manifest = Manifest::from_path(&repo.join(manifest_file)).expect("manifest");
    let exe = std::env::current_exe().expect("exe");
    let search = SearchPath::with(None, &manifest.dir, Some(exe));
    let registry = Registry::load(&manifest.bundles, &search).expect("bundles");
    let action = repo.join("actions/pick_and_place.xml");
    let checked = check_file(&action, &ActionOptions::default()).expect("action");
    let machine =
        translate(checked.machine.as_ref().expect("valid"), &checked.source, &manifest, &registry).expect("translates");
    let scenario = Scenario::from_path(&repo.join(scenario_file), &machine.world).expect("scenario");

    let mut ratios = Vec::new();
    let mut sim_time = 0.0;
    let mut result = String::new();
    for _ in 0..9 {
        let mut prepared = prepare(&machine, &manifest, &registry).expect("prepare");
        prepared.use_scenario(&scenario);
        let t0 = Instant::now();
        let report = prepared.run(&RunOptions::default());
        let wall = t0.elapsed().as_secs_f64();
        sim_time = report.sim_time_s;
        result = format!("{:?} in {}", report.result, report.final_state);
        ratios.push(sim_time / wall);
    }
    let loop_ratio = median(&mut ratios);

    let mut process = Vec::new();
    for _ in 0..9 {
        let t0 = Instant::now();
        let out = Command::new(env!("CARGO_BIN_EXE_eima"))
            .args(["run", "--manifest"])
            .arg(repo.join(manifest_file))
            .arg(&action)
            .arg("--scenario")
            .arg(repo.join(scenario_file))
            .output()
            .expect("eima runs");
        process.push(t0.elapsed().as_secs_f64());
        assert!(out.status.code().is_some(), "eima exited by a signal");
    }
    let process_s = median(&mut process);
    println!(
        "{manifest_file} + {scenario_file}: pick_and_place {result}, {sim_time:.3} s simulated; \
         run loop {loop_ratio:.0}× real time (target ≥ 500×: {}); whole process {:.0}× ({:.1} ms)",
        if loop_ratio >= 500.0 { "met" } else { "NOT met" },
        sim_time / process_s,
        process_s * 1e3
    );
    loop_ratio
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("repo").to_path_buf();
    let melfa = platform(&repo, "manifests/melfa_rv3sb_pg70.toml", "scenarios/bottle.toml");
    let pa10 = platform(&repo, "manifests/pa10_barrett_jr3.toml", "scenarios/bottle.toml");
    // The same run's ratio: the machine's speed (which varies between VMs
    // and sessions by 2× and more) cancels.
    println!("run loop real time, PA-10 over Melfa in this run: {:.2}", pa10 / melfa);
}
