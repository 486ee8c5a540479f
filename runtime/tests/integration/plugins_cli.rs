use std::fs;

use eima_runtime::{Manifest, Registry, SearchPath};
use serde_json::Value;

use crate::support::*;

// --- the seed manifests ---

/// The JSON listing of each seed manifest is what the runtime library loads
/// from the same manifest, component by component.
#[test]
fn seed_manifests_list_their_components_as_json() {
    for entry in fs::read_dir(repo().join("manifests")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let run = plugins(&path, &["--json"]);
        assert_eq!(run.code, 0, "{}: {}", path.display(), run.stderr);
        let listing: Value = serde_json::from_str(&run.stdout).expect("valid JSON");

        // The same manifest, loaded in-process the way the binary does.
        let manifest = Manifest::from_path(&path).unwrap();
        let search = SearchPath::with(
            std::env::var_os("EIMA_PLUGIN_PATH"),
            &manifest.dir,
            Some(env!("CARGO_BIN_EXE_eima").into()),
        );
        let registry = Registry::load(&manifest.bundles, &search).unwrap();

        let bundles = listing["bundles"].as_array().unwrap();
        assert_eq!(bundles.len(), registry.bundles().len());
        for (json, loaded) in bundles.iter().zip(registry.bundles()) {
            assert_eq!(json["name"], loaded.name.as_str());
            let file = std::path::PathBuf::from(json["path"].as_str().unwrap());
            assert!(file.is_absolute() && file.is_file(), "{}", file.display());
            assert_eq!(json["found_in"], loaded.found_in.key());
            let components = json["components"].as_array().unwrap();
            assert!(!components.is_empty());
            assert_eq!(components.len(), loaded.components.len());
            for (c, d) in components.iter().zip(&loaded.components) {
                assert_eq!(c["id"], d.id.as_str());
                assert_eq!(c["kind"], d.kind.name());
                let actuators: Vec<&str> = d.actuators.iter().map(|a| a.as_str()).collect();
                assert_eq!(c["actuators"], serde_json::json!(actuators));
                let requires: Vec<&str> = d.requires.iter().map(|a| a.name.as_str()).collect();
                assert_eq!(c["requires"], serde_json::json!(requires));
                let names: Vec<&str> = d.attributes.iter().map(|a| a.name.as_str()).collect();
                let json_names: Vec<&str> =
                    c["attributes"].as_array().unwrap().iter().map(|a| a["name"].as_str().unwrap()).collect();
                assert_eq!(json_names, names);
            }
        }
    }
}

/// Inside `cargo test` the bundle is found by name in the executable's `deps/`.
#[test]
fn bundles_are_found_by_name_beside_the_executable() {
    let dir = tempfile::tempdir().unwrap();
    let m = manifest(dir.path(), &by_name("eima_common"));
    let run = plugins(&m, &["--json"]);
    assert_eq!(run.code, 0, "{}", run.stderr);
    let listing: Value = serde_json::from_str(&run.stdout).unwrap();
    let found_in = listing["bundles"][0]["found_in"].as_str().unwrap();
    assert!(found_in.starts_with("executable"), "{found_in}");
}

/// `$EIMA_PLUGIN_PATH` is searched before anything else.
#[test]
fn plugin_path_is_searched_first() {
    let dir = tempfile::tempdir().unwrap();
    let lib = dir.path().join("libs");
    fs::create_dir(&lib).unwrap();
    let copy = lib.join(SearchPath::file_name("eima_common"));
    fs::copy(bundle_file("eima_common"), &copy).unwrap();
    let m = manifest(dir.path(), &by_name("eima_common"));
    let run: Run =
        eima().args(["plugins", "--json", "--manifest"]).arg(&m).env("EIMA_PLUGIN_PATH", &lib).output().unwrap().into();
    assert_eq!(run.code, 0, "{}", run.stderr);
    let listing: Value = serde_json::from_str(&run.stdout).unwrap();
    assert_eq!(listing["bundles"][0]["path"], copy.display().to_string());
    assert_eq!(listing["bundles"][0]["found_in"], "EIMA_PLUGIN_PATH");
}

/// The text listing names every component with its kind and schema.
#[test]
fn text_listing_names_every_component() {
    let run = plugins(&repo().join("manifests/melfa_rv3sb_pg70.toml"), &[]);
    assert_eq!(run.code, 0, "{}", run.stderr);
    let json = plugins(&repo().join("manifests/melfa_rv3sb_pg70.toml"), &["--json"]);
    let listing: Value = serde_json::from_str(&json.stdout).unwrap();
    for c in listing["bundles"][0]["components"].as_array().unwrap() {
        let line = format!("{} {}", c["kind"].as_str().unwrap(), c["id"].as_str().unwrap());
        assert!(run.stdout.contains(&line), "missing {line:?} in\n{}", run.stdout);
        for a in c["attributes"].as_array().unwrap() {
            assert!(run.stdout.contains(&format!("attribute {} (", a["name"].as_str().unwrap())));
        }
    }
}

