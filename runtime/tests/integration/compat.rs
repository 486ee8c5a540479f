use std::{
    fs,
    path::{Path, PathBuf},
    process::Command,
};

use serde_json::Value;

use crate::support::*;

/// The plugin-api a compatibility fixture is built against.
enum Api {
    /// The frozen plugin-api 0.1.2 sources (`tests/compat/plugin-api-0.1.2`),
    /// the last release of the previous line.
    Frozen012,
    /// This workspace's plugin-api, the runtime's own.
    Current,
    /// The runtime's sources under a newer version number of its line.
    Newer(&'static str),
}

fn quoted(p: &Path) -> String {
    format!("{:?}", p.display().to_string())
}

/// A plugin-api package of `version` over the sources `lib` (its build
/// script `build`, its dependencies `dependencies`), written in `dir`.
fn api_package(dir: &Path, version: &str, build: &Path, lib: &Path, dependencies: &str) -> String {
    let api_dir = dir.join(format!("plugin-api-{version}"));
    fs::create_dir_all(&api_dir).unwrap();
    fs::write(
        api_dir.join("Cargo.toml"),
        format!(
            "[package]\nname = \"eima-plugin-api\"\nversion = \"{version}\"\nedition = \"2024\"\nbuild = {}\n\n\
             [lib]\npath = {}\n\n[dependencies]\n{dependencies}",
            quoted(build),
            quoted(lib)
        ),
    )
    .unwrap();
    format!("{{ path = {} }}", quoted(&api_dir))
}

/// Builds `source` (under `tests/compat/`) as bundle `name` against `api`,
/// in a temporary folder, with plain `cargo build --offline` (the target
/// folder is kept under the workspace's `target/` so reruns are quick).
/// Returns the built library.
fn build_fixture(dir: &Path, name: &str, source: &str, api: Api) -> PathBuf {
    let plugin_api = repo().join("plugin-api");
    let dependency = match api {
        Api::Current => format!("{{ path = {} }}", quoted(&plugin_api)),
        Api::Frozen012 => {
            let frozen = repo().join("tests/compat/plugin-api-0.1.2");
            api_package(dir, "0.1.2", &frozen.join("build.rs"), &frozen.join("src/lib.rs"), "abi_stable = \"0.11.3\"\n")
        }
        Api::Newer(version) => {
            let dependencies = format!(
                "abi_stable = \"0.11.3\"\nserde = \"1\"\neima-plugin-api-derive = {{ path = {} }}\neima-world = {{ path = {} }}\n",
                quoted(&plugin_api.join("derive")),
                quoted(&repo().join("world"))
            );
            api_package(dir, version, &plugin_api.join("build.rs"), &plugin_api.join("src/lib.rs"), &dependencies)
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
            quoted(&repo().join("tests/compat").join(source))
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
/// - a bundle built against a newer plugin-api of the line is refused, the
///   message naming both versions and what to do;
/// - a bundle of the previous release line, built from the frozen 0.1.2
///   sources, is refused with the sentence that says what to rebuild.
///
/// (0.2.0 is the first release of its line, so no older bundle of the line
/// exists yet: the first root-module field 0.2.1 appends gets the
/// older-loads-in-newer combination back, as 0.1.1 had it.)
#[test]
fn bundles_load_from_their_own_plugin_api_line_only() {
    let dir = tempfile::tempdir().unwrap();
    let runtime_api = eima_plugin_api::API_VERSION;

    let same = build_fixture(dir.path(), "eima_compat_same", "bundle.rs", Api::Current);
    let (r, listing) = plugins_json(dir.path(), &same);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let b = &listing.unwrap()["bundles"][0];
    assert_eq!(b["plugin_api"], runtime_api);
    assert_eq!(b["description"], "compatibility fixture eima_compat_same");
    assert_eq!(b["components"][0]["id"], "compat.after_one_second");

    let newer = build_fixture(dir.path(), "eima_compat_newer", "bundle.rs", Api::Newer("0.2.99"));
    let (r, _) = plugins_json(dir.path(), &newer);
    assert_refused(
        &r,
        &["plugin-api 0.2.99", &format!("plugin-api {runtime_api}"), "upgrade eima", "rebuild the bundle"],
    );

    let old = build_fixture(dir.path(), "eima_compat_old_line", "bundle_0_1.rs", Api::Frozen012);
    let (r, _) = plugins_json(dir.path(), &old);
    assert_refused(&r, &["was built against plugin-api 0.1.2", "rebuild the bundle against plugin-api 0.2"]);
}
