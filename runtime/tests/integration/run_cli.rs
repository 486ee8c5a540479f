use std::fs;

use serde_json::Value;

use crate::support::*;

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

fn visited(report: &Value) -> Vec<String> {
    report["states"].as_array().unwrap().iter().map(|s| s["name"].as_str().unwrap().to_owned()).collect()
}

/// Both seed actions reach their success end state through every state, in
/// order, translated for and run on the test platform's simulation.
#[test]
fn seed_actions_succeed_visiting_every_state_in_order() {
    let dir = tempfile::tempdir().unwrap();
    let m = test_manifest(dir.path(), &[]);
    for action in ["actions/grasp_lift.xml", "actions/pick_and_place.xml"] {
        let (code, report, stderr) = run(&m, action, &[]);
        assert_eq!(code, 0, "{action}: {report:#}\n{stderr}");
        assert_eq!(report["result"], "success");
        let abs = eima_runtime::action::check_file(&repo().join(action), &Default::default()).unwrap().machine.unwrap();
        let working: Vec<String> = abs.states.iter().filter(|s| !s.ty.is_end()).map(|s| s.name.clone()).collect();
        let states = visited(&report);
        assert_eq!(&states[..states.len() - 1], &working[..], "{action}");
        assert_eq!(
            report["final_state"],
            abs.states.iter().find(|s| s.ty == eima_runtime::action::StateType::Success).unwrap().name
        );
        // Entered and exited in time order, each via the properties of its transition.
        let visits = report["states"].as_array().unwrap();
        let at = |v: &Value, k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k} in {v}"));
        for pair in visits.windows(2) {
            assert!(at(&pair[1], "entered_at") > at(&pair[0], "entered_at"), "{action}: {pair:?}");
            assert_eq!(pair[0]["exited_at"], pair[1]["entered_at"]);
            assert!(pair[1]["via"].as_array().is_some_and(|v| !v.is_empty()));
        }
        let sim_time = report["sim_time_s"].as_f64().unwrap();
        assert!(at(visits.last().unwrap(), "entered_at") <= sim_time, "{action}: {report:#}");
        assert!(sim_time > 1.0);
    }
}

/// A heavier object than believed slips during the lift: the platform's own
/// force sensing fires `grasp_lost` there, the failure end state, exit 1.
#[test]
fn a_heavier_object_than_believed_ends_in_failure() {
    let dir = tempfile::tempdir().unwrap();
    let m = test_manifest(
        dir.path(),
        &[("id = \"testhand.sim\"", "id = \"testhand.sim\"\nattributes = { true_mass = 3.0 }")],
    );
    let (code, report, _) = run(&m, "actions/grasp_lift.xml", &[]);
    assert_eq!(code, 1, "{report:#}");
    assert_eq!(report["result"], "failure");
    let visits = report["states"].as_array().unwrap();
    let last = visits.last().unwrap();
    assert_eq!(last["name"], "fail_end");
    assert_eq!(last["via"], serde_json::json!(["grasp_lost"]));
    assert_eq!(visits[visits.len() - 2]["name"], "lift_object");
}

/// The same lockstep run twice gives byte-identical reports.
#[test]
fn lockstep_runs_are_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let m = test_manifest(dir.path(), &[]);
    let a = dir.path().join("a.json");
    let b = dir.path().join("b.json");
    for out in [&a, &b] {
        let r: Run = eima()
            .arg("run")
            .arg("--manifest")
            .arg(&m)
            .arg(repo().join("actions/pick_and_place.xml"))
            .arg("--report")
            .arg(out)
            .output()
            .unwrap()
            .into();
        assert_eq!(r.code, 0, "{}", r.stderr);
    }
    let (ta, tb) = (fs::read(&a).unwrap(), fs::read(&b).unwrap());
    assert!(!ta.is_empty());
    assert_eq!(ta, tb);
}

