use std::path::Path;

use serde_json::Value;

use crate::support::*;

/// The 3D scene of an MCAP recording, read with the independent Python
/// reader: the schemas of `/tf` and the `/scene/…` topics, the number of frames per `/tf`
/// stamp, the tool frame's and every scene entity's positions over time,
/// the first `/scene` message and the states entered.
fn read_scene(path: &Path) -> Value {
    const SCRIPT: &str = r#"
import json, sys
from collections import defaultdict
from mcap.reader import make_reader
with open(sys.argv[1], "rb") as f:
    r = make_reader(f)
    s = r.get_summary()
    schemas = {c.topic: [s.schemas[c.schema_id].name, s.schemas[c.schema_id].encoding, json.loads(s.schemas[c.schema_id].data)]
               for c in s.channels.values() if c.topic == "/tf" or c.topic.startswith("/scene")}
    frames = defaultdict(set)
    tool, entities, states, first_scene, sizes = [], defaultdict(list), [], None, defaultdict(set)
    for schema, channel, message in r.iter_messages(log_time_order=True):
        m = json.loads(message.data)
        t = message.log_time / 1e9
        if channel.topic == "/tf":
            frames[message.log_time].add(m["child_frame_id"])
            assert m["parent_frame_id"] == "world"
            if m["child_frame_id"] == "tool":
                p = m["translation"]; tool.append([t, p["x"], p["y"], p["z"]])
        elif channel.topic.startswith("/scene"):
            if channel.topic == "/scene/obstacles" and first_scene is None:
                first_scene = m
            sizes[channel.topic].add(len(m["entities"]))
            for e in m["entities"]:
                for kind in ("cubes", "cylinders"):
                    for prim in e[kind]:
                        p = prim["pose"]["position"]
                        entities[e["id"]].append([t, p["x"], p["y"], p["z"], kind, prim["size"]])
                for line in e["lines"]:
                    entities[e["id"]].append([t, len(line["points"])])
        elif channel.topic == "/state":
            states.append([m["state"], m["time_s"]])
print(json.dumps({"schemas": schemas, "frames_per_stamp": sorted({len(v) for v in frames.values()}),
                  "frame_names": sorted(set().union(*frames.values())) if frames else [],
                  "tool": tool, "entities": entities, "first_scene": first_scene, "states": states,
                  "entities_per_message": {k: sorted(v) for k, v in sizes.items()}}))
"#;
    python_mcap(SCRIPT, path)
}

/// The value of a time series `[[t, x, y, z, …], …]` at the last sample at
/// or before `t`.
fn at(series: &[Value], t: f64) -> [f64; 3] {
    let s = series.iter().take_while(|s| s[0].as_f64().unwrap() <= t + 1e-9).last().expect("a sample before t");
    [s[1].as_f64().unwrap(), s[2].as_f64().unwrap(), s[3].as_f64().unwrap()]
}

fn entered(scene: &Value, state: &str) -> f64 {
    scene["states"].as_array().unwrap().iter().find(|s| s[0] == state).unwrap_or_else(|| panic!("{state} entered"))[1]
        .as_f64()
        .unwrap()
}

