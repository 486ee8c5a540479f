use std::{
    fs,
    path::{Path, PathBuf},
};

use serde_json::Value;

use crate::support::*;

const MELFA: &str = "manifests/melfa_rv3sb_pg70.toml";
const PANDA: &str = "manifests/franka_panda.toml";

/// `eima sweep` of `actions/grasp_lift.xml` on the bottle over `vary`, on
/// `manifests`, into `out`, with `extra` arguments.
fn sweep(manifests: &[&str], vary: &[&str], out: &Path, extra: &[&str]) -> Run {
    let mut cmd = eima();
    cmd.arg("sweep");
    for m in manifests {
        cmd.arg("--manifest").arg(repo().join(m));
    }
    cmd.arg(repo().join("actions/grasp_lift.xml")).arg("--scenario").arg(repo().join("scenarios/bottle.toml"));
    for v in vary {
        cmd.args(["--vary", v]);
    }
    let r: Run = cmd.arg("-o").arg(out).args(extra).output().unwrap().into();
    // (A plugin's contained panic is reported; eima's own would name its source.)
    assert!(!r.stderr.contains("panicked at runtime/"), "{}", r.stderr);
    r
}

/// The bottle scenario with the row's factors applied as the sweep
/// documents them: the mass scaled, the static friction set and the
/// kinetic kept at the scenario's ratio (0.45 / 0.6).
fn scenario_of(row: &Value, dir: &Path) -> PathBuf {
    let text = fs::read_to_string(repo().join("scenarios/bottle.toml")).unwrap();
    let (mass, friction) = (row["mass"].as_f64().unwrap(), row["friction"].as_f64().unwrap());
    let text = text
        .replace("mass = 0.5", &format!("mass = {:?}", 0.5 * mass))
        .replace("static_friction = 0.6", &format!("static_friction = {friction:?}"))
        .replace("kinetic_friction = 0.45", &format!("kinetic_friction = {:?}", friction * (0.45 / 0.6)));
    assert!(text.contains(&format!("static_friction = {friction:?}")), "the bottle scenario changed");
    let path = dir.join(format!("m{mass}-f{friction}.toml"));
    fs::write(&path, text).unwrap();
    path
}

/// Each row of a sweep is what `eima run` gives in the row's world: the
/// same result, final state, via and simulated time; a failure's latency
/// is the time from the lift's start (`lift_object`) to the failure state
/// in that run's own report. Across 1× to 3× the believed mass the grid
/// holds both outcomes; the map has one panel per platform.
#[test]
fn each_row_of_a_sweep_is_what_eima_run_gives_in_that_world() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let r = sweep(&[MELFA, PANDA], &["mass=1..3:2", "friction=0.4..0.8:2"], &out, &[]);
    assert_eq!(r.code, 0, "{}\n{}", r.stdout, r.stderr);
    assert!(r.stdout.contains("8 runs"), "{}", r.stdout);
    let rows: Vec<Value> = serde_json::from_str(&fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    let csv = fs::read_to_string(out.join("sweep.csv")).unwrap();
    assert_eq!((rows.len(), csv.lines().count()), (8, 9), "{csv}");
    for row in &rows {
        let manifest = if row["platform"] == "franka_panda" { PANDA } else { MELFA };
        let (run, report) =
            run_json(&repo().join(manifest), "actions/grasp_lift.xml", Some(&scenario_of(row, dir.path())));
        assert_eq!(row["outcome"], report["result"], "{row}\n{}", run.stderr);
        assert_eq!(row["final_state"], report["final_state"], "{row}");
        assert_eq!(row["sim_time_s"], report["sim_time_s"], "{row}");
        let states = report["states"].as_array().unwrap();
        assert_eq!(row["via"], states.last().unwrap()["via"], "{row}");
        let entered = |name: &str| states.iter().find(|s| s["name"] == name).map(|s| s["entered_at"].as_f64().unwrap());
        if row["outcome"] == "failure" {
            let latency = entered(row["final_state"].as_str().unwrap()).unwrap() - entered("lift_object").unwrap();
            assert!((row["detection_latency_s"].as_f64().unwrap() - latency).abs() < 1e-9, "{row}");
            assert!(row["lag_mm"].as_f64().is_some_and(|l| l >= 0.0), "{row}");
        } else {
            assert!(row["detection_latency_s"].is_null() && row["lag_mm"].is_null(), "{row}");
        }
    }
    for outcome in ["success", "failure"] {
        assert!(rows.iter().any(|r| r["outcome"] == outcome), "no {outcome} in {csv}");
    }
    let svg = fs::read_to_string(out.join("map.svg")).unwrap();
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let texts: Vec<&str> = doc.descendants().filter(|n| n.has_tag_name("text")).filter_map(|n| n.text()).collect();
    for title in ["melfa_rv3sb_pg70", "franka_panda", "1.5×", "3×"] {
        assert!(texts.iter().any(|t| t.trim() == title), "the map lacks {title:?}: {texts:?}");
    }
}

