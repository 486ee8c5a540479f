use std::fs;

use eima_runtime::action::{ActionOptions, StateType, check_file};

use crate::support::*;

const SCXML_NS: &str = "http://www.w3.org/2005/07/scxml";
const EIMA_NS: &str = "https://eima.invalid/scxml/1";

/// Export each shipped action, read the SCXML back with an independent XML
/// reader (roxmltree), and check that its states, final states and
/// transitions are the action's, in order.
#[test]
fn scxml_round_trips_through_an_independent_reader() {
    for name in ["grasp_lift.xml", "pick_and_place.xml"] {
        let action = repo().join("actions").join(name);
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("machine.scxml");
        let run: Run = eima().args(["export", "--scxml"]).arg(&action).arg("-o").arg(&out).output().unwrap().into();
        assert_eq!(run.code, 0, "{}", run.stderr);
        let text = fs::read_to_string(&out).unwrap();
        // The same document on stdout.
        let stdout: Run = eima().args(["export", "--scxml"]).arg(&action).output().unwrap().into();
        assert_eq!(stdout.stdout, text);

        let doc = roxmltree::Document::parse(&text).expect("well-formed SCXML");
        let root = doc.root_element();
        assert_eq!(root.tag_name().name(), "scxml");
        assert_eq!(root.tag_name().namespace(), Some(SCXML_NS));
        assert_eq!(root.attribute("datamodel"), Some("null"));

        let machine = check_file(&action, &ActionOptions::default()).unwrap().machine.unwrap();
        assert_eq!(root.attribute("initial"), Some(machine.states[machine.initial].name.as_str()));
        let states: Vec<_> = root.children().filter(|n| n.is_element()).collect();
        assert_eq!(states.len(), machine.states.len());
        for (node, state) in states.iter().zip(&machine.states) {
            let expected_tag =
                if matches!(state.ty, StateType::Success | StateType::Failure) { "final" } else { "state" };
            assert_eq!(node.tag_name().name(), expected_tag, "{}", state.name);
            assert_eq!(node.tag_name().namespace(), Some(SCXML_NS));
            assert_eq!(node.attribute("id"), Some(state.name.as_str()));
            let eima = |name: &str| node.attribute((EIMA_NS, name));
            assert_eq!(eima("type"), Some(state.ty.name()));
            assert_eq!(eima("movement"), state.movement.map(|m| m.name()));
            assert_eq!(eima("hand_shape"), state.hand_shape.as_deref());

            let i = machine.state_index(&state.name).unwrap();
            let expected: Vec<(String, String)> = machine
                .outgoing(i)
                .map(|t| {
                    let props: Vec<&str> = t.properties.iter().map(|p| p.property.name()).collect();
                    (machine.states[t.destination].name.clone(), props.join(" "))
                })
                .collect();
            let found: Vec<(String, String)> = node
                .children()
                .filter(|n| n.has_tag_name((SCXML_NS, "transition")))
                .map(|t| {
                    let props =
                        t.attributes().find(|a| a.name() == "properties").map(|a| a.value().to_owned()).unwrap();
                    // The event stands for the conjunction: one token, the properties
                    // joined in Table I's order.
                    let event = t.attribute("event").unwrap();
                    let mut sorted: Vec<eima_runtime::action::Property> =
                        props.split(' ').map(|p| eima_runtime::action::Property::from_name(p).unwrap()).collect();
                    sorted.sort();
                    let expect: Vec<&str> = sorted.iter().map(|p| p.name()).collect();
                    assert_eq!(event, expect.join("_and_"));
                    assert!(!event.contains(' ') && !event.contains('.'), "{event}");
                    (t.attribute("target").unwrap().to_owned(), props)
                })
                .collect();
            assert_eq!(found, expected, "transitions of {}", state.name);
        }
    }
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
