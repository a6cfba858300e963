//! wisp-scene — the scene file of wisp.
//!
//! A scene is one JSON file (format v1, see `docs/scene-format.md`): particle
//! groups and their emitters, forces, colliders, keyframes and output
//! settings. This crate
//! - defines the serde types of the format in their own module ([`types`]:
//!   [`types::Scene`] and everything under it, reached by path so that their
//!   names do not collide with wisp-core's `Force`, `Collider`, `Hold`, ...),
//!   every struct refusing unknown fields;
//! - generates the JSON Schema from those types ([`json_schema`]);
//! - parses ([`parse`]) and validates ([`validate`]) with errors that name the
//!   file, the JSON path, the line and the column, on one line:
//!   `howdy.json: keyframes[0].boundary.end (line 31, col 14): end (1.0 s) must be after start (2.0 s)`;
//! - loads a file ([`load`]) and builds the solver's [`wisp_core::SimSpec`]
//!   from it ([`build`]): deterministic emission, forces, colliders, keyframes.
//!
//! ```
//! let text = r#"{ "wisp": 1, "frames": 48,
//!   "groups": [ { "name": "smoke", "count": 1000,
//!                 "emit": { "sphere": { "center": [0, 1, 0], "radius": 0.5 } } } ],
//!   "keyframes": [ { "position": { "group": "smoke", "start": 0.5, "end": 1.5, "target": "initial" } } ] }"#;
//! let loaded = wisp_scene::LoadedScene::from_bytes(text.as_bytes().to_vec(), "demo.json".as_ref())?;
//! let spec = wisp_scene::build(&loaded)?;
//! assert_eq!(spec.particles.len(), 1000);
//! assert_eq!(spec.position_keyframes[0].label, "keyframes[0].position");
//! # Ok::<(), wisp_scene::SceneError>(())
//! ```
//!
//! Shapes come from `wisp-shapes` ([`build_shape`]; the files they name are
//! read here, relative to the scene's folder): emitters of every kind, boundary
//! keyframes (a position keyframe toward samples of the shape), image colours
//! and image targets, mesh colliders, and saved targets ([`target`]: the
//! `.glb` files of `wisp boundary` and `wisp text`). Density keyframes map
//! their source and target shapes onto the solver's regions, `morph_from`
//! onto a blended signed distance, and `plausibility` onto the solver's path
//! testing, and velocity keyframes onto the solver's velocity plans.

#![cfg_attr(test, allow(clippy::unwrap_used))]

mod adapters;
mod convert;
mod de;
mod error;
mod life;
mod load;
mod numbers;
mod orientation;
mod parse;
mod paths;
mod reach;
mod shapes;
mod span;
mod spec;
pub mod target;
pub mod types;
mod validate;
mod warnings;

pub use error::{ErrorKind, Location, SceneError};
pub use load::{load, InstanceGeometry, LoadedScene, OutputSettings};
pub use parse::parse;
pub use shapes::{build_shape, BuiltShape};
pub use spec::build;
pub use validate::{validate, MAX_GROUPS, MAX_PARTICLES, MAX_SUBSTEPS};
pub use warnings::{build_warnings, run_warnings, warnings};

/// The JSON Schema (draft 2020-12) of scene files, generated from the types:
/// every field's doc comment is its description, with its unit and default.
pub fn json_schema() -> serde_json::Value {
    let schema = schemars::generate::SchemaSettings::draft2020_12()
        .for_deserialize()
        .into_generator()
        .into_root_schema_for::<types::Scene>();
    let mut value = schema.to_value();
    if let Some(obj) = value.as_object_mut() {
        obj.insert("title".into(), "wisp scene, format v1".into());
    }
    value
}
