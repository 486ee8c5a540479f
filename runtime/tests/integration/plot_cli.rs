use std::fs;

use serde_json::Value;

use crate::support::*;

/// A recorded heavy-bottle run on the Melfa, plotted: a valid SVG with one
/// dashed line per state change (as many as the report's states less the
/// initial one), and the tactile load rising at the grasp — low before it,
/// high once the pads squeeze (the paper's Fig. 7).
#[test]
fn a_recording_is_plotted_with_a_line_per_state_change_and_the_grasp_force_rising() {
    let dir = tempfile::tempdir().unwrap();
    let (mcap, svg) = (dir.path().join("heavy.mcap"), dir.path().join("heavy.svg"));
    let r: Run = eima()
        .arg("run")
        .arg("--manifest")
        .arg(repo().join("manifests/melfa_rv3sb_pg70.toml"))
        .arg(repo().join("actions/grasp_lift.xml"))
        .arg("--scenario")
        .arg(repo().join("scenarios/heavy_bottle.toml"))
        .arg("--record")
        .arg(&mcap)
        .arg("--json")
        .output()
        .unwrap()
        .into();
    assert_eq!(r.code, 1, "{}", r.stderr);
    let report: Value = serde_json::from_str(&r.stdout).unwrap();
    let plotted: Run = eima().arg("plot").arg(&mcap).arg("-o").arg(&svg).output().unwrap().into();
    assert_eq!(plotted.code, 0, "{}", plotted.stderr);
    let text = fs::read_to_string(&svg).unwrap();
    let doc = roxmltree::Document::parse(&text).expect("valid SVG (XML)");
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    let lines = doc.descendants().filter(|n| n.attribute("class") == Some("state-change")).count();
    let states = report["states"].as_array().unwrap();
    assert_eq!(lines, states.len() - 1);
    // The signal, back in data units: map the polyline's y through the axis.
    let points: Vec<(f64, f64)> = doc
        .descendants()
        .find(|n| n.attribute("class") == Some("signal"))
        .unwrap()
        .attribute("points")
        .unwrap()
        .split_whitespace()
        .map(|p| {
            let (x, y) = p.split_once(',').unwrap();
            (x.parse().unwrap(), y.parse().unwrap())
        })
        .collect();
    assert!(points.len() > 100);
    // x of the grasp line, from the SVG itself.
    let grasp_x: f64 = doc
        .descendants()
        .filter(|n| n.attribute("class") == Some("state-change"))
        .nth(1)
        .unwrap()
        .attribute("x1")
        .unwrap()
        .parse()
        .unwrap();
    let height = |pred: &dyn Fn(f64) -> bool| {
        let ys: Vec<f64> = points.iter().filter(|p| pred(p.0)).map(|p| p.1).collect();
        ys.iter().sum::<f64>() / ys.len() as f64
    };
    let before = height(&|x| x < grasp_x - 5.0);
    let peak = points.iter().filter(|p| p.0 > grasp_x).map(|p| p.1).fold(f64::INFINITY, f64::min);
    assert!(peak < before - 150.0, "the load rises at the grasp (SVG y: {before:.0} before, {peak:.0} at its peak)");
}

/// Bad input: not a recording, an unknown signal (the recorded ones are
/// listed), a figure that is not SVG — each with its exit code, no figure left.
#[test]
fn plot_refuses_what_it_cannot_plot() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.mcap");
    fs::write(&junk, "not an mcap").unwrap();
    let out = dir.path().join("fig.svg");
    let r: Run = eima().arg("plot").arg(&junk).arg("-o").arg(&out).output().unwrap().into();
    assert_eq!(r.code, 65, "{}", r.stderr);
    assert!(r.stderr.contains("not an MCAP recording"), "{}", r.stderr);
    assert!(!out.exists());
    let png: Run = eima().arg("plot").arg(&junk).arg("-o").arg(dir.path().join("fig.png")).output().unwrap().into();
    assert_eq!(png.code, 2, "{}", png.stderr);

    let mcap = dir.path().join("run.mcap");
    let run: Run = eima()
        .arg("run")
        .arg("--manifest")
        .arg(repo().join("manifests/pa10_barrett_jr3.toml"))
        .arg(repo().join("actions/grasp_lift.xml"))
        .arg("--record")
        .arg(&mcap)
        .output()
        .unwrap()
        .into();
    assert_eq!(run.code, 0, "{}", run.stderr);
    let r: Run =
        eima().arg("plot").arg(&mcap).arg("-o").arg(&out).args(["--signal", "jr3.wrnch:2"]).output().unwrap().into();
    assert_eq!(r.code, 65);
    assert!(r.stderr.contains("no channel `jr3.wrnch`") && r.stderr.contains("jr3.wrench"), "{}", r.stderr);
    let ok: Run =
        eima().arg("plot").arg(&mcap).arg("-o").arg(&out).args(["--signal", "jr3.wrench:2"]).output().unwrap().into();
    assert_eq!(ok.code, 0, "{}", ok.stderr);
    assert!(fs::read_to_string(&out).unwrap().contains("jr3.wrench:2"));
}
