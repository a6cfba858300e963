//! The JSON Schema: generated from the types, with every field described.

use crate::support::{FORCE_KINDS, SHAPE_KINDS};
use serde_json::Value;

fn defs(schema: &Value) -> &serde_json::Map<String, Value> {
    schema["$defs"].as_object().expect("$defs")
}

#[test]
fn top_level_fields_defaults_and_required() {
    let s = wisp_scene::json_schema();
    assert_eq!(s["$schema"], "https://json-schema.org/draft/2020-12/schema");
    assert_eq!(s["title"], "wisp scene, format v1");
    let props = s["properties"].as_object().expect("properties");
    let names: Vec<&str> = props.keys().map(String::as_str).collect();
    for field in [
        "wisp",
        "seed",
        "fps",
        "substeps",
        "frames",
        "groups",
        "forces",
        "colliders",
        "keyframes",
        "output",
    ] {
        assert!(names.contains(&field), "{field} missing from {names:?}");
    }
    assert_eq!(
        s["required"],
        serde_json::json!(["wisp", "frames", "groups"])
    );
    assert_eq!(s["additionalProperties"], false);
    assert_eq!(props["fps"]["default"], 24.0);
    assert_eq!(props["substeps"]["default"], 4);
    assert_eq!(props["seed"]["default"], 0);
    assert!(props["fps"]["description"]
        .as_str()
        .expect("text")
        .contains("Default 24"));
    // Ranges an editor can check as you type.
    assert_eq!(
        (&props["substeps"]["minimum"], &props["substeps"]["maximum"]),
        (&1.into(), &1000.into())
    );
    assert_eq!(props["frames"]["minimum"], 1);
    assert_eq!(props["groups"]["minItems"], 1);
    let randomness = &defs(&s)["PositionKeyframe"]["properties"]["randomness"];
    assert_eq!(
        (&randomness["minimum"], &randomness["maximum"]),
        (&0.0.into(), &1.0.into())
    );
    let group = &defs(&s)["Group"]["properties"];
    assert_eq!(group["radius"]["default"], 0.01_f32 as f64);
    assert!(group["velocity_jitter"]["description"]
        .as_str()
        .expect("text")
        .contains("m/s"));
    let output = &defs(&s)["Output"]["properties"];
    assert_eq!(output["formats"]["default"], serde_json::json!(["glb"]));
    assert_eq!(
        output["attributes"]["default"],
        serde_json::json!(["velocity", "id", "radius"])
    );
}

#[test]
fn every_kind_of_the_contract_is_in_the_schema() {
    let s = wisp_scene::json_schema();
    let text = s.to_string();
    let others = [
        "plane",
        "position",
        "boundary",
        "density",
        "color",
        "alpha",
        "radius",
        "velocity",
        "hold",
        "select",
        "fraction",
        "scaling",
        "randomness",
        "plausibility",
        "attempts",
        "lookahead",
        "accept",
        "sigma_d",
        "priority",
        "assignment",
        "sampling",
        "blue_noise",
        "arrival_velocity",
        "morph_from",
        "confine",
        "target",
        "stagger",
        "spread",
        "reverse",
        "distance",
        "free",
        "refine",
        "targets",
        "region",
        "ease_in",
        "ease_out",
        "smooth",
        "nearest",
        "spring",
        "damping",
        "duration",
        "bounce",
        "friction",
        "glb",
        "ply",
        "vdb",
        "pov",
        "pov-blob",
        "pov-smoke",
        "pc2",
        "age",
        "id",
        "angular_drag",
        "orientation",
        "torque",
        "spin",
        "align",
        "avoid_colliders",
    ];
    for name in SHAPE_KINDS.iter().chain(&FORCE_KINDS).chain(&others) {
        assert!(
            text.contains(&format!("\"{name}\"")),
            "{name} is not in the schema"
        );
    }
    let boundary = &defs(&s)["BoundaryKeyframe"]["properties"];
    assert_eq!(boundary["confine"]["maximum"], serde_json::json!(1.0));
    assert!(defs(&s)["Plausibility"]["properties"]["target"].is_object());
    let priority = &defs(&s)["PositionKeyframe"]["properties"]["priority"]["description"];
    assert!(priority
        .as_str()
        .expect("text")
        .contains("position 3, boundary 2, density 1"));
}

/// Walk the schema: every property of every object has a description, and
/// every object with properties refuses unknown ones (except references inside
/// described enum-variant wrappers).
fn check_objects(v: &Value, at: &str, checked: &mut usize) {
    match v {
        Value::Object(map) => {
            if let Some(Value::Object(props)) = map.get("properties") {
                assert_eq!(
                    map.get("additionalProperties"),
                    Some(&Value::Bool(false)),
                    "{at} accepts unknown fields"
                );
                for (name, p) in props {
                    let has_description = |v: &Value| {
                        v.get("description")
                            .and_then(Value::as_str)
                            .is_some_and(|d| !d.is_empty())
                    };
                    // A `{ "kind": ... }` wrapper of an enum variant carries the
                    // description itself (a referenced type has its own too).
                    let wrapper =
                        props.len() == 1 && map.get("required") == Some(&serde_json::json!([name]));
                    let described = has_description(p)
                        || (wrapper || p.get("$ref").is_some()) && has_description(v);
                    assert!(described, "{at}.{name} has no description");
                    *checked += 1;
                }
            }
            for (k, child) in map {
                check_objects(child, &format!("{at}.{k}"), checked);
            }
        }
        Value::Array(items) => {
            for (i, child) in items.iter().enumerate() {
                check_objects(child, &format!("{at}[{i}]"), checked);
            }
        }
        _ => {}
    }
}

#[test]
fn every_field_is_described_and_closed() {
    let s = wisp_scene::json_schema();
    let mut checked = 0;
    check_objects(&s, "", &mut checked);
    assert!(checked > 100, "only {checked} properties seen");
}