/// `eima translate --manifest M ACTION --json`, which must succeed.
fn translate_json(manifest: &std::path::Path, action: &str) -> Run {
    let t: Run = eima()
        .arg("translate")
        .arg("--manifest")
        .arg(manifest)
        .arg(repo().join(action))
        .arg("--json")
        .output()
        .unwrap()
        .into();
    assert_eq!(t.code, 0, "{}", t.stderr);
    t
}

/// A hand-edited embodied machine runs (paper §III-B): translate, edit, run.
#[test]
fn an_embodied_machine_translated_and_edited_runs() {
    let dir = tempfile::tempdir().unwrap();
    let m = test_manifest(dir.path(), &[]);
    let t = translate_json(&m, "actions/grasp_lift.xml");
    let mut machine: Value = serde_json::from_str(&t.stdout).unwrap();
    // Edit: lift higher, by hand.
    let lift = machine["states"].as_array_mut().unwrap().iter_mut().find(|s| s["name"] == "lift_object").unwrap();
    let arm = lift["controllers"].as_array_mut().unwrap().iter_mut().find(|c| c["actuator"] == "arm").unwrap();
    arm["attributes"]["positions"] = serde_json::json!([0.45, 0.0, 0.33]);
    let f = dir.path().join("edited.json");
    fs::write(&f, serde_json::to_string_pretty(&machine).unwrap()).unwrap();
    let r: Run =
        eima().arg("run").arg("--manifest").arg(&m).arg("--embodied").arg(&f).arg("--json").output().unwrap().into();
    assert_eq!(r.code, 0, "{}", r.stderr);
    let report: Value = serde_json::from_str(&r.stdout).unwrap();
    let z = report["final_tool_pose"]["position"][2].as_f64().unwrap();
    assert!((z - 0.33).abs() < 2e-3, "the edited lift height was not used: {z}");
}

/// Regression: an embodied machine run directly skipped translation's
/// check for `[limits]`, and ran with no speed or workspace clamping.
#[test]
fn an_embodied_machine_never_runs_without_the_manifests_safety_limits() {
    let dir = tempfile::tempdir().unwrap();
    let m = test_manifest(dir.path(), &[]);
    let t = translate_json(&m, "actions/grasp_lift.xml");
    let f = dir.path().join("machine.json");
    fs::write(&f, &t.stdout).unwrap();
    let text = fs::read_to_string(&m).unwrap();
    let start = text.find("[limits]").unwrap();
    let end = start + text[start..].find("\n\n").unwrap();
    fs::write(&m, format!("{}{}", &text[..start], &text[end..])).unwrap();
    let r: Run = eima().arg("run").arg("--manifest").arg(&m).arg("--embodied").arg(&f).output().unwrap().into();
    assert_eq!(r.code, 78, "{}", r.stderr);
    assert!(r.stderr.contains("no [limits]") && r.stderr.contains("add [limits]"), "{}", r.stderr);
}

#[test]
fn a_file_that_is_not_an_embodied_machine_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let m = test_manifest(dir.path(), &[]);
    let f = dir.path().join("x.json");
    fs::write(&f, r#"{"format": "something else"}"#).unwrap();
    let r: Run = eima().arg("run").arg("--manifest").arg(&m).arg("--embodied").arg(&f).output().unwrap().into();
    assert_eq!(r.code, 65, "{}", r.stderr);
    assert!(r.stderr.contains("not an embodied machine"), "{}", r.stderr);
}

/// The index of state `name` in an embodied machine.
fn state_index(machine: &Value, name: &str) -> usize {
    machine["states"].as_array().unwrap().iter().position(|s| s["name"] == name).unwrap()
}

/// Runs the embodied machine `machine`, written to a file, on `manifest`.
fn run_embodied(dir: &std::path::Path, manifest: &std::path::Path, machine: &Value) -> Run {
    let f = dir.join("edited.json");
    fs::write(&f, serde_json::to_string_pretty(machine).unwrap()).unwrap();
    eima().arg("run").arg("--manifest").arg(manifest).arg("--embodied").arg(&f).arg("--json").output().unwrap().into()
}

