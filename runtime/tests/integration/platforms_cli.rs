use std::{
    fs,
    path::{Path, PathBuf},
};

use serde_json::Value;

use crate::support::*;

/// Each platform: its manifest, its arm's joint count, its sim driver and
/// what it feels a grasp with.
struct Platform {
    manifest: &'static str,
    joints: usize,
    driver: &'static str,
    sensing: &'static str,
    /// How far (mm) the heavy bottle may have lagged the tool when its slip
    /// is detected.
    slip_lag_mm: f64,
}

/// The two seed platforms and the Panda (issue 18), held to the same checks:
/// the same action files, the same scenarios, the same envelope.
const PLATFORMS: [Platform; 3] = [
    Platform {
        manifest: "manifests/melfa_rv3sb_pg70.toml",
        joints: 6,
        driver: "melfa.sim",
        sensing: "Weiss tactile pads (2 × 6 × 14, 230 Hz)",
        slip_lag_mm: 5.0,
    },
    Platform {
        manifest: "manifests/pa10_barrett_jr3.toml",
        joints: 7,
        driver: "pa10.sim",
        sensing: "Barrett fingertip arrays and strain gauges, JR3",
        slip_lag_mm: 5.0,
    },
    Platform {
        manifest: "manifests/franka_panda.toml",
        joints: 7,
        driver: "panda.sim",
        sensing: "gripper width (≈ 30 Hz) and joint-torque external wrench (1 kHz), no tactile",
        // Felt through the wrench estimate's load: its compliant fingertips
        // shear until static friction gives way, and the load falls to the
        // kinetic level a few tens of ms later, once filtered and debounced.
        slip_lag_mm: 5.0,
    },
];

impl Platform {
    fn manifest(&self) -> PathBuf {
        repo().join(self.manifest)
    }
}

/// Writes `text`, a copy of the manifest of `p` (edited), into `dir` as
/// `name`; a relative `urdf` file attribute, which the runtime resolves
/// against the manifest's folder, is made the checkout's absolute path so
/// that the copy reads the same URDF.
fn write_manifest(p: &Platform, dir: &Path, name: &str, text: &str) -> PathBuf {
    let mut text = text.to_owned();
    if let Some(start) = text.find("urdf = \"").map(|i| i + "urdf = \"".len()) {
        let end = start + text[start..].find('"').unwrap();
        let file = Path::new(&text[start..end]);
        if !file.as_os_str().is_empty() && file.is_relative() {
            let absolute = p.manifest().parent().unwrap().join(file);
            assert!(absolute.is_file(), "{}: {}", p.manifest, absolute.display());
            text.replace_range(start..end, &absolute.display().to_string());
        }
    }
    let m = dir.join(name);
    fs::write(&m, text).unwrap();
    m
}

fn visited(report: &Value) -> Vec<String> {
    report["states"].as_array().unwrap().iter().map(|s| s["name"].as_str().unwrap().to_owned()).collect()
}

/// The states a successful run of `action` passes through: its states in
/// document order (the seed actions are written in execution order), less
/// the failure end states.
fn success_path(action: &str) -> Vec<String> {
    let text = fs::read_to_string(repo().join(action)).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    doc.descendants()
        .filter(|n| n.has_tag_name("state") && n.attribute("type") != Some("failure"))
        .map(|n| n.attribute("name").unwrap().to_owned())
        .collect()
}

/// The type of state `name` in `action`.
fn state_type(action: &str, name: &str) -> String {
    let text = fs::read_to_string(repo().join(action)).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    let n = doc.descendants().find(|n| n.has_tag_name("state") && n.attribute("name") == Some(name)).unwrap();
    n.attribute("type").unwrap().to_owned()
}

/// The bottle scenario with its mass and friction scaled.
fn scaled_bottle(dir: &Path, mass_factor: f64, friction_factor: f64) -> PathBuf {
    let text = fs::read_to_string(repo().join("scenarios/bottle.toml")).unwrap();
    let value: toml::Table = text.parse().unwrap();
    let o = &value["object"][0];
    let (m, s, k) = (
        o["mass"].as_float().unwrap(),
        o["static_friction"].as_float().unwrap(),
        o["kinetic_friction"].as_float().unwrap(),
    );
    let p = dir.join(format!("bottle_m{mass_factor}_mu{friction_factor}.toml"));
    let scaled = format!(
        "[[object]]\nname = \"bottle\"\nshape = \"cylinder\"\nsize = [0.05, 0.05, 0.16]\nmass = {}\n\
         static_friction = {}\nkinetic_friction = {}\n",
        m * mass_factor,
        s * friction_factor,
        k * friction_factor
    );
    fs::write(&p, scaled).unwrap();
    p
}

fn assert_joints_within_limits(report: &Value, n: usize) {
    let joints = report["joints"].as_array().expect("a joints summary");
    assert_eq!(joints.len(), n);
    for j in joints {
        let f = |k: &str| j[k].as_f64().unwrap_or_else(|| panic!("{k} in {j}"));
        assert!(f("min") >= f("limit_min") && f("max") <= f("limit_max"), "{j}");
        assert!(f("min") < f("max"), "the joint moved: {j}");
        assert!(f("max_speed") <= f("speed_limit"), "{j}");
    }
}

