//! The command line: argument parsing, logging, and one module per command.

use std::{io::Write, process::ExitCode};

use clap::{Parser, Subcommand};
use eima_runtime::exit;

mod demo;
mod font;
mod plot;
mod plugins;
mod run;
mod serve;
mod sweep;
mod sweep_map;
mod translate;
mod validate;

/// Embodiment-independent robot manipulation: validate, translate and run
/// abstract actions on robot platforms described by a manifest.
#[derive(Debug, Parser)]
#[command(name = "eima", version, about, long_about = None)]
struct Cli {
    /// More log output on stderr (-v: info, -vv: debug, -vvv: trace).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,

    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The paper's demonstrations on every platform: pick-and-place with the bottle and the salt, and the heavy bottle that slips.
    Demo(demo::Args),
    /// Check an abstract action (XML): every problem, with file:line:col. Exit 0 valid, 65 invalid.
    Validate(validate::ValidateArgs),
    /// Write an abstract action in another format (W3C SCXML).
    Export(validate::ExportArgs),
    /// Translate an abstract action for one platform: the embodied machine it runs.
    Translate(translate::Args),
    /// Run an action (or an embodied machine) on a platform. Exit 0 success, 1 failure, 70 fault.
    Run(run::Args),
    /// Load the bundles a manifest names and list every component they provide.
    Plugins(plugins::Args),
    /// Plot a recorded signal (default: the total tactile load) with a line at every state change (SVG or PNG), over the whole run or a window of it (--from/--to).
    Plot(plot::Args),
    /// Run an action over a grid of the world's factors (mass, friction, position) on each platform: rows and a map of the outcome.
    Sweep(sweep::Args),
    /// Stay connected to the robot and run the actions clients submit, one at a time (JSON lines on a Unix socket). SIGINT/SIGTERM end it, exit 0.
    Serve(serve::ServeArgs),
    /// Submit an action to a server (`eima serve`); --wait for its outcome.
    Submit(serve::SubmitArgs),
    /// A server's status, or one action's (--id).
    Status(serve::StatusArgs),
}

/// A command's failure: one or more errors for stderr, and the exit code.
pub struct Failure {
    pub code: u8,
    pub errors: Vec<String>,
}

impl Failure {
    pub fn new(code: u8, error: impl std::fmt::Display) -> Self {
        Self { code, errors: vec![error.to_string()] }
    }

    pub fn many(code: u8, errors: impl IntoIterator<Item = impl std::fmt::Display>) -> Self {
        Self { code, errors: errors.into_iter().map(|e| e.to_string()).collect() }
    }
}

pub fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let code = if e.use_stderr() { exit::USAGE } else { exit::SUCCESS };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    init_logging(cli.verbose);
    let result = match cli.command {
        Command::Demo(args) => demo::run(&args),
        Command::Validate(args) => validate::validate(&args),
        Command::Export(args) => validate::export(&args),
        Command::Translate(args) => translate::run(&args),
        Command::Run(args) => run::run(&args),
        Command::Plugins(args) => plugins::run(&args),
        Command::Plot(args) => plot::run(&args),
        Command::Sweep(args) => sweep::run(&args),
        Command::Serve(args) => serve::serve(&args),
        Command::Submit(args) => serve::submit(&args),
        Command::Status(args) => serve::status(&args),
    };
    match result {
        Ok(code) => ExitCode::from(code),
        Err(failure) => {
            let mut stderr = std::io::stderr().lock();
            for error in &failure.errors {
                let _ = writeln!(stderr, "error: {error}");
            }
            ExitCode::from(failure.code)
        }
    }
}

fn init_logging(verbose: u8) {
    let level = match verbose {
        0 => tracing::Level::WARN,
        1 => tracing::Level::INFO,
        2 => tracing::Level::DEBUG,
        _ => tracing::Level::TRACE,
    };
    // Colours only on a terminal: piped or captured stderr stays plain text.
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let _ = tracing_subscriber::fmt()
        .with_max_level(level)
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_ansi(ansi)
        .try_init();
}

/// Writes `text` on stdout. A closed pipe (`eima … | head`) is not an error.
pub fn print_text(text: &str) -> Result<(), Failure> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        Err(e) => Err(Failure::new(exit::IO_ERROR, format!("cannot write to stdout: {e}"))),
    }
}

/// Writes `value` as one JSON object on stdout.
pub fn print_json(value: &serde_json::Value) -> Result<(), Failure> {
    let mut text = serde_json::to_string_pretty(value)
        .map_err(|e| Failure::new(exit::IO_ERROR, format!("cannot encode JSON: {e}")))?;
    text.push('\n');
    print_text(&text)
}