/// Regression: a state type misspelt in a hand-edited embodied machine
/// (`"sucess"`) was taken for a working state; the run idled for an hour of
/// simulated time and exited 1. Now it is refused before anything runs, at
/// the field's JSON Pointer, with the suggestion.
#[test]
fn a_misspelt_state_type_in_an_embodied_machine_is_refused_at_its_pointer() {
    let dir = tempfile::tempdir().unwrap();
    let m = test_manifest(dir.path(), &[]);
    let mut machine: Value = serde_json::from_str(&translate_json(&m, "actions/grasp_lift.xml").stdout).unwrap();
    let i = state_index(&machine, "success_end");
    machine["states"][i]["type"] = "sucess".into();
    let r = run_embodied(dir.path(), &m, &machine);
    assert_eq!(r.code, 65, "{}", r.stderr);
    assert!(r.stdout.is_empty(), "a report was printed: {}", r.stdout);
    let pointer = format!("`/states/{i}/type`: unknown state type `sucess`");
    assert!(r.stderr.contains(&pointer), "{}", r.stderr);
    // At its line and column in the file, with that line shown.
    let text = fs::read_to_string(dir.path().join("edited.json")).unwrap();
    let (line, entry) = text.lines().enumerate().find(|(_, l)| l.contains("\"sucess\"")).unwrap();
    let col = entry.find('"').unwrap() + 1;
    assert!(r.stderr.contains(&format!("edited.json:{}:{col}: {pointer}", line + 1)), "{}", r.stderr);
    assert!(r.stderr.contains(entry.trim()), "the line is drawn: {}", r.stderr);
    assert!(r.stderr.contains("did you mean `success`?"), "{}", r.stderr);
    assert!(!r.stderr.contains("panicked"), "{}", r.stderr);
}

/// Every check `validate` and `translate` make, applied to a hand-edited
/// machine, and every problem reported at once, each at its JSON Pointer.
#[test]
fn every_problem_of_an_embodied_machine_is_reported_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let m = test_manifest(dir.path(), &[]);
    let mut machine: Value = serde_json::from_str(&translate_json(&m, "actions/grasp_lift.xml").stdout).unwrap();
    let grasp = state_index(&machine, "grasp_object");
    let lift = state_index(&machine, "lift_object");
    let approach = state_index(&machine, "approach");
    let states = machine["states"].as_array_mut().unwrap();
    // An unknown property, a transition to nowhere.
    let t = &mut states[grasp]["transitions"][1];
    let cond = t["conditions"].as_array().unwrap().len() - 1;
    t["conditions"][cond]["property"] = "grasp_stabel".into();
    states[lift]["transitions"][1]["destination"] = "sucess_end".into();
    // An attribute beyond its range, a waypoint outside the workspace, an unknown controller.
    let arm = states[approach]["controllers"].as_array().unwrap().iter().position(|c| c["actuator"] == "arm").unwrap();
    states[approach]["controllers"][arm]["attributes"]["max_linear_speed"] = 100.0.into();
    states[approach]["controllers"][arm]["attributes"]["positions"] = serde_json::json!([5.0, 0.0, 0.3]);
    let hand = states[lift]["controllers"].as_array().unwrap().iter().position(|c| c["actuator"] == "hand").unwrap();
    states[lift]["controllers"][hand]["id"] = "testhand.gripp".into();
    machine["extra"] = true.into();

    let r = run_embodied(dir.path(), &m, &machine);
    assert_eq!(r.code, 65, "{}", r.stderr);
    assert!(r.stdout.is_empty(), "{}", r.stdout);
    let expected = [
        format!(
            "`/states/{grasp}/transitions/1/conditions/{cond}/property`: unknown transition property `grasp_stabel`"
        ),
        "did you mean `grasp_stable`?".to_owned(),
        format!("`/states/{lift}/transitions/1/destination`: a transition to `sucess_end`, which is no state"),
        format!("`/states/{approach}/controllers/{arm}/attributes/max_linear_speed`:"),
        format!(
            "`/states/{approach}/controllers/{arm}/attributes/positions`: waypoint 0: state `approach`: waypoint (5.000, 0.000, 0.300) m lies outside the workspace box"
        ),
        format!("`/states/{lift}/controllers/{hand}/id`: no loaded bundle provides a controller `testhand.gripp`"),
        "did you mean `testhand.grip`?".to_owned(),
        "`/extra`: unknown key `extra` in an embodied machine".to_owned(),
    ];
    for e in &expected {
        assert!(r.stderr.contains(e.as_str()), "stderr lacks {e:?}:\n{}", r.stderr);
    }
    assert!(r.stderr.contains("problems in the embodied machine: nothing was run"), "{}", r.stderr);
}

