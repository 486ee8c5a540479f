//! The 3D scene of a recording, as Foxglove's 3D panel reads it:
//! `foxglove.FrameTransform` messages on `/tf` for the arm's frames, and
//! `foxglove.SceneUpdate` messages for the obstacles (`/scene/obstacles`,
//! once, at the start), the objects (`/scene/objects`) and the arm's links
//! (`/scene/arm`), whenever their poses are recorded. Both JSON-encoded.
//! Each scene topic's every message holds all of its entities, so a player
//! that seeks shows the whole scene from the last message of each topic.
//!
//! The poses come from two display channels a platform's driver may
//! provide: `arm.link_poses` (the base, each joint frame and the tool
//! centre point, seven values `x y z qx qy qz qw` each, world frame) and
//! `sim.object_poses` (each object of the simulated world, seven values
//! each, NaN past the last). The shapes and sizes are the run's world (the
//! scenario's, or the action's beliefs).
//!
//! The JSON Schemas are written here for the fields eima emits, with the
//! names, types and layout of Foxglove's published schemas of the same
//! titles (`foxglove.FrameTransform`, `foxglove.SceneUpdate`), by which
//! Foxglove recognises the messages.

use serde_json::{Value, json};

use crate::scenario::{Shape, WorldSpec};

/// What the recorder needs to draw the scene.
pub(crate) struct Scene {
    /// The index (among the recorded channels) of `arm.link_poses`.
    pub links: Option<usize>,
    /// The index of `sim.object_poses`.
    pub objects: Option<usize>,
    /// The run's world: obstacles, and each object's name, shape and size.
    pub world: WorldSpec,
}

/// The channel whose samples are the arm's frames.
pub(crate) const LINK_POSES: &str = eima_plugin_api::channels::ARM_LINK_POSES.name;
/// The channel whose samples are the simulated objects' poses.
pub(crate) const OBJECT_POSES: &str = eima_plugin_api::channels::SIM_OBJECT_POSES.name;

