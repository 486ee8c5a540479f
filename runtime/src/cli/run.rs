//! `eima run --manifest M.toml (ACTION.xml | --embodied E.json) [--scenario S.toml] [--report OUT.json] [--json]`.
//!
//! A realtime run without `--json` whose stderr is a terminal shows a
//! one-line status view there (platform, state, simulated time, overruns),
//! cleared when the run ends; anywhere else (a pipe, a file, a test) nothing
//! of it is written.

use std::{io::IsTerminal, path::PathBuf};

use eima_runtime::{
    Manifest, Registry, SearchPath,
    action::ActionOptions,
    diagnostic::{Source, Style, render_json_issue},
    exec::{Clock, Outcome, RunOptions, RunReport, StartError, prepare},
    exit,
    scenario::{Scenario, ScenarioError},
    translate::{EMBODIED_FORMAT, EMBODIED_FORMAT_VERSION, EmbodiedMachine, check_embodied},
};

use super::{
    Failure,
    plugins::manifest_failure,
    print_json, print_text,
    translate::translate_action,
    validate::{ActionArgs, write_whole},
};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The platform manifest (TOML).
    #[arg(long, short)]
    manifest: PathBuf,
    /// The abstract action (XML) to translate and run.
    #[arg(required_unless_present = "embodied", conflicts_with = "embodied")]
    action: Option<PathBuf>,
    /// Run an embodied machine (the `eima translate --json` format) instead of an action.
    #[arg(long, value_name = "E.json")]
    embodied: Option<PathBuf>,
    /// The true world to simulate (TOML): objects with their true mass,
    /// friction and pose, obstacles, the noise seed. Without it the world is
    /// the action's beliefs, with nominal friction.
    #[arg(long, value_name = "S.toml")]
    scenario: Option<PathBuf>,
    /// Record the run as MCAP (states, every sensor sample, every command;
    /// the action, the manifest and the scenario attached).
    #[arg(long, value_name = "OUT.mcap")]
    record: Option<PathBuf>,
    /// Write the run report (JSON) to this file.
    #[arg(long, value_name = "OUT.json")]
    report: Option<PathBuf>,
    /// Print the run report as one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// `lockstep`: as fast as possible, deterministic. `realtime`: at the
    /// manifest's control rate in wall-clock time, lateness measured.
    #[arg(long, value_enum, default_value_t = ClockArg::Lockstep)]
    clock: ClockArg,
    /// Serve the slow asynchronous interface on this Unix socket: JSON lines
    /// `{"cmd":"status"}`, `{"cmd":"abort"}`, `{"cmd":"set_attribute",…}`.
    #[arg(long, value_name = "SOCKET")]
    control: Option<PathBuf>,
    /// Give in the report (`state_poses`) where the tool and each object
    /// were as each state was first entered (objects: on a sim driver).
    #[arg(long)]
    poses: bool,
    /// Refuse action files larger than this many bytes.
    #[arg(long, default_value_t = ActionOptions::default().max_bytes, value_name = "BYTES")]
    max_bytes: u64,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum ClockArg {
    Lockstep,
    Realtime,
}

fn read_embodied(path: &std::path::Path, manifest: &Manifest, registry: &Registry) -> Result<EmbodiedMachine, Failure> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        Failure::new(exit::DATA_ERROR, format!("{}: cannot read the embodied machine: {e}", path.display()))
    })?;
    let value: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
        Failure::new(exit::DATA_ERROR, format!("{}:{}:{}: not JSON: {e}", path.display(), e.line(), e.column()))
    })?;
    if value.get("format").and_then(|f| f.as_str()) != Some(EMBODIED_FORMAT) {
        return Err(Failure::new(
            exit::DATA_ERROR,
            format!(
                "{}: not an embodied machine (its `format` is not \"{EMBODIED_FORMAT}\"); write one with `eima translate --json`",
                path.display()
            ),
        ));
    }
    if let Some(v) = value.get("format_version").and_then(|v| v.as_u64())
        && v != u64::from(EMBODIED_FORMAT_VERSION)
    {
        return Err(Failure::new(
            exit::DATA_ERROR,
            format!(
                "{}: embodied-machine format version {v}; this runtime reads version {EMBODIED_FORMAT_VERSION}: translate the action again",
                path.display()
            ),
        ));
    }
    check_embodied(&value, manifest, registry).map_err(|issues| {
        let n = issues.len();
        let source = Source::new(path.display().to_string(), text);
        let style = Style::for_stderr();
        let mut errors: Vec<String> = issues
            .iter()
            .map(|i| render_json_issue(path, &source, &i.pointer, &i.message, i.help.as_deref(), style))
            .collect();
        errors.push(format!(
            "{}: {n} problem{} in the embodied machine: nothing was run; fix it, or translate the action again (`eima translate --json`)",
            path.display(),
            if n == 1 { "" } else { "s" }
        ));
        Failure::many(exit::DATA_ERROR, errors)
    })
}

