//! `eima demo [--out DIR]`: the paper's demonstrations on the three
//! platforms (the two seed platforms and the Franka Panda) — the
//! seven-primitive pick-and-place with the bottle and with the salt
//! container, and the heavy bottle whose slip the platform's own sensors
//! detect — with a table of the outcomes and, per run, a report, a recording
//! and a plot (Fig. 7) in `DIR`: of the tactile load on the seed platforms,
//! of the external force estimate along z (the load along gravity, negated)
//! on the Panda, which has no tactile sensing. Each plot shows the run from
//! its grasp to its end (`eima plot --from grasp`), the whole run beneath it
//! as an overview.
//!
//! The heavy bottle runs twice on each seed platform: with the manifest as it is
//! (`grasp_lost` feels the slip itself, as the tactile pattern and centre of
//! pressure move, a few millimetres into the lift), and with the paper's
//! detection, contact loss alone (`grasp_lost`'s pattern and drift limits
//! opened to their maximum), which fires only once the fingers have slid up
//! the bottle (too heavy to lift, it stays on the table) and off its top:
//! the tactile load collapses first, as in the paper's
//! Fig. 7. That variant of the manifest is written beside its recording
//! (`<platform>_heavy_bottle_contact_loss.toml`) and attached to it. The
//! Panda runs it once: its `grasp_lost` has no tactile pattern to open, and
//! with its manifest it already fires only once the fingers close past the
//! bottle.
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
    Manifest, ManifestError, Registry, SearchPath,
    action::{ActionOptions, StateType},
    exec::{Outcome, RunOptions, RunReport, prepare},
    exit,
    scenario::Scenario,
    translate::EmbodiedMachine,
};

use super::{
    Failure,
    plot::{Bound, Window},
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
    /// The plot's signal (`eima plot --signal`); `None`: the total tactile load.
    signal: Option<&'static str>,
}

impl Case {
    const fn new(manifest: &'static str, scenario: &'static str, expected: Outcome) -> Self {
        Case { manifest, scenario, detection: Detection::Manifest, expected, signal: None }
    }
    const fn contact_loss(manifest: &'static str, scenario: &'static str, expected: Outcome) -> Self {
        Case { manifest, scenario, detection: Detection::ContactLoss, expected, signal: None }
    }
    /// A run plotted with `signal`, for a platform without tactile arrays.
    const fn plotting(self, signal: &'static str) -> Self {
        Case { signal: Some(signal), ..self }
    }
}

/// The `grasp_lost` attributes that leave contact loss as the only sign of
/// a lost grasp: a pattern change of 1 (the images disjoint) and a drift of
/// 50 mm (more than any two cell centres of either platform's pads are apart:
/// 47.4 mm on the PG70's 6 × 14, 44.2 mm on the Barrett's 6 × 13) are their
/// schemas' maxima on both seed platforms.
const CONTACT_LOSS_ONLY: [(&str, f64); 2] = [("max_pattern_change", 1.0), ("max_drift", 0.05)];

/// The manifest `text` with the paper's detection: each
/// `[[property.grasp_lost.condition]]` entry whose condition is a platform's
/// `*.grasp_lost` given [`CONTACT_LOSS_ONLY`] in its `attributes` (added, as
/// an inline table, if it has none; its other attributes kept). An edit of
/// the TOML document, which keeps every comment and the layout, so that the
/// variant reads as the manifest it came from, is validated like any
/// manifest, attached to the recording and written beside it, and `eima run
/// --manifest` reproduces the run. Text that is not TOML is handed back as
/// it is, for the manifest's own reading to say where it is wrong. `None` if
/// `text` has no such entry.
fn contact_loss_variant(text: &str) -> Option<String> {
    let Ok(mut doc) = text.parse::<toml_edit::DocumentMut>() else { return Some(text.to_owned()) };
    let conditions = doc.get_mut("property")?.get_mut("grasp_lost")?.get_mut("condition")?;
    // `[[property.grasp_lost.condition]]` tables, or an array of inline tables.
    let entries: Vec<&mut dyn toml_edit::TableLike> = match conditions {
        toml_edit::Item::ArrayOfTables(tables) => {
            tables.iter_mut().map(|t| t as &mut dyn toml_edit::TableLike).collect()
        }
        toml_edit::Item::Value(toml_edit::Value::Array(array)) => array
            .iter_mut()
            .filter_map(|v| v.as_inline_table_mut())
            .map(|t| t as &mut dyn toml_edit::TableLike)
            .collect(),
        _ => return None,
    };
    let mut changed = 0;
    for entry in entries {
        if !entry.get("id").and_then(toml_edit::Item::as_str).is_some_and(|id| id.ends_with(".grasp_lost")) {
            continue;
        }
        let attributes = entry.entry("attributes").or_insert_with(|| toml_edit::value(toml_edit::InlineTable::new()));
        let Some(attributes) = attributes.as_table_like_mut() else { continue };
        for (key, limit) in CONTACT_LOSS_ONLY {
            attributes.insert(key, toml_edit::value(limit));
        }
        changed += 1;
    }
    (changed > 0).then(|| doc.to_string())
}