/// Regression: the rows are the runs', not the workers'. One thread, two
/// threads and two `eima run` processes write the same sweep.csv, byte for
/// byte, and each seed its own row.
#[test]
fn threads_processes_and_any_number_of_jobs_write_the_same_rows() {
    let dir = tempfile::tempdir().unwrap();
    let vary = ["mass=0.5..3:2", "friction=0.6..0.6:1"];
    let mut csvs = Vec::new();
    for (k, extra) in [
        ["--jobs", "1", "--workers", "threads"],
        ["--jobs", "2", "--workers", "threads"],
        ["--jobs", "2", "--workers", "processes"],
    ]
    .iter()
    .enumerate()
    {
        let out = dir.path().join(k.to_string());
        let r = sweep(&[PANDA], &vary, &out, &[extra.as_slice(), &["--seeds", "2"]].concat());
        assert_eq!(r.code, 0, "{extra:?}: {}", r.stderr);
        csvs.push(fs::read_to_string(out.join("sweep.csv")).unwrap());
        let left: Vec<_> = fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(left.len(), 3, "{extra:?}: only the three outputs are left: {left:?}");
    }
    assert_eq!(csvs[0], csvs[1]);
    assert_eq!(csvs[0], csvs[2]);
    let seeds: Vec<&str> = csvs[0].lines().skip(1).map(|l| l.split(',').nth(3).unwrap()).collect();
    assert_eq!(seeds, ["1", "2", "1", "2"], "{}", csvs[0]);
}

/// Bad sweeps are refused with exit 2 before any run, and nothing is
/// written: an unknown key (with the closest one), an empty range, no
/// seed, and more than 100,000 runs without `--yes`.
#[test]
fn a_bad_sweep_is_refused_with_exit_2_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let cases: [(&[&str], &[&str], &str); 5] = [
        (&["frction=0.2..1:3"], &[], "did you mean `friction`?"),
        (&["mass=2..1:3"], &[], "empty range"),
        (&["mass=1..2:0"], &[], "empty range"),
        (&["mass=1..2:3"], &["--seeds", "0"], "--seeds"),
        (&["mass=1..2:1000", "friction=0.2..1:101"], &[], "add --yes"),
    ];
    for (vary, extra, needle) in cases {
        let r = sweep(&[MELFA], vary, &out, extra);
        assert_eq!(r.code, 2, "{vary:?}: {}", r.stderr);
        assert!(r.stderr.contains(needle), "{vary:?}: {}", r.stderr);
        assert!(!out.exists(), "{vary:?}: wrote {}", out.display());
    }
}