/// An end state nothing leads to, and a machine whose success end state
/// became a failure: both refused, as `validate` refuses them in an action.
#[test]
fn unreachable_and_missing_end_states_in_an_embodied_machine_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let m = test_manifest(dir.path(), &[]);
    let mut machine: Value = serde_json::from_str(&translate_json(&m, "actions/grasp_lift.xml").stdout).unwrap();
    let success = state_index(&machine, "success_end");
    machine["states"][success]["type"] = "failure".into();
    let states = machine["states"].as_array_mut().unwrap();
    states.push(serde_json::json!({"name": "orphan_end", "type": "failure", "controllers": [], "transitions": []}));
    let orphan = states.len() - 1;
    let r = run_embodied(dir.path(), &m, &machine);
    assert_eq!(r.code, 65, "{}", r.stderr);
    let unreachable =
        format!("`/states/{orphan}`: state `orphan_end` cannot be reached from the initial state `approach`");
    assert!(r.stderr.contains(&unreachable), "{}", r.stderr);
    assert!(r.stderr.contains("`/states`: the machine has no success end state"), "{}", r.stderr);
}

// --- fault containment through `eima run`: exit 70, the component named, no crash ---

fn misbehaving(dir: &std::path::Path, controller: &str) -> std::path::PathBuf {
    test_manifest(
        dir,
        &[
            (
                "[[bundle]]\nname = \"eima_common\"",
                "[[bundle]]\nname = \"eima_common\"\n\n[[bundle]]\nname = \"eima_fixture_misbehaving\"",
            ),
            // The fixture outranks the move controller, which stays so the
            // trajectory has a controller to follow it.
            (
                "id = \"common.cartesian_move_to_pose\"\npriority = 10\nattributes = { max_linear_speed = 0.25 }",
                &format!(
                    "id = \"{controller}\"\npriority = 20\n[[state.controller]]\nid = \"common.cartesian_move_to_pose\"\npriority = 10\nattributes = {{ max_linear_speed = 0.25 }}"
                ),
            ),
        ],
    )
}

#[test]
fn a_controller_panicking_in_step_is_a_fault() {
    let dir = tempfile::tempdir().unwrap();
    let m = misbehaving(dir.path(), "fixture.panic_in_step");
    let (code, report, stderr) = run(&m, "actions/grasp_lift.xml", &[]);
    assert_eq!(code, 70, "{report:#}");
    assert_eq!(report["result"], "fault");
    assert_eq!(report["fault"]["component"], "fixture.panic_in_step");
    assert_eq!(report["fault"]["bundle"], "eima_fixture_misbehaving");
    assert_eq!(report["fault"]["during"], "step");
    assert!(report["fault"]["reason"].as_str().unwrap().contains("deliberate panic in step 0"), "{report:#}");
    assert_eq!(report["final_state"], "approach");
    // Regression: the plugin's own panic text was a bare `thread '<unnamed>'
    // panicked at src/lib.rs:…`; it names the component now. And the
    // fault's one-line summary is on stderr with `--json` too.
    assert!(stderr.contains("eima plugin `fixture.panic_in_step` panicked at "), "{stderr}");
    assert!(!stderr.contains("'<unnamed>' panicked"), "{stderr}");
    let summary = "fault: `fixture.panic_in_step` (bundle eima_fixture_misbehaving) in `step`: panicked: fixture: deliberate panic in step 0";
    assert!(stderr.contains(summary), "{stderr}");
}

