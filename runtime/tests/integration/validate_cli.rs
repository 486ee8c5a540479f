use std::fs;

use serde_json::Value;

use crate::support::*;

/// A valid machine the rule tests vary.
const BASE: &str = r#"<statemachine name="t">
  <object name="box">
    <pose><position>0.4 0 0.05</position></pose>
    <mass>0.5</mass>
    <size>0.05 0.05 0.1</size>
  </object>
  <state name="approach" type="move">
    <movement>free</movement>
    <hand_shape>open</hand_shape>
    <trajectory frame="object"><position>0 0 0.1</position></trajectory>
  </state>
  <state name="grasp" type="grasp">
    <movement>guarded</movement>
    <hand_shape>pinch_grasp</hand_shape>
  </state>
  <state name="lift" type="transport">
    <movement>guarded</movement>
    <hand_shape>pinch_grasp</hand_shape>
  </state>
  <state name="done" type="success"/>
  <state name="failed" type="failure"/>
  <transition origin="approach" destination="grasp"><success/></transition>
  <transition origin="grasp" destination="lift"><grasp_stable/></transition>
  <transition origin="lift" destination="failed"><grasp_lost/></transition>
  <transition origin="lift" destination="done"><success/></transition>
</statemachine>
"#;

/// The marker a test puts right before the spot it expects to be reported.
const MARK: &str = "@@";

/// `BASE` with each `(from, to)` replaced once; `to` may hold [`MARK`].
fn vary(edits: &[(&str, &str)]) -> String {
    let mut xml = BASE.to_owned();
    for (from, to) in edits {
        assert!(xml.contains(from), "{from:?} is not in the base machine");
        xml = xml.replacen(from, to, 1);
    }
    xml
}

/// Strips the markers; returns the text and each marker's 1-based line and column.
fn unmark(xml: &str) -> (String, Vec<(u64, u64)>) {
    let mut out = String::new();
    let mut marks = Vec::new();
    let mut rest = xml;
    while let Some(i) = rest.find(MARK) {
        out.push_str(&rest[..i]);
        let line = out.matches('\n').count() as u64 + 1;
        let col = out.rsplit('\n').next().unwrap().chars().count() as u64 + 1;
        marks.push((line, col));
        rest = &rest[i + MARK.len()..];
    }
    out.push_str(rest);
    (out, marks)
}

/// Runs `eima validate --json` on `xml` (markers stripped).
fn validate(xml: &str, extra: &[&str]) -> (i32, Value, Vec<(u64, u64)>) {
    let (text, marks) = unmark(xml);
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("action.xml");
    fs::write(&f, text).unwrap();
    let run: Run = eima().arg("validate").arg(&f).arg("--json").args(extra).output().unwrap().into();
    assert!(!run.stderr.contains("panicked"), "{}", run.stderr);
    let json: Value =
        serde_json::from_str(&run.stdout).unwrap_or_else(|e| panic!("not one JSON object ({e}):\n{}", run.stdout));
    (run.code, json, marks)
}

/// Asserts a diagnostic of `severity` whose message holds `needle`, at the marker.
fn assert_diag(json: &Value, severity: &str, needle: &str, at: (u64, u64)) {
    let diags = json["diagnostics"].as_array().unwrap();
    let found = diags.iter().find(|d| d["message"].as_str().unwrap().contains(needle));
    let Some(d) = found else { panic!("no diagnostic with {needle:?} in {json:#}") };
    assert_eq!(d["severity"], severity, "{d}");
    assert_eq!((d["line"].as_u64().unwrap(), d["column"].as_u64().unwrap()), at, "{d}");
}

/// One rule: the variation must give exit 65 and the error at the marker.
fn assert_rule(edits: &[(&str, &str)], needle: &str) -> Value {
    let (code, json, marks) = validate(&vary(edits), &[]);
    assert_eq!(code, 65, "{json:#}");
    assert_eq!(json["valid"], false);
    assert_eq!(marks.len(), 1, "one marker per rule test");
    assert_diag(&json, "error", needle, marks[0]);
    json
}