/// `eima run --poses`, which the sweep's lag is measured from: at each
/// state's first entry, the tool's and the objects' positions. The bottle
/// stands where the scenario puts it until the grasp, and from the lift to
/// the release it moves with the tool (the Melfa's rigid pads, the Panda's
/// 0.5 mm sag under its weight).
#[test]
fn the_reports_poses_follow_the_bottle_from_the_lift_to_the_release() {
    for manifest in [MELFA, PANDA] {
        let r: Run = eima()
            .args(["run", "--json", "--poses", "--manifest"])
            .arg(repo().join(manifest))
            .arg(repo().join("actions/pick_and_place.xml"))
            .arg("--scenario")
            .arg(repo().join("scenarios/bottle.toml"))
            .output()
            .unwrap()
            .into();
        assert_eq!(r.code, 0, "{}", r.stderr);
        let report: Value = serde_json::from_str(&r.stdout).unwrap();
        let poses = report["state_poses"].as_array().unwrap();
        let at = |state: &str, what: &str| -> [f64; 3] {
            let p = poses.iter().find(|p| p["state"] == state).unwrap_or_else(|| panic!("{manifest}: no {state}"));
            let v = if what == "tool" { &p["tool"] } else { &p["objects"][0]["position"] };
            std::array::from_fn(|k| v[k].as_f64().unwrap())
        };
        assert_eq!(at("grasp", "bottle"), [0.45, 0.0, 0.08], "{manifest}: the bottle stood still");
        let moved = |what: &str| -> [f64; 3] {
            let (a, b) = (at("lift_and_move", what), at("release", what));
            std::array::from_fn(|k| b[k] - a[k])
        };
        let (tool, bottle) = (moved("tool"), moved("bottle"));
        assert!((tool[1] - 0.2).abs() < 0.005, "{manifest}: the tool went 0.2 m aside: {tool:?}");
        for k in 0..3 {
            assert!((tool[k] - bottle[k]).abs() < 1e-3, "{manifest}: tool {tool:?}, bottle {bottle:?}");
        }
    }
}