// --- the seed actions on the seed objects ---

/// On every platform, both seed actions — the same files — reach their
/// success end state with the bottle and the salt container (another shape,
/// size and friction), visiting every state in order, every joint (6 on the
/// Melfa, 7 on the PA-10 and the Panda) always within its limits.
#[test]
fn the_seed_actions_succeed_with_the_bottle_and_the_salt() {
    for (p, action, scenario) in PLATFORMS.iter().flat_map(|p| {
        ["actions/grasp_lift.xml", "actions/pick_and_place.xml"]
            .into_iter()
            .flat_map(move |a| ["scenarios/bottle.toml", "scenarios/salt.toml"].map(|s| (p, a, s)))
    }) {
        {
            let (r, rep) = run_json(&p.manifest(), action, Some(&repo().join(scenario)));
            assert_eq!(r.code, 0, "{}: {action} with {scenario}: {rep:#}\n{}", p.manifest, r.stderr);
            assert_eq!(visited(&rep), success_path(action), "{}: {action} with {scenario}", p.manifest);
            assert_joints_within_limits(&rep, p.joints);
            let allocations = &rep["tick_allocations"];
            assert_eq!(allocations["runtime"], 0, "{allocations:#}");
            for (bundle, n) in allocations["bundles"].as_object().unwrap() {
                assert_eq!(n, 0, "{bundle} allocated in the tick");
            }
            assert_eq!(allocations["bundles"].as_object().unwrap().len(), 2, "{allocations:#}");
        }
    }
}

/// Without a scenario the world is the action's beliefs, and they hold.
#[test]
fn without_a_scenario_the_beliefs_are_grasped() {
    for p in &PLATFORMS {
        let (r, rep) = run_json(&p.manifest(), "actions/grasp_lift.xml", None);
        assert_eq!(r.code, 0, "{}: {rep:#}", p.manifest);
        assert_eq!(visited(&rep), success_path("actions/grasp_lift.xml"));
    }
}

// --- the behaviour envelope of DESIGN.md, beliefs unchanged ---

/// The grip force comes from the believed 0.5 kg with a safety factor of 2.
/// Up to 1.5× the mass it holds, and 1.5× with twice the friction too; half
/// the mass holds as well (on the Panda a light object loads the hand with
/// less than its believed weight, which must not read as a slip).
#[test]
fn the_grasp_holds_up_to_one_and_a_half_times_the_believed_mass() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [(0.5, 1.0), (1.5, 1.0), (1.5, 2.0)];
    for (p, (mass, friction)) in PLATFORMS.iter().flat_map(|p| cases.map(|c| (p, c))) {
        let s = scaled_bottle(dir.path(), mass, friction);
        let (r, rep) = run_json(&p.manifest(), "actions/pick_and_place.xml", Some(&s));
        assert_eq!(r.code, 0, "{}: {mass}× mass, {friction}× friction: {rep:#}", p.manifest);
        assert_eq!(visited(&rep), success_path("actions/pick_and_place.xml"));
    }
}

/// From 3× the mass, or at a friction far below nominal, the bottle slips as
/// it is lifted: each platform's own sensors feel it (the PG70's pads, the
/// Barrett's fingertips, the Panda's width and external wrench), `grasp_lost` fires in the lift (a transport state),
/// the failure end state is reached, exit 1.
#[test]
fn a_heavy_or_slippery_object_slips_and_grasp_lost_fires_in_the_lift() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (repo().join("scenarios/heavy_bottle.toml"), "actions/pick_and_place.xml"),
        (scaled_bottle(dir.path(), 3.0, 1.0), "actions/grasp_lift.xml"),
        (scaled_bottle(dir.path(), 1.0, 0.25), "actions/grasp_lift.xml"),
    ];
    for (p, (scenario, action)) in PLATFORMS.iter().flat_map(|p| cases.clone().map(|c| (p, c))) {
        let (r, rep) = run_json(&p.manifest(), action, Some(&scenario));
        assert_eq!(r.code, 1, "{}: {}: {rep:#}", p.manifest, scenario.display());
        assert_eq!(rep["result"], "failure");
        let states = rep["states"].as_array().unwrap();
        let (before, last) = (&states[states.len() - 2], &states[states.len() - 1]);
        assert_eq!(last["via"], serde_json::json!(["grasp_lost"]), "{}", scenario.display());
        assert_eq!(state_type(action, before["name"].as_str().unwrap()), "transport");
        assert_eq!(state_type(action, last["name"].as_str().unwrap()), "failure");
    }
}

