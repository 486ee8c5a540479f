use std::{fs, path::PathBuf};

use eima_runtime::{
    action::{Property, StateType},
    translate::EmbodiedMachine,
};
use serde_json::Value;

use crate::support::*;

fn test_manifest() -> String {
    fs::read_to_string(repo().join("tests/fixtures/manifests/test_platform.toml")).unwrap()
}

/// Writes a variation of the test manifest and, if given, an action, into a temporary folder.
struct Case {
    dir: tempfile::TempDir,
    manifest: PathBuf,
    action: PathBuf,
}

fn case(manifest_edits: &[(&str, &str)], action: &str) -> Case {
    let dir = tempfile::tempdir().unwrap();
    let mut text = test_manifest();
    for (from, to) in manifest_edits {
        assert!(text.contains(from), "{from:?} not in the test manifest");
        text = text.replacen(from, to, 1);
    }
    let manifest = dir.path().join("platform.toml");
    fs::write(&manifest, text).unwrap();
    let action_path = dir.path().join("action.xml");
    let action_text =
        if action.ends_with(".xml") { fs::read_to_string(repo().join(action)).unwrap() } else { action.to_owned() };
    fs::write(&action_path, action_text).unwrap();
    Case { dir, manifest, action: action_path }
}

fn translate(c: &Case, json: bool) -> Run {
    let mut cmd = eima();
    cmd.arg("translate").arg("--manifest").arg(&c.manifest).arg(&c.action);
    if json {
        cmd.arg("--json");
    }
    let run: Run = cmd.output().unwrap().into();
    assert!(!run.stderr.contains("panicked"), "{}", run.stderr);
    run
}

/// Line (1-based) of the first occurrence of `needle` in `text`.
fn line_of(text: &str, needle: &str) -> usize {
    let at = text.find(needle).unwrap_or_else(|| panic!("{needle:?} not found"));
    text[..at].matches('\n').count() + 1
}

fn assert_fails(c: &Case, code: i32, needles: &[&str]) -> String {
    let run = translate(c, false);
    assert_eq!(run.code, code, "stderr:\n{}", run.stderr);
    assert!(run.stdout.is_empty(), "{}", run.stdout);
    for n in needles {
        assert!(run.stderr.contains(n), "stderr lacks {n:?}:\n{}", run.stderr);
    }
    let _ = &c.dir;
    run.stderr
}

// --- the translation itself ---

/// Both seed actions translate; the JSON is the documented format and reads
/// back; what each controller receives comes from the action and the mapping.
#[test]
fn seed_actions_translate_to_the_embodied_format() {
    for action in ["actions/grasp_lift.xml", "actions/pick_and_place.xml"] {
        let c = case(&[], action);
        let run = translate(&c, true);
        assert_eq!(run.code, 0, "{action}: {}", run.stderr);
        let json: Value = serde_json::from_str(&run.stdout).unwrap();
        let machine: EmbodiedMachine = serde_json::from_value(json.clone()).expect("reads back as an embodied machine");
        assert_eq!(machine.format, "eima.embodied_machine");
        assert_eq!(machine.format_version, 1);
        assert_eq!(machine.platform, "test_platform");
        assert_eq!(machine.control_rate_hz, 500.0);

        let checked = eima_runtime::action::check_file(&c.action, &Default::default()).unwrap();
        let abs = checked.machine.unwrap();
        let object = abs.object.as_ref().unwrap();
        assert_eq!(machine.world.objects[0].mass, object.mass);
        assert_eq!(machine.states.len(), abs.states.len(), "no implicit state: the action has a failure end");
        let failure = abs.states.iter().find(|s| s.ty == eima_runtime::action::StateType::Failure).unwrap();
        for (st, a) in machine.states.iter().zip(&abs.states) {
            assert_eq!(st.name, a.name);
            if a.ty.is_end() {
                assert!(st.controllers.is_empty() && st.transitions.is_empty());
                continue;
            }
            // One arm and one hand controller per working state.
            let arm: Vec<_> = st.controllers.iter().filter(|c| c.actuator == "arm").collect();
            let hand: Vec<_> = st.controllers.iter().filter(|c| c.actuator == "hand").collect();
            assert_eq!((arm.len(), hand.len()), (1, 1), "{}", st.name);
            // The trajectory, resolved from the object frame to the world.
            if let Some(t) = &a.trajectory {
                let positions: Vec<f64> = arm[0].attributes.vector("positions").unwrap().to_vec();
                assert_eq!(positions.len(), 3 * t.waypoints.len());
                for (i, w) in t.waypoints.iter().enumerate() {
                    for k in 0..3 {
                        let expect = object.pose.position[k] + w.position[k];
                        assert!((positions[3 * i + k] - expect).abs() < 1e-12, "{}: {positions:?}", st.name);
                    }
                }
            }
            // The believed mass reaches the grip controller.
            if hand[0].id == "testhand.grip" {
                assert_eq!(hand[0].attributes.number("object_mass").unwrap(), object.mass);
            }
            // Implicit hardware_failure first, implicit timeout last, both to the failure end.
            let first = st.transitions.first().unwrap();
            let last = st.transitions.last().unwrap();
            assert!(first.implicit && first.conditions[0].property == Property::HardwareFailure, "{}", st.name);
            assert!(last.implicit && last.conditions[0].property == Property::Timeout, "{}", st.name);
            assert_eq!(last.conditions[0].attributes.number("seconds").unwrap(), 12.0);
            assert_eq!(
                (first.destination.as_str(), last.destination.as_str()),
                (failure.name.as_str(), failure.name.as_str())
            );
            // The explicit transitions, in document order, each a conjunction in property order.
            let explicit: Vec<_> = st.transitions.iter().filter(|t| !t.implicit).collect();
            let i = abs.state_index(&a.name).unwrap();
            let abstract_out: Vec<_> = abs.outgoing(i).collect();
            assert_eq!(explicit.len(), abstract_out.len());
            for (e, t) in explicit.iter().zip(abstract_out) {
                assert_eq!(e.destination, abs.states[t.destination].name);
                let props: Vec<&str> = e.conditions.iter().map(|c| c.property.name()).collect();
                let expect: Vec<&str> = t.properties.iter().map(|p| p.property.name()).collect();
                assert_eq!(props, expect);
            }
        }
    }
}

