//! Parse arbitrary bytes as a platform manifest. Nothing may panic.
#![no_main]

use eima_runtime::Manifest;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = Manifest::from_str(text, std::path::Path::new("/fuzz/platform.toml")).map_err(|e| e.to_string());
    }
});
