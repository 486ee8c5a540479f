use std::{
    collections::{HashMap, VecDeque},
    fs,
    io::Write as _,
    path::{Path, PathBuf},
    process::Stdio,
};

use eima_runtime::action::{ActionOptions, Property, StateType, check_file};
use serde_json::{Value, json};

use crate::support::*;

const SCXML_NS: &str = "http://www.w3.org/2005/07/scxml";
const EIMA_NS: &str = "https://eima.invalid/scxml/1";
const MELFA: &str = "manifests/melfa_rv3sb_pg70.toml";

/// `eima export --scxml ACTION -o DIR/machine.scxml`, checked to succeed and
/// to write what it prints without `-o`; the file.
fn export(action: &Path, dir: &Path) -> PathBuf {
    let out = dir.join("machine.scxml");
    let run: Run = eima().args(["export", "--scxml"]).arg(action).arg("-o").arg(&out).output().unwrap().into();
    assert_eq!(run.code, 0, "{}", run.stderr);
    let stdout: Run = eima().args(["export", "--scxml"]).arg(action).output().unwrap().into();
    assert_eq!(stdout.stdout, fs::read_to_string(&out).unwrap());
    out
}

/// `eima translate --manifest M ACTION --json`: the machine eima runs,
/// implicit transitions included.
fn translate(manifest: &Path, action: &Path) -> Value {
    let run: Run =
        eima().arg("translate").arg("--manifest").arg(manifest).arg(action).arg("--json").output().unwrap().into();
    assert_eq!(run.code, 0, "{}", run.stderr);
    serde_json::from_str(&run.stdout).unwrap()
}

/// The properties of an embodied transition, in order, each once (a
/// property may map to several conditions).
fn properties(t: &Value) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for c in t["conditions"].as_array().unwrap() {
        let p = c["property"].as_str().unwrap().to_owned();
        if !out.contains(&p) {
            out.push(p);
        }
    }
    out
}

/// The export's event for a conjunction of properties, by the documented
/// rule (actions/README.md): the names in Table I's order, joined by `_and_`.
fn event<S: AsRef<str>>(props: &[S]) -> String {
    let mut sorted: Vec<Property> =
        props.iter().map(|p| Property::from_name(p.as_ref()).unwrap_or_else(|| panic!("{}", p.as_ref()))).collect();
    sorted.sort();
    sorted.iter().map(|p| p.name()).collect::<Vec<_>>().join("_and_")
}

/// Loads an SCXML document in python-statemachine's SCXML processor (the
/// engine under test), and for each list of events starts the machine
/// afresh, sends them in order and records the active configuration after
/// the start and after each event.
const ENGINE: &str = r#"
import json, sys
from statemachine.io import load

request = json.load(sys.stdin)
machine = load(request["scxml"])
runs = []
for events in request["runs"]:
    sm = machine()
    trace = [sorted(sm.configuration_values)]
    for e in events:
        sm.send(e)
        trace.append(sorted(sm.configuration_values))
    runs.append({"trace": trace, "terminated": sm.is_terminated})
print(json.dumps({
    "name": machine.name,
    "states": [{"id": s.id, "final": s.final} for s in machine.states],
    "runs": runs,
}))
"#;

/// What the engine did with one document.
struct Engine {
    /// The machine's name (the document's `name`).
    name: String,
    /// Its top-level states: id and whether final.
    states: Vec<(String, bool)>,
    /// Per run: the state after the start and after each event, and whether
    /// it ended in a final state.
    runs: Vec<(Vec<String>, bool)>,
}

fn engine(scxml: &Path, runs: &[Vec<String>]) -> Engine {
    let mut child = python()
        .arg("-c")
        .arg(ENGINE)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python3 runs");
    let request = json!({ "scxml": scxml, "runs": runs });
    child.stdin.take().unwrap().write_all(request.to_string().as_bytes()).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "the SCXML engine refused {}:\n{}",
        scxml.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let text = |v: &Value| v.as_str().unwrap().to_owned();
    Engine {
        name: text(&v["name"]),
        states: v["states"].as_array().unwrap().iter().map(|s| (text(&s["id"]), s["final"] == true)).collect(),
        runs: v["runs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| {
                let trace = r["trace"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|c| {
                        let c = c.as_array().unwrap();
                        assert_eq!(c.len(), 1, "one active state at a time: {c:?}");
                        text(&c[0])
                    })
                    .collect();
                (trace, r["terminated"] == true)
            })
            .collect(),
    }
}

