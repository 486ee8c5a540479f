//! The Panda's URDF through `eima run`: the manifest's `urdf` driver
//! attribute is a file attribute, resolved relative to the manifest's
//! folder (not the working directory), and a URDF whose chain the arm cannot
//! be built from is refused before anything runs, at its file and line.
//!
//! Everything else the Panda is held to — the same actions and scenarios as
//! the other platforms, the envelope, faults, the mapping — is in
//! `platforms_cli`, where it is one of the platforms.

use std::{
    fs,
    path::{Path, PathBuf},
};

use crate::support::*;

const MANIFEST: &str = "manifests/franka_panda.toml";
const URDF: &str = "plugins/franka-panda/urdf/panda.urdf";
/// The manifest's driver attribute, as the checkout's manifest gives it.
const URDF_ATTRIBUTE: &str = "urdf = \"../plugins/franka-panda/urdf/panda.urdf\"";

/// The Panda's manifest copied into `dir`, its `urdf` attribute `urdf`
/// (as written: relative or not), and the shipped URDF, edited by `edit`,
/// copied to `dir/urdf/panda.urdf`. Returns the manifest and the URDF copy.
fn copied(dir: &Path, urdf: &str, edit: impl Fn(&str) -> String) -> (PathBuf, PathBuf) {
    let text = fs::read_to_string(repo().join(MANIFEST)).unwrap();
    assert!(text.contains(URDF_ATTRIBUTE), "the manifest's urdf attribute changed: {text}");
    let manifest = dir.join("franka_panda.toml");
    fs::write(&manifest, text.replace(URDF_ATTRIBUTE, &format!("urdf = {urdf:?}"))).unwrap();
    fs::create_dir_all(dir.join("urdf")).unwrap();
    let copy = dir.join("urdf/panda.urdf");
    fs::write(&copy, edit(&fs::read_to_string(repo().join(URDF)).unwrap())).unwrap();
    (manifest, copy)
}

/// `eima run --manifest M actions/grasp_lift.xml --scenario scenarios/bottle.toml`
/// from working directory `cwd`.
fn run_from(cwd: &Path, manifest: &Path) -> Run {
    eima()
        .arg("run")
        .arg("--manifest")
        .arg(manifest)
        .arg(repo().join("actions/grasp_lift.xml"))
        .arg("--scenario")
        .arg(repo().join("scenarios/bottle.toml"))
        .arg("--json")
        .current_dir(cwd)
        .output()
        .unwrap()
        .into()
}

/// The line (1-based) of the first line of `text` containing `needle`.
fn line_of(text: &str, needle: &str) -> usize {
    text.lines().position(|l| l.contains(needle)).unwrap_or_else(|| panic!("{needle} not in the URDF")) + 1
}

/// A copy of the manifest in a folder of its own, naming a copy of the URDF
/// relative to itself (`urdf/panda.urdf`), runs the grasp-and-lift to its
/// success end state, from a working directory where that relative path
/// names nothing — the path is the manifest's folder's — and gives the same
/// report as the checkout's manifest with the checkout's URDF.
#[test]
fn a_copied_panda_manifest_with_a_relative_urdf_runs_from_any_folder() {
    let dir = tempfile::tempdir().unwrap();
    let cwd = tempfile::tempdir().unwrap();
    let (manifest, _) = copied(dir.path(), "urdf/panda.urdf", str::to_owned);
    let r = run_from(cwd.path(), &manifest);
    assert_eq!(r.code, 0, "{}\n{}", r.stdout, r.stderr);
    let copy: serde_json::Value = serde_json::from_str(&r.stdout).unwrap();
    assert_eq!(copy["result"], "success");
    let (r, original) =
        run_json(&repo().join(MANIFEST), "actions/grasp_lift.xml", Some(&repo().join("scenarios/bottle.toml")));
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert_eq!(copy["states"], original["states"]);
    assert_eq!(copy["final_tool_pose"], original["final_tool_pose"]);

    // The copy is the one read: without it the run is refused, naming it.
    fs::remove_file(dir.path().join("urdf/panda.urdf")).unwrap();
    let r = run_from(cwd.path(), &manifest);
    assert_eq!(r.code, 78, "{}", r.stderr);
    assert!(!r.stderr.contains("panicked"), "{}", r.stderr);
    assert!(r.stderr.contains("panda.urdf"), "{}", r.stderr);
}