fn time(t: f64) -> Value {
    let ns = (t.max(0.0) * 1e9).round() as u64;
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

fn vector3(v: &[f64]) -> Value {
    json!({"x": v[0], "y": v[1], "z": v[2]})
}

fn quaternion(q: &[f64]) -> Value {
    json!({"x": q[0], "y": q[1], "z": q[2], "w": q[3]})
}

fn pose(p: &[f64]) -> Value {
    json!({"position": vector3(&p[..3]), "orientation": quaternion(&p[3..7])})
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({"r": r, "g": g, "b": b, "a": a})
}

/// A scene entity in the world frame, with only the given primitives.
fn entity(t: f64, id: &str, primitives: &[(&str, Value)]) -> Value {
    let mut e = json!({
        "timestamp": time(t), "frame_id": "world", "id": id,
        "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": false, "metadata": [],
        "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "lines": [],
        "triangles": [], "texts": [], "models": [],
    });
    for (kind, p) in primitives {
        e[*kind] = json!([p]);
    }
    e
}

/// The frames' names: the base, `link1`…`linkN`, the tool centre point.
pub(crate) fn frame_name(k: usize, frames: usize) -> String {
    match k {
        0 => "base".to_owned(),
        k if k + 1 == frames => "tool".to_owned(),
        k => format!("link{k}"),
    }
}

/// The obstacles, for the scene's first update (they never move).
pub(crate) fn obstacles(scene: &Scene) -> Option<Value> {
    if scene.world.obstacles.is_empty() {
        return None;
    }
    let entities: Vec<Value> = scene
        .world
        .obstacles
        .iter()
        .map(|o| {
            let p = [o.position.as_slice(), o.orientation.as_slice()].concat();
            let cube = json!({"pose": pose(&p), "size": vector3(&o.size), "color": color(0.55, 0.5, 0.45, 1.0)});
            entity(0.0, &format!("obstacle/{}", o.name), &[("cubes", cube)])
        })
        .collect();
    Some(json!({"deletions": [], "entities": entities}))
}

/// The `/tf` messages and the arm's scene update of one `arm.link_poses` sample.
pub(crate) fn links(t: f64, values: &[f64]) -> (Vec<Value>, Value) {
    // Named by their place in the sample, so a frame left out (not finite)
    // does not rename the others.
    let count = values.len() / 7;
    let frames: Vec<(usize, &[f64])> =
        values.chunks_exact(7).enumerate().filter(|(_, p)| p.iter().all(|v| v.is_finite())).collect();
    let transforms = frames
        .iter()
        .map(|(k, p)| {
            json!({
                "timestamp": time(t), "parent_frame_id": "world", "child_frame_id": frame_name(*k, count),
                "translation": vector3(&p[..3]), "rotation": quaternion(&p[3..7]),
            })
        })
        .collect();
    let line = json!({
        "type": 0, "pose": pose(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), "thickness": 0.04, "scale_invariant": false,
        "points": frames.iter().map(|(_, p)| vector3(&p[..3])).collect::<Vec<_>>(),
        "color": color(0.95, 0.55, 0.1, 1.0), "colors": [], "indices": [],
    });
    (transforms, json!({"deletions": [], "entities": [entity(t, "arm", &[("lines", line)])]}))
}

/// The objects' scene update of one `sim.object_poses` sample.
pub(crate) fn objects(scene: &Scene, t: f64, values: &[f64]) -> Value {
    let entities: Vec<Value> = values
        .chunks_exact(7)
        .zip(&scene.world.objects)
        .filter(|(p, _)| p.iter().all(|v| v.is_finite()))
        .map(|(p, o)| {
            let c = color(0.2, 0.45, 0.85, 1.0);
            let id = format!("object/{}", o.name);
            match o.shape {
                Shape::Box => entity(t, &id, &[("cubes", json!({"pose": pose(p), "size": vector3(&o.size), "color": c}))]),
                Shape::Cylinder => entity(
                    t,
                    &id,
                    &[(
                        "cylinders",
                        json!({"pose": pose(p), "size": vector3(&o.size), "bottom_scale": 1.0, "top_scale": 1.0, "color": c}),
                    )],
                ),
            }
        })
        .collect();
    json!({"deletions": [], "entities": entities})
}

fn number() -> Value {
    json!({"type": "number"})
}

fn object(title: &str, fields: &[(&str, Value)]) -> Value {
    let properties: serde_json::Map<String, Value> = fields.iter().map(|(k, v)| ((*k).to_owned(), v.clone())).collect();
    let required: Vec<&str> = fields.iter().map(|(k, _)| *k).collect();
    json!({"title": title, "type": "object", "properties": properties, "required": required})
}

fn time_schema(title: &str) -> Value {
    let nsec = json!({"type": "integer", "minimum": 0, "maximum": 999_999_999});
    let sec = if title == "time" { json!({"type": "integer", "minimum": 0}) } else { json!({"type": "integer"}) };
    object(title, &[("sec", sec), ("nsec", nsec)])
}

fn vector3_schema() -> Value {
    object("foxglove.Vector3", &[("x", number()), ("y", number()), ("z", number())])
}

fn quaternion_schema() -> Value {
    object("foxglove.Quaternion", &[("x", number()), ("y", number()), ("z", number()), ("w", number())])
}

fn pose_schema() -> Value {
    object("foxglove.Pose", &[("position", vector3_schema()), ("orientation", quaternion_schema())])
}

fn color_schema() -> Value {
    object("foxglove.Color", &[("r", number()), ("g", number()), ("b", number()), ("a", number())])
}

/// The JSON Schema of `foxglove.FrameTransform`.
pub(crate) fn frame_transform_schema() -> String {
    let mut s = object(
        "foxglove.FrameTransform",
        &[
            ("timestamp", time_schema("time")),
            ("parent_frame_id", json!({"type": "string"})),
            ("child_frame_id", json!({"type": "string"})),
            ("translation", vector3_schema()),
            ("rotation", quaternion_schema()),
        ],
    );
    s["description"] = json!("A transform between two reference frames in 3D space");
    s.to_string()
}

/// The JSON Schema of `foxglove.SceneUpdate`, its entities holding cubes,
/// cylinders and lines (the other primitive arrays are always empty).
pub(crate) fn scene_update_schema() -> String {
    let array = |items: Value| json!({"type": "array", "items": items});
    let cube = object(
        "foxglove.CubePrimitive",
        &[("pose", pose_schema()), ("size", vector3_schema()), ("color", color_schema())],
    );
    let cylinder = object(
        "foxglove.CylinderPrimitive",
        &[
            ("pose", pose_schema()),
            ("size", vector3_schema()),
            ("bottom_scale", number()),
            ("top_scale", number()),
            ("color", color_schema()),
        ],
    );
    let line = object(
        "foxglove.LinePrimitive",
        &[
            (
                "type",
                json!({"title": "foxglove.LineType", "oneOf": [
                {"title": "LINE_STRIP", "const": 0}, {"title": "LINE_LOOP", "const": 1}, {"title": "LINE_LIST", "const": 2}]}),
            ),
            ("pose", pose_schema()),
            ("thickness", number()),
            ("scale_invariant", json!({"type": "boolean"})),
            ("points", array(object("foxglove.Point3", &[("x", number()), ("y", number()), ("z", number())]))),
            ("color", color_schema()),
            ("colors", array(color_schema())),
            ("indices", array(json!({"type": "integer", "minimum": 0}))),
        ],
    );
    let unused = || array(json!({"type": "object"}));
    let entity = object(
        "foxglove.SceneEntity",
        &[
            ("timestamp", time_schema("time")),
            ("frame_id", json!({"type": "string"})),
            ("id", json!({"type": "string"})),
            ("lifetime", time_schema("duration")),
            ("frame_locked", json!({"type": "boolean"})),
            (
                "metadata",
                array(object(
                    "foxglove.KeyValuePair",
                    &[("key", json!({"type": "string"})), ("value", json!({"type": "string"}))],
                )),
            ),
            ("arrows", unused()),
            ("cubes", array(cube)),
            ("spheres", unused()),
            ("cylinders", array(cylinder)),
            ("lines", array(line)),
            ("triangles", unused()),
            ("texts", unused()),
            ("models", unused()),
        ],
    );
    let deletion = object(
        "foxglove.SceneEntityDeletion",
        &[
            ("timestamp", time_schema("time")),
            (
                "type",
                json!({"title": "foxglove.SceneEntityDeletionType", "oneOf": [
                {"title": "MATCHING_ID", "const": 0}, {"title": "ALL", "const": 1}]}),
            ),
            ("id", json!({"type": "string"})),
        ],
    );
    let mut s = object("foxglove.SceneUpdate", &[("deletions", array(deletion)), ("entities", array(entity))]);
    s["description"] = json!("An update to the entities displayed in a 3D scene");
    s.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_named_base_links_and_tool() {
        let names: Vec<String> = (0..9).map(|k| frame_name(k, 9)).collect();
        assert_eq!(names[0], "base");
        assert_eq!(names[1], "link1");
        assert_eq!(names[7], "link7");
        assert_eq!(names[8], "tool");
    }

    #[test]
    fn a_link_sample_gives_one_transform_per_frame_and_the_arm_as_a_line() {
        let mut values = vec![0.0; 7 * 4];
        for (k, p) in values.chunks_exact_mut(7).enumerate() {
            p[0] = k as f64;
            p[6] = 1.0;
        }
        let (tf, update) = links(1.5, &values);
        assert_eq!(tf.len(), 4);
        assert_eq!(tf[3]["child_frame_id"], "tool");
        assert_eq!(tf[2]["translation"]["x"], 2.0);
        assert_eq!(tf[0]["timestamp"], json!({"sec": 1, "nsec": 500_000_000}));
        let line = &update["entities"][0]["lines"][0];
        assert_eq!(line["points"].as_array().unwrap().len(), 4);
    }

    #[test]
    fn the_schemas_require_what_the_messages_hold() {
        let schema: Value = serde_json::from_str(&frame_transform_schema()).unwrap();
        let (tf, update) = links(0.0, &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        for key in schema["required"].as_array().unwrap() {
            assert!(tf[0].get(key.as_str().unwrap()).is_some(), "{key}");
        }
        let schema: Value = serde_json::from_str(&scene_update_schema()).unwrap();
        let entity = &schema["properties"]["entities"]["items"];
        for key in entity["required"].as_array().unwrap() {
            assert!(update["entities"][0].get(key.as_str().unwrap()).is_some(), "{key}");
        }
    }
}
