//! Target point sets: the points of a PLY or glTF file, to use as keyframe
//! destinations (`{ "points": "file.ply" }` in a scene). The reader lives in
//! wisp-io ([`wisp_io::read_points`]); this is it with the crate's error.

use std::path::Path;

use glam::Vec3;

use crate::ExportError;

/// Reads the points of a PLY (`.ply`) or glTF (`.glb`, `.gltf`) file: see
/// [`wisp_io::read_points`] for the formats.
///
/// # Errors
/// [`ExportError::File`] (`Io`) when the file cannot be read; [`ExportError::File`] (`Malformed`)
/// naming the file and what is wrong. Never panics, whatever the bytes.
pub fn read_points(path: &Path) -> Result<Vec<Vec3>, ExportError> {
    Ok(wisp_io::read_points(path)?)
}
