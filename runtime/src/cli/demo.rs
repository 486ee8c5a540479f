//! `eima demo [--out DIR]`: the paper's demonstrations on both seed
//! platforms — the seven-primitive pick-and-place with the bottle and with
//! the salt container, and the heavy bottle whose slip the platform's own
//! sensors detect — with a table of the outcomes and, per run, a report, a
//! recording and a plot of the tactile load (Fig. 7) in `DIR`.
//!
//! The heavy bottle runs twice on each platform: with the manifest as it is
//! (`grasp_lost` feels the slip itself, as the tactile pattern and centre of
//! pressure move, a few millimetres into the lift), and with the paper's
//! detection, contact loss alone (`grasp_lost`'s pattern and drift limits
//! opened to their maximum), which fires only once the bottle has slid out
//! of the fingers: the tactile load collapses first, as in the paper's
//! Fig. 7.
//!
//! Manifests, actions and scenarios are read from the checkout the `eima`
//! binary was built in (found at build time, or by walking up from the
//! executable), so it works from any working directory. Exit 0 when every
//! outcome is the expected one (the heavy bottle's failure included), 1 otherwise.

use std::{
    path::{Path, PathBuf},
    time::Instant,
};

use eima_plugin_api::AttrValue;
use eima_runtime::{
    Manifest, Registry, SearchPath,
    action::{ActionOptions, Property},
    exec::{Outcome, RunOptions, prepare},
    exit,
    scenario::Scenario,
};

use super::{
    Failure,
    plugins::manifest_failure,
    print_text,
    translate::translate_action,
    validate::{ActionArgs, write_whole},
};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Where to write the reports and recordings (default `./eima-demo/`).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

/// How `grasp_lost` detects a failing grasp in a demonstration run.
#[derive(Clone, Copy, PartialEq)]
enum Detection {
    /// As the manifest maps it: the slip itself.
    Manifest,
    /// The paper's: contact loss only (pattern and drift limits at their maximum).
    ContactLoss,
}

/// One demonstration run.
struct Case {
    manifest: &'static str,
    scenario: &'static str,
    detection: Detection,
    expected: Outcome,
}

impl Case {
    const fn new(manifest: &'static str, scenario: &'static str, expected: Outcome) -> Self {
        Case { manifest, scenario, detection: Detection::Manifest, expected }
    }
    const fn contact_loss(manifest: &'static str, scenario: &'static str, expected: Outcome) -> Self {
        Case { manifest, scenario, detection: Detection::ContactLoss, expected }
    }
}

/// The `grasp_lost` limits that leave contact loss as the only sign of a
/// lost grasp: a pattern change of 1 (the images disjoint) and a drift of
/// 50 mm (longer than the pads) are their schemas' maxima on both platforms.
const CONTACT_LOSS_ONLY: [(&str, f64); 2] = [("max_pattern_change", 1.0), ("max_drift", 0.05)];

/// Opens every `grasp_lost` condition's slip limits to [`CONTACT_LOSS_ONLY`].
fn detect_contact_loss_only(manifest: &mut Manifest) {
    if let Some(rule) = manifest.properties.get_mut(&Property::GraspLost) {
        for c in rule.conditions.iter_mut().filter(|c| c.id.ends_with(".grasp_lost")) {
            for (name, value) in CONTACT_LOSS_ONLY {
                c.attributes.set(name, AttrValue::Number(value));
            }
        }
    }
}

const ACTION: &str = "actions/pick_and_place.xml";

const MELFA: &str = "manifests/melfa_rv3sb_pg70.toml";
const PA10: &str = "manifests/pa10_barrett_jr3.toml";

const CASES: [Case; 8] = [
    Case::new(MELFA, "scenarios/bottle.toml", Outcome::Success),
    Case::new(MELFA, "scenarios/salt.toml", Outcome::Success),
    Case::new(MELFA, "scenarios/heavy_bottle.toml", Outcome::Failure),
    Case::contact_loss(MELFA, "scenarios/heavy_bottle.toml", Outcome::Failure),
    Case::new(PA10, "scenarios/bottle.toml", Outcome::Success),
    Case::new(PA10, "scenarios/salt.toml", Outcome::Success),
    Case::new(PA10, "scenarios/heavy_bottle.toml", Outcome::Failure),
    Case::contact_loss(PA10, "scenarios/heavy_bottle.toml", Outcome::Failure),
];

/// The checkout: where this binary was built, else the first ancestor of
/// the executable that holds `manifests/` and `actions/`.
fn checkout() -> Option<PathBuf> {
    let holds = |d: &Path| d.join("manifests").is_dir() && d.join("actions").is_dir() && d.join("scenarios").is_dir();
    let built = Path::new(env!("CARGO_MANIFEST_DIR")).parent().map(Path::to_path_buf);
    if let Some(d) = built.filter(|d| holds(d)) {
        return Some(d);
    }
    let exe = std::env::current_exe().ok()?;
    exe.ancestors().find(|d| holds(d)).map(Path::to_path_buf)
}