/// A run of eima's, as the engine should replay it: the events of the
/// transitions taken (each visit's `via`), the states visited, and the final one.
struct Replay {
    what: String,
    events: Vec<String>,
    states: Vec<String>,
    terminates: bool,
}

impl Replay {
    /// From an `eima run --json` report.
    fn of_report(what: String, report: &Value) -> Self {
        let visits = report["states"].as_array().unwrap();
        let states: Vec<String> = visits.iter().map(|s| s["name"].as_str().unwrap().to_owned()).collect();
        assert!(visits[0].get("via").is_none(), "{what}: the initial state has no `via`");
        let events = visits[1..]
            .iter()
            .map(|s| {
                let via: Vec<&str> = s["via"].as_array().unwrap().iter().map(|p| p.as_str().unwrap()).collect();
                event(&via)
            })
            .collect();
        assert_eq!(report["final_state"].as_str(), states.last().map(String::as_str), "{what}");
        Replay { what, events, states, terminates: true }
    }
}

/// Every transition of the embodied machine (what eima runs, implicit ones
/// included) as a replay: the shortest way there from the initial state,
/// then the transition's event. Of a state's transitions on one same
/// conjunction only the first is taken, by eima as by SCXML.
fn every_transition(embodied: &Value) -> Vec<Replay> {
    let states = embodied["states"].as_array().unwrap();
    let name = |s: &Value| s["name"].as_str().unwrap().to_owned();
    let by_name: HashMap<String, &Value> = states.iter().map(|s| (name(s), s)).collect();
    let is_end = |s: &str| matches!(by_name[s]["type"].as_str(), Some("success" | "failure"));
    // Each state's transitions that can be taken: (event, destination, implicit).
    let edges = |s: &Value| {
        let mut seen = Vec::new();
        let mut out = Vec::new();
        for t in s["transitions"].as_array().unwrap() {
            let e = event(&properties(t));
            if !seen.contains(&e) {
                seen.push(e.clone());
                out.push((e, t["destination"].as_str().unwrap().to_owned(), t["implicit"] == true));
            }
        }
        out
    };
    let initial = embodied["initial"].as_str().unwrap().to_owned();
    // Breadth first: the events and states that lead to each state.
    let mut path: HashMap<String, (Vec<String>, Vec<String>)> = HashMap::new();
    path.insert(initial.clone(), (Vec::new(), vec![initial.clone()]));
    let mut queue = VecDeque::from([initial]);
    let mut replays = Vec::new();
    while let Some(s) = queue.pop_front() {
        let (events, visited) = path[&s].clone();
        for (e, d, implicit) in edges(by_name[&s]) {
            let mut events = events.clone();
            events.push(e.clone());
            let mut visited = visited.clone();
            visited.push(d.clone());
            let kind = if implicit { "implicit" } else { "own" };
            replays.push(Replay {
                what: format!("{s} --{e}--> {d} ({kind})"),
                events: events.clone(),
                states: visited.clone(),
                terminates: is_end(&d),
            });
            if !path.contains_key(&d) {
                path.insert(d.clone(), (events, visited));
                queue.push_back(d);
            }
        }
    }
    replays
}

/// Asserts the engine replayed each run as eima ran it.
fn assert_replayed(what: &str, replays: &[Replay], found: &Engine) {
    assert_eq!(found.runs.len(), replays.len());
    for (r, (trace, terminated)) in replays.iter().zip(&found.runs) {
        assert_eq!(trace, &r.states, "{what}, {}: the engine's states for the events {:?}", r.what, r.events);
        assert_eq!(*terminated, r.terminates, "{what}, {}: whether the engine ended", r.what);
    }
}

