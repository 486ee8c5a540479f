//! Records the rustc that builds plugin-api, so every bundle's info symbol can
//! name the compiler it was built with (one crate graph is built by one rustc).

use std::process::Command;

fn main() {
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".to_owned());
    let version = Command::new(rustc)
        .arg("--version")
        .output()
        .ok()
        .and_then(|out| String::from_utf8(out.stdout).ok())
        .map(|s| s.trim().to_owned())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "rustc (unknown version)".to_owned());
    println!("cargo:rustc-env=EIMA_RUSTC_VERSION={version}");
    println!("cargo:rerun-if-env-changed=RUSTC");
    // Set only by the frozen 0.1.0 snapshot the compatibility tests build
    // (tests/compat/): it compiles these sources without what 0.1.1 added.
    println!("cargo::rustc-check-cfg=cfg(eima_api_snapshot_0_1_0)");
    println!("cargo:rerun-if-changed=build.rs");
}
