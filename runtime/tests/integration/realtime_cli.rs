use std::fs;

use serde_json::Value;

use crate::support::*;

/// The test platform manifest with edits and `append`ed text, in a temporary folder.
fn manifest_with(dir: &std::path::Path, edits: &[(&str, &str)], append: &str) -> std::path::PathBuf {
    let p = test_manifest(dir, edits);
    let text = fs::read_to_string(&p).unwrap();
    fs::write(&p, format!("{text}\n{append}")).unwrap();
    p
}

/// With the misbehaving bundle loaded, and the test sim silent from tick 500
/// (at 500 Hz: the run ends in `hardware_failure`, exit 1, after about one
/// second of simulated time, unless something faults first).
const MISBEHAVING: (&str, &str) = (
    "[[bundle]]\nname = \"eima_common\"",
    "[[bundle]]\nname = \"eima_common\"\n\n[[bundle]]\nname = \"eima_fixture_misbehaving\"",
);
const SHORT: (&str, &str) = ("id = \"testhand.sim\"", "id = \"testhand.sim\"\nattributes = { fail_after_ticks = 500 }");

/// Free-movement states also run `fixture.burn_cpu` (computing `burn_us` µs
/// of CPU time a step) at a priority below the move, which stays in charge.
fn burning_controller(burn_us: u32) -> (&'static str, String) {
    (
        "id = \"common.cartesian_move_to_pose\"\npriority = 10\nattributes = { max_linear_speed = 0.25 }",
        format!(
            "id = \"common.cartesian_move_to_pose\"\npriority = 10\nattributes = {{ max_linear_speed = 0.25 }}\n[[state.controller]]\nid = \"fixture.burn_cpu\"\npriority = 0\nattributes = {{ burn_us = {burn_us} }}"
        ),
    )
}

fn burning_controller_manifest(dir: &std::path::Path, burn_us: u32, budget_us: u32) -> std::path::PathBuf {
    let (from, to) = burning_controller(burn_us);
    manifest_with(dir, &[MISBEHAVING, SHORT, (from, &to)], &format!("[budgets]\ncontroller_us = {budget_us}\n"))
}