/// The recording of the pick-and-place on each platform shows the arm's
/// frames, the table and the bottle as Foxglove reads them, and the data
/// agree with the run: the bottle rises with the tool while carried and
/// ends where it was put down, the table has the scenario's size.
#[test]
fn recordings_show_the_arm_the_table_and_the_carried_object_in_3d() {
    let dir = tempfile::tempdir().unwrap();
    for (manifest, joints) in [("manifests/melfa_rv3sb_pg70.toml", 6usize), ("manifests/pa10_barrett_jr3.toml", 7)] {
        let rec = dir.path().join("run.mcap");
        let out: Run = eima()
            .arg("run")
            .arg("--manifest")
            .arg(repo().join(manifest))
            .arg(repo().join("actions/pick_and_place.xml"))
            .arg("--scenario")
            .arg(repo().join("scenarios/bottle.toml"))
            .arg("--record")
            .arg(&rec)
            .arg("--json")
            .output()
            .unwrap()
            .into();
        assert_eq!(out.code, 0, "{manifest}: {}", out.stderr);
        let report: Value = serde_json::from_str(&out.stdout).unwrap();
        let scene = read_scene(&rec);

        let topics = [
            ("/tf", "foxglove.FrameTransform"),
            ("/scene/obstacles", "foxglove.SceneUpdate"),
            ("/scene/objects", "foxglove.SceneUpdate"),
            ("/scene/arm", "foxglove.SceneUpdate"),
        ];
        for (topic, name) in topics {
            let schema = &scene["schemas"][topic];
            assert_eq!(schema[0], name, "{manifest} {topic}");
            assert_eq!(schema[1], "jsonschema");
            assert_eq!(schema[2]["title"], name);
        }
        // The base, every joint frame and the tool at each stamp.
        assert_eq!(scene["frames_per_stamp"], serde_json::json!([joints + 2]), "{manifest}");
        assert_eq!(report["joints"].as_array().unwrap().len(), joints);

        // The table, at the start, with the scenario's (the seed action's) size.
        let first = &scene["first_scene"]["entities"];
        let table = first.as_array().unwrap().iter().find(|e| e["id"] == "obstacle/table").expect("the table");
        assert_eq!(table["cubes"][0]["size"], serde_json::json!({"x": 0.8, "y": 1.2, "z": 0.02}), "{manifest}");

        let tool = scene["tool"].as_array().unwrap();
        let bottle = scene["entities"]["object/bottle"].as_array().expect("the bottle in the scene");
        assert_eq!(bottle[0][4], "cylinders", "the scenario's bottle is a cylinder");
        // Foxglove's cylinder size is its bounding box: diameter, diameter, height.
        assert_eq!(bottle[0][5], serde_json::json!({"x": 0.05, "y": 0.05, "z": 0.16}), "{manifest}");
        // Every message of a scene topic holds all of its entities (a player
        // that seeks shows the last one of each topic): one table, one
        // object, one arm.
        let per_message = &scene["entities_per_message"];
        for topic in ["/scene/obstacles", "/scene/objects", "/scene/arm"] {
            assert_eq!(per_message[topic], serde_json::json!([1]), "{manifest} {topic}");
        }
        let arm = scene["entities"]["arm"].as_array().expect("the arm's links");
        assert_eq!(arm[0][1], joints + 2, "the arm's line runs through every frame");

        // Carried: from the lift's start to its end the bottle moves with the tool.
        let (lift, down) = (entered(&scene, "lift_and_move"), entered(&scene, "move_down"));
        let (t0, b0) = (at(tool, lift), at(bottle, lift));
        let (t1, b1) = (at(tool, down), at(bottle, down));
        let moved: f64 = (0..3).map(|i| (t1[i] - t0[i]).powi(2)).sum::<f64>().sqrt();
        assert!(moved > 0.1, "{manifest}: the tool moved {moved} m in lift_and_move");
        for i in 0..3 {
            let (dt, db) = (t1[i] - t0[i], b1[i] - b0[i]);
            assert!((dt - db).abs() < 0.01, "{manifest}: axis {i}: tool moved {dt} m, bottle {db} m");
        }
        // Put down: at the end it stands on the table (centre at half its
        // height) where the tool let it go, and the tool has moved away.
        let end = report["sim_time_s"].as_f64().unwrap();
        let (te, be) = (at(tool, end), at(bottle, end));
        let released = at(bottle, entered(&scene, "move_away"));
        assert!((be[2] - 0.08).abs() < 0.005, "{manifest}: the bottle ends at z {}", be[2]);
        assert!((be[0] - released[0]).abs() < 0.005 && (be[1] - released[1]).abs() < 0.005, "{manifest}");
        assert!((te[2] - be[2]).abs() > 0.02, "{manifest}: the tool moved away");
    }
}

/// The display channels are the simulation's truth: no shipped condition
/// may read them (a condition reading `sim.*` would sense the world, not
/// the platform's sensors).
#[test]
fn no_condition_reads_the_display_channels() {
    for manifest in ["manifests/melfa_rv3sb_pg70.toml", "manifests/pa10_barrett_jr3.toml"] {
        let out = plugins(&repo().join(manifest), &["--json"]);
        assert_eq!(out.code, 0, "{}", out.stderr);
        let listing: Value = serde_json::from_str(&out.stdout).unwrap();
        let text = listing.to_string();
        assert!(text.contains("sim.object_poses") && text.contains("arm.link_poses"), "{manifest}: provided");
        let mut conditions = 0;
        for bundle in listing["bundles"].as_array().unwrap() {
            for c in bundle["components"].as_array().unwrap().iter().filter(|c| c["kind"] == "condition") {
                conditions += 1;
                for r in c["requires"].as_array().unwrap() {
                    let name = r.as_str().or_else(|| r["name"].as_str()).unwrap();
                    assert!(!name.starts_with("sim.") && name != "arm.link_poses", "{}: {name}", c["id"]);
                }
            }
        }
        assert!(conditions > 3, "{manifest}: {conditions} conditions listed");
    }
}