const ACTION: &str = "actions/pick_and_place.xml";

const MELFA: &str = "manifests/melfa_rv3sb_pg70.toml";
const PA10: &str = "manifests/pa10_barrett_jr3.toml";
const PANDA: &str = "manifests/franka_panda.toml";
/// The Panda's plot: the external force estimate along the base's z
/// (`O_F_ext_hat_K`), the held load along gravity with its sign turned.
const PANDA_SIGNAL: &str = "franka.o_f_ext_hat_k:2";

const CASES: [Case; 11] = [
    Case::new(MELFA, "scenarios/bottle.toml", Outcome::Success),
    Case::new(MELFA, "scenarios/salt.toml", Outcome::Success),
    Case::new(MELFA, "scenarios/heavy_bottle.toml", Outcome::Failure),
    Case::contact_loss(MELFA, "scenarios/heavy_bottle.toml", Outcome::Failure),
    Case::new(PA10, "scenarios/bottle.toml", Outcome::Success),
    Case::new(PA10, "scenarios/salt.toml", Outcome::Success),
    Case::new(PA10, "scenarios/heavy_bottle.toml", Outcome::Failure),
    Case::contact_loss(PA10, "scenarios/heavy_bottle.toml", Outcome::Failure),
    Case::new(PANDA, "scenarios/bottle.toml", Outcome::Success).plotting(PANDA_SIGNAL),
    Case::new(PANDA, "scenarios/salt.toml", Outcome::Success).plotting(PANDA_SIGNAL),
    Case::new(PANDA, "scenarios/heavy_bottle.toml", Outcome::Failure).plotting(PANDA_SIGNAL),
];

