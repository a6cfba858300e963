//! The manifest's JSON Schema: `docs/manifest.schema.json` is what
//! `wisp_export::manifest::json_schema()` generates from the Rust types, and
//! every manifest the writer produces validates against it.
//!
//! After changing the manifest types, regenerate the file with
//! `WISP_BLESS=1 cargo test -p wisp-export --test manifest_schema`.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use serde_json::Value;
use wisp_core::{Frame, FrameSink, Vec3, Vec4};
use wisp_export::manifest::{
    json_schema, DensityEntry, Group, KeyframeEntry, PathEntry, PlausibilityEntry,
};
use wisp_export::{Attributes, CacheWriter, RunInfo};

fn schema_file() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/manifest.schema.json")
}

fn schema_text() -> String {
    serde_json::to_string_pretty(&json_schema()).unwrap() + "\n"
}

#[test]
fn the_committed_schema_is_the_generated_one() {
    let want = schema_text();
    let path = schema_file();
    if std::env::var_os("WISP_BLESS").is_some_and(|v| v == "1") {
        std::fs::write(&path, &want).unwrap();
        return;
    }
    let got = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        got == want,
        "{} is not the schema the manifest types generate; regenerate it with \
         `WISP_BLESS=1 cargo test -p wisp-export --test manifest_schema` and commit it",
        path.display()
    );
}

/// A two-frame cache in `formats` with every optional part of a keyframe entry.
fn write_cache(dir: &Path, formats: &[&str], attributes: &[&str]) -> String {
    let run = RunInfo {
        scene: "howdy.json".into(),
        scene_hash: "sha256:00".into(),
        seed: 42,
        fps: 24.0,
        substeps: 4,
        frame_start: 1,
        frame_end: 2,
        groups: vec![Group {
            name: "smoke".into(),
            first: 0,
            count: 2,
        }],
        wisp_version: "0.1.0".into(),
        target_bounds: None,
        floor: None,
    };
    let attributes = Attributes::from_names(attributes.iter().copied()).unwrap();
    let mut sink = CacheWriter::new(dir, formats, attributes, run).unwrap();
    let position = [Vec3::ZERO, Vec3::Y];
    for number in 1..=2 {
        sink.write_frame(&Frame {
            number,
            time: (number - 1) as f32 / 24.0,
            position: &position,
            velocity: &[Vec3::ZERO; 2],
            color: &[Vec4::ONE; 2],
            radius: &[0.01; 2],
            id: &[0, 1],
            age: &[0.0; 2],
            orientation: &[],
        })
        .unwrap();
    }
    sink.set_keyframe_stats(vec![
        KeyframeEntry {
            density: None,
            finished: true,
            keyframe: "keyframes[0].position".into(),
            members: 2,
            routed: 1,
            path: Some(PathEntry {
                collider_entry_fraction: 0.5,
                mean_velocity_change: 0.25,
                morph_mean_sqdist: None,
            }),
            plausibility: Some(PlausibilityEntry {
                acceptance_rate: 0.5,
                candidates: 8,
                choices: 2,
                collider_rejections: 1,
                mean_rating: 0.75,
            }),
        },
        KeyframeEntry {
            density: Some(DensityEntry {
                corrections: 0,
                in_source: 2,
                region_counts: vec![1, 1],
            }),
            finished: false,
            keyframe: "keyframes[1].density".into(),
            members: 2,
            routed: 0,
            path: Some(PathEntry {
                collider_entry_fraction: 0.0,
                mean_velocity_change: 0.0,
                morph_mean_sqdist: Some(0.125),
            }),
            plausibility: None,
        },
    ]);
    sink.commit().unwrap();
    std::fs::read_to_string(dir.join("manifest.json")).unwrap()
}

/// Checks `v` against `schema` (the subset of JSON Schema schemars emits:
/// `$ref` into `$defs`, `type` (one or a list), `properties`, `required`,
/// `additionalProperties`, `items`, `anyOf`/`oneOf`, `enum`, `const`,
/// `minimum`); returns the first violation with its JSON path.
fn check(root: &Value, schema: &Value, v: &Value, at: &str) -> Result<(), String> {
    if let Some(r) = schema.get("$ref").and_then(Value::as_str) {
        let name = r.strip_prefix("#/$defs/").ok_or(format!("{at}: ref {r}"))?;
        return check(root, &root["$defs"][name], v, at);
    }
    check_alternatives(root, schema, v, at)?;
    check_type(schema, v, at)?;
    check_value(schema, v, at)?;
    if let Some(obj) = v.as_object() {
        check_fields(root, schema, obj, at)?;
    }
    if let (Some(items), Some(a)) = (schema.get("items"), v.as_array()) {
        for (i, x) in a.iter().enumerate() {
            check(root, items, x, &format!("{at}[{i}]"))?;
        }
    }
    Ok(())
}

