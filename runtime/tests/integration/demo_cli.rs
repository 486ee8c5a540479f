use std::fs;

use serde_json::Value;

use crate::support::*;

/// A time series: (time s, value).
type Series = Vec<(f64, f64)>;
/// The states entered: (name, time s).
type Entries = Vec<(String, f64)>;

/// The total tactile load (every `weiss.*` array, summed over the arrays'
/// samples of one stamp) against time, and the states entered, read from a
/// recording with the independent Python reader.
fn tactile_load(path: &std::path::Path) -> (Series, Entries) {
    const SCRIPT: &str = r#"
import json, sys
from collections import defaultdict
from mcap.reader import make_reader
load, states = defaultdict(float), []
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
        m = json.loads(message.data)
        if channel.topic.startswith("/sensor/weiss."):
            load[m["time_s"]] += sum(m["values"])
        elif channel.topic == "/state":
            states.append([m["state"], m["time_s"]])
print(json.dumps({"load": sorted(load.items()), "states": states}))
"#;
    let v = python_mcap(SCRIPT, path);
    let load = v["load"].as_array().unwrap().iter().map(|p| (p[0].as_f64().unwrap(), p[1].as_f64().unwrap())).collect();
    let states = v["states"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| (s[0].as_str().unwrap().to_owned(), s[1].as_f64().unwrap()))
        .collect();
    (load, states)
}

/// The paper's Fig. 7 from the demo's recordings of the heavy bottle, on
/// both platforms. In both runs the tactile load rises at the grasp and the
/// failure state is entered from the lift through `grasp_lost`. With the
/// manifests' detection (the slip itself) the failure comes while the
/// fingers still hold the bottle, the load above half its peak; with the
/// paper's (contact loss only) the load first collapses below a tenth of
/// its peak during the lift, the fingers having slid off the bottle, and the failure
/// comes after it — later than the slip's detection.
fn assert_fig7(out: &std::path::Path, platform: &str) {
    let mut failed_at = Vec::new();
    for variant in ["heavy_bottle", "heavy_bottle_contact_loss"] {
        let stem = format!("{platform}_{variant}");
        let (load, states) = tactile_load(&out.join(format!("{stem}.mcap")));
        let entered = |name: &str| states.iter().find(|(s, _)| s == name).unwrap_or_else(|| panic!("{stem}: {name}")).1;
        let (grasp, lift, fail) = (entered("grasp"), entered("lift_and_move"), entered("fail_end"));
        assert_eq!(states.last().unwrap().0, "fail_end", "{stem}");
        let at = |t: f64| load.iter().take_while(|(s, _)| *s <= t + 1e-9).last().map_or(0.0, |(_, v)| *v);
        let peak = load.iter().filter(|(t, _)| *t <= fail).map(|(_, v)| *v).fold(0.0, f64::max);
        let before = at(grasp);
        assert!(at(lift) > 10.0 * before.max(1.0) && at(lift) > 0.5 * peak, "{stem}: no rise at the grasp");
        if variant == "heavy_bottle" {
            assert!(at(fail) > 0.5 * peak, "{stem}: load {} of peak {peak} at the failure", at(fail));
        } else {
            let collapse = load.iter().find(|(t, v)| *t > lift && *v < 0.1 * peak).map(|(t, _)| *t);
            let collapse = collapse.unwrap_or_else(|| panic!("{stem}: the load never collapses"));
            assert!(collapse <= fail, "{stem}: collapse at {collapse} s, failure at {fail} s");
        }
        failed_at.push(fail - lift);
    }
    assert!(failed_at[0] < failed_at[1], "{platform}: the slip is felt before the contact is lost: {failed_at:?}");
}

