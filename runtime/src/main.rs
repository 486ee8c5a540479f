//! `eima`: run embodiment-independent manipulation actions on robot platforms.

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
