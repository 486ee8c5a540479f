//! `eima validate ACTION.xml [--json]` and `eima export --scxml ACTION.xml`.

use std::path::{Path, PathBuf};

use eima_runtime::{
    action::{ActionOptions, CheckedAction, check_file, to_scxml},
    diagnostic::Style,
    exit,
};
use serde_json::json;

use super::{Failure, print_json, print_text};

/// Options shared by every command that reads an action.
#[derive(Debug, clap::Args)]
pub struct ActionArgs {
    /// The abstract action (XML).
    pub action: PathBuf,
    /// Refuse action files larger than this many bytes (read nothing of them).
    #[arg(long, default_value_t = ActionOptions::default().max_bytes, value_name = "BYTES")]
    pub max_bytes: u64,
}

impl ActionArgs {
    fn options(&self) -> ActionOptions {
        ActionOptions { max_bytes: self.max_bytes, ..ActionOptions::default() }
    }
}

#[derive(Debug, clap::Args)]
pub struct ValidateArgs {
    #[command(flatten)]
    action: ActionArgs,
    /// Print one JSON object on stdout: {"valid", "diagnostics": [{"severity", "message", "line", "column"}]}.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    #[command(flatten)]
    action: ActionArgs,
    /// Write W3C SCXML (the only format for now).
    #[arg(long, required = true)]
    scxml: bool,
    /// Write to this file instead of stdout (written whole or not at all).
    #[arg(long, short)]
    output: Option<PathBuf>,
}

/// Reads and checks an action; an unreadable file is an invalid action (65).
pub fn read_action(args: &ActionArgs) -> Result<CheckedAction, Failure> {
    check_file(&args.action, &args.options()).map_err(|e| Failure::new(exit::DATA_ERROR, e))
}

/// The diagnostics as JSON objects.
pub fn diagnostics_json(checked: &CheckedAction) -> Vec<serde_json::Value> {
    checked
        .diagnostics
        .iter()
        .map(|d| {
            let (line, column) = checked.source.line_col(d.span.start);
            json!({
                "severity": d.severity.name(),
                "message": d.message,
                "line": line,
                "column": column,
                "help": d.help,
            })
        })
        .collect()
}

pub fn validate(args: &ValidateArgs) -> Result<u8, Failure> {
    let checked = match read_action(&args.action) {
        Ok(c) => c,
        // `--json` prints one object whatever happens.
        Err(f) if args.json => {
            let diagnostics: Vec<_> = f
                .errors
                .iter()
                .map(|e| json!({"severity": "error", "message": e, "line": null, "column": null, "help": null}))
                .collect();
            print_json(&json!({ "valid": false, "diagnostics": diagnostics }))?;
            return Ok(f.code);
        }
        Err(f) => return Err(f),
    };
    let code = if checked.is_valid() { exit::SUCCESS } else { exit::DATA_ERROR };
    if args.json {
        print_json(&json!({ "valid": checked.is_valid(), "diagnostics": diagnostics_json(&checked) }))?;
    } else {
        eprint!("{}", checked.render_styled(Style::for_stderr()));
        if checked.is_valid() {
            let m = checked.machine.as_ref().expect("valid");
            print_text(&format!(
                "{}: valid: {} states, {} transitions{}\n",
                args.action.action.display(),
                m.states.len(),
                m.transitions.len(),
                match checked.diagnostics.len() {
                    0 => String::new(),
                    n => format!(", {n} warning{}", if n == 1 { "" } else { "s" }),
                }
            ))?;
        } else {
            let n = checked.errors().count();
            eprintln!("{}: invalid: {n} error{}", args.action.action.display(), if n == 1 { "" } else { "s" });
        }
    }
    Ok(code)
}

pub fn export(args: &ExportArgs) -> Result<u8, Failure> {
    debug_assert!(args.scxml);
    let checked = read_action(&args.action)?;
    let Some(machine) = &checked.machine else {
        eprint!("{}", checked.render_styled(Style::for_stderr()));
        return Err(Failure::new(
            exit::DATA_ERROR,
            format!("{} is not a valid action; nothing exported", args.action.action.display()),
        ));
    };
    eprint!("{}", checked.render_styled(Style::for_stderr()));
    let doc = to_scxml(machine);
    match &args.output {
        None => print_text(&doc)?,
        Some(path) => write_whole(path, doc.as_bytes())?,
    }
    Ok(exit::SUCCESS)
}

/// Writes a file whole or not at all: into a temporary file beside it, then renamed.
pub fn write_whole(path: &Path, bytes: &[u8]) -> Result<(), Failure> {
    eima_runtime::record::write_whole(path, bytes).map_err(|e| Failure::new(exit::IO_ERROR, e))
}
