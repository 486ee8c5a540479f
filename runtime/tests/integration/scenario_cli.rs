use std::{
    fs,
    path::{Path, PathBuf},
};

use serde_json::Value;

use crate::support::*;

/// The test platform manifest, as it is.
fn test_manifest() -> PathBuf {
    repo().join("tests/fixtures/manifests/test_platform.toml")
}

/// Writes `text` as a scenario file in `dir`.
fn scenario(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    fs::write(&p, text).unwrap();
    p
}

/// `eima run --manifest (test platform) ACTION --scenario S --json [extra…]`.
fn run_with(action: &str, scenario: &Path, extra: &[&std::ffi::OsStr]) -> Run {
    eima()
        .arg("run")
        .arg("--manifest")
        .arg(test_manifest())
        .arg(repo().join(action))
        .arg("--scenario")
        .arg(scenario)
        .arg("--json")
        .args(extra)
        .output()
        .unwrap()
        .into()
}

fn report(r: &Run) -> Value {
    assert!(!r.stderr.contains("panicked"), "{}", r.stderr);
    serde_json::from_str(&r.stdout).unwrap_or_else(|e| panic!("{e}: stdout {:?}\nstderr {}", r.stdout, r.stderr))
}

fn last_two(report: &Value) -> (Value, Value) {
    let visits = report["states"].as_array().unwrap();
    (visits[visits.len() - 2].clone(), visits[visits.len() - 1].clone())
}

const BOTTLE: &str = "[[object]]\nname = \"bottle\"\nshape = \"cylinder\"\nsize = [0.05, 0.05, 0.16]\n";

/// The test hand grips with a force from the believed mass (0.5 kg) and holds
/// while 2 μ F ≥ m g: a true mass three times the belief slips during the
/// lift, the force sensing fires `grasp_lost`, exit 1. The same action
/// without the scenario succeeds.
#[test]
fn a_scenario_much_heavier_than_believed_makes_the_grasp_slip() {
    let dir = tempfile::tempdir().unwrap();
    let s = scenario(dir.path(), "heavy.toml", &format!("seed = 7\n{BOTTLE}mass = 1.5\n"));
    let out = dir.path().join("report.json");
    let r = run_with("actions/grasp_lift.xml", &s, &["--report".as_ref(), out.as_os_str()]);
    let rep = report(&r);
    assert_eq!(r.code, 1, "{rep:#}");
    assert_eq!(rep["result"], "failure");
    let (before, last) = last_two(&rep);
    assert_eq!(last["name"], "fail_end");
    assert_eq!(last["via"], serde_json::json!(["grasp_lost"]));
    assert_eq!(before["name"], "lift_object");
    assert_eq!(rep["scenario"], serde_json::json!({"path": s.display().to_string(), "seed": 7}));
    let written: Value = serde_json::from_str(&fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(written, rep);

    let plain: Run = eima()
        .arg("run")
        .arg("--manifest")
        .arg(test_manifest())
        .arg(repo().join("actions/grasp_lift.xml"))
        .arg("--json")
        .output()
        .unwrap()
        .into();
    assert_eq!(plain.code, 0, "{}", plain.stderr);
    assert!(report(&plain).get("scenario").is_none());
}

/// Within the grip's margin the run succeeds; extra objects and listed
/// obstacles are accepted, and the report names the scenario and its seed.
#[test]
fn a_scenario_within_the_grip_margin_succeeds_and_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let s = scenario(
        dir.path(),
        "ok.toml",
        &format!(
            "{BOTTLE}mass = 0.6\nstatic_friction = 0.7\nkinetic_friction = 0.5\n\
             [[object]]\nname = \"cup\"\nshape = \"box\"\nsize = [0.06, 0.06, 0.1]\nmass = 0.2\nposition = [0.3, 0.3, 0.05]\n\
             [[obstacle]]\nname = \"table\"\nposition = [0.45, 0, -0.01]\nsize = [0.8, 1.2, 0.02]\n"
        ),
    );
    let r = run_with("actions/pick_and_place.xml", &s, &[]);
    let rep = report(&r);
    assert_eq!(r.code, 0, "{rep:#}\n{}", r.stderr);
    assert_eq!(rep["scenario"]["seed"], 1, "the default seed");
    assert!(rep["scenario"]["path"].as_str().unwrap().ends_with("ok.toml"));
}

/// A friction far below nominal slips at the believed mass.
#[test]
fn a_scenario_with_low_friction_slips_at_the_believed_mass() {
    let dir = tempfile::tempdir().unwrap();
    let s = scenario(
        dir.path(),
        "slippery.toml",
        &format!("{BOTTLE}mass = 0.5\nstatic_friction = 0.15\nkinetic_friction = 0.1\n"),
    );
    let r = run_with("actions/grasp_lift.xml", &s, &[]);
    let rep = report(&r);
    assert_eq!(r.code, 1, "{rep:#}");
    assert_eq!(last_two(&rep).1["via"], serde_json::json!(["grasp_lost"]));
}