/// The slip's detection, measured for the heavy bottle (`pick_and_place`,
/// as `eima demo` runs it) on every platform from a recording: the ms from
/// entering the lift (`lift_and_move`) to entering the failure state, and
/// how far the object lagged the tool at that moment (the tool's
/// displacement since the lift's start less the object's, the object's
/// pose `sim.object_poses`, 50 Hz, interpolated). Prints the README's
/// slip-detection table (`--nocapture`); each lag is within its platform's
/// bound.
#[test]
fn the_heavy_bottles_slip_is_detected_and_the_lag_measured_on_every_platform() {
    const SCRIPT: &str = r#"
import json, sys
from mcap.reader import make_reader
tool, obj, states = [], [], []
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
        m = json.loads(message.data)
        if channel.topic == "/state":
            states.append([m["state"], m["time_s"]])
        elif channel.topic == "/sensor/arm.pose":
            tool.append([m["time_s"]] + m["values"][:3])
        elif channel.topic == "/sensor/sim.object_poses":
            obj.append([m["time_s"]] + m["values"][:3])
print(json.dumps({"tool": tool, "object": obj, "states": states}))
"#;
    // The position at `t` of a series of [t, x, y, z], linearly interpolated.
    fn at(series: &[Value], t: f64) -> [f64; 3] {
        let row = |v: &Value| -> Vec<f64> { v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect() };
        let i = series.iter().rposition(|v| row(v)[0] <= t).expect("a sample before t");
        let a = row(&series[i]);
        let Some(b) = series.get(i + 1).map(row) else { return [a[1], a[2], a[3]] };
        let f = (t - a[0]) / (b[0] - a[0]);
        [0, 1, 2].map(|k| a[k + 1] + (b[k + 1] - a[k + 1]) * f)
    }
    let dir = tempfile::tempdir().unwrap();
    let mut table = String::from(
        "| platform | sensing | ms from lift start to detection | mm the object lagged the tool |\n|---|---|---|---|\n",
    );
    for p in &PLATFORMS {
        let mcap = dir.path().join(format!("{}.mcap", p.driver));
        let r: Run = eima()
            .arg("run")
            .arg("--manifest")
            .arg(p.manifest())
            .arg(repo().join("actions/pick_and_place.xml"))
            .arg("--scenario")
            .arg(repo().join("scenarios/heavy_bottle.toml"))
            .arg("--record")
            .arg(&mcap)
            .output()
            .unwrap()
            .into();
        assert_eq!(r.code, 1, "{}: {}", p.manifest, r.stderr);
        let v = python_mcap(SCRIPT, &mcap);
        let states: Vec<(String, f64)> = v["states"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| (s[0].as_str().unwrap().to_owned(), s[1].as_f64().unwrap()))
            .collect();
        let entered = |n: &str| states.iter().find(|(s, _)| s == n).unwrap_or_else(|| panic!("{}: {n}", p.manifest)).1;
        let (lift, detected) = (entered("lift_and_move"), entered("fail_end"));
        assert_eq!(states.last().unwrap().0, "fail_end", "{}", p.manifest);
        let (tool, object) = (v["tool"].as_array().unwrap(), v["object"].as_array().unwrap());
        let moved = |s: &[Value]| {
            let (a, b) = (at(s, lift), at(s, detected));
            [0, 1, 2].map(|k| b[k] - a[k])
        };
        let (dt, dobj) = (moved(tool), moved(object));
        let lag = (0..3).map(|k| (dt[k] - dobj[k]).powi(2)).sum::<f64>().sqrt() * 1e3;
        let ms = (detected - lift) * 1e3;
        assert!(ms > 0.0 && dt[2] > 0.0, "{}: detected {ms} ms into the lift, the tool {dt:?} up", p.manifest);
        assert!(lag <= p.slip_lag_mm, "{}: the bottle lagged {lag:.1} mm at the detection", p.manifest);
        let platform = p.manifest.trim_start_matches("manifests/").trim_end_matches(".toml");
        table += &format!("| {platform} | {} | {ms:.0} | {lag:.1} |\n", p.sensing);
    }
    println!("{table}");
}

// --- carrying with a turn ---

/// `actions/grasp_lift.xml` with its lift made a carry with a turn: up to
/// 0.15 m above the object's centre as before, then two waypoints along +y
/// (0.10 m, 0.20 m), both turned by `yaw_deg` about z; every waypoint has an
/// orientation. Returns the action and the last waypoint in the object frame.
fn turning_lift(yaw_deg: f64) -> (String, [f64; 3]) {
    let (s, w) = (0.5 * yaw_deg.to_radians()).sin_cos();
    let last = [0.0, 0.20, 0.15];
    let trajectory = format!(
        "<trajectory frame=\"object\">\
         <waypoint><position>0 0 0.15</position><orientation>0 0 0 1</orientation></waypoint>\
         <waypoint><position>0 0.10 0.15</position><orientation>0 0 {s} {w}</orientation></waypoint>\
         <waypoint><position>{} {} {}</position><orientation>0 0 {s} {w}</orientation></waypoint>\
         </trajectory>",
        last[0], last[1], last[2]
    );
    (lift_with(&trajectory), last)
}

/// `actions/grasp_lift.xml` with `trajectory` (a `<trajectory>` element) as
/// its lift's.
fn lift_with(trajectory: &str) -> String {
    let text = fs::read_to_string(repo().join("actions/grasp_lift.xml")).unwrap();
    let lift = text.find("<state name=\"lift_object\"").expect("a lift_object state");
    let start = lift + text[lift..].find("<trajectory").expect("the lift's trajectory");
    let end = start + text[start..].find("</trajectory>").unwrap() + "</trajectory>".len();
    format!("{}{trajectory}{}", &text[..start], &text[end..])
}