pub fn run(args: &Args) -> Result<u8, Failure> {
    let manifest = Manifest::from_path(&args.manifest).map_err(manifest_failure)?;
    let registry = Registry::load(&manifest.bundles, &SearchPath::new(&manifest.dir))
        .map_err(|e| Failure::many(exit::CONFIG_ERROR, e.0))?;
    for b in registry.bundles() {
        tracing::info!("bundle `{}` from {}", b.name, b.path.display());
    }
    let machine = match (&args.embodied, &args.action) {
        (Some(path), _) => read_embodied(path, &manifest, &registry)?,
        (None, Some(action)) => {
            translate_action(&ActionArgs { action: action.clone(), max_bytes: args.max_bytes }, &manifest, &registry)?
        }
        (None, None) => unreachable!("clap requires an action or --embodied"),
    };
    if machine.platform != manifest.platform {
        return Err(Failure::new(
            exit::DATA_ERROR,
            format!(
                "the embodied machine is for platform `{}`, the manifest is `{}`",
                machine.platform, manifest.platform
            ),
        ));
    }
    // Checked before anything is built or written: a bad scenario leaves
    // no report and no recording behind.
    let scenario = args
        .scenario
        .as_deref()
        .map(|path| Scenario::from_path(path, &machine.world))
        .transpose()
        .map_err(scenario_failure)?;
    let mut prepared = prepare(&machine, &manifest, &registry).map_err(|e| {
        let code = if matches!(e, StartError::Inconsistent(_)) { exit::DATA_ERROR } else { exit::CONFIG_ERROR };
        Failure::new(code, e)
    })?;
    if let Some(s) = &scenario {
        prepared.use_scenario(s);
    }
    if args.poses {
        prepared.log_poses();
    }
    if let Some(path) = &args.record {
        let mut attachments = Vec::new();
        let source = args
            .action
            .as_ref()
            .map(|a| (a, "application/xml"))
            .or(args.embodied.as_ref().map(|e| (e, "application/json")));
        let toml =
            [Some(&args.manifest), args.scenario.as_ref()].into_iter().flatten().map(|f| (f, "application/toml"));
        for (file, media) in source.into_iter().chain(toml) {
            let bytes =
                std::fs::read(file).map_err(|e| Failure::new(exit::DATA_ERROR, format!("{}: {e}", file.display())))?;
            let name = file.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            attachments.push((name, media.to_owned(), bytes));
        }
        prepared.record_to(path, attachments).map_err(|e| Failure::new(exit::IO_ERROR, e))?;
    }
    if let Some(path) = &args.control {
        prepared.open_control(path).map_err(|e| Failure::new(exit::USAGE, e))?;
    }
    let clock = match args.clock {
        ClockArg::Lockstep => Clock::Lockstep,
        ClockArg::Realtime => Clock::Realtime,
    };
    if show_status(clock, args.json, std::io::stderr().is_terminal()) {
        prepared.show_status(Box::new(std::io::stderr()));
    }
    let report = prepared.run(&RunOptions { clock, ..RunOptions::default() });
    finish(args, &report)
}

/// Whether the status line is drawn: a realtime run, no `--json`, stderr a terminal.
fn show_status(clock: Clock, json: bool, stderr_is_terminal: bool) -> bool {
    clock == Clock::Realtime && !json && stderr_is_terminal
}

/// A scenario that cannot be used: exit 78, one line per problem, and what to do.
pub fn scenario_failure(e: ScenarioError) -> Failure {
    let mut errors = e.render(Style::for_stderr());
    if matches!(e, ScenarioError::Invalid { .. }) {
        errors.push(
            "nothing was run: fix the scenario (its format: docs/scenarios.md in the eima checkout), or run without `--scenario` to simulate the action's own beliefs".to_owned(),
        );
    }
    Failure::many(exit::CONFIG_ERROR, errors)
}

fn finish(args: &Args, report: &RunReport) -> Result<u8, Failure> {
    if let Some(e) = &report.recording_error {
        eprintln!("error: the recording is incomplete: {e}");
    }
    // The fault's one line goes to stderr whatever stdout carries (`--json`).
    if let Some(f) = &report.fault {
        eprintln!("{}", f.summary());
    }
    let value = serde_json::to_value(report).map_err(|e| Failure::new(exit::IO_ERROR, e))?;
    if let Some(path) = &args.report {
        let mut text = serde_json::to_string_pretty(&value).map_err(|e| Failure::new(exit::IO_ERROR, e))?;
        text.push('\n');
        write_whole(path, text.as_bytes())?;
    }
    if args.json {
        print_json(&value)?;
    } else {
        let path: Vec<&str> = report.states.iter().map(|s| s.name.as_str()).collect();
        let mut text = format!(
            "{}: {} in `{}` after {:.3} s ({} ticks)\n  {}\n",
            report.platform,
            report.result.name(),
            report.final_state,
            report.sim_time_s,
            report.ticks,
            path.join(" → ")
        );
        if let Some(f) = &report.fault {
            text += &format!("  {}; safe stop (zero twist, the hand holds its last command)\n", f.summary());
        }
        if let Some(r) = &report.realtime {
            text += &format!(
                "  realtime at {} Hz: lateness p50 {} µs, p99 {} µs, p99.9 {} µs, max {:.0} µs; {} overruns\n",
                r.rate_hz, r.lateness_p50_us, r.lateness_p99_us, r.lateness_p999_us, r.lateness_max_us, r.overruns
            );
        }
        if let Some(s) = &report.stopped {
            text += &format!("  stopped: {s}\n");
        }
        print_text(&text)?;
    }
    if report.recording_error.is_some() && report.result == Outcome::Success {
        return Ok(exit::IO_ERROR);
    }
    Ok(report.result.exit_code())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_status_line_is_for_realtime_runs_on_a_terminal_without_json() {
        assert!(show_status(Clock::Realtime, false, true));
        assert!(!show_status(Clock::Realtime, false, false));
        assert!(!show_status(Clock::Realtime, true, true));
        assert!(!show_status(Clock::Lockstep, false, true));
    }
}