/// The hand-shape configuration and the rule's attributes reach the controllers.
#[test]
fn hand_shapes_and_rule_attributes_reach_the_controllers() {
    let c = case(
        &[("[hand_shape.pinch_grasp_preshape]\nopening = 0.06", "[hand_shape.pinch_grasp_preshape]\nopening = 0.0425")],
        "actions/grasp_lift.xml",
    );
    let run = translate(&c, true);
    assert_eq!(run.code, 0, "{}", run.stderr);
    let m: EmbodiedMachine = serde_json::from_str(&run.stdout).unwrap();
    let preshape = m.states.iter().find(|s| s.name == "preshape_hand").unwrap();
    let hand = preshape.controllers.iter().find(|c| c.actuator == "hand").unwrap();
    assert_eq!(hand.attributes.number("opening").unwrap(), 0.0425);
    let arm = preshape.controllers.iter().find(|c| c.actuator == "arm").unwrap();
    // preshape_hand is guarded: the guarded rule's speed.
    assert_eq!(arm.attributes.number("max_linear_speed").unwrap(), 0.05);
}

/// An explicit timeout's seconds reach the timeout condition, and no implicit one is added.
#[test]
fn an_explicit_timeout_keeps_its_seconds() {
    let action = fs::read_to_string(repo().join("actions/grasp_lift.xml")).unwrap().replace(
        r#"<transition origin="approach" destination="preshape_hand"><success/></transition>"#,
        r#"<transition origin="approach" destination="preshape_hand"><success/></transition>
  <transition origin="approach" destination="fail_end"><timeout>4.5</timeout></transition>"#,
    );
    let c = case(&[], &action);
    let run = translate(&c, true);
    assert_eq!(run.code, 0, "{}", run.stderr);
    let m: EmbodiedMachine = serde_json::from_str(&run.stdout).unwrap();
    let approach = &m.states[0];
    let timeouts: Vec<_> =
        approach.transitions.iter().filter(|t| t.conditions.iter().any(|c| c.property == Property::Timeout)).collect();
    assert_eq!(timeouts.len(), 1);
    assert!(!timeouts[0].implicit);
    assert_eq!(timeouts[0].conditions[0].attributes.number("seconds").unwrap(), 4.5);
}

