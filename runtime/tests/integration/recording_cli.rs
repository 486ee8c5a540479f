use std::{fs, path::Path};

use serde_json::Value;

use crate::support::*;

/// Reads a recording with the independent Python `mcap` reader and checks
/// every message against the JSON Schema its channel declares, with the
/// independent `jsonschema` validator (the draft the schema names, else
/// 2020-12). Gives the messages per topic, the invalid ones per topic with
/// the first error, and each chunk's compression and sizes.
fn validate_recording(path: &Path) -> Value {
    const SCRIPT: &str = r#"
import json, sys
from collections import Counter
from jsonschema import Draft202012Validator
from jsonschema.validators import validator_for
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.records import Chunk
validators, counts, invalid, first, lengths = {}, Counter(), Counter(), {}, set()
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages():
        if schema.id not in validators:
            s = json.loads(schema.data)
            cls = validator_for(s, default=Draft202012Validator)
            cls.check_schema(s)
            validators[schema.id] = cls(s)
        counts[channel.topic] += 1
        body = json.loads(message.data)
        if channel.topic == "/sensor/sim.object_poses":
            lengths.add(len(body["values"]))
        errors = list(validators[schema.id].iter_errors(body))
        if errors:
            invalid[channel.topic] += 1
            first.setdefault(channel.topic, f"{errors[0].json_path}: {errors[0].message}")
chunks = []
with open(sys.argv[1], "rb") as f:
    for r in StreamReader(f, emit_chunks=True).records:
        if isinstance(r, Chunk):
            chunks.append([r.compression, r.uncompressed_size, len(r.data)])
print(json.dumps({"counts": counts, "invalid": invalid, "first_error": first, "chunks": chunks, "object_pose_lengths": sorted(lengths)}))
"#;
    python_mcap(SCRIPT, path)
}

/// Records `action` on `manifest` in `scenario` (repository paths), checked
/// not to panic: the exit code and the report.
fn record(manifest: &Path, action: &str, scenario: Option<&str>, out: &Path) -> (i32, Value) {
    let mut cmd = eima();
    cmd.arg("run").arg("--manifest").arg(manifest).arg(repo().join(action)).arg("--json").arg("--record").arg(out);
    if let Some(s) = scenario {
        cmd.arg("--scenario").arg(repo().join(s));
    }
    let r: Run = cmd.output().unwrap().into();
    assert!(!r.stderr.contains("panicked"), "{}", r.stderr);
    (r.code, serde_json::from_str(&r.stdout).unwrap_or_else(|e| panic!("{e}: {}\n{}", r.stdout, r.stderr)))
}

/// Asserts that every message of the recording validates against its
/// channel's schema, and that `topics` each carry messages.
fn assert_valid(path: &Path, topics: &[&str]) -> Value {
    let v = validate_recording(path);
    assert_eq!(v["invalid"], serde_json::json!({}), "{}: invalid messages: {:#}", path.display(), v["first_error"]);
    for t in topics {
        assert!(v["counts"][t].as_u64().unwrap_or(0) > 0, "{}: no message on {t}: {:#}", path.display(), v["counts"]);
    }
    v
}

/// Regression: every `/sensor/sim.object_poses` message held JSON `null`
/// (the channel's NaN padding past the last object) where its schema says
/// `number`. Every message of both platforms' recordings, the scene's
/// Foxglove topics included, now validates against its channel's schema.
#[test]
fn every_recorded_message_validates_against_its_channels_schema() {
    let dir = tempfile::tempdir().unwrap();
    for manifest in ["manifests/melfa_rv3sb_pg70.toml", "manifests/pa10_barrett_jr3.toml"] {
        let out = dir.path().join("run.mcap");
        let (code, report) =
            record(&repo().join(manifest), "actions/grasp_lift.xml", Some("scenarios/bottle.toml"), &out);
        assert_eq!(code, 0, "{manifest}: {report:#}");
        let topics =
            ["/state", "/sensor/arm.pose", "/sensor/sim.object_poses", "/tf", "/scene/objects", "/command/arm"];
        let v = assert_valid(&out, &topics);
        // Each objects message carries the scenario's objects, 7 values
        // each, without the padding.
        let scenario: toml::Table = fs::read_to_string(repo().join("scenarios/bottle.toml")).unwrap().parse().unwrap();
        let objects = scenario["object"].as_array().unwrap().len();
        assert_eq!(v["object_pose_lengths"], serde_json::json!([7 * objects]), "{manifest}");
        assert!(v["counts"]["/sensor/sim.object_poses"].as_u64().unwrap() > 10, "{manifest}");
    }
}

/// Recordings are zstd-compressed chunks (several times smaller than their
/// content), and two lockstep recordings of one run are the same bytes.
#[test]
fn recordings_are_zstd_compressed_and_byte_identical_between_runs() {
    let dir = tempfile::tempdir().unwrap();
    let manifest = repo().join("manifests/pa10_barrett_jr3.toml");
    let files: Vec<_> = ["a.mcap", "b.mcap"]
        .iter()
        .map(|name| {
            let out = dir.path().join(name);
            let (code, report) = record(&manifest, "actions/grasp_lift.xml", Some("scenarios/bottle.toml"), &out);
            assert_eq!(code, 0, "{report:#}");
            out
        })
        .collect();
    let (a, b) = (fs::read(&files[0]).unwrap(), fs::read(&files[1]).unwrap());
    assert!(a == b, "two lockstep recordings differ ({} and {} bytes)", a.len(), b.len());
    let chunks = validate_recording(&files[0])["chunks"].as_array().unwrap().clone();
    assert!(!chunks.is_empty());
    let (mut content, mut stored) = (0, 0);
    for c in &chunks {
        assert_eq!(c[0], "zstd", "{c}");
        content += c[1].as_u64().unwrap();
        stored += c[2].as_u64().unwrap();
    }
    assert!(content > 3 * stored, "zstd kept {stored} of {content} bytes");
    assert!((a.len() as u64) < content / 3, "the file is {} bytes for {content} of content", a.len());
}

/// A sensor that reads NaN is no measurement: a driver with none publishes
/// nothing, so one that publishes a non-finite value is at fault — safe
/// stop at that sample, the driver, its bundle and the channel named,
/// before any component reads it — and the value is never recorded.
#[test]
fn a_driver_publishing_nan_is_a_fault_and_the_value_is_never_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let m = test_manifest(
        dir.path(),
        &[("id = \"testhand.sim\"", "id = \"testhand.sim\"\nattributes = { nan_force_after_ticks = 1500 }")],
    );
    let out = dir.path().join("run.mcap");
    let (code, report) = record(&m, "actions/grasp_lift.xml", None, &out);
    assert_eq!(code, 70, "{report:#}");
    let fault = &report["fault"];
    assert_eq!(
        (fault["component"].as_str(), fault["during"].as_str()),
        (Some("testhand.sim"), Some("publish")),
        "{report:#}"
    );
    assert_eq!(fault["bundle"], "eima_fixture_test_hand");
    assert!(fault["reason"].as_str().unwrap().contains("non-finite value on `testhand.force`"), "{report:#}");
    // At the first NaN sample, tick 1500.
    assert_eq!(report["ticks"], 1500, "{report:#}");
    let v = assert_valid(&out, &["/sensor/testhand.force"]);
    assert_eq!(v["counts"]["/sensor/testhand.force"], 1500, "every finite sample, not the NaN one");
}