/// The Melfa manifest with its driver's link to the devices dying at `at_s`
/// (the channels go stale: `hardware_failure`), written into `dir`.
fn dead_link_manifest(dir: &Path, at_s: f64) -> PathBuf {
    let text = fs::read_to_string(repo().join(MELFA)).unwrap();
    let entry = "id = \"melfa.sim\"\nbackend = \"sim\"\n";
    assert!(text.contains(entry), "the Melfa manifest's driver entry changed shape");
    let p = dir.join(format!("melfa_dead_link_{at_s}.toml"));
    fs::write(&p, text.replacen(entry, &format!("{entry}attributes = {{ fail_at_s = {at_s} }}\n"), 1)).unwrap();
    p
}

/// How an action is run on the Melfa for the replay: in a scenario, or in
/// the bottle scenario with the device link dying at some second.
enum How {
    Scenario(&'static str),
    DeadLinkAt(f64),
}

/// The first transition of the embodied machine's state `from` on exactly
/// the properties `via`: the one eima took.
fn taken<'a>(embodied: &'a Value, from: &str, via: &Value) -> &'a Value {
    let mut via: Vec<String> = via.as_array().unwrap().iter().map(|p| p.as_str().unwrap().to_owned()).collect();
    via.sort();
    let state = embodied["states"].as_array().unwrap().iter().find(|s| s["name"] == from).unwrap();
    state["transitions"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| {
            let mut props = properties(t);
            props.sort();
            props == via
        })
        .unwrap_or_else(|| panic!("no transition from `{from}` on {via:?}"))
}

/// `grasp_lift.xml` with each `(from, to)` edit applied everywhere (each must apply).
fn grasp_lift_with(edits: &[(&str, &str)]) -> String {
    let mut text = fs::read_to_string(repo().join("actions/grasp_lift.xml")).unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "{from:?} is not in actions/grasp_lift.xml");
        text = text.replace(from, to);
    }
    text
}