/// The object is where the scenario puts it, not where the action believes:
/// 3 cm aside, the fingers close on nothing, the grasp never becomes stable
/// and the grasp state times out.
#[test]
fn a_scenario_position_moves_the_object() {
    let dir = tempfile::tempdir().unwrap();
    let s = scenario(dir.path(), "moved.toml", &format!("{BOTTLE}mass = 0.5\nposition = [0.45, 0.03, 0.08]\n"));
    let r = run_with("actions/grasp_lift.xml", &s, &[]);
    let rep = report(&r);
    assert_eq!(r.code, 1, "{rep:#}");
    let (before, last) = last_two(&rep);
    assert_eq!(last["name"], "fail_end");
    assert_eq!(last["via"], serde_json::json!(["timeout"]));
    assert_eq!(before["name"], "grasp_object");
}

/// A bad scenario: exit 78 before anything runs — stderr names the file,
/// line:col and TOML path of every problem and says what to do; no panic,
/// no stdout, and no report or recording file left behind.
#[test]
fn bad_scenarios_are_refused_with_path_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let cases: &[(&str, String, &[&str])] = &[
        (
            "unknown_field.toml",
            format!("{BOTTLE}mass = 0.5\nfricton = 0.6\n"),
            &["unknown_field.toml:6:1: `object[0].fricton`: unknown key `fricton`"],
        ),
        ("nan_mass.toml", format!("{BOTTLE}mass = nan\n"), &["nan_mass.toml:5:8: `object[0].mass`", "not a finite number"]),
        (
            "negative_mass.toml",
            format!("{BOTTLE}mass = -0.5\n"),
            &["negative_mass.toml:5:8: `object[0].mass`: the mass must be more than 0 kg, not -0.5"],
        ),
        (
            "kinetic_above_static.toml",
            format!("{BOTTLE}mass = 0.5\nstatic_friction = 0.4\nkinetic_friction = 0.5\n"),
            &["kinetic_above_static.toml:7:20: `object[0].kinetic_friction`", "0 < kinetic_friction <= static_friction"],
        ),
        (
            "unknown_stands_for.toml",
            "[[object]]\nname = \"salt\"\nstands_for = \"botle\"\nshape = \"box\"\nsize = [0.05, 0.05, 0.1]\nmass = 0.5\n"
                .to_owned(),
            &["unknown_stands_for.toml:3:14: `object[0].stands_for`", "did you mean `bottle`?"],
        ),
        (
            "everything.toml",
            format!("seed = -2\n{BOTTLE}mass = nan\nmas = 1\n"),
            &["everything.toml:1:8: `seed`", "everything.toml:6:8: `object[0].mass`", "everything.toml:7:1: `object[0].mas`"],
        ),
        ("not_toml.toml", "[[object]\n".to_owned(), &["not_toml.toml:1:", "not valid TOML"]),
    ];
    for (name, text, needles) in cases {
        let s = scenario(dir.path(), name, text);
        let out = dir.path().join(format!("{name}.json"));
        let rec = dir.path().join(format!("{name}.mcap"));
        let r = run_with(
            "actions/grasp_lift.xml",
            &s,
            &["--report".as_ref(), out.as_os_str(), "--record".as_ref(), rec.as_os_str()],
        );
        assert_eq!(r.code, 78, "{name}: {}", r.stderr);
        assert!(!r.stderr.contains("panicked"), "{name}: {}", r.stderr);
        assert!(r.stdout.is_empty(), "{name}: {}", r.stdout);
        for n in *needles {
            assert!(r.stderr.contains(n), "{name}: stderr lacks {n:?}:\n{}", r.stderr);
        }
        assert!(r.stderr.contains("run without `--scenario`"), "{name}: no advice:\n{}", r.stderr);
        assert!(!out.exists(), "{name}: a report was written");
        assert!(!rec.exists(), "{name}: a recording was written");
    }
}

#[test]
fn a_missing_scenario_file_is_a_configuration_error() {
    let dir = tempfile::tempdir().unwrap();
    let r = run_with("actions/grasp_lift.xml", &dir.path().join("nowhere.toml"), &[]);
    assert_eq!(r.code, 78, "{}", r.stderr);
    assert!(r.stderr.contains("nowhere.toml: cannot read the scenario"), "{}", r.stderr);
}

/// A recording of a scenario run carries the scenario beside the action and
/// the manifest (read back with the Python `mcap` reader).
#[test]
fn a_recording_attaches_the_scenario() {
    let dir = tempfile::tempdir().unwrap();
    let s = scenario(dir.path(), "heavy.toml", &format!("{BOTTLE}mass = 1.5\n"));
    let rec = dir.path().join("run.mcap");
    let r = run_with("actions/grasp_lift.xml", &s, &["--record".as_ref(), rec.as_os_str()]);
    assert_eq!(r.code, 1, "{}", r.stderr);
    const SCRIPT: &str = "import json, sys\nfrom mcap.reader import make_reader\n\
        with open(sys.argv[1], 'rb') as f:\n    print(json.dumps([a.name for a in make_reader(f).iter_attachments()]))\n";
    let names = python_mcap(SCRIPT, &rec);
    assert_eq!(names, serde_json::json!(["grasp_lift.xml", "test_platform.toml", "heavy.toml"]));
}
