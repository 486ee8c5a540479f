//! The `eima` command's exit codes (sysexits), as DESIGN.md fixes them.

/// A success end state was reached, or the command did what was asked.
pub const SUCCESS: u8 = 0;
/// A failure end state was reached (the machine's own failure detection).
pub const FAILURE: u8 = 1;
/// The command line was wrong.
pub const USAGE: u8 = 2;
/// The action is invalid (XML), or the mapping cannot translate it.
pub const DATA_ERROR: u8 = 65;
/// A plugin faulted: the run ended in a safe stop.
pub const FAULT: u8 = 70;
/// An output could not be written (stdout, a report, an exported file).
pub const IO_ERROR: u8 = 74;
/// The configuration is invalid: a manifest, a scenario, or a bundle that will not load.
pub const CONFIG_ERROR: u8 = 78;
