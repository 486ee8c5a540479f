use std::{
    fs,
    path::{Path, PathBuf},
    process::Command,
};

use serde_json::Value;

use crate::support::*;

/// Copies `templates/bundle/` into `dir` as a third party would, points its
/// plugin-api dependency at this workspace's, and builds it with plain
/// `cargo build`, offline (the workspace's own build fetched every crate) and
/// with the workspace's lock file, so the versions are the ones the runtime
/// was built with. The build's target folder is kept under the workspace's
/// `target/` so reruns reuse its compiled dependencies; nothing of the
/// runtime is rebuilt. Returns the built bundle.
fn build_template_in(dir: &Path) -> PathBuf {
    let template = repo().join("templates/bundle");
    fs::create_dir_all(dir.join("src")).unwrap();
    fs::copy(template.join("src/lib.rs"), dir.join("src/lib.rs")).unwrap();
    let manifest = fs::read_to_string(template.join("Cargo.toml")).unwrap();
    let plugin_api = repo().join("plugin-api");
    let adjusted = manifest.replace(
        "eima-plugin-api = { path = \"../../plugin-api\" }",
        &format!("eima-plugin-api = {{ path = {:?} }}", plugin_api.display().to_string()),
    );
    assert_ne!(adjusted, manifest, "the template's plugin-api dependency line changed");
    fs::write(dir.join("Cargo.toml"), adjusted).unwrap();
    fs::copy(repo().join("Cargo.lock"), dir.join("Cargo.lock")).unwrap();
    let target = repo().join("target/template-test");
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let out = Command::new(cargo)
        .args(["build", "--offline", "--quiet"])
        .arg("--target-dir")
        .arg(&target)
        .current_dir(dir)
        // The test's own build settings are not the template's business.
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_TARGET_DIR")
        .env_remove("CARGO_BUILD_TARGET_DIR")
        .output()
        .unwrap();
    assert!(out.status.success(), "the template does not build:\n{}", String::from_utf8_lossy(&out.stderr));
    let lib = target.join("debug").join(eima_runtime::SearchPath::file_name("eima_template_bundle"));
    assert!(lib.is_file(), "{} was not built", lib.display());
    lib
}

/// A third party's bundle, built outside the workspace against its
/// plugin-api, dropped into a copy of the Melfa manifest by path: its
/// controller dwells in the release state and its condition joins `success`
/// (the arm must also have settled). No part of the runtime is rebuilt: the
/// `eima` binary is the one these tests were built with. The new components
/// are really used: they appear in the embodied machine, the release state
/// lasts at least the dwell, and every `success` transition waits for the
/// arm to settle.
#[test]
fn a_bundle_built_outside_the_workspace_is_used_by_a_manifest() {
    let dir = tempfile::tempdir().unwrap();
    let lib = build_template_in(&dir.path().join("my-bundle"));

    let seed = fs::read_to_string(repo().join("manifests/melfa_rv3sb_pg70.toml")).unwrap();
    let release_rule = "[[state]]\ntype = \"release\"\n[[state.controller]]\nid = \"common.cartesian_move_to_pose\"\npriority = 10\nattributes = { max_linear_speed = 0.05 }\n";
    assert!(seed.contains(release_rule), "the seed manifest's release rule changed");
    let dwell = 1.0;
    let manifest = seed
        .replace(
            release_rule,
            &format!(
                "[[state]]\ntype = \"release\"\n[[state.controller]]\nid = \"template.dwell\"\npriority = 10\nattributes = {{ seconds = {dwell} }}\n"
            ),
        )
        .replace(
            "[[property.success.condition]]\nid = \"common.controllers_done\"\n",
            "[[property.success.condition]]\nid = \"common.controllers_done\"\n\n[[property.success.condition]]\nid = \"template.arm_settled\"\nattributes = { window_s = 0.2 }\n",
        )
        + &format!("\n[[bundle]]\npath = {:?}\n", lib.display().to_string());
    let m = dir.path().join("melfa_with_my_bundle.toml");
    fs::write(&m, &manifest).unwrap();

    let listing: Run = eima().args(["plugins", "--json", "--manifest"]).arg(&m).output().unwrap().into();
    assert_eq!(listing.code, 0, "{}", listing.stderr);
    assert!(listing.stdout.contains("template.dwell") && listing.stdout.contains("template.arm_settled"));

    let translated: Run = eima()
        .arg("translate")
        .arg("--manifest")
        .arg(&m)
        .arg(repo().join("actions/pick_and_place.xml"))
        .arg("--json")
        .output()
        .unwrap()
        .into();
    assert_eq!(translated.code, 0, "{}", translated.stderr);
    let machine: Value = serde_json::from_str(&translated.stdout).unwrap();
    let release = machine["states"].as_array().unwrap().iter().find(|s| s["name"] == "release").unwrap();
    assert_eq!(release["controllers"][0]["id"], "template.dwell");
    assert_eq!(release["controllers"][0]["attributes"]["seconds"], dwell);

    let run = |manifest: &Path| -> (Run, Value) {
        let r: Run = eima()
            .arg("run")
            .arg("--manifest")
            .arg(manifest)
            .arg(repo().join("actions/pick_and_place.xml"))
            .arg("--scenario")
            .arg(repo().join("scenarios/bottle.toml"))
            .arg("--json")
            .output()
            .unwrap()
            .into();
        let rep = serde_json::from_str(&r.stdout).unwrap_or_else(|e| panic!("{e}\n{}", r.stderr));
        (r, rep)
    };
    let duration = |rep: &Value, name: &str| {
        let s = rep["states"].as_array().unwrap().iter().find(|s| s["name"] == name).unwrap();
        s["exited_at"].as_f64().unwrap() - s["entered_at"].as_f64().unwrap()
    };
    let (with, rep) = run(&m);
    assert_eq!(with.code, 0, "{rep:#}\n{}", with.stderr);
    assert!(duration(&rep, "release") >= dwell, "the release dwells: {rep:#}");
    let (plain, base) = run(&repo().join("manifests/melfa_rv3sb_pg70.toml"));
    assert_eq!(plain.code, 0);
    assert!(duration(&base, "release") < dwell, "without the bundle the release is quicker: {base:#}");
    // Waiting for the arm to settle lengthens every state left on `success`.
    assert!(duration(&rep, "approach") > duration(&base, "approach"));
}
