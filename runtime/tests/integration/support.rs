use std::{
    path::{Path, PathBuf},
    process::{Command, Output},
};

use eima_runtime::SearchPath;

/// The `eima` binary Cargo built for these tests.
pub fn eima() -> Command {
    Command::new(env!("CARGO_BIN_EXE_eima"))
}

/// The repository's root folder.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// Where Cargo put the dev-dependency bundles: beside this test executable.
pub fn deps_dir() -> PathBuf {
    std::env::current_exe().unwrap().parent().unwrap().to_path_buf()
}

/// The built library of bundle (or fixture) `name`.
pub fn bundle_file(name: &str) -> PathBuf {
    let p = deps_dir().join(SearchPath::file_name(name));
    assert!(p.is_file(), "{} was not built", p.display());
    p
}

/// Writes a manifest with the given `[[bundle]]` entries (TOML text) into `dir`.
pub fn manifest(dir: &Path, bundles: &str) -> PathBuf {
    let p = dir.join("platform.toml");
    let text = format!("manifest_version = 1\n\n[platform]\nname = \"test_platform\"\n\n{bundles}");
    std::fs::write(&p, text).unwrap();
    p
}

/// A `[[bundle]]` entry with a path.
pub fn by_path(path: &Path) -> String {
    format!("[[bundle]]\npath = {:?}\n", path.display().to_string())
}

/// A `[[bundle]]` entry with a name.
pub fn by_name(name: &str) -> String {
    format!("[[bundle]]\nname = {name:?}\n")
}

/// The result of running `eima`.
pub struct Run {
    pub code: i32,
    pub stdout: String,
    pub stderr: String,
}

impl From<Output> for Run {
    fn from(o: Output) -> Self {
        Run {
            code: o.status.code().expect("eima was killed by a signal"),
            stdout: String::from_utf8(o.stdout).unwrap(),
            stderr: String::from_utf8(o.stderr).unwrap(),
        }
    }
}

/// `eima run --manifest M ACTION [--scenario S] --json` (ACTION relative to
/// the repository, or absolute), checked not to panic, and its report.
pub fn run_json(manifest: &Path, action: impl AsRef<Path>, scenario: Option<&Path>) -> (Run, serde_json::Value) {
    let mut cmd = eima();
    cmd.arg("run").arg("--manifest").arg(manifest).arg(repo().join(action)).arg("--json");
    if let Some(s) = scenario {
        cmd.arg("--scenario").arg(s);
    }
    let r: Run = cmd.output().unwrap().into();
    assert!(!r.stderr.contains("panicked"), "{}", r.stderr);
    let report = serde_json::from_str(&r.stdout).unwrap_or_else(|e| panic!("{e}: {}\n{}", r.stdout, r.stderr));
    (r, report)
}

/// Runs `eima plugins --manifest M [extra…]`.
pub fn plugins(manifest: &Path, extra: &[&str]) -> Run {
    eima().arg("plugins").arg("--manifest").arg(manifest).args(extra).output().unwrap().into()
}

/// Asserts a refused load: exit 78, no panic or abort, and each `needle` in stderr.
pub fn assert_refused(run: &Run, needles: &[&str]) {
    assert_eq!(run.code, 78, "exit code\nstderr:\n{}", run.stderr);
    assert!(!run.stderr.contains("panicked"), "a panic:\n{}", run.stderr);
    assert!(run.stdout.is_empty(), "output on failure:\n{}", run.stdout);
    for n in needles {
        assert!(run.stderr.contains(n), "stderr lacks {n:?}:\n{}", run.stderr);
    }
}

/// Runs the Python `script` (it reads the MCAP file given as its argument
/// with the independent `mcap` reader, which `.ci/run` installs) on `path`
/// and parses the JSON it prints.
pub fn python_mcap(script: &str, path: &Path) -> serde_json::Value {
    let out =
        std::process::Command::new("python3").arg("-c").arg(script).arg(path).output().expect("python3 is needed");
    assert!(
        out.status.success(),
        "the Python mcap reader failed (is it installed? `python3 -m pip install mcap`):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}