fn help_of<'a>(json: &'a Value, needle: &str) -> &'a str {
    json["diagnostics"].as_array().unwrap().iter().find(|d| d["message"].as_str().unwrap().contains(needle)).unwrap()["help"]
        .as_str()
        .unwrap_or("")
}

// --- the base and the shipped actions ---

#[test]
fn the_base_machine_is_valid_without_diagnostics() {
    let (code, json, _) = validate(BASE, &[]);
    assert_eq!(code, 0, "{json:#}");
    assert_eq!(json, serde_json::json!({"valid": true, "diagnostics": []}));
}

/// Every `.xml` in `actions/` is a valid action with no error.
#[test]
fn every_shipped_action_is_valid() {
    let mut n = 0;
    for entry in fs::read_dir(repo().join("actions")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "xml") {
            continue;
        }
        n += 1;
        let run: Run = eima().arg("validate").arg(&path).output().unwrap().into();
        assert_eq!(run.code, 0, "{}:\n{}", path.display(), run.stderr);
        assert!(!run.stderr.contains("warning"), "{}:\n{}", path.display(), run.stderr);
    }
    assert!(n >= 2, "the seed actions are missing");
}

// --- the paper's Table II ---

#[test]
fn table2_as_printed_is_not_well_formed_and_names_the_first_spot() {
    let f = repo().join("tests/fixtures/actions/table2_as_printed.xml");
    let text = fs::read_to_string(&f).unwrap();
    // The first malformed spot: `<hand_shape>pinch_grasp_preshape/hand_shape>`.
    let offset = text.find("<hand_shape>pinch_grasp_preshape/").unwrap();
    let line = text[..offset].matches('\n').count() as u64 + 1;
    let col = (offset - text[..offset].rfind('\n').map_or(0, |i| i + 1)) as u64 + 1;
    let run: Run = eima().arg("validate").arg(&f).arg("--json").output().unwrap().into();
    assert_eq!(run.code, 65);
    let json: Value = serde_json::from_str(&run.stdout).unwrap();
    assert_diag(&json, "error", "<hand_shape> is never closed", (line, col));
    // The text form names file:line:col and shows the line with a caret.
    let run: Run = eima().arg("validate").arg(&f).output().unwrap().into();
    assert_eq!(run.code, 65);
    assert!(run.stderr.contains(&format!("{}:{line}:{col}", f.display())), "{}", run.stderr);
    assert!(run.stderr.contains("^^^^"), "{}", run.stderr);
}

#[test]
fn table2_typos_are_all_reported_at_once() {
    let f = repo().join("tests/fixtures/actions/table2_typos.xml");
    let text = fs::read_to_string(&f).unwrap();
    let at = |needle: &str, skip: usize| {
        let offset = text.find(needle).unwrap() + skip;
        let line = text[..offset].matches('\n').count() as u64 + 1;
        let col = (offset - text[..offset].rfind('\n').map_or(0, |i| i + 1)) as u64 + 1;
        (line, col)
    };
    let run: Run = eima().arg("validate").arg(&f).arg("--json").output().unwrap().into();
    assert_eq!(run.code, 65);
    let json: Value = serde_json::from_str(&run.stdout).unwrap();
    assert_diag(&json, "error", "`preshape hand` is not a valid name", at("\"preshape hand\"", 1));
    assert_diag(&json, "error", "unknown movement `quarded`", at("quarded", 0));
    assert_diag(&json, "error", "unknown element <traiectory>", at("<traiectory>", 1));
    assert_diag(&json, "error", "`lift object` names no state", at("\"lift object\"", 1));
    let errors = json["diagnostics"].as_array().unwrap().iter().filter(|d| d["severity"] == "error").count();
    assert_eq!(errors, 4, "{json:#}");
    assert_eq!(help_of(&json, "quarded"), "did you mean `guarded`?");
    assert_eq!(help_of(&json, "lift object"), "did you mean `lift_object`?");
}

