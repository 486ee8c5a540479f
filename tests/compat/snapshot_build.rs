//! Build script of the frozen plugin-api 0.1.0 snapshot that the
//! compatibility tests build from plugin-api's sources: the cfg that compiles
//! them without what 0.1.1 added, and the rustc version plugin-api's own
//! build script records.

use std::process::Command;

fn main() {
    println!("cargo::rustc-check-cfg=cfg(eima_api_snapshot_0_1_0)");
    println!("cargo::rustc-cfg=eima_api_snapshot_0_1_0");
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".to_owned());
    let version = Command::new(rustc)
        .arg("--version")
        .output()
        .ok()
        .and_then(|out| String::from_utf8(out.stdout).ok())
        .map(|s| s.trim().to_owned())
        .unwrap_or_else(|| "rustc (unknown version)".to_owned());
    println!("cargo:rustc-env=EIMA_RUSTC_VERSION={version}");
}