/// The window a run is plotted over: from the entry of the action's first
/// grasp state (pick-and-place's `grasp`) to the end of the run, where the
/// grasp, the lift and any slip are (the plot shows the whole run beneath it);
/// the whole run if the run did not go through that state.
fn grasp_window(machine: &EmbodiedMachine, report: &RunReport) -> Window {
    let grasp = machine.states.iter().find(|s| s.ty == StateType::Grasp).map(|s| s.name.as_str());
    // (Left again: time passed in it, so the window is not empty.)
    let visited = grasp.filter(|g| report.states.iter().any(|v| v.name == *g && v.exited_at.is_some()));
    Window { from: visited.map(|g| Bound::State(g.to_owned())), to: None }
}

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
        let manifest_file = root.join(case.manifest);
        let mut manifest_text = std::fs::read_to_string(&manifest_file)
            .map_err(|source| manifest_failure(ManifestError::Read { path: manifest_file.clone(), source }))?;
        if case.detection == Detection::ContactLoss {
            manifest_text = contact_loss_variant(&manifest_text).ok_or_else(|| {
                Failure::new(
                    exit::CONFIG_ERROR,
                    format!(
                        "{}: no [[property.grasp_lost.condition]] of a `*.grasp_lost` condition to give the paper's contact-loss detection",
                        manifest_file.display()
                    ),
                )
            })?;
        }
        // (Read from the manifest's own path: its bundles are found as for it.)
        let manifest = Manifest::from_str(&manifest_text, &manifest_file).map_err(manifest_failure)?;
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
        let file_name = |f: &Path| f.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let mut attachments = Vec::new();
        for (file, media) in [(&action, "application/xml"), (&scenario_file, "application/toml")] {
            let bytes =
                std::fs::read(file).map_err(|e| Failure::new(exit::DATA_ERROR, format!("{}: {e}", file.display())))?;
            attachments.push((file_name(file), media.to_owned(), bytes));
        }
        // The manifest the run used (the variant, for the paper's detection),
        // also written beside the recording when it is not the checkout's.
        let mut manifest_name = file_name(&manifest_file);
        if case.detection == Detection::ContactLoss {
            manifest_name = format!("{stem}.toml");
            write_whole(&out.join(&manifest_name), manifest_text.as_bytes())?;
        }
        attachments.insert(1, (manifest_name, "application/toml".to_owned(), manifest_text.into_bytes()));
        prepared.record_to(&recording, attachments).map_err(|e| Failure::new(exit::IO_ERROR, e))?;
        let started = Instant::now();
        let report = prepared.run(&RunOptions::default());
        let wall = started.elapsed().as_secs_f64();
        let mut text = serde_json::to_string_pretty(&report).map_err(|e| Failure::new(exit::IO_ERROR, e))?;
        text.push('\n');
        write_whole(&out.join(format!("{stem}.json")), text.as_bytes())?;
        // A call that never returned leaves a thread stuck in a plugin: no
        // further run in this process.
        if let Some(f) = report.fault.as_ref().filter(|_| report.stuck()) {
            return Err(Failure::new(exit::FAULT, format!("{stem}: {}; the demo stops here", f.summary())));
        }
        super::plot::plot_file(
            &recording,
            &out.join(format!("{stem}.svg")),
            case.signal,
            &grasp_window(&machine, &report),
        )?;
        let expected = report.result == case.expected && report.recording_error.is_none();
        all_expected &= expected;
        let via = report.states.last().and_then(|s| s.via.as_ref()).map(|v| v.join("+")).unwrap_or_default();
        rows.push([
            manifest.platform.clone(),
            scenario_name,
            format!("{}{}", report.result.name(), if expected { "" } else { " (UNEXPECTED)" }),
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
        "\n{} pick-and-place runs ({ACTION}, lockstep); a report (.json), a recording (.mcap) and a plot (.svg: the tactile load, on the Panda the external force along z, from the grasp on) of each in {}\n{}\n",
        rows.len(),
        out.display(),
        if all_expected {
            "every outcome as expected: both household objects picked and placed on every platform, the heavy bottle \
             felt to slip (`_contact_loss`: detected as the paper did, once the fingers have slid off it)"
        } else {
            "NOT every outcome as expected"
        }
    );
    print_text(&text)?;
    Ok(if all_expected { exit::SUCCESS } else { exit::FAILURE })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The variant of each seed manifest is the manifest with one line
    /// more: the contact-loss attributes after the `grasp_lost` condition's
    /// id; every comment and blank line kept.
    #[test]
    fn the_contact_loss_variant_adds_one_line_and_keeps_the_rest() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
        for manifest in [MELFA, PA10] {
            let text = std::fs::read_to_string(root.join(manifest)).unwrap();
            let variant = contact_loss_variant(&text).unwrap();
            let (before, after): (Vec<&str>, Vec<&str>) = (text.lines().collect(), variant.lines().collect());
            assert_eq!(after.len(), before.len() + 1, "{manifest}:\n{variant}");
            let at = before.iter().zip(&after).position(|(b, a)| b != a).unwrap();
            assert!(before[at - 1].trim_start().starts_with("id =") && before[at - 1].contains(".grasp_lost\""));
            assert_eq!(after[at], "attributes = { max_pattern_change = 1.0, max_drift = 0.05 }", "{manifest}");
            assert_eq!(&after[at + 1..], &before[at..], "{manifest}");
            assert_eq!(&after[..at], &before[..at], "{manifest}");
        }
    }

    /// Attributes of its own are kept (the two limits set among them), in
    /// either form of TOML table; only `*.grasp_lost` conditions change.
    #[test]
    fn the_contact_loss_variant_keeps_an_entrys_own_attributes() {
        let text = "# the map\n[[property.grasp_lost.condition]]\nid = \"weiss.grasp_lost\" # ours\nattributes = { min_contact = 3, max_drift = 0.01 }\n\n[[property.grasp_lost.condition]]\nid = \"x.other\"\n";
        let variant: toml::Table = toml::from_str(&contact_loss_variant(text).unwrap()).unwrap();
        let entries = variant["property"]["grasp_lost"]["condition"].as_array().unwrap();
        let attributes = entries[0]["attributes"].as_table().unwrap();
        assert_eq!(attributes["min_contact"].as_integer(), Some(3));
        assert_eq!(attributes["max_drift"].as_float(), Some(0.05));
        assert_eq!(attributes["max_pattern_change"].as_float(), Some(1.0));
        assert!(entries[1].get("attributes").is_none());
        let kept = contact_loss_variant(text).unwrap();
        assert!(kept.starts_with("# the map\n") && kept.contains("\"weiss.grasp_lost\" # ours\n"), "{kept}");

        let inline = "[property.grasp_lost]\ncondition = [{ id = \"weiss.grasp_lost\" }]\n";
        let variant: toml::Table = toml::from_str(&contact_loss_variant(inline).unwrap()).unwrap();
        assert_eq!(variant["property"]["grasp_lost"]["condition"][0]["attributes"]["max_drift"].as_float(), Some(0.05));
    }

    /// No `*.grasp_lost` condition mapped: no variant; text that is not TOML
    /// is handed back unchanged, for the manifest's reading to report.
    #[test]
    fn no_variant_without_a_grasp_lost_condition() {
        assert_eq!(contact_loss_variant("[[property.grasp_lost.condition]]\nid = \"x.slip\"\n"), None);
        assert_eq!(contact_loss_variant("[property.success]\n"), None);
        assert_eq!(contact_loss_variant("property = 3\n"), None);
        assert_eq!(contact_loss_variant("[property\n").as_deref(), Some("[property\n"));
    }
}