fn outcome_name(o: Outcome) -> &'static str {
    match o {
        Outcome::Success => "success",
        Outcome::Failure => "failure",
        Outcome::Fault => "fault",
    }
}

pub fn run(args: &Args) -> Result<u8, Failure> {
    let root = checkout().ok_or_else(|| {
        Failure::new(
            exit::CONFIG_ERROR,
            "cannot find the checkout's manifests/, actions/ and scenarios/ (eima demo runs from the checkout it was built in)",
        )
    })?;
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("eima-demo"));
    std::fs::create_dir_all(&out).map_err(|e| {
        Failure::new(exit::IO_ERROR, format!("{}: cannot create the output folder: {e}", out.display()))
    })?;
    let mut rows = Vec::new();
    let mut all_expected = true;
    for case in &CASES {
        let mut manifest = Manifest::from_path(&root.join(case.manifest)).map_err(manifest_failure)?;
        if case.detection == Detection::ContactLoss {
            detect_contact_loss_only(&mut manifest);
        }
        let registry = Registry::load(&manifest.bundles, &SearchPath::new(&manifest.dir))
            .map_err(|e| Failure::many(exit::CONFIG_ERROR, e.0))?;
        let action = root.join(ACTION);
        let machine = translate_action(
            &ActionArgs { action: action.clone(), max_bytes: ActionOptions::default().max_bytes },
            &manifest,
            &registry,
        )?;
        let scenario_file = root.join(case.scenario);
        let scenario = Scenario::from_path(&scenario_file, &machine.world)
            .map_err(|e| Failure::many(exit::CONFIG_ERROR, e.messages()))?;
        let mut prepared = prepare(&machine, &manifest, &registry).map_err(|e| Failure::new(exit::CONFIG_ERROR, e))?;
        prepared.use_scenario(&scenario);
        let scenario_name = format!(
            "{}{}",
            Path::new(case.scenario).file_stem().map(|s| s.to_string_lossy()).unwrap_or_default(),
            if case.detection == Detection::ContactLoss { "_contact_loss" } else { "" }
        );
        let stem = format!("{}_{scenario_name}", manifest.platform);
        let recording = out.join(format!("{stem}.mcap"));
        let mut attachments = Vec::new();
        for (file, media) in [
            (&action, "application/xml"),
            (&root.join(case.manifest), "application/toml"),
            (&scenario_file, "application/toml"),
        ] {
            let bytes =
                std::fs::read(file).map_err(|e| Failure::new(exit::DATA_ERROR, format!("{}: {e}", file.display())))?;
            let name = file.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            attachments.push((name, media.to_owned(), bytes));
        }
        prepared.record_to(&recording, attachments).map_err(|e| Failure::new(exit::IO_ERROR, e))?;
        let started = Instant::now();
        let report = prepared.run(&RunOptions::default());
        let wall = started.elapsed().as_secs_f64();
        let mut text = serde_json::to_string_pretty(&report).map_err(|e| Failure::new(exit::IO_ERROR, e))?;
        text.push('\n');
        write_whole(&out.join(format!("{stem}.json")), text.as_bytes())?;
        super::plot::plot_file(&recording, &out.join(format!("{stem}.svg")), None)?;
        let expected = report.result == case.expected && report.recording_error.is_none();
        all_expected &= expected;
        let via = report.states.last().and_then(|s| s.via.as_ref()).map(|v| v.join("+")).unwrap_or_default();
        rows.push([
            manifest.platform.clone(),
            scenario_name,
            format!("{}{}", outcome_name(report.result), if expected { "" } else { " (UNEXPECTED)" }),
            if via.is_empty() { report.final_state.clone() } else { format!("{} via {via}", report.final_state) },
            report.states.len().to_string(),
            format!("{:.3} s", report.sim_time_s),
            format!("{:.1} ms", wall * 1e3),
        ]);
    }
    let header = ["platform", "scenario", "outcome", "final state", "states", "simulated", "wall"];
    let widths: Vec<usize> = (0..header.len())
        .map(|i| rows.iter().map(|r| r[i].chars().count()).chain([header[i].len()]).max().unwrap_or(0))
        .collect();
    let line = |cells: &[String]| {
        cells.iter().zip(&widths).map(|(c, w)| format!("{c:<w$}")).collect::<Vec<_>>().join("  ").trim_end().to_owned()
    };
    let mut text = format!("{}\n", line(&header.map(str::to_owned)));
    for r in &rows {
        text += &format!("{}\n", line(r));
    }
    text += &format!(
        "\n{} pick-and-place runs ({ACTION}, lockstep); a report (.json), a recording (.mcap) and a plot of the tactile load (.svg) of each in {}\n{}\n",
        rows.len(),
        out.display(),
        if all_expected {
            "every outcome as expected: both household objects picked and placed, the heavy bottle felt to slip \
             (`_contact_loss`: detected as the paper did, once it has slid out of the fingers)"
        } else {
            "NOT every outcome as expected"
        }
    );
    print_text(&text)?;
    Ok(if all_expected { exit::SUCCESS } else { exit::FAILURE })
}