/// The Panda's Fig. 7 from the demo's recording of the heavy bottle: the
/// load along gravity (−F_z of the external wrench estimate, tared before
/// the lift) rises only once the lift starts (the bottle rests on the table
/// while it is grasped), to the static peak 2μsF, and has fallen towards
/// the sliding 2μkF when the failure state is entered, within 0.3 s of the
/// lift and with the fingers still on the bottle (the width unchanged).
fn assert_panda_fig7(out: &std::path::Path) {
    const SCRIPT: &str = r#"
import json, sys
from mcap.reader import make_reader
load, width, states = [], [], []
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
        m = json.loads(message.data)
        if channel.topic == "/sensor/franka.o_f_ext_hat_k":
            load.append([m["time_s"], -m["values"][2]])
        elif channel.topic == "/sensor/franka_hand.width":
            width.append([m["time_s"], m["values"][0]])
        elif channel.topic == "/state":
            states.append([m["state"], m["time_s"]])
print(json.dumps({"load": load, "width": width, "states": states}))
"#;
    let stem = "franka_panda_heavy_bottle";
    let v = python_mcap(SCRIPT, &out.join(format!("{stem}.mcap")));
    let series = |k: &str| -> Series {
        v[k].as_array().unwrap().iter().map(|p| (p[0].as_f64().unwrap(), p[1].as_f64().unwrap())).collect()
    };
    let (load, width) = (series("load"), series("width"));
    let states: Entries = v["states"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| (s[0].as_str().unwrap().to_owned(), s[1].as_f64().unwrap()))
        .collect();
    let entered = |name: &str| states.iter().find(|(s, _)| s == name).unwrap_or_else(|| panic!("{stem}: {name}")).1;
    let (lift, fail) = (entered("lift_and_move"), entered("fail_end"));
    assert_eq!(states.last().unwrap().0, "fail_end", "{stem}");
    // Means over 20 ms (the estimate's noise is 0.5 N).
    let mean = |s: &Series, from: f64, to: f64| {
        let v: Vec<f64> = s.iter().filter(|(t, _)| *t >= from && *t < to).map(|(_, v)| *v).collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    let tare = mean(&load, lift - 0.05, lift);
    // The static peak: the highest 5 ms mean between the lift and the failure.
    let peak = (0..)
        .map(|k| lift + 0.005 * f64::from(k))
        .take_while(|t| *t < fail)
        .map(|t| mean(&load, t, t + 0.005) - tare)
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(peak > 5.0, "{stem}: the lift loads the hand with {peak} N at most");
    let last = mean(&load, fail - 0.01, fail + 1e-9) - tare;
    assert!(last < 0.9 * peak && last > 0.5 * peak, "{stem}: {last} N at the failure, {peak} N at the peak");
    assert!(fail - lift < 0.3, "{stem}: felt {:.3} s into the lift", fail - lift);
    let w = |t: f64| width.iter().take_while(|(s, _)| *s <= t).last().unwrap().1;
    assert!((w(fail) - w(lift)).abs() < 0.001, "{stem}: width {} then {}: still on the bottle", w(lift), w(fail));
}

/// `eima demo` from an unrelated working directory: the eleven runs (the
/// two seed platforms × bottle, salt, heavy bottle, and the heavy bottle
/// with the paper's contact-loss detection; the Panda × bottle, salt, heavy
/// bottle), exit 0 because every outcome is the expected one, one report,
/// recording and plot per run in `--out`, and the reports agree with the
/// table: the heavy bottle fails through `grasp_lost` in a transport state,
/// the others succeed; the recordings show the paper's Fig. 7
/// ([`assert_fig7`], [`assert_panda_fig7`]).
#[test]
fn the_demo_runs_every_platform_and_writes_a_report_and_recording_per_run() {
    let cwd = tempfile::tempdir().unwrap();
    let out = cwd.path().join("out");
    let r: Run = eima().args(["demo", "--out"]).arg(&out).current_dir(cwd.path()).output().unwrap().into();
    assert_eq!(r.code, 0, "{}\n{}", r.stdout, r.stderr);
    // One table row, one report, one recording and one plot per run: the
    // demo writes no more and no fewer than its table says.
    let rows: Vec<&str> = r.stdout.lines().filter(|l| l.contains(" success ") || l.contains(" failure ")).collect();
    let written = |ext: &str| {
        let mut stems: Vec<String> = fs::read_dir(&out)
            .unwrap()
            .filter_map(|e| e.unwrap().file_name().into_string().ok())
            .filter_map(|n| n.strip_suffix(ext).map(str::to_owned))
            .collect();
        stems.sort();
        stems
    };
    let mut expected = Vec::new();
    for platform in ["melfa_rv3sb_pg70", "pa10_barrett_jr3", "franka_panda"] {
        let seed = platform != "franka_panda";
        let scenarios: &[&str] = if seed {
            &["bottle", "salt", "heavy_bottle", "heavy_bottle_contact_loss"]
        } else {
            &["bottle", "salt", "heavy_bottle"]
        };
        for &scenario in scenarios {
            let stem = format!("{platform}_{scenario}");
            assert!(r.stdout.lines().any(|l| l.starts_with(platform) && l.contains(&format!(" {scenario} "))));
            let report: Value =
                serde_json::from_str(&fs::read_to_string(out.join(format!("{stem}.json"))).unwrap()).unwrap();
            assert!(fs::metadata(out.join(format!("{stem}.mcap"))).unwrap().len() > 1000);
            let svg = fs::read_to_string(out.join(format!("{stem}.svg"))).unwrap();
            assert!(roxmltree::Document::parse(&svg).is_ok(), "{stem}.svg is not valid SVG");
            let last = report["states"].as_array().unwrap().last().unwrap().clone();
            if scenario.starts_with("heavy_bottle") {
                assert_eq!(report["result"], "failure", "{stem}");
                assert_eq!(last["via"], serde_json::json!(["grasp_lost"]), "{stem}");
            } else {
                assert_eq!(report["result"], "success", "{stem}");
            }
            expected.push(stem);
        }
        if !seed {
            assert_panda_fig7(&out);
            continue;
        }
        assert_fig7(&out, platform);
        // The paper's-detection variant of the manifest is written beside
        // its recording, and `eima run` on it repeats the run exactly.
        let stem = format!("{platform}_heavy_bottle_contact_loss");
        let variant = out.join(format!("{stem}.toml"));
        assert!(fs::read_to_string(&variant).unwrap().contains("max_pattern_change = 1.0"), "{stem}");
        let heavy = repo().join("scenarios/heavy_bottle.toml");
        let (again, rerun) = run_json(&variant, "actions/pick_and_place.xml", Some(&heavy));
        assert_eq!(again.code, 1, "{}", again.stderr);
        let demo: Value = serde_json::from_str(&fs::read_to_string(out.join(format!("{stem}.json"))).unwrap()).unwrap();
        assert_eq!(rerun["sim_time_s"], demo["sim_time_s"], "{stem}");
        assert_eq!(rerun["states"], demo["states"], "{stem}");
    }
    expected.sort();
    assert_eq!(rows.len(), expected.len(), "{}", r.stdout);
    for ext in [".json", ".mcap", ".svg"] {
        assert_eq!(written(ext), expected, "the {ext} files written");
    }
}