// --- every way a bundle is refused: exit 78, the full path, the reason ---

#[test]
fn a_text_file_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("notes.so");
    fs::write(&f, "these are not machine instructions\n").unwrap();
    let run = plugins(&manifest(dir.path(), &by_path(&f)), &[]);
    assert_refused(&run, &[&f.display().to_string(), "not a shared library", "text file"]);
}

/// A program (here the `eima` binary itself, which every test machine has)
/// is refused as one, not loaded.
#[test]
fn an_executable_program_is_refused() {
    let program = std::path::Path::new(env!("CARGO_BIN_EXE_eima"));
    let dir = tempfile::tempdir().unwrap();
    let run = plugins(&manifest(dir.path(), &by_path(program)), &[]);
    assert_refused(&run, &[&program.display().to_string(), "not a shared library", "executable program"]);
}

#[test]
fn a_missing_file_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let m = manifest(dir.path(), "[[bundle]]\npath = \"gone/libnothing.so\"\n");
    let run = plugins(&m, &[]);
    let full = dir.path().join("gone/libnothing.so");
    assert_refused(&run, &[&full.display().to_string(), "no such file"]);
}

#[test]
fn random_bytes_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("noise.so");
    // A deterministic pseudo-random sequence (xorshift), not text, not ELF.
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    let bytes: Vec<u8> = (0..8192)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 56) as u8
        })
        .collect();
    fs::write(&f, bytes).unwrap();
    let run = plugins(&manifest(dir.path(), &by_path(&f)), &[]);
    assert_refused(&run, &[&f.display().to_string(), "not a shared library", "header"]);
}

#[test]
fn an_empty_file_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("empty.so");
    fs::write(&f, b"").unwrap();
    let run = plugins(&manifest(dir.path(), &by_path(&f)), &[]);
    assert_refused(&run, &[&f.display().to_string(), "empty"]);
}

#[test]
fn a_library_built_without_the_macro_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let f = bundle_file("eima_fixture_plain_cdylib");
    let run = plugins(&manifest(dir.path(), &by_path(&f)), &[]);
    assert_refused(&run, &[&f.display().to_string(), "not an eima bundle", "eima_bundle_info"]);
}

#[test]
fn a_bundle_of_another_plugin_api_major_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let f = bundle_file("eima_fixture_foreign_api");
    let run = plugins(&manifest(dir.path(), &by_path(&f)), &[]);
    let runtime_line = format!("plugin-api 0.{}", eima_plugin_api::API_VERSION_MINOR);
    assert_refused(
        &run,
        &[&f.display().to_string(), "built against plugin-api 9", &runtime_line, "rebuild the bundle"],
    );
}

#[test]
fn a_bundle_built_with_panic_abort_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let f = bundle_file("eima_fixture_panic_abort");
    let run = plugins(&manifest(dir.path(), &by_path(&f)), &[]);
    assert_refused(&run, &[&f.display().to_string(), "panic = \"abort\"", "rebuild it with panic = \"unwind\""]);
}

#[test]
fn a_root_module_of_another_layout_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let f = bundle_file("eima_fixture_wrong_layout");
    let run = plugins(&manifest(dir.path(), &by_path(&f)), &[]);
    assert_refused(&run, &[&f.display().to_string(), "stable-ABI check", "BundleRoot", "WrongRoot"]);
}

/// The pin is checked before the file is opened: a pinned text file reports
/// the pin, not the file type.
#[test]
fn a_sha256_pin_mismatch_is_refused_before_opening() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("x.so");
    fs::write(&f, "not a library").unwrap();
    let pin = "0".repeat(64);
    let m = manifest(dir.path(), &format!("{}sha256 = \"{pin}\"\n", by_path(&f)));
    let run = plugins(&m, &[]);
    assert_refused(&run, &[&f.display().to_string(), "sha256 is", &pin]);
    assert!(!run.stderr.contains("not a shared library"), "{}", run.stderr);
}

#[test]
fn a_matching_sha256_pin_loads() {
    let dir = tempfile::tempdir().unwrap();
    let f = bundle_file("eima_common");
    // The pin from another implementation of sha256 (Python's hashlib),
    // so a wrong digest in eima could not pin and check itself.
    let out = python()
        .args(["-c", "import hashlib, sys; print(hashlib.sha256(open(sys.argv[1], 'rb').read()).hexdigest())"])
        .arg(&f)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let digest = String::from_utf8(out.stdout).unwrap().trim().to_owned();
    assert_eq!(eima_runtime::plugin::sha256_file(&f).unwrap(), digest);
    let m = manifest(dir.path(), &format!("{}sha256 = \"{}\"\n", by_path(&f), digest.to_uppercase()));
    let run = plugins(&m, &[]);
    assert_eq!(run.code, 0, "{}", run.stderr);
}