/// An action without a failure end state gets an implicit one for its implicit transitions.
#[test]
fn an_action_without_failure_end_gets_an_implicit_one() {
    let action = fs::read_to_string(repo().join("actions/grasp_lift.xml"))
        .unwrap()
        .replace(r#"  <state name="fail_end" type="failure"/>"#, "")
        .replace(r#"<transition origin="lift_object" destination="fail_end"><grasp_lost/></transition>"#, "");
    let c = case(&[], &action);
    let run = translate(&c, true);
    assert_eq!(run.code, 0, "{}", run.stderr);
    let m: EmbodiedMachine = serde_json::from_str(&run.stdout).unwrap();
    let last = m.states.last().unwrap();
    assert!(last.implicit && last.ty == StateType::Failure, "{last:?}");
    assert!(m.states[0].transitions.iter().filter(|t| t.implicit).all(|t| t.destination == last.name));
}

// --- every translation failure: exit code, the XML line and the manifest key ---

#[test]
fn a_state_the_mapping_does_not_cover() {
    let action = fs::read_to_string(repo().join("actions/pick_and_place.xml")).unwrap();
    // Without the rules for free and guarded motion, `release` (guarded) has none.
    let c = case(
        &[("[[state]]\ntype = \"*\"\nmovement = \"guarded\"", "[[state]]\ntype = \"move\"\nmovement = \"guarded\"")],
        &action,
    );
    let line = line_of(&action, r#"<state name="release""#);
    assert_fails(&c, 65, &["no mapping for state `release`", &format!("action.xml:{line}:"), "platform.toml"]);
}

#[test]
fn a_property_the_mapping_does_not_cover() {
    let action = fs::read_to_string(repo().join("actions/pick_and_place.xml")).unwrap();
    let c = case(
        &[("[[property.collision.condition]]\nid = \"testhand.force_above\"\nattributes = { threshold = 150.0 }", "")],
        &action,
    );
    let line = line_of(&action, "<collision/>");
    assert_fails(
        &c,
        65,
        &[
            "maps no condition to the property `collision`",
            &format!("action.xml:{line}:"),
            "[[property.collision.condition]]",
        ],
    );
}

/// Regression: a manifest without `timeout` was reported once per working
/// state, blamed on the action (exit 65). Every working state's implicit
/// transition needs it: one manifest error (exit 78).
#[test]
fn a_manifest_without_the_implicit_transitions_property_is_one_manifest_error() {
    let c = case(&[("[[property.timeout.condition]]\nid = \"common.timeout\"\n", "")], "actions/pick_and_place.xml");
    let stderr = assert_fails(
        &c,
        78,
        &["maps no condition to the property `timeout`, which the implicit transition of every working state needs"],
    );
    assert_eq!(stderr.matches("maps no condition").count(), 1, "{stderr}");
}

/// Regression: an unknown condition id used by several transitions was
/// reported once per use.
#[test]
fn an_unknown_condition_used_by_many_transitions_is_reported_once() {
    let c = case(
        &[(
            "id = \"testhand.force_above\"\nattributes = { threshold = 5.0 }",
            "id = \"testhand.forse_above\"\nattributes = { threshold = 5.0 }",
        )],
        "actions/pick_and_place.xml",
    );
    let stderr = assert_fails(&c, 78, &["testhand.forse_above"]);
    let uses =
        fs::read_to_string(repo().join("actions/pick_and_place.xml")).unwrap().matches("<grasp_stable/>").count();
    assert!(uses > 1, "the action uses grasp_stable {uses} times");
    assert_eq!(stderr.matches("error").count(), 1, "{stderr}");
}

#[test]
fn a_hand_shape_the_platform_does_not_know() {
    let action = fs::read_to_string(repo().join("actions/grasp_lift.xml")).unwrap().replacen(
        "<hand_shape>open</hand_shape>",
        "<hand_shape>tripod_grasp</hand_shape>",
        1,
    );
    let c = case(&[], &action);
    let line = line_of(&action, r#"<state name="approach""#);
    assert_fails(
        &c,
        65,
        &[
            "hand shape `tripod_grasp`",
            "unknown to platform `test_platform`",
            &format!("action.xml:{line}:"),
            "`state[0]`",
        ],
    );
}

#[test]
fn a_missing_attribute() {
    let c = case(&[("[hand_shape.open]\nopening = 0.068", "[hand_shape.open]")], "actions/grasp_lift.xml");
    let line = line_of(&fs::read_to_string(&c.action).unwrap(), r#"<state name="approach""#);
    assert_fails(
        &c,
        78,
        &[
            "`testhand.move_to_opening`: missing required attribute `opening`",
            &format!("action.xml:{line}:"),
            "`state[0].controller[1]`",
        ],
    );
}

#[test]
fn an_attribute_of_the_wrong_type() {
    let c = case(
        &[("attributes = { max_linear_speed = 0.25 }", "attributes = { max_linear_speed = \"fast\" }")],
        "actions/grasp_lift.xml",
    );
    assert_fails(
        &c,
        78,
        &["`max_linear_speed` must be a number, found a text", "`state[0].controller[0].attributes.max_linear_speed`"],
    );
}

#[test]
fn an_attribute_out_of_its_declared_range() {
    let c = case(
        &[("attributes = { max_linear_speed = 0.25 }", "attributes = { max_linear_speed = 9.0 }")],
        "actions/grasp_lift.xml",
    );
    let text = fs::read_to_string(&c.manifest).unwrap();
    let line = line_of(&text, "max_linear_speed = 9.0");
    assert_fails(&c, 78, &["`max_linear_speed` = 9 m/s is outside its range [", &format!("platform.toml:{line}:")]);
}

/// A mass the action believes that the grip controller cannot take is the action's problem (65).
#[test]
fn an_action_value_out_of_range_is_the_actions_problem() {
    let action = fs::read_to_string(repo().join("actions/grasp_lift.xml"))
        .unwrap()
        .replace("<mass>0.5</mass>", "<mass>50</mass>");
    let c = case(&[], &action);
    assert_fails(&c, 65, &["`object_mass` = 50 kg is outside its range"]);
}

#[test]
fn a_component_no_bundle_provides() {
    let c = case(
        &[(
            "id = \"testhand.grip\"\npriority = 10\nattributes = { friction = 0.4 }",
            "id = \"testhand.gripp\"\npriority = 10\nattributes = { friction = 0.4 }",
        )],
        "actions/grasp_lift.xml",
    );
    assert_fails(
        &c,
        78,
        &[
            "no loaded bundle provides a controller `testhand.gripp`",
            "did you mean `testhand.grip`?",
            "`state[2].controller[1]`",
        ],
    );
}

#[test]
fn two_controllers_claiming_one_actuator_at_one_priority() {
    let c = case(
        &[(
            "[[state.controller]]\nid = \"common.hold_position\"\npriority = 10",
            "[[state.controller]]\nid = \"common.hold_position\"\npriority = 10\n[[state.controller]]\nid = \"common.cartesian_move_to_pose\"\npriority = 10",
        )],
        "actions/grasp_lift.xml",
    );
    let line = line_of(&fs::read_to_string(&c.action).unwrap(), r#"<state name="grasp_object""#);
    assert_fails(
        &c,
        78,
        &["both claim the arm at priority 10", &format!("action.xml:{line}:"), "`state[2].controller[1]`"],
    );
}

#[test]
fn a_waypoint_outside_the_workspace_box() {
    let action = fs::read_to_string(repo().join("actions/grasp_lift.xml")).unwrap().replacen(
        "<position>0 0 0.15</position>",
        "<position>0 0 1.5</position>",
        1,
    );
    let c = case(&[], &action);
    let line = line_of(&action, "<position>0 0 1.5</position>");
    assert_fails(&c, 65, &["lies outside the workspace box", &format!("action.xml:{line}:"), "`limits`"]);
}

#[test]
fn a_waypoint_beyond_the_arms_reach() {
    let action = fs::read_to_string(repo().join("actions/grasp_lift.xml")).unwrap().replacen(
        "<position>0 0 0.15</position>",
        "<position>0.30 0.5 0.5</position>",
        1,
    );
    let c = case(&[], &action);
    let line = line_of(&action, "<position>0.30 0.5 0.5</position>");
    assert_fails(&c, 65, &["beyond its reach of 0.7 m", &format!("action.xml:{line}:"), "`robot`"]);
}

#[test]
fn a_waypoint_inside_an_obstacle() {
    let action = fs::read_to_string(repo().join("actions/grasp_lift.xml")).unwrap().replacen(
        "<position>0 0 0.15</position>",
        "<position>0 0 -0.088</position>",
        1,
    );
    let c = case(&[], &action);
    let line = line_of(&action, "<position>0 0 -0.088</position>");
    assert_fails(&c, 65, &["lies inside the obstacle `table`", &format!("action.xml:{line}:")]);
}

#[test]
fn a_hand_shape_attribute_no_controller_accepts() {
    let c = case(
        &[("[hand_shape.closed]\nopening = 0.0", "[hand_shape.closed]\nopenning = 0.0")],
        "actions/grasp_lift.xml",
    );
    assert_fails(&c, 78, &["hand shape `closed` sets `openning`", "`hand_shape.closed.openning`"]);
}

#[test]
fn every_failure_is_reported_at_once() {
    let action = fs::read_to_string(repo().join("actions/pick_and_place.xml")).unwrap().replacen(
        "<position>0 0 0.15</position>",
        "<position>0 0 1.5</position>",
        1,
    );
    let c = case(
        &[("[[property.collision.condition]]\nid = \"testhand.force_above\"\nattributes = { threshold = 150.0 }", "")],
        &action,
    );
    let stderr = assert_fails(&c, 65, &["outside the workspace box", "`collision`"]);
    assert!(stderr.matches("error: ").count() >= 4, "{stderr}");
}

// --- manifest and bundle problems: exit 78 with the TOML path ---

#[test]
fn a_broken_manifest_reports_every_problem_with_its_toml_path() {
    let c = case(
        &[
            ("control_rate_hz = 500", "control_rate_hz = -500"),
            ("max_linear_speed = 0.5", "max_linear_speed = nan"),
            ("max_angular_speed = 1.5", "max_angular_speed = 1.5\nmax_anglar_speed = 2"),
            ("[[bundle]]\nname = \"eima_fixture_test_hand\"", "[[bundle]]\npath = \"libs/libmissing.so\""),
        ],
        "actions/grasp_lift.xml",
    );
    let stderr = assert_fails(
        &c,
        78,
        &[
            "`platform.control_rate_hz`",
            "`limits.max_linear_speed`",
            "not a finite number",
            "`limits.max_anglar_speed`",
            "did you mean `max_angular_speed`?",
        ],
    );
    // The manifest is refused before any bundle is opened.
    assert!(!stderr.contains("libmissing"), "{stderr}");
    // With the manifest fixed, the missing bundle file is named.
    let c = case(
        &[("[[bundle]]\nname = \"eima_fixture_test_hand\"", "[[bundle]]\npath = \"libs/libmissing.so\"")],
        "actions/grasp_lift.xml",
    );
    assert_fails(&c, 78, &["libs/libmissing.so: no such file"]);
}

#[test]
fn an_invalid_action_is_refused_before_translation() {
    let c = case(&[], "tests/fixtures/actions/table2_typos.xml");
    assert_fails(&c, 65, &["unknown movement `quarded`", "is not a valid action"]);
}

/// A trajectory in a state whose mapping runs no controller that follows one.
#[test]
fn a_trajectory_no_mapped_controller_follows() {
    let action = fs::read_to_string(repo().join("actions/grasp_lift.xml")).unwrap().replacen(
        "<hand_shape>pinch_grasp</hand_shape>\n  </state>",
        "<hand_shape>pinch_grasp</hand_shape>\n    <trajectory><position>0.45 0 0.1</position></trajectory>\n  </state>",
        1,
    );
    let c = case(&[], &action);
    let line = line_of(&action, "<trajectory><position>0.45 0 0.1</position>");
    assert_fails(
        &c,
        65,
        &[
            "state `grasp_object` has a trajectory",
            "common.hold_position",
            &format!("action.xml:{line}:"),
            "`state[2]`",
        ],
    );
}

/// Regression: a NaN attribute in a rule said where but not for which
/// component (the out-of-range error names it); a bad value from a
/// `[hand_shape.X]` table was reported at the rule's controller, not at the
/// table's key that holds it.
#[test]
fn bad_attribute_values_are_named_for_their_component_and_located_where_written() {
    let dir = tempfile::tempdir().unwrap();
    let translate = |m: &std::path::Path| -> Run {
        eima()
            .arg("translate")
            .arg("--manifest")
            .arg(m)
            .arg(repo().join("actions/grasp_lift.xml"))
            .output()
            .unwrap()
            .into()
    };
    let nan = crate::support::test_manifest(
        dir.path(),
        &[("attributes = { max_linear_speed = 0.25 }", "attributes = { max_linear_speed = nan }")],
    );
    let r = translate(&nan);
    assert_eq!(r.code, 78, "{}", r.stderr);
    assert!(
        r.stderr.contains("`state[0].controller[0].attributes.max_linear_speed`: `common.cartesian_move_to_pose`: NaN is not a finite number"),
        "{}",
        r.stderr
    );
    let wide = crate::support::test_manifest(
        dir.path(),
        &[("[hand_shape.open]\nopening = 0.068", "[hand_shape.open]\nopening = 7.0")],
    );
    let text = fs::read_to_string(&wide).unwrap();
    let at = text.find("[hand_shape.open]").unwrap();
    let key_line = text[..at].lines().count() + 2;
    let r = translate(&wide);
    assert_eq!(r.code, 78, "{}", r.stderr);
    let located = format!("platform.toml:{key_line}:11 (`hand_shape.open.opening`)");
    assert!(
        r.stderr.contains("`testhand.move_to_opening`: attribute `opening` = 7 m is outside its range"),
        "{}",
        r.stderr
    );
    assert!(r.stderr.contains(&located), "{located}\n{}", r.stderr);
}
