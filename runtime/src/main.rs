//! `eima`: run embodiment-independent manipulation actions on robot platforms.

mod cli;

// Counts the runtime's allocations, so a run can report how many happened
// inside its ticks (none should).
#[global_allocator]
static ALLOCATOR: eima_plugin_api::CountingAllocator = eima_plugin_api::CountingAllocator;

fn main() -> std::process::ExitCode {
    cli::main()
}
