//! What several test files use: loading and building scenes from text, and
//! the kinds the scene format names.
#![allow(clippy::unwrap_used)]

use std::path::Path;
use wisp_scene::LoadedScene;

/// Parse and validate `text` as if read from `file`; panics with the error.
pub fn load_at(text: &str, file: &Path) -> LoadedScene {
    match LoadedScene::from_bytes(text.as_bytes().to_vec(), file) {
        Ok(l) => l,
        Err(e) => panic!("{e}"),
    }
}

/// Build the simulation of a loaded scene; panics with the error.
pub fn build(l: &LoadedScene) -> wisp_core::SimSpec {
    match wisp_scene::build(l) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    }
}

/// The shape kinds of the format, in the order of the docs.
pub const SHAPE_KINDS: [&str; 7] = ["sphere", "box", "polygon", "text", "image", "mesh", "file"];

/// The force kinds of the format, in the order of the docs (and of the
/// contract example's `forces`).
pub const FORCE_KINDS: [&str; 7] = [
    "gravity",
    "buoyancy",
    "drag",
    "wind",
    "turbulence",
    "vortex",
    "attractor",
];