/// Each shipped action, and some written here, exported and loaded in an
/// SCXML engine of other people's (python-statemachine's SCXML processor),
/// runs there as eima runs it:
/// - the engine's states are the translated machine's (the implicit failure
///   end state included), its final states the end states, and it starts in
///   the action's initial state;
/// - the transitions of real runs on the Melfa (the bottle: success; the
///   heavy bottle: grasp_lost, or an implicit timeout where the action has no
///   grasp_lost transition; a dead device link: an implicit or an own
///   hardware_failure), fed to the engine as the events of each visit's
///   `via`, take it through the same states to the same final state;
/// - from every state, every transition of the translated machine, implicit
///   `hardware_failure` and `timeout` included, leads the engine where it
///   leads eima.
///
/// And the export without its `eima:implicit` parts does not replay a run
/// that ends by an implicit transition: the check sees what the export drops.
#[test]
fn the_export_runs_in_an_scxml_engine_as_eima_runs_the_action() {
    let dir = tempfile::tempdir().unwrap();
    let approach = "  <state name=\"approach\" type=\"move\">";
    let success_end = "  <state name=\"success_end\" type=\"success\"/>\n";
    let written = [
        (
            // Names with `-` and `.`, and an initial state that is not the first.
            "renamed.xml",
            grasp_lift_with(&[
                (success_end, ""),
                (approach, &format!("{success_end}{approach}")),
                (
                    "<statemachine name=\"grasp_and_lift\">",
                    "<statemachine name=\"grasp-lift.v2\" initial=\"approach\">",
                ),
                ("\"approach\"", "\"approach.v2\""),
                ("\"lift_object\"", "\"lift-object\""),
            ]),
            vec![How::Scenario("bottle"), How::Scenario("heavy_bottle")],
        ),
        (
            // No failure end state and no grasp_lost transition: the heavy
            // bottle slips and the lift times out into the implicit failure end.
            "no_failure_state.xml",
            grasp_lift_with(&[
                ("  <state name=\"fail_end\" type=\"failure\"/>\n", ""),
                ("  <transition origin=\"lift_object\" destination=\"fail_end\"><grasp_lost/></transition>\n", ""),
            ]),
            vec![How::Scenario("heavy_bottle"), How::DeadLinkAt(2.0)],
        ),
        (
            // The same, with a state already named `implicit_failure_end`.
            "name_taken.xml",
            grasp_lift_with(&[
                ("  <state name=\"fail_end\" type=\"failure\"/>\n", ""),
                ("  <transition origin=\"lift_object\" destination=\"fail_end\"><grasp_lost/></transition>\n", ""),
                ("\"success_end\"", "\"implicit_failure_end\""),
            ]),
            vec![How::Scenario("bottle"), How::Scenario("heavy_bottle")],
        ),
        (
            // Own transitions on `hardware_failure` and `timeout` alone
            // replace the implicit ones; one on `timeout` with another
            // property does not.
            "own_failures.xml",
            grasp_lift_with(&[(
                "</statemachine>",
                "  <transition origin=\"approach\" destination=\"fail_end\"><hardware_failure/></transition>\n  \
                 <transition origin=\"grasp_object\" destination=\"approach\"><timeout>3</timeout></transition>\n  \
                 <transition origin=\"lift_object\" destination=\"fail_end\"><timeout>30</timeout><collision/></transition>\n\
                 </statemachine>",
            )]),
            vec![How::Scenario("bottle"), How::DeadLinkAt(0.5), How::DeadLinkAt(2.0)],
        ),
    ];
    let mut actions: Vec<(PathBuf, Vec<How>)> = ["grasp_lift.xml", "pick_and_place.xml"]
        .into_iter()
        .map(|a| {
            let runs = vec![How::Scenario("bottle"), How::Scenario("heavy_bottle"), How::DeadLinkAt(2.0)];
            (repo().join("actions").join(a), runs)
        })
        .collect();
    for (file, text, runs) in written {
        let p = dir.path().join(file);
        fs::write(&p, text).unwrap();
        actions.push((p, runs));
    }

    let mut implicit_ends = 0;
    for (i, (action, runs)) in actions.iter().enumerate() {
        let what = action.file_name().unwrap().to_string_lossy().into_owned();
        let out = dir.path().join(i.to_string());
        fs::create_dir(&out).unwrap();
        let scxml = export(action, &out);
        let embodied = translate(&repo().join(MELFA), action);

        let mut replays = Vec::new();
        for run in runs {
            let (manifest, scenario, label) = match run {
                How::Scenario(s) => {
                    (repo().join(MELFA), Some(repo().join(format!("scenarios/{s}.toml"))), s.to_string())
                }
                How::DeadLinkAt(at) => (
                    dead_link_manifest(dir.path(), *at),
                    Some(repo().join("scenarios/bottle.toml")),
                    format!("a dead link at {at} s"),
                ),
            };
            let (r, report) = run_json(&manifest, action, scenario.as_deref());
            assert!(matches!(r.code, 0 | 1), "{what}, {label}: exit {}\n{}", r.code, r.stderr);
            let replay = Replay::of_report(format!("the run with {label}"), &report);
            let visits = report["states"].as_array().unwrap();
            let [.., before, last] = visits.as_slice() else { panic!("{what}, {label}: one state visited") };
            let implicit = taken(&embodied, before["name"].as_str().unwrap(), &last["via"])["implicit"] == true;
            implicit_ends += usize::from(implicit);
            if what == "no_failure_state.xml" {
                assert!(implicit, "{what}, {label}: the run did not end by an implicit transition");
            }
            replays.push(replay);
        }
        let from_runs = replays.len();
        let transitions = every_transition(&embodied);
        assert!(transitions.iter().any(|r| r.what.ends_with("(implicit)")), "{what}: no implicit transition");
        replays.extend(transitions);

        let events: Vec<Vec<String>> = replays.iter().map(|r| r.events.clone()).collect();
        let found = engine(&scxml, &events);
        let machine = check_file(action, &ActionOptions::default()).unwrap().machine.unwrap();
        assert_eq!(Some(&found.name), machine.name.as_ref(), "{what}: the machine's name");
        let expected_states: Vec<(String, bool)> = embodied["states"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| {
                (s["name"].as_str().unwrap().to_owned(), matches!(s["type"].as_str(), Some("success" | "failure")))
            })
            .collect();
        assert_eq!(found.states, expected_states, "{what}: the engine's states");
        for (trace, _) in &found.runs {
            assert_eq!(trace[0], machine.states[machine.initial].name, "{what}: the engine's initial state");
        }
        assert_replayed(&what, &replays, &found);

        // Without the implicit transitions (what the export used to write),
        // the runs that end by one are not replayed.
        if what == "no_failure_state.xml" {
            let text = fs::read_to_string(&scxml).unwrap();
            let stripped: String =
                text.lines().filter(|l| !l.contains("eima:implicit")).map(|l| format!("{l}\n")).collect();
            assert_ne!(stripped, text);
            let old = out.join("without_implicit.scxml");
            fs::write(&old, stripped).unwrap();
            let found = engine(&old, &events[..from_runs]);
            for (r, (trace, terminated)) in replays.iter().zip(&found.runs) {
                assert!(
                    trace != &r.states && !terminated,
                    "{}: replayed without the implicit transitions: {trace:?}",
                    r.what
                );
            }
        }
    }
    // The runs really went through implicit transitions: the heavy bottle
    // without grasp_lost (twice) and every dead link but the one the action
    // catches itself.
    assert!(implicit_ends >= 6, "{implicit_ends} runs ended by an implicit transition");
}