/// The run's final tool orientation `x y z w`, and its angle from the turn
/// by `yaw_deg` about z, rad.
fn yaw_error(report: &Value, yaw_deg: f64) -> ([f64; 4], f64) {
    let q: Vec<f64> =
        report["final_tool_pose"]["orientation"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let (s, w) = (0.5 * yaw_deg.to_radians()).sin_cos();
    let dot = (q[2] * s + q[3] * w).abs() / q.iter().map(|v| v * v).sum::<f64>().sqrt();
    ([q[0], q[1], q[2], q[3]], 2.0 * dot.min(1.0).acos())
}

/// Regression (issue 15, item 2): translation refused actions/README.md's
/// own trajectory example, which gives one waypoint an orientation and not
/// the other. A waypoint without one keeps the orientation the tool has
/// when it starts towards it. Every platform carries the bottle through the
/// README's example (taken from the README), and through (none, turned 30°
/// about z, none): each succeeds, and ends turned as the last orientation
/// given says.
#[test]
fn waypoints_without_an_orientation_keep_the_last_one_given_on_every_platform() {
    let dir = tempfile::tempdir().unwrap();
    let readme = fs::read_to_string(repo().join("actions/README.md")).unwrap();
    let start = readme.find("<trajectory frame=\"object\">").expect("the README's trajectory example");
    let end = start + readme[start..].find("</trajectory>").unwrap() + "</trajectory>".len();
    let example = &readme[start..end];
    let mixed = |xml: &str| {
        xml.matches("<orientation>").count() > 0
            && xml.matches("<position>").count() > xml.matches("<orientation>").count()
    };
    assert!(mixed(example), "the README's example mixes waypoints with and without orientation: {example}");
    let (s, w) = (15f64.to_radians().sin(), 15f64.to_radians().cos());
    let three = format!(
        "<trajectory frame=\"object\"><position>0 0 0.15</position>\
         <position>0 0.10 0.15</position><orientation>0 0 {s} {w}</orientation>\
         <position>0 0.20 0.15</position></trajectory>"
    );
    // The README's example ends with the identity given; the other keeps 30°.
    for (name, trajectory, yaw) in [("readme", example.to_owned(), 0.0), ("none_30_none", three, 30.0)] {
        let action = dir.path().join(format!("{name}.xml"));
        fs::write(&action, lift_with(&trajectory)).unwrap();
        for p in &PLATFORMS {
            let (r, rep) = run_json(&p.manifest(), &action, Some(&repo().join("scenarios/bottle.toml")));
            assert_eq!(r.code, 0, "{name} on {}: {:#}\n{}", p.manifest, rep["states"], r.stderr);
            assert_eq!(visited(&rep), success_path("actions/grasp_lift.xml"), "{name} on {}", p.manifest);
            let (q, off) = yaw_error(&rep, yaw);
            assert!(
                off <= 0.6_f64.to_radians(),
                "{name} on {}: {:.2}° from {yaw}° ({q:?})",
                p.manifest,
                off.to_degrees()
            );
        }
    }
}

/// Regression (issue 15, item 11): carrying the bottle, the hand turns about
/// z on the way (the turn given to the middle and the last waypoint of the
/// lift), from 0° to 90°, on every platform. Each run succeeds and ends at
/// the commanded yaw (within 0.6°: the controller's tolerance is 0.01 rad)
/// and the last waypoint (within 2 mm). The PA-10 used to miss the middle
/// waypoint for ever at 20°, 40°, 60°, 80° and at 8.5°, 14.3°, 17°, 25.5°,
/// 28.6°, 45.5°, 74.5° among others (its turn came early, overshot and swung
/// around the target while the position swung around its own), and time out.
#[test]
fn a_turn_about_z_while_carrying_reaches_the_commanded_yaw_on_every_platform() {
    let dir = tempfile::tempdir().unwrap();
    let doc_text = fs::read_to_string(repo().join("actions/grasp_lift.xml")).unwrap();
    let doc = roxmltree::Document::parse(&doc_text).unwrap();
    let numbers = |tag: &str| -> Vec<f64> {
        let object = doc.descendants().find(|n| n.has_tag_name("object")).unwrap();
        let n = object.descendants().find(|n| n.has_tag_name(tag)).unwrap();
        n.text().unwrap().split_whitespace().map(|v| v.parse().unwrap()).collect()
    };
    let centre = numbers("position");
    assert_eq!(numbers("orientation"), [0.0, 0.0, 0.0, 1.0], "the object frame is the world's turned by nothing");
    let scenario = repo().join("scenarios/bottle.toml");
    // Every 5°, and angles between that the PA-10 used to fail at.
    let off = [8.5, 14.3, 17.0, 25.5, 28.6, 45.5, 74.5];
    let angles: Vec<f64> = (0..=18).map(|k| f64::from(5 * k)).chain(off).collect();
    let actions: Vec<(f64, PathBuf, [f64; 3])> = angles
        .iter()
        .map(|&yaw| {
            let (text, last) = turning_lift(yaw);
            let file = dir.path().join(format!("turn_{yaw}.xml"));
            fs::write(&file, text).unwrap();
            (yaw, file, last)
        })
        .collect();
    // One platform a thread: the runs are independent processes.
    std::thread::scope(|scope| {
        for p in &PLATFORMS {
            let (actions, scenario, centre) = (&actions, &scenario, &centre);
            scope.spawn(move || {
                for (yaw, file, last) in actions {
                    let (r, rep) = run_json(&p.manifest(), file, Some(scenario));
                    let what = format!("{}: {yaw}°", p.manifest);
                    assert_eq!(r.code, 0, "{what}: {:#}", rep["states"]);
                    assert_eq!(visited(&rep), success_path("actions/grasp_lift.xml"), "{what}");
                    let position: Vec<f64> = rep["final_tool_pose"]["position"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|v| v.as_f64().unwrap())
                        .collect();
                    // The angle between the final and the commanded orientation.
                    let (q, off) = yaw_error(&rep, *yaw);
                    assert!(off <= 0.6_f64.to_radians(), "{what}: ended {:.2}° off, at {q:?}", off.to_degrees());
                    let miss = (0..3).map(|i| (position[i] - centre[i] - last[i]).powi(2)).sum::<f64>().sqrt();
                    assert!(miss <= 2e-3, "{what}: ended {:.1} mm from the last waypoint", miss * 1e3);
                }
            });
        }
    });
}

/// Regression (issue 15, item 11): a target the arm truly cannot reach
/// ended in a silent timeout 12 s later. Now the run ends when the arm
/// stops following its commands, seconds earlier, saying what blocks: on
/// the Melfa, a waypoint far out presses J3 into its limit; on the PA-10 and
/// the Panda, a top-down pose at the edge of its reach, every joint clear of
/// its limits.
/// The reason agrees with the report's own final joints and limits.
#[test]
fn an_unreachable_target_stalls_the_run_saying_what_blocks() {
    let dir = tempfile::tempdir().unwrap();
    let text = fs::read_to_string(repo().join("actions/grasp_lift.xml")).unwrap();
    let approach =
        "<trajectory frame=\"object\"><position>0 0 0.15</position><orientation>0 0 0 1</orientation></trajectory>";
    assert!(text.contains(approach), "grasp_lift's approach changed");
    // Where each is sent, and whether a joint limit (and which) is to blame.
    let cases = [
        (&PLATFORMS[0], "0.80 0.0 0.35", Some(3)),
        (&PLATFORMS[1], "0.52 0.0 0.40", None),
        (&PLATFORMS[2], "0.72 0.1 0.40", None),
    ];
    for (p, at, blocked_by) in cases {
        let far = format!(
            "<trajectory frame=\"world\"><position>{at}</position><orientation>0 0 0 1</orientation></trajectory>"
        );
        let action = dir.path().join(format!("{}.xml", p.driver));
        fs::write(&action, text.replacen(approach, &far, 1)).unwrap();
        let (r, rep) = run_json(&p.manifest(), &action, None);
        assert_eq!(r.code, 1, "{}: {rep:#}", p.manifest);
        let stalled = &rep["stalled"];
        assert_eq!(stalled["state"], "approach", "{}: {rep:#}", p.manifest);
        let at_s = stalled["at_s"].as_f64().unwrap();
        assert!(at_s < 4.0, "{}: stalled only at {at_s} s", p.manifest);
        assert_eq!(rep["final_state"], "approach", "{}", p.manifest);
        // The reason, against the final joints and the driver's limits.
        let q = rep["arm"]["final_joints"].as_array().unwrap();
        let joints = rep["joints"].as_array().unwrap();
        let pressed: Vec<usize> = (0..q.len())
            .filter(|&i| {
                let (x, lo, hi) = (
                    q[i].as_f64().unwrap(),
                    joints[i]["limit_min"].as_f64().unwrap(),
                    joints[i]["limit_max"].as_f64().unwrap(),
                );
                x <= lo + 0.01 || x >= hi - 0.01
            })
            .collect();
        let reason = stalled["reason"].as_str().unwrap();
        assert_eq!(pressed.first().map(|i| i + 1), blocked_by, "{}: the joints at a limit: {q:?}", p.manifest);
        match blocked_by {
            Some(j) => assert!(reason.contains(&format!("joint J{j} is at its")), "{}: {reason}", p.manifest),
            None => assert!(reason.contains("every joint is clear of its limits"), "{}: {reason}", p.manifest),
        }
        assert!(rep["stopped"].as_str().unwrap().contains(reason), "{rep:#}");
        println!("{}: {}", p.driver, rep["stopped"].as_str().unwrap());
    }
}

// --- the sensors' noise and determinism ---

/// With noise on, no seed raises a false collision or contact: the
/// pick-and-place, which watches for collisions in three states, succeeds
/// on every seed.
#[test]
fn noise_raises_no_false_collision_on_any_seed() {
    let dir = tempfile::tempdir().unwrap();
    let bottle = fs::read_to_string(repo().join("scenarios/bottle.toml")).unwrap();
    for seed in 11..15 {
        let s = dir.path().join(format!("seed{seed}.toml"));
        let seeded = bottle.replace("seed = 1", &format!("seed = {seed}"));
        assert_ne!(seeded, bottle, "the scenario's seed line changed");
        fs::write(&s, seeded).unwrap();
        for p in &PLATFORMS {
            let (r, rep) = run_json(&p.manifest(), "actions/pick_and_place.xml", Some(&s));
            assert_eq!(r.code, 0, "{}: seed {seed}: {rep:#}", p.manifest);
        }
    }
}

/// The lockstep clock is deterministic: the same inputs give the same report, byte for byte.
#[test]
fn the_same_run_gives_the_same_report_byte_for_byte() {
    let s = repo().join("scenarios/salt.toml");
    for p in &PLATFORMS {
        let (a, _) = run_json(&p.manifest(), "actions/pick_and_place.xml", Some(&s));
        let (b, _) = run_json(&p.manifest(), "actions/pick_and_place.xml", Some(&s));
        assert_eq!(a.stdout, b.stdout, "{}", p.manifest);
    }
}

// --- faults of the world and of the devices ---

/// An obstacle the action does not know of, in the way of the approach: the
/// platform's own sensing (the Melfa's current-residual wrench, the PA-10's
/// JR3) feels the hand run into it, `collision` fires and the failure end
/// state is reached.
#[test]
fn an_unexpected_obstacle_in_the_way_is_a_collision() {
    let dir = tempfile::tempdir().unwrap();
    let s = dir.path().join("shelf.toml");
    let bottle = fs::read_to_string(repo().join("scenarios/bottle.toml")).unwrap();
    fs::write(
        &s,
        format!(
            // (the seed scenario lists the table)
            "{bottle}\n[[obstacle]]\nname = \"shelf\"\nposition = [0.40, 0.0, 0.30]\nsize = [0.04, 0.3, 0.02]\n"
        ),
    )
    .unwrap();
    for p in &PLATFORMS {
        let (r, rep) = run_json(&p.manifest(), "actions/pick_and_place.xml", Some(&s));
        assert_eq!(r.code, 1, "{}: {rep:#}", p.manifest);
        assert_eq!(visited(&rep), ["approach", "fail_end"], "{}: {rep:#}", p.manifest);
        assert_eq!(rep["states"][1]["via"], serde_json::json!(["collision"]));
    }
}

/// A dead link to the devices from 2 s on (the Melfa's sim stops
/// answering; the PA-10's commands stop reaching its servo, whose watchdog
/// brakes it after three missed 2 ms cycles and stops answering): the
/// channels go stale, `hardware_failure` takes the machine to its failure
/// end state, exit 1.
#[test]
fn a_dead_device_link_ends_in_hardware_failure() {
    let dir = tempfile::tempdir().unwrap();
    for p in &PLATFORMS {
        let text = fs::read_to_string(p.manifest()).unwrap();
        let entry = format!("id = \"{}\"\nbackend = \"sim\"\n", p.driver);
        let at =
            text.find(&entry).unwrap_or_else(|| panic!("{}: the manifest's driver entry changed shape", p.manifest))
                + entry.len();
        // An entry with attributes of its own (the Panda's URDF, after
        // comments) gets one more; else an attributes line is added.
        let rest = &text[at..text[at..].find("\n[").map_or(text.len(), |e| at + e)];
        let broken = match rest.find("attributes = { ") {
            Some(a) => {
                let a = at + a + "attributes = { ".len();
                format!("{}fail_at_s = 2.0, {}", &text[..a], &text[a..])
            }
            None => format!("{}attributes = {{ fail_at_s = 2.0 }}\n{}", &text[..at], &text[at..]),
        };
        assert_ne!(broken, text, "{}: the manifest's driver entry changed shape", p.manifest);
        let m = write_manifest(p, dir.path(), &format!("{}_dead_link.toml", p.driver), &broken);
        let (r, rep) = run_json(&m, "actions/grasp_lift.xml", Some(&repo().join("scenarios/bottle.toml")));
        assert_eq!(r.code, 1, "{}: {rep:#}", p.manifest);
        let states = rep["states"].as_array().unwrap();
        let last = &states[states.len() - 1];
        assert_eq!(last["via"], serde_json::json!(["hardware_failure"]), "{}", p.manifest);
        let at = last["entered_at"].as_f64().unwrap();
        assert!(at > 2.0 && at < 2.1, "{}: stale after three periods, at {at} s", p.manifest);
    }
}

/// Regression: home joints of the wrong count were found only by the
/// driver's start, a fault (exit 70); they are a manifest error (78), found
/// before anything runs, with the manifest's line.
#[test]
fn home_joints_of_the_wrong_count_are_a_manifest_error() {
    let dir = tempfile::tempdir().unwrap();
    for p in &PLATFORMS {
        let text = fs::read_to_string(p.manifest()).unwrap();
        let line = text.lines().find(|l| l.starts_with("home_joints = [")).expect("home_joints");
        let broken = text.replace(line, &line.replace("[", "[0.0, "));
        let m = write_manifest(p, dir.path(), &format!("{}_home.toml", p.driver), &broken);
        let r: Run = eima()
            .arg("run")
            .arg("--manifest")
            .arg(&m)
            .arg(repo().join("actions/grasp_lift.xml"))
            .arg("--scenario")
            .arg(repo().join("scenarios/bottle.toml"))
            .output()
            .unwrap()
            .into();
        assert_eq!(r.code, 78, "{}: {}", p.manifest, r.stderr);
        let expected =
            format!("has {} values, and the arm of driver `{}` has {} joints", p.joints + 1, p.driver, p.joints);
        assert!(r.stderr.contains(&expected), "{}: {}", p.manifest, r.stderr);
    }
}

// --- the mapping ---

/// Each manifest covers every state type × movement × seed hand shape and all
/// eight transition properties: an action that uses each combination once
/// translates, and every working state gets an arm and a hand controller.
#[test]
fn the_mapping_covers_every_state_movement_hand_shape_and_property() {
    let dir = tempfile::tempdir().unwrap();
    let mut states = String::new();
    let mut transitions = String::new();
    let mut names = Vec::new();
    for ty in ["move", "transport", "grasp", "release"] {
        for movement in ["free", "guarded"] {
            for hand in eima_runtime::action::SEED_HAND_SHAPES {
                names.push(format!("{ty}_{movement}_{hand}"));
                let trajectory = if matches!(ty, "move" | "transport") {
                    "<trajectory frame=\"object\"><position>0 0 0.1</position></trajectory>"
                } else {
                    ""
                };
                states.push_str(&format!(
                    "<state name=\"{}\" type=\"{ty}\"><movement>{movement}</movement>\
                     <hand_shape>{hand}</hand_shape>{trajectory}</state>\n",
                    names.last().unwrap()
                ));
            }
        }
    }
    let properties = [
        "<grasp_stable/>",
        "<grasp_lost/>",
        "<finger_contact/>",
        "<finger_contact_lost/>",
        "<timeout>5</timeout>",
        "<collision/>",
        "<hardware_failure/>",
    ];
    for (i, name) in names.iter().enumerate() {
        let next = names.get(i + 1).map_or("done", String::as_str);
        transitions
            .push_str(&format!("<transition origin=\"{name}\" destination=\"{next}\"><success/></transition>\n"));
        let p = properties[i % properties.len()];
        transitions.push_str(&format!("<transition origin=\"{name}\" destination=\"failed\">{p}</transition>\n"));
    }
    let action = format!(
        "<statemachine name=\"coverage\">\n<object name=\"bottle\"><pose><position>0.45 0 0.08</position></pose>\
         <mass>0.5</mass><size>0.05 0.05 0.16</size></object>\n{states}\
         <state name=\"done\" type=\"success\"/><state name=\"failed\" type=\"failure\"/>\n{transitions}</statemachine>\n"
    );
    let file = dir.path().join("coverage.xml");
    fs::write(&file, action).unwrap();
    for p in &PLATFORMS {
        let r: Run = eima()
            .arg("translate")
            .arg("--manifest")
            .arg(p.manifest())
            .arg(&file)
            .arg("--json")
            .output()
            .unwrap()
            .into();
        assert_eq!(r.code, 0, "{}: {}", p.manifest, r.stderr);
        let machine: Value = serde_json::from_str(&r.stdout).unwrap();
        let mut used = std::collections::BTreeSet::new();
        for s in machine["states"].as_array().unwrap() {
            if !names.iter().any(|n| n == s["name"].as_str().unwrap()) {
                continue;
            }
            let actuators: Vec<&str> =
                s["controllers"].as_array().unwrap().iter().map(|c| c["actuator"].as_str().unwrap()).collect();
            assert_eq!(actuators.len(), 2, "{}: {actuators:?}", s["name"]);
            assert!(actuators.contains(&"arm") && actuators.contains(&"hand"), "{}: {actuators:?}", s["name"]);
            for t in s["transitions"].as_array().unwrap() {
                for c in t["conditions"].as_array().unwrap() {
                    used.insert(c["property"].as_str().unwrap().to_owned());
                }
            }
        }
        assert_eq!(used.len(), 8, "{}: {used:?}", p.manifest);
    }
}

/// Regression (review): lifting a heavy object the grip does hold is a
/// carried load, not a collision — the tare was taken while it still rested
/// on the table.
#[test]
fn a_heavy_object_held_by_high_friction_is_carried_not_a_collision() {
    let dir = tempfile::tempdir().unwrap();
    let s = scaled_bottle(dir.path(), 5.0, 3.3);
    for p in &PLATFORMS {
        let (r, rep) = run_json(&p.manifest(), "actions/pick_and_place.xml", Some(&s));
        assert_eq!(r.code, 0, "{}: {rep:#}", p.manifest);
    }
}

/// The same action translated for every platform: the arm controllers are
/// the same components (the common Cartesian interface), the hand
/// controllers and the grasp conditions are each platform's own.
#[test]
fn the_platforms_share_the_arm_controllers_and_differ_in_hand_and_grasp_sensing() {
    let translated: Vec<Value> = PLATFORMS
        .iter()
        .map(|p| {
            let r: Run = eima()
                .arg("translate")
                .arg("--manifest")
                .arg(p.manifest())
                .arg(repo().join("actions/pick_and_place.xml"))
                .arg("--json")
                .output()
                .unwrap()
                .into();
            assert_eq!(r.code, 0, "{}", r.stderr);
            serde_json::from_str(&r.stdout).unwrap()
        })
        .collect();
    let ids = |m: &Value, pick: &dyn Fn(&Value) -> bool| -> Vec<String> {
        m["states"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|s| {
                s["controllers"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .filter(|c| pick(c))
                    .map(|c| c["id"].as_str().unwrap().to_owned())
            })
            .collect()
    };
    let arm = |c: &Value| c["actuator"] == "arm";
    let hand = |c: &Value| c["actuator"] == "hand";
    // Every pair of platforms.
    let pairs: Vec<(usize, usize)> =
        (0..translated.len()).flat_map(|i| (i + 1..translated.len()).map(move |j| (i, j))).collect();
    for &(i, j) in &pairs {
        let what = format!("{} vs {}", PLATFORMS[i].manifest, PLATFORMS[j].manifest);
        assert_eq!(ids(&translated[i], &arm), ids(&translated[j], &arm), "{what}");
        let (h0, h1) = (ids(&translated[i], &hand), ids(&translated[j], &hand));
        assert_eq!(h0.len(), h1.len(), "{what}");
        assert!(h0.iter().zip(&h1).all(|(a, b)| a != b), "{what}: {h0:?} vs {h1:?}");
    }
    let grasp_conditions = |m: &Value| -> Vec<String> {
        m["states"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|s| s["transitions"].as_array().unwrap().iter())
            .flat_map(|t| t["conditions"].as_array().unwrap().iter())
            .filter(|c| c["property"] == "grasp_stable" || c["property"] == "grasp_lost")
            .map(|c| c["id"].as_str().unwrap().to_owned())
            .collect()
    };
    for &(i, j) in &pairs {
        let (g0, g1) = (grasp_conditions(&translated[i]), grasp_conditions(&translated[j]));
        assert!(!g0.is_empty() && g0.len() == g1.len(), "{g0:?} vs {g1:?}");
        assert!(g0.iter().zip(&g1).all(|(a, b)| a != b), "{g0:?} vs {g1:?}");
    }
}

/// Regression (review of platform 2): a bottle 5 mm off the believed
/// position is still grasped on every platform — on the Barrett the finger
/// that touches first holds still (its drive is not back-drivable) while the
/// others close on the object, instead of the grasp waiting for ever.
#[test]
fn an_object_a_few_millimetres_off_centre_is_still_grasped() {
    let dir = tempfile::tempdir().unwrap();
    let s = dir.path().join("off.toml");
    let bottle = fs::read_to_string(repo().join("scenarios/bottle.toml")).unwrap();
    let off = bottle.replace("position = [0.45, 0.0, 0.08]", "position = [0.455, 0.0, 0.08]");
    assert_ne!(off, bottle, "the scenario's position line changed");
    fs::write(&s, off).unwrap();
    for p in &PLATFORMS {
        let (r, rep) = run_json(&p.manifest(), "actions/pick_and_place.xml", Some(&s));
        assert_eq!(r.code, 0, "{}: {rep:#}", p.manifest);
    }
}

/// Regression (review of platform 2): an action that believes its object
/// light (0.3 kg) squeezes lightly; the fingertips' pattern then wavers with
/// the arrays' noise, which must not keep `grasp_stable` from holding. The
/// object is light in truth too: the salt scenario's 0.5 kg would be 1.67×
/// the belief, between the envelope's "holds" (1.5×) and "lost" (3×), where
/// the outcome is the grip's margin and not what this test guards.
#[test]
fn a_light_object_believed_light_is_grasped_stably() {
    let dir = tempfile::tempdir().unwrap();
    let action = dir.path().join("light.xml");
    let text = fs::read_to_string(repo().join("actions/pick_and_place.xml")).unwrap();
    let light = text.replace("<mass>0.5</mass>", "<mass>0.3</mass>");
    assert_ne!(light, text);
    fs::write(&action, light).unwrap();
    let scenario = dir.path().join("light_salt.toml");
    let salt = fs::read_to_string(repo().join("scenarios/salt.toml")).unwrap();
    let light_salt = salt.replace("mass = 0.5", "mass = 0.3");
    assert_ne!(light_salt, salt);
    fs::write(&scenario, light_salt).unwrap();
    for p in &PLATFORMS {
        let (r, rep) = run_json(&p.manifest(), &action, Some(&scenario));
        assert_eq!(r.code, 0, "{}: {rep:#}\n{}", p.manifest, r.stderr);
    }
}
