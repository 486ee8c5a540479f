use std::{
    fs,
    path::{Path, PathBuf},
    process::Command,
};

use serde_json::Value;

use crate::support::*;

/// The plugin-api a compatibility fixture is built against.
enum Api {
    /// The frozen 0.1.0 snapshot: plugin-api's sources without what 0.1.1
    /// appended to the root module.
    Snapshot010,
    /// This workspace's plugin-api, the runtime's own.
    Current,
    /// The runtime's sources under a newer version number of its line.
    Newer(&'static str),
}

fn quoted(p: &Path) -> String {
    format!("{:?}", p.display().to_string())
}

/// Builds `tests/compat/bundle.rs` as bundle `name` against `api`, in a
/// temporary folder, with plain `cargo build --offline` (the target folder
/// is kept under the workspace's `target/` so reruns are quick). Returns the
/// built library.
fn build_fixture(dir: &Path, name: &str, api: Api) -> PathBuf {
    let plugin_api = repo().join("plugin-api");
    let dependency = match api {
        Api::Current => format!("{{ path = {} }}", quoted(&plugin_api)),
        Api::Snapshot010 | Api::Newer(_) => {
            let (version, build) = match api {
                Api::Snapshot010 => ("0.1.0", repo().join("tests/compat/snapshot_build.rs")),
                Api::Newer(v) => (v, plugin_api.join("build.rs")),
                Api::Current => unreachable!(),
            };
            let api_dir = dir.join(format!("plugin-api-{version}"));
            fs::create_dir_all(&api_dir).unwrap();
            fs::write(
                api_dir.join("Cargo.toml"),
                format!(
                    "[package]\nname = \"eima-plugin-api\"\nversion = \"{version}\"\nedition = \"2024\"\nbuild = {}\n\n\
                     [lib]\npath = {}\n\n[dependencies]\nabi_stable = \"0.11.3\"\n",
                    quoted(&build),
                    quoted(&plugin_api.join("src/lib.rs"))
                ),
            )
            .unwrap();
            format!("{{ path = {} }}", quoted(&api_dir))
        }
    };
    let package = dir.join(name);
    fs::create_dir_all(&package).unwrap();
    fs::write(
        package.join("Cargo.toml"),
        format!(
            "[package]\nname = \"{name}\"\nversion = \"0.3.0\"\nedition = \"2024\"\n\
             description = \"compatibility fixture {name}\"\n\n\
             [lib]\nname = \"{name}\"\npath = {}\ncrate-type = [\"cdylib\"]\n\n\
             [dependencies]\neima-plugin-api = {dependency}\n\n[workspace]\n",
            quoted(&repo().join("tests/compat/bundle.rs"))
        ),
    )
    .unwrap();
    fs::copy(repo().join("Cargo.lock"), package.join("Cargo.lock")).unwrap();
    let target = repo().join("target/compat-test");
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let out = Command::new(cargo)
        .args(["build", "--offline", "--quiet", "--target-dir"])
        .arg(&target)
        .current_dir(&package)
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_TARGET_DIR")
        .env_remove("CARGO_BUILD_TARGET_DIR")
        .output()
        .unwrap();
    assert!(out.status.success(), "fixture {name} does not build:\n{}", String::from_utf8_lossy(&out.stderr));
    let lib = target.join("debug").join(eima_runtime::SearchPath::file_name(name));
    assert!(lib.is_file(), "{} was not built", lib.display());
    lib
}

fn plugins_json(dir: &Path, lib: &Path) -> (Run, Option<Value>) {
    let m = manifest(dir, &by_path(lib));
    let r = plugins(&m, &["--json"]);
    let v = serde_json::from_str(&r.stdout).ok();
    (r, v)
}

/// The compatibility policy, one combination each, with bundles really
/// built against each plugin-api version:
/// - the same version loads, with every root-module field;
/// - a bundle built against an older plugin-api of the line (the 0.1.0
///   snapshot, whose root module lacks the field 0.1.1 appended) loads in
///   this newer runtime, and the appended field reads as absent;
/// - a bundle built against a newer plugin-api of the line is refused, the
///   message naming both versions and what to do.
///
/// (A bundle of another release line is refused by
/// `plugins_cli::a_bundle_of_another_plugin_api_major_is_refused`.)
#[test]
fn bundles_load_from_the_same_or_an_older_plugin_api_of_the_line_only() {
    let dir = tempfile::tempdir().unwrap();
    let runtime_api = eima_plugin_api::API_VERSION;

    let same = build_fixture(dir.path(), "eima_compat_same", Api::Current);
    let (r, listing) = plugins_json(dir.path(), &same);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let b = &listing.unwrap()["bundles"][0];
    assert_eq!(b["plugin_api"], runtime_api);
    assert_eq!(b["description"], "compatibility fixture eima_compat_same");

    let older = build_fixture(dir.path(), "eima_compat_older", Api::Snapshot010);
    let (r, listing) = plugins_json(dir.path(), &older);
    assert_eq!(r.code, 0, "an older bundle of the line must load: {}", r.stderr);
    let b = &listing.unwrap()["bundles"][0];
    assert_eq!(b["plugin_api"], "0.1.0");
    assert_eq!(b["description"], Value::Null, "0.1.0 has no description field");
    assert_eq!(b["components"][0]["id"], "compat.after_one_second");

    let newer = build_fixture(dir.path(), "eima_compat_newer", Api::Newer("0.1.99"));
    let (r, _) = plugins_json(dir.path(), &newer);
    assert_refused(
        &r,
        &["plugin-api 0.1.99", &format!("plugin-api {runtime_api}"), "upgrade eima", "rebuild the bundle"],
    );
}