#[test]
fn a_controller_commanding_nan_is_a_fault() {
    let dir = tempfile::tempdir().unwrap();
    let m = misbehaving(dir.path(), "fixture.nan_twist");
    let (code, report, _) = run(&m, "actions/grasp_lift.xml", &[]);
    assert_eq!(code, 70, "{report:#}");
    assert_eq!(report["fault"]["component"], "fixture.nan_twist");
    assert!(report["fault"]["reason"].as_str().unwrap().contains("non-finite"), "{report:#}");
}

#[test]
fn a_condition_panicking_in_check_is_a_fault() {
    let dir = tempfile::tempdir().unwrap();
    let m = test_manifest(
        dir.path(),
        &[
            (
                "[[bundle]]\nname = \"eima_common\"",
                "[[bundle]]\nname = \"eima_common\"\n\n[[bundle]]\nname = \"eima_fixture_misbehaving\"",
            ),
            (
                "[[property.collision.condition]]\nid = \"testhand.force_above\"\nattributes = { threshold = 150.0 }",
                "[[property.collision.condition]]\nid = \"fixture.panic_in_check\"",
            ),
        ],
    );
    let (code, report, _) = run(&m, "actions/pick_and_place.xml", &[]);
    assert_eq!(code, 70, "{report:#}");
    assert_eq!(report["fault"]["component"], "fixture.panic_in_check");
    assert_eq!(report["fault"]["during"], "check");
}

/// A driver whose channels go stale raises `hardware_failure`, which the
/// implicit transition takes to the failure end state: exit 1.
#[test]
fn a_stale_channel_is_a_hardware_failure() {
    let dir = tempfile::tempdir().unwrap();
    let m = test_manifest(
        dir.path(),
        &[("id = \"testhand.sim\"", "id = \"testhand.sim\"\nattributes = { fail_after_ticks = 500 }")],
    );
    let (code, report, _) = run(&m, "actions/grasp_lift.xml", &[]);
    assert_eq!(code, 1, "{report:#}");
    let last = report["states"].as_array().unwrap().last().unwrap().clone();
    assert_eq!(last["name"], "fail_end");
    assert_eq!(last["via"], serde_json::json!(["hardware_failure"]));
    // The last sample is at tick 499; the channel is stale three of its
    // declared periods later (as the driver declares them, or a tick if
    // that is longer).
    let listing: Run = eima().args(["plugins", "--json", "--manifest"]).arg(&m).output().unwrap().into();
    let listing: Value = serde_json::from_str(&listing.stdout).unwrap();
    let period = listing["bundles"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|b| b["components"].as_array().unwrap())
        .find(|c| c["id"] == "testhand.sim")
        .map(|c| c["provides"][0]["period_s"].as_f64().unwrap())
        .unwrap();
    let dt = 1.0 / 500.0;
    let t = last["entered_at"].as_f64().unwrap();
    let last_sample = 499.0 * dt;
    let stale_after = 3.0 * period.max(dt);
    assert!(t > last_sample + stale_after && t <= last_sample + stale_after + dt + 1e-9, "{t}");
}

/// A state that lasts too long leaves by the implicit timeout.
#[test]
fn the_implicit_timeout_ends_a_stuck_state() {
    let dir = tempfile::tempdir().unwrap();
    // Fingers too slow to open in time: approach cannot finish within 0.5 s.
    let m = test_manifest(
        dir.path(),
        &[
            ("default_timeout_s = 12", "default_timeout_s = 0.5"),
            ("attributes = { max_linear_speed = 0.25 }", "attributes = { max_linear_speed = 0.01 }"),
        ],
    );
    let (code, report, _) = run(&m, "actions/grasp_lift.xml", &[]);
    assert_eq!(code, 1, "{report:#}");
    let last = report["states"].as_array().unwrap().last().unwrap().clone();
    assert_eq!(last["via"], serde_json::json!(["timeout"]));
    assert!((last["entered_at"].as_f64().unwrap() - 0.5).abs() < 0.003, "{last}");
}