fn run(manifest: &std::path::Path, action: &str, extra: &[&str]) -> (i32, Value, String) {
    let out: Run = eima()
        .arg("run")
        .arg("--manifest")
        .arg(manifest)
        .arg(repo().join(action))
        .arg("--json")
        .args(extra)
        .output()
        .unwrap()
        .into();
    assert!(!out.stderr.contains("panicked at runtime"), "{}", out.stderr);
    let json: Value = serde_json::from_str(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: stdout {:?}\nstderr {}", out.stdout, out.stderr));
    (out.code, json, out.stderr)
}

/// The µs a budget fault says the call took.
fn took_us(reason: &str) -> u64 {
    let rest = reason.split("(took ").nth(1).unwrap_or_else(|| panic!("{reason}"));
    rest.trim_end_matches(" µs)").parse().unwrap_or_else(|e| panic!("{e}: {reason}"))
}

// --- per-call time budgets in thread CPU time ---

/// A controller that computes for 1000 µs of CPU time a step, against a
/// budget of 200 µs: a fault on its first step, a safe stop, exit 70.
#[test]
fn a_controller_over_its_cpu_budget_is_a_fault() {
    let dir = tempfile::tempdir().unwrap();
    let m = burning_controller_manifest(dir.path(), 1000, 200);
    let (code, report, stderr) = run(&m, "actions/grasp_lift.xml", &["--clock", "realtime"]);
    assert_eq!(code, 70, "{report:#}\n{stderr}");
    assert_eq!(report["result"], "fault");
    assert_eq!(report["final_state"], "approach");
    let fault = &report["fault"];
    assert_eq!(fault["component"], "fixture.burn_cpu", "{fault}");
    assert_eq!(fault["during"], "step", "{fault}");
    let reason = fault["reason"].as_str().unwrap();
    assert!(reason.starts_with("exceeded its budget of 200 µs of CPU time (took "), "{reason}");
    // CPU time, not wall time: at least what the fixture computed.
    assert!(took_us(reason) >= 1000, "{reason}");
    // On its first step: the run stopped at once.
    assert!(report["ticks"].as_u64().unwrap() < 5, "{report:#}");
}

/// The same, in the text report.
#[test]
fn a_budget_fault_is_named_in_the_text_report() {
    let dir = tempfile::tempdir().unwrap();
    let m = burning_controller_manifest(dir.path(), 1000, 200);
    let out: Run = eima()
        .args(["run", "--clock", "realtime", "--manifest"])
        .arg(&m)
        .arg(repo().join("actions/grasp_lift.xml"))
        .output()
        .unwrap()
        .into();
    assert_eq!(out.code, 70, "{}\n{}", out.stdout, out.stderr);
    assert!(
        out.stdout.contains("fault: `fixture.burn_cpu` (bundle eima_fixture_misbehaving) in `step`: exceeded its budget of 200 µs of CPU time (took "),
        "{}",
        out.stdout
    );
    assert!(out.stdout.contains("safe stop"), "{}", out.stdout);
}

/// A generous budget (50 ms for a step computing 100 µs) never trips: the run
/// goes on to its end (here the hardware failure the test sim is set up
/// for), and measuring allocates nothing on the tick.
#[test]
fn a_controller_within_a_generous_budget_runs_on() {
    let dir = tempfile::tempdir().unwrap();
    let m = burning_controller_manifest(dir.path(), 100, 50_000);
    let (code, report, stderr) = run(&m, "actions/grasp_lift.xml", &["--clock", "realtime"]);
    assert_eq!(code, 1, "{report:#}\n{stderr}");
    assert_eq!(report["result"], "failure");
    assert!(report.get("fault").is_none(), "{report:#}");
    let last = report["states"].as_array().unwrap().last().unwrap().clone();
    assert_eq!(last["via"], serde_json::json!(["hardware_failure"]), "{report:#}");
    // Many steps within the budget (a starved driver thread on a loaded
    // machine may end the run a little early, by the same hardware failure).
    assert!(report["ticks"].as_u64().unwrap() > 50, "{report:#}");
    let a = &report["tick_allocations"];
    assert_eq!(a["runtime"], 0, "{a}");
    for (name, n) in a["bundles"].as_object().unwrap() {
        assert_eq!(n, 0, "bundle {name} allocated on the tick");
    }
}

/// The lockstep clock has no wall-clock budget: the same manifest that
/// faults in realtime runs to its end.
#[test]
fn lockstep_ignores_budgets() {
    let dir = tempfile::tempdir().unwrap();
    let m = burning_controller_manifest(dir.path(), 1000, 200);
    let (code, report, stderr) = run(&m, "actions/grasp_lift.xml", &[]);
    assert_eq!(code, 1, "{report:#}\n{stderr}");
    assert!(report.get("fault").is_none(), "{report:#}");
    assert_eq!(report["tick_allocations"]["runtime"], 0);
}

/// A condition over its budget (`condition_us`) is a fault in `check`.
#[test]
fn a_condition_over_its_cpu_budget_is_a_fault() {
    let dir = tempfile::tempdir().unwrap();
    let m = manifest_with(
        dir.path(),
        &[
            MISBEHAVING,
            SHORT,
            (
                "[[property.collision.condition]]\nid = \"testhand.force_above\"\nattributes = { threshold = 150.0 }",
                "[[property.collision.condition]]\nid = \"fixture.burn_cpu_check\"\nattributes = { burn_us = 1000 }",
            ),
        ],
        "[budgets]\ncontroller_us = 50000\ncondition_us = 300\n",
    );
    let (code, report, stderr) = run(&m, "actions/pick_and_place.xml", &["--clock", "realtime"]);
    assert_eq!(code, 70, "{report:#}\n{stderr}");
    let fault = &report["fault"];
    assert_eq!(fault["component"], "fixture.burn_cpu_check", "{fault}");
    assert_eq!(fault["during"], "check", "{fault}");
    let reason = fault["reason"].as_str().unwrap();
    assert!(reason.starts_with("exceeded its budget of 300 µs of CPU time"), "{reason}");
    assert!(took_us(reason) >= 1000, "{reason}");
}

/// A driver over its budget (`driver_us`), measured on its own thread, is a
/// fault in the call that overran.
#[test]
fn a_driver_over_its_cpu_budget_is_a_fault() {
    let dir = tempfile::tempdir().unwrap();
    let m = manifest_with(
        dir.path(),
        &[
            MISBEHAVING,
            (
                "id = \"testhand.sim\"",
                "id = \"testhand.sim\"\nattributes = { fail_after_ticks = 500 }\n\n[[driver]]\nid = \"fixture.burn_cpu_driver\"\nattributes = { burn_us = 1000 }",
            ),
        ],
        "[budgets]\ndriver_us = 250\n",
    );
    let (code, report, stderr) = run(&m, "actions/grasp_lift.xml", &["--clock", "realtime"]);
    assert_eq!(code, 70, "{report:#}\n{stderr}");
    let fault = &report["fault"];
    assert_eq!(fault["component"], "fixture.burn_cpu_driver", "{fault}");
    assert_eq!(fault["during"], "advance", "{fault}");
    let reason = fault["reason"].as_str().unwrap();
    assert!(reason.starts_with("exceeded its budget of 250 µs of CPU time"), "{reason}");
    assert!(took_us(reason) >= 1000, "{reason}");
}

/// A bad `[budgets]` table is refused before anything runs: exit 78, each
/// problem with its TOML path and line.
#[test]
fn a_bad_budget_is_refused_with_its_path_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let m = manifest_with(dir.path(), &[], "[budgets]\ncontroller_us = 0\ndriver_us = nan\nstep_us = 5\n");
    let lines = fs::read_to_string(&m).unwrap().lines().count();
    let out: Run =
        eima().args(["run", "--manifest"]).arg(&m).arg(repo().join("actions/grasp_lift.xml")).output().unwrap().into();
    assert_eq!(out.code, 78, "{}", out.stderr);
    for (line, path) in
        [(lines - 2, "budgets.controller_us"), (lines - 1, "budgets.driver_us"), (lines, "budgets.step_us")]
    {
        assert!(out.stderr.contains(&format!(":{line}:")), "line {line} in {}", out.stderr);
        assert!(out.stderr.contains(&format!("`{path}`")), "{path} in {}", out.stderr);
    }
    assert!(out.stderr.contains("0 µs is outside [1, 100000] µs"), "{}", out.stderr);
}