/// `anyOf`: at least one option fits; `oneOf`: exactly one does.
fn check_alternatives(root: &Value, schema: &Value, v: &Value, at: &str) -> Result<(), String> {
    for key in ["anyOf", "oneOf"] {
        if let Some(options) = schema.get(key).and_then(Value::as_array) {
            let fits = options
                .iter()
                .filter(|s| check(root, s, v, at).is_ok())
                .count();
            if fits == 0 || (key == "oneOf" && fits > 1) {
                return Err(format!("{at}: {fits} of the {key} options fit {v}"));
            }
        }
    }
    Ok(())
}

/// `type`, one name or a list of them.
fn check_type(schema: &Value, v: &Value, at: &str) -> Result<(), String> {
    if let Some(t) = schema.get("type") {
        let types: Vec<&str> = match t {
            Value::Array(a) => a.iter().filter_map(Value::as_str).collect(),
            t => t.as_str().into_iter().collect(),
        };
        let is = |t: &str| match t {
            "object" => v.is_object(),
            "array" => v.is_array(),
            "string" => v.is_string(),
            "boolean" => v.is_boolean(),
            "null" => v.is_null(),
            "integer" => v.is_u64() || v.is_i64(),
            "number" => v.is_number(),
            _ => false,
        };
        if !types.iter().any(|t| is(t)) {
            return Err(format!("{at}: {v} is not of type {t}"));
        }
    }
    Ok(())
}

/// The value itself: `enum`, `const` and `minimum`.
fn check_value(schema: &Value, v: &Value, at: &str) -> Result<(), String> {
    if let Some(e) = schema.get("enum").and_then(Value::as_array) {
        if !e.contains(v) {
            return Err(format!("{at}: {v} is not one of {e:?}"));
        }
    }
    if let Some(c) = schema.get("const") {
        if c != v {
            return Err(format!("{at}: {v} is not {c}"));
        }
    }
    if let (Some(min), Some(x)) = (schema.get("minimum").and_then(Value::as_f64), v.as_f64()) {
        if x < min {
            return Err(format!("{at}: {x} is below {min}"));
        }
    }
    Ok(())
}

/// An object's fields: every `required` one present, each checked against
/// its `properties` entry or `additionalProperties` (`false`: not allowed).
fn check_fields(
    root: &Value,
    schema: &Value,
    obj: &serde_json::Map<String, Value>,
    at: &str,
) -> Result<(), String> {
    let props = schema.get("properties").and_then(Value::as_object);
    for name in schema
        .get("required")
        .and_then(Value::as_array)
        .into_iter()
        .flatten()
        .filter_map(Value::as_str)
    {
        if !obj.contains_key(name) {
            return Err(format!("{at}: required field {name} is missing"));
        }
    }
    for (k, x) in obj {
        let sub = props
            .and_then(|p| p.get(k))
            .or(schema.get("additionalProperties"));
        match sub {
            Some(Value::Bool(false)) => return Err(format!("{at}: unexpected field {k}")),
            Some(s) if s.is_object() => check(root, s, x, &format!("{at}.{k}"))?,
            _ => {}
        }
    }
    Ok(())
}

#[test]
fn written_manifests_validate_against_the_schema() {
    let schema = json_schema();
    let tmp = tempfile::tempdir().unwrap();
    for (i, (formats, attributes)) in [
        (&["glb"][..], &[][..]),
        (
            &["glb", "ply", "pc2", "pov"][..],
            &["velocity", "id", "age"][..],
        ),
        (&["pov-blob", "pov-smoke"][..], &["radius"][..]),
    ]
    .into_iter()
    .enumerate()
    {
        let text = write_cache(&tmp.path().join(format!("c{i}")), formats, attributes);
        let manifest: Value = serde_json::from_str(&text).unwrap();
        check(&schema, &schema, &manifest, "manifest").unwrap();
        // The checker is not vacuous: a field of the wrong type or a
        // missing one fails.
        let mut bad = manifest.clone();
        bad["keyframes"][0]["members"] = "two".into();
        assert!(check(&schema, &schema, &bad, "manifest").is_err());
        let mut bad = manifest.clone();
        bad.as_object_mut().unwrap().remove("frames");
        assert!(check(&schema, &schema, &bad, "manifest").is_err());
    }
}
