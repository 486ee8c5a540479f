use serde_json::Value;

use crate::support::*;

fn run(manifest: &std::path::Path, action: &str) -> (i32, Value) {
    let out: Run = eima()
        .arg("run")
        .arg("--manifest")
        .arg(manifest)
        .arg(repo().join(action))
        .arg("--json")
        .output()
        .unwrap()
        .into();
    assert!(!out.stderr.contains("panicked"), "{}", out.stderr);
    let json = serde_json::from_str(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: stdout {:?}\nstderr {}", out.stdout, out.stderr));
    (out.code, json)
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// The limits `testhand.sim` declares, as `eima plugins --json` lists them.
fn declared_defaults(manifest: &std::path::Path, name: &str) -> Vec<f64> {
    let listing: Run = eima().args(["plugins", "--json", "--manifest"]).arg(manifest).output().unwrap().into();
    let listing: Value = serde_json::from_str(&listing.stdout).unwrap();
    let sim = listing["bundles"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|b| b["components"].as_array().unwrap())
        .find(|c| c["id"] == "testhand.sim")
        .unwrap()
        .clone();
    let attr = sim["attributes"].as_array().unwrap().iter().find(|a| a["name"] == name).unwrap().clone();
    attr["default"].as_array().unwrap().iter().map(num).collect()
}

/// A driver providing `arm.joints` gets the report's `joints` (each joint's
/// range and fastest speed over the run, beside the limits the driver was
/// built with) and `arm` (the last joints, the flange pose in the base
/// frame) — the figures are those of the motion that happened.
#[test]
fn the_report_summarises_the_arm_joints_within_their_limits() {
    let dir = tempfile::tempdir().unwrap();
    let m = test_manifest(dir.path(), &[]);
    let (code, report) = run(&m, "actions/pick_and_place.xml");
    assert_eq!(code, 0, "{report:#}");
    let joints = report["joints"].as_array().expect("joints");
    let names: Vec<&str> = joints.iter().map(|j| j["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["J1", "J2", "J3", "J4", "J5", "J6"]);
    let (lo, hi, speed) = (
        declared_defaults(&m, "joint_min"),
        declared_defaults(&m, "joint_max"),
        declared_defaults(&m, "joint_max_speed"),
    );
    for (i, j) in joints.iter().enumerate() {
        let (min, max, max_speed) = (num(&j["min"]), num(&j["max"]), num(&j["max_speed"]));
        assert_eq!((num(&j["limit_min"]), num(&j["limit_max"]), num(&j["speed_limit"])), (lo[i], hi[i], speed[i]));
        assert!(min <= max, "{j}");
        assert!(lo[i] <= min && max <= hi[i], "outside its limits: {j}");
        assert!((0.0..=speed[i]).contains(&max_speed), "{j}");
    }
    // J2 follows the reach and J3 the height: both moved. J3 = 1.57 − 1.5 z,
    // and no move is faster than the free moves' 0.25 m/s.
    for j in [&joints[1], &joints[2]] {
        assert!(num(&j["max"]) - num(&j["min"]) > 0.05, "{j}");
        assert!(num(&j["max_speed"]) > 0.05, "{j}");
    }
    assert!(num(&joints[2]["max_speed"]) <= 1.5 * 0.25 + 1e-6, "{}", joints[2]);

    let arm = &report["arm"];
    let q: Vec<f64> = arm["final_joints"].as_array().unwrap().iter().map(num).collect();
    assert_eq!(q.len(), 6);
    for (i, x) in q.iter().enumerate() {
        assert!(num(&joints[i]["min"]) <= *x && *x <= num(&joints[i]["max"]), "J{}: {x}", i + 1);
    }
    assert_eq!(report["final_tool_pose"]["frame"], "world", "{report:#}");
    assert_eq!(arm["final_flange_pose"]["frame"], "base", "{report:#}");
    // The last sample is the final tool pose's (the base is at the world origin).
    let tool: Vec<f64> = report["final_tool_pose"]["position"].as_array().unwrap().iter().map(num).collect();
    assert!((q[0] - tool[1].atan2(tool[0])).abs() < 1e-9, "{q:?} {tool:?}");
    assert!((q[2] - (1.57 - 1.5 * (tool[2] - 0.4))).abs() < 1e-9, "{q:?} {tool:?}");
    let flange: Vec<f64> = arm["final_flange_pose"]["position"].as_array().unwrap().iter().map(num).collect();
    let d = (0..3).map(|i| (flange[i] - tool[i]).powi(2)).sum::<f64>().sqrt();
    assert!((d - 0.1).abs() < 1e-9, "the flange is 0.1 m from the tool point: {d}");
    let o: Vec<f64> = arm["final_flange_pose"]["orientation"].as_array().unwrap().iter().map(num).collect();
    assert!((o.iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-9, "{o:?}");
}

/// The limits reported are the driver's as built: a manifest's values
/// replace the defaults, and a run beyond them shows.
#[test]
fn the_reported_limits_are_the_drivers_as_built() {
    let dir = tempfile::tempdir().unwrap();
    let m = test_manifest(
        dir.path(),
        &[(
            "id = \"testhand.sim\"",
            "id = \"testhand.sim\"\nattributes = { joint_max = [3.2, 1.5, 1.9, 0.5, 2.5, 3.2], joint_max_speed = [3, 2, 0.1, 1, 1, 3] }",
        )],
    );
    let (code, report) = run(&m, "actions/grasp_lift.xml");
    assert_eq!(code, 0, "{report:#}");
    let j3 = &report["joints"][2];
    assert_eq!((num(&j3["limit_max"]), num(&j3["speed_limit"])), (1.9, 0.1));
    assert_eq!(num(&j3["limit_min"]), 0.0, "the default kept");
    // Going down to the bottle (z 0.08) takes J3 to 1.57 + 1.5 × 0.32 = 2.05.
    assert!(num(&j3["max"]) > 1.9, "{j3}");
    assert!(num(&j3["max_speed"]) > 0.1, "{j3}");
}

/// Each reported pose names its frame, and is in it: with the robot's base
/// moved and turned in the world, the flange pose (base frame) put back in
/// the world is 0.1 m from the tool point (world frame) along the tool's z.
#[test]
fn reported_poses_are_in_the_frames_they_name() {
    let dir = tempfile::tempdir().unwrap();
    let (s, c) = (15f64.to_radians() / 2.0).sin_cos();
    let m = test_manifest(
        dir.path(),
        &[(
            "base_position = [0.0, 0.0, 0.0]\nbase_orientation = [0, 0, 0, 1]",
            &format!("base_position = [0.05, -0.02, 0.01]\nbase_orientation = [0, 0, {s}, {c}]"),
        )],
    );
    let (code, report) = run(&m, "actions/grasp_lift.xml");
    assert_eq!(code, 0, "{report:#}");
    let tool = &report["final_tool_pose"];
    let flange = &report["arm"]["final_flange_pose"];
    assert_eq!((tool["frame"].as_str(), flange["frame"].as_str()), (Some("world"), Some("base")));
    let v = |p: &Value, k: &str| -> Vec<f64> { p[k].as_array().unwrap().iter().map(num).collect() };
    // The flange in the world: base_position + R(base) · flange.
    let f = v(flange, "position");
    let (sin, cos) = 15f64.to_radians().sin_cos();
    let world = [0.05 + cos * f[0] - sin * f[1], -0.02 + sin * f[0] + cos * f[1], 0.01 + f[2]];
    let t = v(tool, "position");
    let d = (0..3).map(|i| (world[i] - t[i]).powi(2)).sum::<f64>().sqrt();
    assert!((d - 0.1).abs() < 1e-9, "the flange, put in the world, is {d} m from the tool point");
    // Read as if it were in the world, it would not be.
    let wrong = (0..3).map(|i| (f[i] - t[i]).powi(2)).sum::<f64>().sqrt();
    assert!((wrong - 0.1).abs() > 1e-3, "{wrong}");
}