/// On a terminal (a pseudo-terminal from Python's `pty`) the sweep draws
/// its progress bar in place and clears it before the summary; off one
/// (the other tests' pipes) it draws nothing.
#[test]
fn a_sweep_on_a_terminal_draws_its_progress_bar_and_off_one_nothing() {
    let dir = tempfile::tempdir().unwrap();
    const SCRIPT: &str = "import os, pty, sys\nsys.exit(os.waitstatus_to_exitcode(pty.spawn(sys.argv[1:])))";
    let out = python()
        .args(["-c", SCRIPT, env!("CARGO_BIN_EXE_eima"), "sweep", "--manifest"])
        .arg(repo().join(PANDA))
        .arg(repo().join("actions/grasp_lift.xml"))
        .arg("--scenario")
        .arg(repo().join("scenarios/bottle.toml"))
        .args(["--vary", "mass=1..2:2", "-o"])
        .arg(dir.path().join("tty"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{text:?}");
    assert!(text.contains("\r[") && text.contains(" runs/s, "), "{text:?}");
    let clear = text.rfind("\r\x1b[K").unwrap_or_else(|| panic!("{text:?}"));
    assert!(text[clear..].contains("2 runs in "), "{text:?}");
    let piped = sweep(&[PANDA], &["mass=1..2:2"], &dir.path().join("pipe"), &[]);
    assert_eq!(piped.code, 0, "{}", piped.stderr);
    assert!(!piped.stderr.contains('\r') && !piped.stdout.contains('\r'), "{:?}", piped.stderr);
}

/// A run that faults is a row, not the end of the sweep: each run of a
/// platform whose controller panics gives a `fault` row naming it, in
/// threads and in processes alike, and the sweep exits 70 with every row
/// written.
#[test]
fn a_run_that_faults_is_a_fault_row_and_the_sweep_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let panic = "id = \"fixture.panic_in_step\"\npriority = 0\nattributes = { after = 3 }";
    let m = with_fixture(dir.path(), MELFA, "movement = \"free\"", panic, "");
    for workers in ["threads", "processes"] {
        let out = dir.path().join(workers);
        let r = sweep(&[m.to_str().unwrap()], &["mass=1..2:2"], &out, &["--workers", workers]);
        assert_eq!(r.code, 70, "{workers}: {}\n{}", r.stdout, r.stderr);
        let rows: Vec<Value> = serde_json::from_str(&fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
        assert_eq!(rows.len(), 2, "{workers}");
        for row in rows {
            assert_eq!(row["outcome"], "fault", "{workers}: {row}");
            assert!(row["fault"].as_str().unwrap().contains("fixture.panic_in_step"), "{workers}: {row}");
        }
    }
}

/// Regression (review): a plugin call that never returns leaves a thread
/// stuck in this process. The sweep starts no further run, writes the rows
/// of the runs done, and says to sweep the rest with processes (exit 70).
#[test]
fn a_stuck_run_ends_a_threaded_sweep_with_the_rows_done() {
    let dir = tempfile::tempdir().unwrap();
    let m = crate::support::hanging(dir.path(), "");
    let out = dir.path().join("out");
    let r = sweep(&[m.to_str().unwrap()], &["mass=1..3:3"], &out, &["--jobs", "1"]);
    assert_eq!(r.code, 70, "{}\n{}", r.stdout, r.stderr);
    assert!(r.stderr.contains("stuck") && r.stderr.contains("--workers processes"), "{}", r.stderr);
    assert!(r.stderr.contains("1 of 3 runs done"), "{}", r.stderr);
    let csv = fs::read_to_string(out.join("sweep.csv")).unwrap();
    assert_eq!(csv.lines().count(), 2, "the one run done: {csv}");
}

/// One factor, `position.x`: the bottle moved along x by each offset (the
/// report's poses at the grasp say where it stood), and the map's y axis is
/// the seed, one row of cells per seed.
#[test]
fn a_position_sweep_moves_the_object_and_maps_over_the_seeds() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let r = sweep(&[MELFA], &["position.x=-0.01..0.01:2"], &out, &["--seeds", "2"]);
    assert_eq!(r.code, 0, "{}\n{}", r.stdout, r.stderr);
    let rows: Vec<Value> = serde_json::from_str(&fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    let offsets: Vec<f64> = rows.iter().map(|r| r["position.x"].as_f64().unwrap()).collect();
    assert_eq!(offsets, [-0.01, -0.01, 0.01, 0.01]);
    // The same worlds through `eima run --poses`: the bottle stands at 0.45 + the offset.
    for (row, offset) in rows.iter().zip(&offsets) {
        let text = fs::read_to_string(repo().join("scenarios/bottle.toml")).unwrap();
        let moved =
            text.replace("position = [0.45, 0.0, 0.08]", &format!("position = [{:?}, 0.0, 0.08]", 0.45 + offset));
        let moved = moved.replace("seed = 1", &format!("seed = {}", row["seed"]));
        assert_ne!(moved, text, "the bottle scenario changed");
        let s = dir.path().join("moved.toml");
        fs::write(&s, moved).unwrap();
        let report: Value = serde_json::from_slice(
            &eima()
                .args(["run", "--json", "--poses", "--manifest"])
                .arg(repo().join(MELFA))
                .arg(repo().join("actions/grasp_lift.xml"))
                .arg("--scenario")
                .arg(&s)
                .output()
                .unwrap()
                .stdout,
        )
        .unwrap();
        assert_eq!(row["outcome"], report["result"], "{row}");
        let grasp = report["state_poses"].as_array().unwrap().iter().find(|p| p["state"] == "grasp_object").unwrap();
        let x = grasp["objects"][0]["position"][0].as_f64().unwrap();
        assert!((x - (0.45 + offset)).abs() < 1e-12, "{row}: the bottle stood at x = {x}");
    }
    let svg = fs::read_to_string(out.join("map.svg")).unwrap();
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let texts: Vec<&str> = doc.descendants().filter(|n| n.has_tag_name("text")).filter_map(|n| n.text()).collect();
    assert!(texts.iter().any(|t| t.trim() == "seed"), "the y axis is the seed: {texts:?}");
}