#[test]
fn one_component_id_in_two_bundles_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let original = bundle_file("eima_fixture_misbehaving");
    let copy = dir.path().join("libsecond_copy.so");
    fs::copy(&original, &copy).unwrap();
    let m = manifest(dir.path(), &format!("{}{}", by_path(&original), by_path(&copy)));
    let run = plugins(&m, &[]);
    assert_refused(&run, &["provided by two bundles", &original.display().to_string(), &copy.display().to_string()]);
}

#[test]
fn an_unknown_bundle_name_lists_the_folders_searched() {
    let dir = tempfile::tempdir().unwrap();
    let run = plugins(&manifest(dir.path(), &by_name("no_such_bundle")), &[]);
    assert_refused(
        &run,
        &[
            "`no_such_bundle`",
            &SearchPath::file_name("no_such_bundle"),
            &dir.path().display().to_string(),
            "EIMA_PLUGIN_PATH",
        ],
    );
}

/// Every failing bundle of a manifest is reported, not only the first.
#[test]
fn every_bad_bundle_is_reported_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("empty.so");
    fs::write(&empty, b"").unwrap();
    let plain = bundle_file("eima_fixture_plain_cdylib");
    let m = manifest(dir.path(), &format!("{}{}{}", by_path(&empty), by_name("eima_common"), by_path(&plain)));
    let run = plugins(&m, &[]);
    assert_refused(&run, &[&empty.display().to_string(), &plain.display().to_string()]);
    assert_eq!(run.stderr.matches("error: ").count(), 2, "{}", run.stderr);
}

// --- manifests and usage ---

#[test]
fn a_misspelt_manifest_key_names_its_toml_path_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let m = dir.path().join("m.toml");
    fs::write(
        &m,
        "manifest_version = 1\n[platform]\nname = \"p\"\n[[bundle]]\nname = \"eima_common\"\nsha265 = \"00\"\n",
    )
    .unwrap();
    let run = plugins(&m, &[]);
    assert_refused(
        &run,
        &[&format!("{}:6:1", m.display()), "bundle[0].sha265", "unknown key `sha265` (did you mean `sha256`?)"],
    );
}

#[test]
fn every_manifest_problem_is_reported_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let m = dir.path().join("m.toml");
    fs::write(
        &m,
        "manifest_version = 7\n[platform]\nname = \"p\"\n[[bundle]]\nname = \"a\"\npath = \"b\"\n[[bundle]]\nname = \"c\"\nsha256 = \"xyz\"\n",
    )
    .unwrap();
    let run = plugins(&m, &[]);
    assert_refused(&run, &[":1:20: `manifest_version`", ":6:8: `bundle[0].path`", ":9:10: `bundle[1].sha256`"]);
}

#[test]
fn a_manifest_that_is_not_toml_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let m = dir.path().join("m.toml");
    fs::write(&m, "manifest_version = 1\n[platform\n").unwrap();
    let run = plugins(&m, &[]);
    assert_refused(&run, &[&format!("{}:2:", m.display()), "not valid TOML"]);
}

#[test]
fn a_missing_manifest_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let m = dir.path().join("absent.toml");
    let run = plugins(&m, &[]);
    assert_refused(&run, &[&m.display().to_string(), "cannot read the manifest"]);
}

#[test]
fn a_usage_error_exits_2() {
    let run: Run = eima().args(["plugins"]).output().unwrap().into();
    assert_eq!(run.code, 2, "{}", run.stderr);
    assert!(run.stderr.contains("--manifest"), "{}", run.stderr);
}

/// Regression: nothing stopped a condition from reading the simulator's
/// ground truth (`sim.object_poses`) and so "working" only in simulation.
/// A bundle whose controller or condition reads a display-only channel is
/// refused at load, the component and the channel named.
#[test]
fn a_bundle_whose_condition_reads_the_simulators_truth_is_refused_at_load() {
    let dir = tempfile::tempdir().unwrap();
    let m = manifest(dir.path(), &by_path(&bundle_file("eima_fixture_ground_truth")));
    let run = plugins(&m, &[]);
    assert_refused(&run, &["condition `cheat.object_lifted` reads `sim.object_poses`", "display-only channel"]);
    // The same refusal before a run.
    let r: Run =
        eima().arg("run").arg("--manifest").arg(&m).arg(repo().join("actions/grasp_lift.xml")).output().unwrap().into();
    assert_refused(&r, &["cheat.object_lifted", "sim.object_poses"]);
}