/// Export each shipped action, read the SCXML back with an independent XML
/// reader (roxmltree), and check that its states, final states and
/// transitions are those of the machine eima runs (`eima translate`), in
/// order, with the implicit ones marked, and the eima attributes the action's.
#[test]
fn scxml_round_trips_through_an_independent_reader() {
    for name in ["grasp_lift.xml", "pick_and_place.xml"] {
        let action = repo().join("actions").join(name);
        let dir = tempfile::tempdir().unwrap();
        let text = fs::read_to_string(export(&action, dir.path())).unwrap();
        let embodied = translate(&repo().join(MELFA), &action);

        let doc = roxmltree::Document::parse(&text).expect("well-formed SCXML");
        let root = doc.root_element();
        assert_eq!(root.tag_name().name(), "scxml");
        assert_eq!(root.tag_name().namespace(), Some(SCXML_NS));
        assert_eq!(root.attribute("datamodel"), Some("null"));

        let machine = check_file(&action, &ActionOptions::default()).unwrap().machine.unwrap();
        assert_eq!(root.attribute("initial"), Some(machine.states[machine.initial].name.as_str()));
        assert_eq!(root.attribute("name"), machine.name.as_deref());
        let nodes: Vec<_> = root.children().filter(|n| n.is_element()).collect();
        let states = embodied["states"].as_array().unwrap();
        assert_eq!(nodes.len(), states.len());
        for (node, state) in nodes.iter().zip(states) {
            let name = state["name"].as_str().unwrap();
            let eima = |attr: &str| node.attribute((EIMA_NS, attr));
            let ty = StateType::from_name(state["type"].as_str().unwrap()).unwrap();
            assert_eq!(node.tag_name().name(), if ty.is_end() { "final" } else { "state" }, "{name}");
            assert_eq!(node.tag_name().namespace(), Some(SCXML_NS));
            assert_eq!(node.attribute("id"), Some(name));
            assert_eq!(eima("type"), Some(ty.name()));
            assert_eq!(eima("implicit"), (state["implicit"] == true).then_some("true"));
            if let Some(s) = machine.states.iter().find(|s| s.name == name) {
                assert_eq!(eima("movement"), s.movement.map(|m| m.name()));
                assert_eq!(eima("hand_shape"), s.hand_shape.as_deref());
            }

            let expected: Vec<(String, String, bool)> = state["transitions"]
                .as_array()
                .unwrap()
                .iter()
                .map(|t| {
                    (t["destination"].as_str().unwrap().to_owned(), properties(t).join(" "), t["implicit"] == true)
                })
                .collect();
            let found: Vec<(String, String, bool)> = node
                .children()
                .filter(|n| n.has_tag_name((SCXML_NS, "transition")))
                .map(|t| {
                    let props = t.attribute((EIMA_NS, "properties")).unwrap().to_owned();
                    // The event stands for the conjunction: one token, the
                    // properties joined in Table I's order.
                    let event_attr = t.attribute("event").unwrap();
                    assert_eq!(event_attr, event(&props.split(' ').collect::<Vec<_>>()));
                    assert!(!event_attr.contains(' ') && !event_attr.contains('.'), "{event_attr}");
                    let implicit = t.attribute((EIMA_NS, "implicit")) == Some("true");
                    (t.attribute("target").unwrap().to_owned(), props, implicit)
                })
                .collect();
            assert_eq!(found, expected, "transitions of {name}");
        }
    }
}