// --- the status view and the logs ---

/// Off a terminal (here stderr and stdout are pipes) a realtime run draws no
/// status line: no `\r`, no terminal escapes, anywhere.
#[test]
fn a_realtime_run_off_a_terminal_draws_no_status_line() {
    let dir = tempfile::tempdir().unwrap();
    let m = manifest_with(dir.path(), &[SHORT], "");
    let out: Run = eima()
        .args(["run", "--clock", "realtime", "--manifest"])
        .arg(&m)
        .arg(repo().join("actions/grasp_lift.xml"))
        .output()
        .unwrap()
        .into();
    assert_eq!(out.code, 1, "{}\n{}", out.stdout, out.stderr);
    assert!(out.stdout.contains("realtime at 500 Hz"), "{}", out.stdout);
    for text in [&out.stdout, &out.stderr] {
        assert!(!text.contains('\r') && !text.contains('\x1b'), "{text:?}");
    }
}

/// On a terminal (a pseudo-terminal from Python's `pty`, which every
/// machine the tests run on has) the status line is redrawn in place and
/// cleared before the result.
#[test]
fn a_realtime_run_on_a_terminal_draws_its_status_line() {
    let dir = tempfile::tempdir().unwrap();
    let m = manifest_with(dir.path(), &[SHORT], "");
    let report = dir.path().join("report.json");
    // The child's stdout and stderr are the pseudo-terminal; pty.spawn
    // copies what it writes to our stdout and gives its wait status.
    const SCRIPT: &str = "import os, pty, sys\nsys.exit(os.waitstatus_to_exitcode(pty.spawn(sys.argv[1:])))";
    let out = python()
        .args(["-c", SCRIPT, env!("CARGO_BIN_EXE_eima"), "run", "--clock", "realtime", "--manifest"])
        .arg(&m)
        .arg(repo().join("actions/grasp_lift.xml"))
        .arg("--report")
        .arg(&report)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{text:?}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("\rtest_platform  state approach  t="), "{text:?}");
    assert!(text.contains("overruns "), "{text:?}");
    // Cleared, then the result.
    let clear = text.rfind("\r\x1b[K").unwrap_or_else(|| panic!("{text:?}"));
    assert!(text[clear..].contains("test_platform: failure in `fail_end`"), "{text:?}");
    // The view costs the tick no allocation.
    let report: Value = serde_json::from_str(&fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(report["tick_allocations"]["runtime"], 0, "{report:#}");
}