// --- no allocation inside a tick, in the runtime or the bundles ---

/// Over more than 10,000 ticks of a real action, neither the runtime nor any
/// bundle allocates (each bundle counts through the allocator
/// `export_bundle!` installs; the runtime through the `eima` binary's).
#[test]
fn ticks_allocate_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let m = test_manifest(dir.path(), &[("control_rate_hz = 500", "control_rate_hz = 1000")]);
    // Recording too: the recorder's thread allocates, the control thread must not.
    let rec = dir.path().join("run.mcap");
    let (code, report, _) = run(&m, "actions/pick_and_place.xml", &["--record", rec.to_str().unwrap()]);
    assert_eq!(code, 0, "{report:#}");
    assert!(report["ticks"].as_u64().unwrap() > 10_000, "{}", report["ticks"]);
    let a = &report["tick_allocations"];
    assert_eq!(a["runtime"], 0, "{a}");
    let bundles = a["bundles"].as_object().unwrap();
    assert_eq!(bundles.len(), 2, "{a}");
    for (name, n) in bundles {
        assert_eq!(n, 0, "bundle {name} allocated on the tick");
    }
}

/// The audit is real: a controller that allocates in `step` is counted.
#[test]
fn an_allocating_controller_is_counted() {
    let dir = tempfile::tempdir().unwrap();
    let m = misbehaving(dir.path(), "fixture.allocating_step");
    // The fixture's zero twist outranks the move, so the approach times out:
    // a failure, after many steps of the allocating controller.
    let (code, report, _) = run(&m, "actions/grasp_lift.xml", &[]);
    assert_eq!(code, 1, "{report:#}");
    let n = report["tick_allocations"]["bundles"]["eima_fixture_misbehaving"].as_u64().unwrap();
    assert!(n > 1000, "{report:#}");
    assert_eq!(report["tick_allocations"]["runtime"], 0);
}

// --- the realtime clock ---

/// A realtime run keeps wall-clock pace and reports its lateness histogram.
#[test]
fn a_realtime_run_keeps_pace_and_reports_its_lateness() {
    let dir = tempfile::tempdir().unwrap();
    // Ends after about one second: the driver goes silent at tick 500 (500 Hz).
    let m = test_manifest(
        dir.path(),
        &[("id = \"testhand.sim\"", "id = \"testhand.sim\"\nattributes = { fail_after_ticks = 500 }")],
    );
    let (code, report, _) = run(&m, "actions/grasp_lift.xml", &["--clock", "realtime"]);
    assert_eq!(code, 1, "{report:#}");
    let rt = &report["realtime"];
    assert_eq!(rt["rate_hz"], 500.0);
    let sim = report["sim_time_s"].as_f64().unwrap();
    let wall = rt["wall_time_s"].as_f64().unwrap();
    // Paced, not as fast as possible: the loop took (nearly) the simulated
    // time, and it kept up: most ticks started within a period of their
    // deadline (a 2 ms period; the loop sleeps, then spins the last 200 µs).
    assert!(wall >= sim * 0.98, "wall {wall} s for {sim} s simulated");
    assert!(wall <= sim * 1.5 + 0.5, "wall {wall} s for {sim} s simulated: it fell behind");
    let ticks = report["ticks"].as_u64().unwrap();
    assert!(rt["lateness_p50_us"].as_f64().unwrap() < 2000.0, "{rt}");
    assert!(rt["overruns"].as_u64().unwrap() < ticks / 2, "{rt}");
    // The same run on the lockstep clock carries no wall-clock figures.
    let (_, lockstep, _) = run(&m, "actions/grasp_lift.xml", &[]);
    assert!(lockstep.get("realtime").is_none());
}

// --- the slow asynchronous interface ---