/// An action name that is not a name (`grasp and lift`) is refused as state
/// names are: exit 65, located at the value, with the name to write; the
/// export writes nothing. The suggested name is valid, and its export loads
/// in the SCXML engine under that name.
#[test]
fn an_action_name_with_blanks_is_refused_with_the_name_to_write() {
    let dir = tempfile::tempdir().unwrap();
    let bad = "grasp and lift";
    let text = grasp_lift_with(&[("name=\"grasp_and_lift\"", &format!("name=\"{bad}\""))]);
    let action = dir.path().join("spaced.xml");
    fs::write(&action, &text).unwrap();
    let at = text.find(&format!("\"{bad}\"")).unwrap() + 1;
    let line = text[..at].matches('\n').count() + 1;
    let column = at - text[..at].rfind('\n').map_or(0, |i| i + 1) + 1;

    let run: Run = eima().arg("validate").arg(&action).output().unwrap().into();
    assert_eq!(run.code, 65, "{}", run.stderr);
    assert!(!run.stderr.contains("panicked"), "{}", run.stderr);
    assert!(run.stderr.contains(&format!("action name `{bad}` is not a valid name")), "{}", run.stderr);
    assert!(run.stderr.contains(&format!("{}:{line}:{column}", action.display())), "{}", run.stderr);

    let json: Run = eima().arg("validate").arg(&action).arg("--json").output().unwrap().into();
    assert_eq!(json.code, 65);
    let report: Value = serde_json::from_str(&json.stdout).unwrap();
    assert_eq!(report["valid"], false);
    let diags = report["diagnostics"].as_array().unwrap();
    assert_eq!(diags.len(), 1, "{report:#}");
    assert_eq!((diags[0]["line"].as_u64(), diags[0]["column"].as_u64()), (Some(line as u64), Some(column as u64)));
    let help = diags[0]["help"].as_str().unwrap();
    let fixed = help.strip_prefix("write `").and_then(|h| h.strip_suffix('`')).unwrap_or_else(|| panic!("{help}"));
    assert!(!fixed.contains(char::is_whitespace) && fixed.split('_').eq(bad.split(' ')), "{fixed}");

    let out = dir.path().join("spaced.scxml");
    let run: Run = eima().args(["export", "--scxml"]).arg(&action).arg("-o").arg(&out).output().unwrap().into();
    assert_eq!(run.code, 65, "{}", run.stderr);
    assert!(run.stderr.contains(&format!("action name `{bad}` is not a valid name")), "{}", run.stderr);
    assert!(!out.exists());

    // The name the help gives.
    fs::write(&action, text.replace(&format!("\"{bad}\""), &format!("\"{fixed}\""))).unwrap();
    let run: Run = eima().arg("validate").arg(&action).output().unwrap().into();
    assert_eq!(run.code, 0, "{}", run.stderr);
    let found = engine(&export(&action, dir.path()), &[]);
    assert_eq!(found.name, fixed);
}

/// An invalid action exports nothing: exit 65, no output file, not even a partial one.
#[test]
fn an_invalid_action_exports_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.scxml");
    let action = repo().join("tests/fixtures/actions/table2_typos.xml");
    let run: Run = eima().args(["export", "--scxml"]).arg(&action).arg("-o").arg(&out).output().unwrap().into();
    assert_eq!(run.code, 65, "{}", run.stderr);
    assert!(!out.exists());
    assert!(fs::read_dir(dir.path()).unwrap().next().is_none(), "a temporary file was left behind");
    assert!(run.stderr.contains("quarded"), "{}", run.stderr);
}