/// `-v` logs the run (info) on stderr, `-vv` each state entered (debug),
/// none of it coloured off a terminal; without `-v` there is none of it.
#[test]
fn verbose_runs_log_on_stderr() {
    let dir = tempfile::tempdir().unwrap();
    let m = manifest_with(dir.path(), &[], "");
    let run_v = |v: Option<&str>| -> Run {
        let mut c = eima();
        c.arg("run");
        if let Some(v) = v {
            c.arg(v);
        }
        c.arg("--manifest").arg(&m).arg(repo().join("actions/grasp_lift.xml")).output().unwrap().into()
    };
    let quiet = run_v(None);
    assert_eq!(quiet.code, 0, "{}", quiet.stderr);
    assert!(!quiet.stderr.contains("INFO"), "{}", quiet.stderr);
    let info = run_v(Some("-v"));
    assert_eq!(info.code, 0, "{}", info.stderr);
    assert!(info.stderr.contains("INFO"), "{}", info.stderr);
    assert!(info.stderr.contains("running `grasp_and_lift` on `test_platform`"), "{}", info.stderr);
    assert!(info.stderr.contains("bundle `eima_common` from "), "{}", info.stderr);
    assert!(info.stderr.contains("success in `success_end` after"), "{}", info.stderr);
    assert!(!info.stderr.contains("DEBUG") && !info.stderr.contains('\x1b'), "{}", info.stderr);
    let debug = run_v(Some("-vv"));
    assert!(debug.stderr.contains("DEBUG"), "{}", debug.stderr);
    assert!(debug.stderr.contains("entered `grasp_object` at "), "{}", debug.stderr);
    // The report on stdout is the same.
    assert_eq!(quiet.stdout, info.stdout);
}

/// Regression: on a loaded 2-core machine, plain realtime runs sometimes
/// ended in `hardware_failure`: staleness was judged in the control
/// thread's time, so a driver thread the machine did not schedule for a
/// while looked like a dead link. Judged in the driver's own time, a driver
/// that stalls 100 ms now and then (longer than three of its 20 ms periods)
/// is no dead link; one that really goes silent still is.
#[test]
fn a_driver_thread_the_machine_did_not_schedule_is_not_a_dead_link() {
    let dir = tempfile::tempdir().unwrap();
    let paused = "id = \"testhand.sim\"\nattributes = { pause_every_ticks = 400, pause_ms = 100 }";
    let m = manifest_with(dir.path(), &[("id = \"testhand.sim\"", paused)], "");
    let r: Run = eima()
        .args(["run", "--clock", "realtime", "--json", "--manifest"])
        .arg(&m)
        .arg(repo().join("actions/grasp_lift.xml"))
        .output()
        .unwrap()
        .into();
    let report: Value = serde_json::from_str(&r.stdout).unwrap_or_else(|e| panic!("{e}: {}", r.stderr));
    assert_eq!(r.code, 0, "{report:#}\n{}", r.stderr);
    assert_eq!(report["result"], "success", "{report:#}");
}