/// A URDF with a prismatic joint on the chain (the elbow, J4) — or a
/// continuous one — is refused before anything runs: exit 78, and stderr
/// names the URDF's file and the joint's line and says what is wrong.
#[test]
fn a_panda_urdf_with_a_prismatic_or_continuous_joint_on_the_chain_is_refused_at_its_line() {
    for kind in ["prismatic", "continuous"] {
        let dir = tempfile::tempdir().unwrap();
        let joint = "<joint name=\"panda_joint4\" type=\"revolute\">";
        let (manifest, copy) = copied(dir.path(), "urdf/panda.urdf", |t| {
            assert!(t.contains(joint), "the URDF's J4 changed");
            t.replace(joint, &format!("<joint name=\"panda_joint4\" type=\"{kind}\">"))
        });
        let line = line_of(&fs::read_to_string(&copy).unwrap(), "name=\"panda_joint4\"");
        let r = run_from(dir.path(), &manifest);
        assert_eq!(r.code, 78, "{kind}: {}\n{}", r.stdout, r.stderr);
        assert!(!r.stderr.contains("panicked"), "{}", r.stderr);
        assert!(r.stdout.trim().is_empty() || !r.stdout.contains("\"result\""), "{kind}: a run: {}", r.stdout);
        assert!(r.stderr.contains(&format!("panda.urdf:{line}")), "{kind}: no panda.urdf:{line} in\n{}", r.stderr);
        assert!(r.stderr.contains(kind) && r.stderr.contains("panda_joint4"), "{kind}: {}", r.stderr);
    }
}

/// A prismatic joint off the chain (the fingers', as shipped) is ignored:
/// the shipped URDF has two, and it runs (the test above and
/// `platforms_cli`); a chain that names a link the URDF lacks is refused at
/// the URDF, exit 78.
#[test]
fn a_panda_urdf_missing_a_link_of_the_chain_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (manifest, _) = copied(dir.path(), "urdf/panda.urdf", |t| {
        let link = "<child link=\"panda_link5\"/>";
        assert!(t.contains(link), "the URDF's J5 changed");
        t.replace(link, "<child link=\"panda_link5_missing\"/>")
    });
    let r = run_from(dir.path(), &manifest);
    assert_eq!(r.code, 78, "{}\n{}", r.stdout, r.stderr);
    assert!(!r.stderr.contains("panicked"), "{}", r.stderr);
    assert!(r.stderr.contains("panda.urdf:"), "{}", r.stderr);
}

/// Regression (issue 18): the heavy bottle (3× the believed mass) lifted
/// only 3 cm or 6 cm instead of 15 cm fails on every platform. The Panda
/// once felt nothing here — the jaws slid up the bottle at 2μkF, a steady
/// load like that of a lighter bottle held, and never reached its top — and
/// the action *succeeded* with the bottle still on the table; it now feels
/// the load fall from the static peak as the fingertips' shear gives way.
#[test]
fn a_heavy_bottle_lifted_a_few_centimetres_fails_on_every_platform() {
    let dir = tempfile::tempdir().unwrap();
    let text = fs::read_to_string(repo().join("actions/grasp_lift.xml")).unwrap();
    let lift = "<state name=\"lift_object\"";
    let at = text.find(lift).expect("a lift_object state");
    let target = "<position>0 0 0.15</position>";
    let start = at + text[at..].find(target).expect("the lift's 0.15 m");
    for height in ["0.03", "0.06"] {
        let action = dir.path().join(format!("lift_{height}.xml"));
        fs::write(
            &action,
            format!("{}<position>0 0 {height}</position>{}", &text[..start], &text[start + target.len()..]),
        )
        .unwrap();
        for manifest in ["manifests/melfa_rv3sb_pg70.toml", "manifests/pa10_barrett_jr3.toml", MANIFEST] {
            let (r, rep) = run_json(&repo().join(manifest), &action, Some(&repo().join("scenarios/heavy_bottle.toml")));
            assert_eq!(r.code, 1, "{manifest}: lifted {height} m: {:#}", rep["states"]);
        }
    }
}
