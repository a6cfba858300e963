//! PLY meshes through wisp-io's defensive PLY reader.

use super::{mesh_err, TriMesh};
use crate::ShapeError;
use std::path::Path;
use wisp_io::IoError;

impl TriMesh {
    /// Parse a PLY file's bytes (ascii or binary): the `vertex` element's
    /// `x`, `y`, `z` and the `face` element's `vertex_indices`, each polygon
    /// fanned from its first vertex as OBJ faces are.
    pub fn from_ply(bytes: &[u8]) -> Result<TriMesh, ShapeError> {
        // Loaders take bytes; the caller names the file around this message.
        let m = wisp_io::ply_mesh::read_ply_mesh(Path::new(""), bytes).map_err(|e| match e {
            IoError::Malformed { message, .. } => mesh_err(format!("PLY: {message}")),
            other => mesh_err(format!("PLY: {other}")),
        })?;
        TriMesh::new(m.positions, m.triangles)
    }
}
