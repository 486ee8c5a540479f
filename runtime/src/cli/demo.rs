//! `eima demo [--out DIR]`: the paper's demonstrations on both seed
//! platforms — the seven-primitive pick-and-place with the bottle and with
//! the salt container, and the heavy bottle whose slip the platform's own
//! sensors detect — with a table of the outcomes and, per run, a report, a
//! recording and a plot of the tactile load (Fig. 7) in `DIR`.
//!
//! Manifests, actions and scenarios are read from the checkout the `eima`
//! binary was built in (found at build time, or by walking up from the
//! executable), so it works from any working directory. Exit 0 when every
//! outcome is the expected one (the heavy bottle's failure included), 1 otherwise.

use std::{
    path::{Path, PathBuf},
    time::Instant,
};

use eima_runtime::{
    Manifest, Registry, SearchPath,
    action::ActionOptions,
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

/// One demonstration run.
struct Case {
    manifest: &'static str,
    scenario: &'static str,
    expected: Outcome,
}

const ACTION: &str = "actions/pick_and_place.xml";

const CASES: [Case; 6] = [
    Case { manifest: "manifests/melfa_rv3sb_pg70.toml", scenario: "scenarios/bottle.toml", expected: Outcome::Success },
    Case { manifest: "manifests/melfa_rv3sb_pg70.toml", scenario: "scenarios/salt.toml", expected: Outcome::Success },
    Case {
        manifest: "manifests/melfa_rv3sb_pg70.toml",
        scenario: "scenarios/heavy_bottle.toml",
        expected: Outcome::Failure,
    },
    Case { manifest: "manifests/pa10_barrett_jr3.toml", scenario: "scenarios/bottle.toml", expected: Outcome::Success },
    Case { manifest: "manifests/pa10_barrett_jr3.toml", scenario: "scenarios/salt.toml", expected: Outcome::Success },
    Case {
        manifest: "manifests/pa10_barrett_jr3.toml",
        scenario: "scenarios/heavy_bottle.toml",
        expected: Outcome::Failure,
    },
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
        let manifest = Manifest::from_path(&root.join(case.manifest)).map_err(manifest_failure)?;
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
        let stem = format!(
            "{}_{}",
            manifest.platform,
            Path::new(case.scenario).file_stem().map(|s| s.to_string_lossy()).unwrap_or_default()
        );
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
            Path::new(case.scenario).file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default(),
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
            "every outcome as expected: both household objects picked and placed, the heavy bottle felt to slip"
        } else {
            "NOT every outcome as expected"
        }
    );
    print_text(&text)?;
    Ok(if all_expected { exit::SUCCESS } else { exit::FAILURE })
}