#[test]
fn table2_corrected_is_valid() {
    let run: Run =
        eima().arg("validate").arg(repo().join("tests/fixtures/actions/table2_corrected.xml")).output().unwrap().into();
    assert_eq!(run.code, 0, "{}", run.stderr);
}

// --- one test per validation rule: exit 65 and the line and column ---

#[test]
fn unknown_element() {
    let json = assert_rule(
        &[("<hand_shape>open</hand_shape>", "<hand_shape>open</hand_shape><@@traiectory/>")],
        "unknown element <traiectory>",
    );
    assert_eq!(help_of(&json, "traiectory"), "did you mean `trajectory`?");
}

#[test]
fn unknown_attribute() {
    let json = assert_rule(
        &[(r#"<state name="grasp" type="grasp">"#, r#"<state name="grasp" @@typ="grasp" type="grasp">"#)],
        "unknown attribute `typ`",
    );
    assert_eq!(help_of(&json, "`typ`"), "did you mean `type`?");
}

#[test]
fn unknown_attribute_is_located() {
    assert_rule(
        &[(r#"<state name="grasp" type="grasp">"#, r#"<state name="grasp" type="grasp" @@colour="red">"#)],
        "unknown attribute `colour`",
    );
}

#[test]
fn malformed_number() {
    assert_rule(&[("<mass>0.5</mass>", "<mass>@@0.5.1</mass>")], "`0.5.1` is not a number");
}

#[test]
fn non_finite_number() {
    assert_rule(
        &[("<position>0.4 0 0.05</position>", "<position>0.4 @@NaN 0.05</position>")],
        "`NaN` is not a finite number",
    );
}

#[test]
fn non_positive_mass() {
    assert_rule(&[("<mass>0.5</mass>", "<mass>@@-0.5</mass>")], "mass (kg) must be positive");
}

#[test]
fn non_positive_size() {
    assert_rule(&[("<size>0.05 0.05 0.1</size>", "<size>@@0.05 0 0.1</size>")], "size (m) must be positive");
}

#[test]
fn position_without_three_numbers() {
    assert_rule(
        &[("<position>0 0 0.1</position>", "<position>@@0 0.1</position>")],
        "a position needs 3 numbers (x y z), found 2",
    );
}

#[test]
fn initial_names_no_state() {
    let json = assert_rule(
        &[(r#"<statemachine name="t">"#, r#"<statemachine name="t" initial="@@aproach">"#)],
        "the initial state `aproach` names no state",
    );
    assert_eq!(help_of(&json, "aproach"), "did you mean `approach`?");
}

#[test]
fn zero_quaternion_is_an_error() {
    assert_rule(
        &[(
            "<pose><position>0.4 0 0.05</position></pose>",
            "<pose><position>0.4 0 0.05</position><orientation>@@0 0 0 0</orientation></pose>",
        )],
        "length zero",
    );
}

/// A quaternion off unit length is normalised with a warning: documented
/// in actions/README.md.
#[test]
fn non_unit_quaternion_is_normalised_with_a_warning() {
    let xml = vary(&[(
        "<pose><position>0.4 0 0.05</position></pose>",
        "<pose><position>0.4 0 0.05</position><orientation>@@0 0 0 2</orientation></pose>",
    )]);
    let (code, json, marks) = validate(&xml, &[]);
    assert_eq!(code, 0, "{json:#}");
    assert_diag(&json, "warning", "has length 2.000000, not 1", marks[0]);
}

#[test]
fn duplicate_state_names() {
    assert_rule(
        &[(
            r#"<state name="done" type="success"/>"#,
            r#"<state name="done" type="success"/><state name="@@grasp" type="success"/>"#,
        )],
        "a second state named `grasp`",
    );
}

#[test]
fn transition_to_no_state() {
    let json =
        assert_rule(&[(r#"destination="done""#, r#"destination="@@dnoe""#)], "destination `dnoe` names no state");
    assert_eq!(help_of(&json, "dnoe"), "did you mean `done`?");
}

#[test]
fn transition_from_no_state() {
    assert_rule(
        &[(r#"<transition origin="grasp""#, r#"<transition origin="@@grsap""#)],
        "origin `grsap` names no state",
    );
}

#[test]
fn empty_transition() {
    assert_rule(
        &[(
            r#"<transition origin="grasp" destination="lift"><grasp_stable/></transition>"#,
            r#"@@<transition origin="grasp" destination="lift"></transition>"#,
        )],
        "an empty transition",
    );
}

#[test]
fn timeout_not_positive() {
    assert_rule(
        &[(
            "<grasp_stable/></transition>",
            "<grasp_stable/></transition><transition origin=\"grasp\" destination=\"failed\"><timeout>@@-3</timeout></transition>",
        )],
        "a timeout of `-3` seconds is not a positive number",
    );
}

#[test]
fn no_success_end_state() {
    assert_rule(
        &[
            (r#"<statemachine name="t">"#, r#"<@@statemachine name="t">"#),
            (r#"<state name="done" type="success"/>"#, r#"<state name="done" type="failure"/>"#),
        ],
        "no success end state",
    );
}

#[test]
fn end_state_with_outgoing_transition() {
    assert_rule(
        &[(
            "</statemachine>",
            "<transition origin=\"@@done\" destination=\"approach\"><success/></transition></statemachine>",
        )],
        "the end state `done` has an outgoing transition",
    );
}

#[test]
fn non_end_state_without_transition() {
    assert_rule(
        &[(
            r#"<state name="done" type="success"/>"#,
            r#"<state name="done" type="success"/><@@state name="idle" type="move"><movement>free</movement><hand_shape>open</hand_shape></state>"#,
        )],
        "state `idle` has no outgoing transition",
    );
}

#[test]
fn unreachable_state() {
    assert_rule(
        &[
            (
                r#"<state name="done" type="success"/>"#,
                r#"<state name="done" type="success"/><@@state name="idle" type="move"><movement>free</movement><hand_shape>open</hand_shape></state>"#,
            ),
            (
                "</statemachine>",
                r#"<transition origin="idle" destination="done"><success/></transition></statemachine>"#,
            ),
        ],
        "state `idle` cannot be reached",
    );
}

#[test]
fn object_frame_without_object() {
    assert_rule(
        &[
            (
                "<object name=\"box\">\n    <pose><position>0.4 0 0.05</position></pose>\n    <mass>0.5</mass>\n    <size>0.05 0.05 0.1</size>\n  </object>",
                "",
            ),
            (r#"<trajectory frame="object">"#, r#"<trajectory frame="@@object">"#),
        ],
        "a trajectory in the object frame, but the action describes no <object>",
    );
}

#[test]
fn unknown_state_type() {
    let json = assert_rule(&[(r#"type="transport""#, r#"type="@@transprot""#)], "unknown state type `transprot`");
    assert_eq!(help_of(&json, "transprot"), "did you mean `transport`?");
}

#[test]
fn missing_movement() {
    assert_rule(
        &[(
            "<state name=\"lift\" type=\"transport\">\n    <movement>guarded</movement>",
            "<@@state name=\"lift\" type=\"transport\">\n    ",
        )],
        "state `lift` (transport) needs a <movement>",
    );
}

#[test]
fn end_state_that_runs_something() {
    assert_rule(
        &[(
            r#"<state name="done" type="success"/>"#,
            r#"<state name="done" type="success"><@@movement>free</movement></state>"#,
        )],
        "the end state `done` has a <movement>",
    );
}

#[test]
fn property_listed_twice() {
    assert_rule(
        &[("<grasp_stable/></transition>", "<grasp_stable/><@@grasp_stable/></transition>")],
        "<grasp_stable> is listed twice",
    );
}

#[test]
fn unknown_property() {
    let json = assert_rule(&[("<grasp_lost/>", "<@@grasp_lsot/>")], "unknown element <grasp_lsot> in <transition>");
    assert_eq!(help_of(&json, "grasp_lsot"), "did you mean `grasp_lost`?");
}

#[test]
fn wrong_root_element() {
    let xml = "<@@statemachin><state name=\"a\" type=\"success\"/></statemachin>";
    let (code, json, marks) = validate(xml, &[]);
    assert_eq!(code, 65);
    assert_diag(&json, "error", "the root element is <statemachin>", marks[0]);
}

// --- warnings: valid, exit 0 ---

#[test]
fn no_failure_end_state_is_a_warning() {
    let xml = vary(&[
        (r#"<statemachine name="t">"#, r#"<@@statemachine name="t">"#),
        (r#"<state name="failed" type="failure"/>"#, ""),
        (r#"<transition origin="lift" destination="failed"><grasp_lost/></transition>"#, ""),
    ]);
    let (code, json, marks) = validate(&xml, &[]);
    assert_eq!(code, 0, "{json:#}");
    assert_eq!(json["valid"], true);
    assert_diag(&json, "warning", "no failure end state", marks[0]);
}

#[test]
fn transport_before_grasp_is_a_warning() {
    let xml = vary(&[(r#"<state name="approach" type="move">"#, r#"<@@state name="approach" type="transport">"#)]);
    let (code, json, marks) = validate(&xml, &[]);
    assert_eq!(code, 0, "{json:#}");
    assert_diag(&json, "warning", "transport state `approach` can be entered before any grasp state", marks[0]);
}

#[test]
fn a_shadowed_transition_is_a_warning() {
    let xml = vary(&[(
        "</statemachine>",
        "@@<transition origin=\"lift\" destination=\"failed\"><success/><collision/></transition></statemachine>",
    )]);
    let (code, json, marks) = validate(&xml, &[]);
    assert_eq!(code, 0, "{json:#}");
    assert_diag(&json, "warning", "can never fire", marks[0]);
}

// --- hostile input: refused, never a panic ---

#[test]
fn doctype_is_refused() {
    let xml =
        format!("<?xml version=\"1.0\"?>\n@@<!DOCTYPE statemachine [<!ENTITY boom \"{}\">]>\n{BASE}", "x".repeat(10));
    let (code, json, marks) = validate(&xml, &[]);
    assert_eq!(code, 65);
    assert_diag(&json, "error", "DOCTYPE declarations are refused", marks[0]);
}

#[test]
fn undefined_entities_are_refused() {
    let (code, json, marks) = validate(&vary(&[("<mass>0.5</mass>", "<mass>@@&boom;</mass>")]), &[]);
    assert_eq!(code, 65);
    assert_diag(&json, "error", "unknown entity `&boom;`", marks[0]);
}

#[test]
fn files_over_the_size_limit_are_refused_before_parsing() {
    let (code, json, _) = validate(BASE, &["--max-bytes", "100"]);
    assert_eq!(code, 65);
    let msg = json["diagnostics"][0]["message"].as_str().unwrap();
    assert!(msg.contains(&format!("is {} bytes, over the limit of 100", BASE.len())), "{msg}");
    // A file of garbage over the limit is not even parsed: the same error, not an XML one.
    let (code, json, _) = validate(&"<".repeat(200), &["--max-bytes", "100"]);
    assert_eq!(code, 65);
    assert!(json["diagnostics"][0]["message"].as_str().unwrap().contains("over the limit"));
}

#[test]
fn deep_nesting_is_refused() {
    let deep = format!(
        "<statemachine>{}{}</statemachine>",
        "<@@state>".to_owned() + &"<state>".repeat(99),
        "</state>".repeat(100)
    );
    let (code, json, _) = validate(&deep, &[]);
    assert_eq!(code, 65);
    assert!(json["diagnostics"][0]["message"].as_str().unwrap().contains("nested deeper than"), "{json:#}");
}

#[test]
fn non_utf8_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("latin1.xml");
    let mut bytes = BASE.replacen("name=\"box\"", "name=\"b\u{f6}x\"", 1).into_bytes();
    // ö in Latin-1 is the single byte 0xF6.
    let i = bytes.windows(2).position(|w| w == "\u{f6}".as_bytes()).unwrap();
    bytes.splice(i..i + 2, [0xf6]);
    fs::write(&f, bytes).unwrap();
    let run: Run = eima().arg("validate").arg(&f).arg("--json").output().unwrap().into();
    assert_eq!(run.code, 65);
    let json: Value = serde_json::from_str(&run.stdout).unwrap();
    let d = &json["diagnostics"][0];
    assert!(d["message"].as_str().unwrap().contains("not UTF-8: invalid byte 0xf6 at line 2"), "{d}");
    assert_eq!(d["line"], 2);
}

#[test]
fn a_declared_foreign_encoding_is_refused() {
    let (code, json, marks) = validate(&format!("@@<?xml version=\"1.0\" encoding=\"ISO-8859-1\"?>\n{BASE}"), &[]);
    assert_eq!(code, 65);
    assert_diag(&json, "error", "only UTF-8 is read", marks[0]);
}

#[test]
fn random_bytes_never_panic() {
    // A deterministic xorshift stream cut into pieces of XML-ish noise.
    let mut x: u64 = 0x2545_f491_4f6c_dd1d;
    let alphabet = b"<>/=\"' \nabc&;!?-[]statemachine";
    for round in 0..40 {
        let len = 20 + round * 7;
        let s: String = (0..len)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                alphabet[(x % alphabet.len() as u64) as usize] as char
            })
            .collect();
        let (code, json, _) = validate(&s.replace(MARK, ""), &[]);
        assert!(code == 65 || code == 0, "exit {code} for {s:?}");
        assert!(json["valid"].is_boolean());
    }
}

// --- output contract ---

#[test]
fn json_output_is_exactly_the_documented_object() {
    let (code, json, _) = validate(&vary(&[("<mass>0.5</mass>", "<mass>x</mass>")]), &[]);
    assert_eq!(code, 65);
    let keys: Vec<&String> = json.as_object().unwrap().keys().collect();
    assert_eq!(keys, ["valid", "diagnostics"]);
    for d in json["diagnostics"].as_array().unwrap() {
        for k in ["severity", "message", "line", "column"] {
            assert!(d.get(k).is_some(), "{k} missing in {d}");
        }
    }
}

#[test]
fn a_missing_action_file_exits_65_naming_it() {
    let run: Run = eima().args(["validate", "/nonexistent/action.xml"]).output().unwrap().into();
    assert_eq!(run.code, 65);
    assert!(run.stderr.contains("/nonexistent/action.xml") && run.stderr.contains("cannot read"), "{}", run.stderr);
}

// --- the remaining rules, each through the binary ---

#[test]
fn missing_required_attribute() {
    assert_rule(
        &[
            (r#"<state name="grasp" type="grasp">"#, r#"<state name="grasp">"#),
            ("<state name=\"grasp\">", "<@@state name=\"grasp\">"),
        ],
        "<state> needs a `type` attribute",
    );
}

#[test]
fn a_second_object() {
    assert_rule(
        &[
            (
                "<state name=\"approach\"",
                "<object name=\"other\"><pose><position>0 0 0</position></pose><mass>1</mass><size>1 1 1</size></object>\n  <state name=\"approach\"",
            ),
            ("<object name=\"other\">", "<@@object name=\"other\">"),
        ],
        "a second <object>",
    );
}

#[test]
fn duplicate_names_in_the_world() {
    assert_rule(
        &[(
            "<state name=\"approach\"",
            "@@<obstacle name=\"box\"><pose><position>0 0 -1</position></pose><size>1 1 1</size></obstacle>\n  <state name=\"approach\"",
        )],
        "a second thing named `box` in the world",
    );
}

#[test]
fn unexpected_text() {
    assert_rule(
        &[("<state name=\"grasp\" type=\"grasp\">", "<state name=\"grasp\" type=\"grasp\">@@oops")],
        "unexpected text in <state>",
    );
}

#[test]
fn unknown_frame() {
    let json = assert_rule(&[(r#"frame="object""#, r#"frame="@@objetc""#)], "unknown frame `objetc`");
    assert_eq!(help_of(&json, "objetc"), "did you mean `object`?");
}

#[test]
fn orientation_without_four_numbers() {
    assert_rule(
        &[("<position>0 0 0.1</position>", "<position>0 0 0.1</position><orientation>@@0 0 1</orientation>")],
        "an orientation needs 4 numbers (x y z w), found 3",
    );
}

#[test]
fn a_second_movement() {
    assert_rule(
        &[("<movement>free</movement>", "<movement>free</movement><@@movement>guarded</movement>")],
        "a second <movement> in <state>",
    );
}

#[test]
fn no_state_at_all() {
    let (code, json, marks) = validate("<@@statemachine></statemachine>", &[]);
    assert_eq!(code, 65);
    assert_diag(&json, "error", "the machine has no <state>", marks[0]);
}

#[test]
fn a_hand_shape_that_is_not_a_name() {
    assert_rule(
        &[("<hand_shape>open</hand_shape>", "<hand_shape>@@open hand</hand_shape>")],
        "`open hand` is not a hand shape name",
    );
}

#[test]
fn a_hand_shape_typo_of_the_seed_vocabulary_is_a_warning() {
    let (code, json, marks) =
        validate(&vary(&[("<hand_shape>open</hand_shape>", "<hand_shape>@@pinch_grsap</hand_shape>")]), &[]);
    assert_eq!(code, 0, "{json:#}");
    assert_diag(&json, "warning", "hand shape `pinch_grsap` is not in the seed vocabulary", marks[0]);
    assert_eq!(help_of(&json, "pinch_grsap"), "did you mean `pinch_grasp`?");
}

#[test]
fn a_misspelt_closing_tag() {
    let xml = vary(&[("<mass>0.5</mass>", "<mass>0.5@@</mas>")]);
    let (code, json, marks) = validate(&xml, &[]);
    assert_eq!(code, 65);
    assert_diag(&json, "error", "closing tag </mas> does not match <mass>", marks[0]);
}

#[test]
fn grasp_without_object_is_a_warning() {
    let xml = vary(&[
        (
            "<object name=\"box\">\n    <pose><position>0.4 0 0.05</position></pose>\n    <mass>0.5</mass>\n    <size>0.05 0.05 0.1</size>\n  </object>",
            "",
        ),
        (r#"<trajectory frame="object">"#, r#"<trajectory>"#),
        (r#"<state name="grasp" type="grasp">"#, r#"<@@state name="grasp" type="grasp">"#),
    ]);
    let (code, json, marks) = validate(&xml, &[]);
    assert_eq!(code, 0, "{json:#}");
    assert_diag(&json, "warning", "grasp state `grasp` in an action without an <object>", marks[0]);
}

// --- regressions (named after what they guard) ---

/// A failure end state reached only through the implicit timeout and
/// hardware_failure transitions is reachable.
#[test]
fn regression_failure_end_reached_only_implicitly_is_reachable() {
    let xml = vary(&[(r#"<transition origin="lift" destination="failed"><grasp_lost/></transition>"#, "")]);
    let (code, json, _) = validate(&xml, &[]);
    assert_eq!(code, 0, "{json:#}");
}

/// An earlier, shorter timeout does not shadow a later, longer one; the reverse does.
#[test]
fn regression_timeouts_shadow_only_longer_ones() {
    let edit = |first: &str, second: &str| {
        vary(&[(
            "</statemachine>",
            &format!(
                "<transition origin=\"lift\" destination=\"failed\"><timeout>{first}</timeout></transition><transition origin=\"lift\" destination=\"done\"><timeout>{second}</timeout></transition></statemachine>"
            ),
        )])
    };
    let (_, json, _) = validate(&edit("5", "10"), &[]);
    assert!(
        json["diagnostics"]
            .as_array()
            .unwrap()
            .iter()
            .any(|d| d["message"].as_str().unwrap().contains("can never fire")),
        "{json:#}"
    );
    let (_, json, _) = validate(&edit("10", "5"), &[]);
    assert!(
        !json["diagnostics"]
            .as_array()
            .unwrap()
            .iter()
            .any(|d| d["message"].as_str().unwrap().contains("can never fire")),
        "{json:#}"
    );
}

/// Hostile lengths in names do not make suggestions quadratic in memory.
#[test]
fn regression_huge_names_get_no_suggestion_and_no_abort() {
    let long_a = "a".repeat(40_000);
    let long_b = "b".repeat(40_000);
    let (code, json, _) = validate(&format!("<statemachine><{long_a}></{long_b}></statemachine>"), &[]);
    assert_eq!(code, 65);
    assert!(
        json["diagnostics"][0]["message"].as_str().unwrap().contains("never closed")
            || json["diagnostics"][0]["message"].as_str().unwrap().contains("does not match")
    );
    let (code, _, _) = validate(&vary(&[(r#"destination="done""#, &format!("destination=\"{long_a}\""))]), &[]);
    assert_eq!(code, 65);
}

#[test]
fn regression_max_bytes_at_its_largest_reads_the_file() {
    let (code, json, _) = validate(BASE, &["--max-bytes", &u64::MAX.to_string()]);
    assert_eq!(code, 0, "{json:#}");
}

/// CRLF files keep exact token positions.
#[test]
fn regression_crlf_positions_are_exact() {
    let xml = vary(&[("<mass>0.5</mass>", "<mass>\n      @@0.5x\n    </mass>")]);
    let (lf_code, lf, marks) = validate(&xml, &[]);
    let (crlf_code, crlf, _) = validate(&xml.replace('\n', "\r\n"), &[]);
    assert_eq!((lf_code, crlf_code), (65, 65));
    // The same line and column in both: the \r is not a column.
    assert_diag(&lf, "error", "`0.5x` is not a number", marks[0]);
    assert_diag(&crlf, "error", "`0.5x` is not a number", marks[0]);
}

/// The line and column of a non-UTF-8 byte, also in CRLF files.
#[test]
fn regression_non_utf8_position_is_exact() {
    for eol in ["\n", "\r\n"] {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("bad.xml");
        let text = format!(
            "<statemachine>{eol}  <state name=\"a\" type=\"success\"/>{eol}  <!-- X -->{eol}</statemachine>{eol}"
        );
        let mut bytes = text.into_bytes();
        let at = bytes.iter().position(|&b| b == b'X').unwrap();
        bytes[at] = 0xff;
        fs::write(&f, bytes).unwrap();
        let run: Run = eima().arg("validate").arg(&f).arg("--json").output().unwrap().into();
        assert_eq!(run.code, 65);
        let json: Value = serde_json::from_str(&run.stdout).unwrap();
        let d = &json["diagnostics"][0];
        assert_eq!((d["line"].as_u64(), d["column"].as_u64()), (Some(3), Some(8)), "{eol:?}: {d}");
    }
}

/// `--json` prints one object even when the file cannot be read.
#[test]
fn regression_json_even_when_the_file_is_missing() {
    let run: Run = eima().args(["validate", "/nonexistent/action.xml", "--json"]).output().unwrap().into();
    assert_eq!(run.code, 65);
    let json: Value = serde_json::from_str(&run.stdout).unwrap();
    assert_eq!(json["valid"], false);
    assert!(json["diagnostics"][0]["message"].as_str().unwrap().contains("/nonexistent/action.xml"));
}
