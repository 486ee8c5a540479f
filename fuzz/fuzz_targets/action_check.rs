//! Parse + validate arbitrary bytes as an action; render every diagnostic
//! (which exercises the line/column code on every span); export valid
//! machines to SCXML. Nothing may panic.
#![no_main]

use eima_runtime::action::{ActionOptions, check_text, to_scxml};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let options = ActionOptions { max_bytes: 1 << 20, max_depth: 32 };
    let checked = check_text("fuzz.xml", data, &options);
    let rendered = checked.render();
    assert_eq!(checked.diagnostics.is_empty(), rendered.is_empty());
    for d in &checked.diagnostics {
        let _ = checked.source.line_col(d.span.start);
        let _ = checked.source.line_col(d.span.end);
    }
    if let Some(machine) = &checked.machine {
        assert!(machine.initial < machine.states.len());
        let scxml = to_scxml(machine);
        assert!(scxml.starts_with("<?xml"));
    }
});
