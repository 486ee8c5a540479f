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

/// The test platform's manifest (`tests/fixtures/manifests/test_platform.toml`)
/// written into `dir` with each `(from, to)` edit applied once (each `from`
/// must be in it).
pub fn test_manifest(dir: &Path, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = std::fs::read_to_string(repo().join("tests/fixtures/manifests/test_platform.toml")).unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "{from:?} not in the test manifest");
        text = text.replacen(from, to, 1);
    }
    let p = dir.join("platform.toml");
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
/// with the independent `mcap` reader) on `path` and parses the JSON it prints.
pub fn python_mcap(script: &str, path: &Path) -> serde_json::Value {
    let out = python().arg("-c").arg(script).arg(path).output().expect("python3 ran once already");
    assert!(out.status.success(), "the Python script failed:\n{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The pinned Python packages the tests read eima's outputs with.
const PYTHON_REQUIREMENTS: &str = include_str!("../python-requirements.txt");

/// A `python3` command that imports the pinned test packages
/// (`runtime/tests/python-requirements.txt`: the `mcap` reader, `jsonschema`,
/// an SCXML interpreter), which the first call installs with
/// `pip install --target` into a folder under `target/tmp/`. Safe with tests
/// in parallel, in threads and in processes (a file lock); nothing goes into
/// the system's Python. Without Python 3 or pip the test fails with one line
/// naming what to install.
pub fn python() -> Command {
    static SITE: std::sync::OnceLock<Result<PathBuf, String>> = std::sync::OnceLock::new();
    match SITE.get_or_init(install_python_packages) {
        Ok(site) => {
            let mut c = Command::new("python3");
            // Our folder first, the user's site-packages not at all: the
            // pinned versions are the ones imported.
            c.arg("-s").env("PYTHONPATH", site).env("PYTHONDONTWRITEBYTECODE", "1");
            c
        }
        Err(e) => panic!("{e}"),
    }
}

/// Installs [`PYTHON_REQUIREMENTS`] once per requirements text and Python
/// version, and gives the folder to put on `PYTHONPATH`.
fn install_python_packages() -> Result<PathBuf, String> {
    const DEBIAN: &str = "(Debian, Ubuntu: `apt-get install python3 python3-pip`)";
    let version = Command::new("python3")
        .args(["-c", "import sys; print('%d.%d' % sys.version_info[:2])"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .ok_or(format!(
            "the tests read eima's outputs with Python 3, and `python3` does not run: install it {DEBIAN}"
        ))?;
    let version = String::from_utf8_lossy(&version.stdout).trim().to_owned();
    let pip = Command::new("python3").args(["-m", "pip", "--version"]).output();
    if !pip.is_ok_and(|o| o.status.success()) {
        return Err(format!(
            "the tests install their Python packages with pip, and `python3 -m pip` does not run: install it {DEBIAN}"
        ));
    }
    // One folder per requirements text and Python version (FNV-1a).
    let hash = (PYTHON_REQUIREMENTS.to_owned() + &version)
        .bytes()
        .fold(0xcbf2_9ce4_8422_2325_u64, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3));
    let root = Path::new(env!("CARGO_TARGET_TMPDIR"));
    let site = root.join(format!("python{version}-{hash:016x}"));
    let done = site.join(".installed");
    std::fs::create_dir_all(root).map_err(|e| format!("{}: {e}", root.display()))?;
    let lock_path = root.join(format!("python{version}-{hash:016x}.lock"));
    let lock = std::fs::File::create(&lock_path).map_err(|e| format!("{}: {e}", lock_path.display()))?;
    lock.lock().map_err(|e| format!("{}: cannot lock: {e}", lock_path.display()))?;
    if done.is_file() {
        return Ok(site);
    }
    // A folder left by an interrupted install is started again.
    let _ = std::fs::remove_dir_all(&site);
    let requirements = root.join(format!("python{version}-{hash:016x}.txt"));
    std::fs::write(&requirements, PYTHON_REQUIREMENTS).map_err(|e| format!("{}: {e}", requirements.display()))?;
    let out = Command::new("python3")
        .args(["-m", "pip", "install", "--quiet", "--disable-pip-version-check", "--no-input", "--no-deps"])
        .args(["--only-binary", ":all:", "--target"])
        .arg(&site)
        .arg("-r")
        .arg(&requirements)
        .output()
        .map_err(|e| format!("python3 -m pip: {e}"))?;
    if !out.status.success() {
        let stderr = String::from_utf8_lossy(&out.stderr);
        let last = stderr.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("no message");
        return Err(format!(
            "installing the tests' Python packages ({}) into {} failed: {last}",
            "runtime/tests/python-requirements.txt",
            site.display()
        ));
    }
    std::fs::write(&done, PYTHON_REQUIREMENTS).map_err(|e| format!("{}: {e}", done.display()))?;
    Ok(site)
}

/// A platform's manifest with the misbehaving bundle added and `controller`
/// (a TOML `[[state.controller]]` body) added to the state rule that starts
/// with `rule`, and `budgets` appended.
pub fn with_fixture(dir: &Path, manifest: &str, rule: &str, controller: &str, budgets: &str) -> PathBuf {
    let text = std::fs::read_to_string(repo().join(manifest)).unwrap();
    let bundles = "[[bundle]]\nname = \"eima_common\"\n";
    assert!(text.contains(bundles), "{manifest}: {bundles:?}");
    let mut text = text.replacen(bundles, &format!("{bundles}\n[[bundle]]\nname = \"eima_fixture_misbehaving\"\n"), 1);
    let at = text.find(rule).unwrap_or_else(|| panic!("{manifest}: no {rule:?}"));
    let first = at + text[at..].find("[[state.controller]]").unwrap();
    text.insert_str(first, &format!("[[state.controller]]\n{controller}\n"));
    text.push_str(&format!("\n{budgets}\n"));
    let p = dir.join("platform.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// The test platform with a controller that never returns from `step` in
/// its guarded moves (`preshape_hand`, entered by a transition), and `budgets`.
pub fn hanging(dir: &Path, budgets: &str) -> PathBuf {
    let hang = "id = \"fixture.hang_in_step\"\npriority = 0";
    with_fixture(dir, "tests/fixtures/manifests/test_platform.toml", "movement = \"guarded\"", hang, budgets)
}
