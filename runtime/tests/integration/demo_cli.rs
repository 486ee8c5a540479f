use std::fs;

use serde_json::Value;

use crate::support::*;

/// `eima demo` from an unrelated working directory: the six runs (two
/// platforms × bottle, salt, heavy bottle), exit 0 because every outcome is
/// the expected one, one report and one recording per run in `--out`, and
/// the reports agree with the table: the heavy bottle fails through
/// `grasp_lost` in a transport state, the others succeed.
#[test]
fn the_demo_runs_both_platforms_and_writes_a_report_and_recording_per_run() {
    let cwd = tempfile::tempdir().unwrap();
    let out = cwd.path().join("out");
    let r: Run = eima().args(["demo", "--out"]).arg(&out).current_dir(cwd.path()).output().unwrap().into();
    assert_eq!(r.code, 0, "{}\n{}", r.stdout, r.stderr);
    let mut reports = 0;
    for platform in ["melfa_rv3sb_pg70", "pa10_barrett_jr3"] {
        for scenario in ["bottle", "salt", "heavy_bottle"] {
            let stem = format!("{platform}_{scenario}");
            assert!(r.stdout.lines().any(|l| l.starts_with(platform) && l.contains(&format!(" {scenario} "))));
            let report: Value =
                serde_json::from_str(&fs::read_to_string(out.join(format!("{stem}.json"))).unwrap()).unwrap();
            assert!(fs::metadata(out.join(format!("{stem}.mcap"))).unwrap().len() > 1000);
            let svg = fs::read_to_string(out.join(format!("{stem}.svg"))).unwrap();
            assert!(roxmltree::Document::parse(&svg).is_ok(), "{stem}.svg is not valid SVG");
            let last = report["states"].as_array().unwrap().last().unwrap().clone();
            if scenario == "heavy_bottle" {
                assert_eq!(report["result"], "failure", "{stem}");
                assert_eq!(last["via"], serde_json::json!(["grasp_lost"]), "{stem}");
            } else {
                assert_eq!(report["result"], "success", "{stem}");
            }
            reports += 1;
        }
    }
    assert_eq!(reports, 6);
}