/// Status, attribute changes (refused with a reason, or accepted) and abort
/// over the control socket of a realtime run.
#[test]
fn the_control_socket_answers_status_set_attribute_and_abort() {
    use std::{
        io::{BufRead, BufReader, Write},
        os::unix::net::UnixStream,
        time::{Duration, Instant},
    };
    let dir = tempfile::tempdir().unwrap();
    let m = test_manifest(dir.path(), &[]);
    let sock = dir.path().join("control.sock");
    let child = eima()
        .arg("run")
        .arg("--manifest")
        .arg(&m)
        .arg(repo().join("actions/pick_and_place.xml"))
        .args(["--clock", "realtime", "--json", "--control"])
        .arg(&sock)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    let stream = loop {
        match UnixStream::connect(&sock) {
            Ok(s) => break s,
            Err(_) if t0.elapsed() < Duration::from_secs(20) => std::thread::sleep(Duration::from_millis(20)),
            Err(e) => panic!("no control socket: {e}"),
        }
    };
    let mut out = stream.try_clone().unwrap();
    let mut lines = BufReader::new(stream).lines();
    let mut ask = |req: &str| -> Value {
        out.write_all(format!("{req}\n").as_bytes()).unwrap();
        serde_json::from_str(&lines.next().unwrap().unwrap()).unwrap()
    };

    std::thread::sleep(Duration::from_millis(300));
    let status = ask(r#"{"cmd":"status"}"#);
    assert_eq!(status["ok"], true, "{status}");
    assert!(status["tick"].as_u64().unwrap() > 0, "{status}");
    assert!(status["state"].is_string(), "{status}");

    let r = ask(
        r#"{"cmd":"set_attribute","state":"aproach","component":"common.cartesian_move_to_pose","name":"max_linear_speed","value":0.1}"#,
    );
    assert_eq!(r["ok"], false);
    assert!(r["error"].as_str().unwrap().contains("did you mean `approach`?"), "{r}");
    let r = ask(
        r#"{"cmd":"set_attribute","state":"move_away","component":"common.cartesian_move_to_pose","name":"max_linear_speed","value":99}"#,
    );
    assert_eq!(r["ok"], false);
    assert!(r["error"].as_str().unwrap().contains("outside its range"), "{r}");
    let r = ask(
        r#"{"cmd":"set_attribute","state":"move_away","component":"common.cartesian_move_to_pose","name":"max_speed","value":0.1}"#,
    );
    assert!(r["error"].as_str().unwrap().contains("has no attribute `max_speed`"), "{r}");
    let r = ask(
        r#"{"cmd":"set_attribute","state":"move_away","component":"common.cartesian_move_to_pose","name":"max_linear_speed","value":0.2}"#,
    );
    assert_eq!(r["ok"], true, "{r}");
    // `testhand.force_above` stands for both collision and grasp_stable in
    // lift_and_move: never a guess which threshold is meant.
    let r = ask(
        r#"{"cmd":"set_attribute","state":"lift_and_move","component":"testhand.force_above","name":"threshold","value":6}"#,
    );
    assert!(r["error"].as_str().unwrap().contains("add \"property\" to say which"), "{r}");
    let r = ask(
        r#"{"cmd":"set_attribute","state":"lift_and_move","component":"testhand.force_above","property":"grasp_stable","name":"threshold","value":6}"#,
    );
    assert_eq!(r["ok"], true, "{r}");
    let r = ask(r#"{"cmd":"fly"}"#);
    assert!(r["error"].as_str().unwrap().contains("unknown cmd"), "{r}");

    let r = ask(r#"{"cmd":"abort"}"#);
    assert_eq!(r["ok"], true);
    let output = child.wait_with_output().unwrap();
    assert_eq!(output.status.code(), Some(1), "{}", String::from_utf8_lossy(&output.stderr));
    let report: Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(report["stopped"], "aborted through the control socket");
    assert!(report["sim_time_s"].as_f64().unwrap() < 10.0, "{report:#}");
    assert!(!sock.exists(), "the socket file is left behind");
}

// --- recording ---

/// Reads an MCAP file with the independent Python reader (the pinned `mcap`
/// package the test support installs): topics with their message counts, schemas,
/// attachments, and a digest of every message (topic, log time, bytes).
fn read_mcap(path: &std::path::Path) -> Value {
    const SCRIPT: &str = r#"
import hashlib, json, sys
from mcap.reader import make_reader
with open(sys.argv[1], "rb") as f:
    r = make_reader(f)
    s = r.get_summary()
    counts = {c.topic: s.statistics.channel_message_counts.get(cid, 0) for cid, c in s.channels.items()}
    schemas = {c.topic: (s.schemas[c.schema_id].name, s.schemas[c.schema_id].encoding, json.loads(s.schemas[c.schema_id].data)) for c in s.channels.values()}
    digest = hashlib.sha256()
    first = {}
    for schema, channel, message in r.iter_messages(log_time_order=False):
        digest.update(channel.topic.encode()); digest.update(str(message.log_time).encode()); digest.update(message.data)
        first.setdefault(channel.topic, json.loads(message.data))
    f.seek(0)
    attachments = [a.name for a in make_reader(f).iter_attachments()]
print(json.dumps({"counts": counts, "schemas": schemas, "digest": digest.hexdigest(), "first": first, "attachments": attachments}))
"#;
    python_mcap(SCRIPT, path)
}

#[test]
fn a_recording_reads_back_with_an_independent_reader() {
    let dir = tempfile::tempdir().unwrap();
    let m = test_manifest(dir.path(), &[]);
    let rec = dir.path().join("run.mcap");
    let (code, report, _) = run(&m, "actions/grasp_lift.xml", &["--record", rec.to_str().unwrap()]);
    assert_eq!(code, 0, "{report:#}");
    let mcap = read_mcap(&rec);
    let counts = &mcap["counts"];
    let visits = report["states"].as_array().unwrap().len() as u64;
    let ticks = report["ticks"].as_u64().unwrap();
    assert_eq!(counts["/state"], visits, "{mcap:#}");
    for ch in ["arm.pose", "testhand.opening", "testhand.force"] {
        // Every tick's sample, the final tick's included.
        assert_eq!(counts[format!("/sensor/{ch}")], ticks + 1, "{ch}: {mcap:#}");
    }
    assert_eq!(counts["/command/arm"], ticks);
    for (topic, schema) in mcap["schemas"].as_object().unwrap() {
        assert_eq!(schema[1], "jsonschema", "{topic}");
        assert_eq!(schema[2]["type"], "object", "{topic}");
    }
    assert_eq!(mcap["first"]["/state"]["state"], "approach");
    assert_eq!(mcap["first"]["/sensor/arm.pose"]["values"].as_array().unwrap().len(), 7);
    assert_eq!(mcap["attachments"], serde_json::json!(["grasp_lift.xml", "platform.toml"]));
}

/// Two lockstep recordings of one run hold the same messages.
#[test]
fn lockstep_recordings_are_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let m = test_manifest(dir.path(), &[]);
    let digests: Vec<Value> = ["a.mcap", "b.mcap"]
        .iter()
        .map(|name| {
            let rec = dir.path().join(name);
            let (code, _, _) = run(&m, "actions/grasp_lift.xml", &["--record", rec.to_str().unwrap()]);
            assert_eq!(code, 0);
            read_mcap(&rec)["digest"].clone()
        })
        .collect();
    assert_eq!(digests[0], digests[1]);
}

/// A backend the driver cannot switch to is a configuration error, not a
/// simulated run that says it is hardware.
#[test]
fn a_backend_the_driver_does_not_offer_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let m =
        test_manifest(dir.path(), &[("id = \"testhand.sim\"", "id = \"testhand.sim\"\nbackend = \"real_hardware\"")]);
    let out: Run =
        eima().arg("run").arg("--manifest").arg(&m).arg(repo().join("actions/grasp_lift.xml")).output().unwrap().into();
    assert_eq!(out.code, 78, "{}", out.stderr);
    assert!(out.stderr.contains("driver `testhand.sim` offers no choice of backend"), "{}", out.stderr);
}
