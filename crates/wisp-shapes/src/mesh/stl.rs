//! STL meshes, binary or ASCII, through the `stl_io` crate, with the format
//! decided here first: `stl_io` takes any file that starts with `solid ` for
//! ASCII, but some CAD exporters begin binary files that way too.

use super::{mesh_err, TriMesh};
use crate::ShapeError;
use glam::Vec3;
use std::borrow::Cow;
use std::io::Cursor;

/// Bytes before a binary STL's first triangle: an 80-byte header and the count.
const BINARY_HEAD: usize = 84;
/// Bytes of one binary triangle: normal, three vertices, attribute count.
const BINARY_TRIANGLE: u64 = 50;

impl TriMesh {
    /// Parse an STL file's bytes. Binary when its size is exactly what its
    /// triangle count says (84 + 50 per triangle), else ASCII (`solid` …
    /// `endsolid`, the first solid of the file). Normals are ignored (the
    /// vertex order gives the orientation); vertices are welded later, by
    /// exact position, like every mesh.
    pub fn from_stl(bytes: &[u8]) -> Result<TriMesh, ShapeError> {
        let input = stl_input(bytes)?;
        let mut cursor = Cursor::new(input.as_ref());
        let reader =
            stl_io::create_stl_reader(&mut cursor).map_err(|e| mesh_err(format!("STL: {e}")))?;
        let mut positions = Vec::new();
        for (i, t) in reader.enumerate() {
            let t = t.map_err(|e| mesh_err(format!("STL: facet {}: {e}", i + 1)))?;
            positions.extend(t.vertices.iter().map(|v| Vec3::from_array(v.0)));
        }
        let triangles = (0..positions.len() as u32 / 3)
            .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
            .collect();
        TriMesh::new(positions, triangles)
    }
}

/// The bytes `stl_io` reads as the file's own format: a binary header that
/// starts with `solid` is blanked, a bare `solid` line gets the name
/// `stl_io` requires.
fn stl_input(bytes: &[u8]) -> Result<Cow<'_, [u8]>, ShapeError> {
    if let Some(count) = binary_count(bytes) {
        if count * BINARY_TRIANGLE == (bytes.len() - BINARY_HEAD) as u64 {
            if bytes.starts_with(b"solid") {
                let mut b = bytes.to_vec();
                b[..5].fill(b' ');
                return Ok(Cow::Owned(b));
            }
            return Ok(Cow::Borrowed(bytes));
        }
    }
    if bytes.starts_with(b"solid ") {
        return Ok(Cow::Borrowed(bytes));
    }
    if bytes.starts_with(b"solid") && bytes.get(5).is_some_and(u8::is_ascii_whitespace) {
        let mut b = b"solid ".to_vec();
        b.extend_from_slice(&bytes[5..]);
        return Ok(Cow::Owned(b));
    }
    Err(mesh_err(match binary_count(bytes) {
        Some(count) => format!(
            "STL: not ASCII (no `solid` line) and not binary: the header declares {count} \
             triangles ({} bytes) but the file has {} bytes",
            BINARY_HEAD as u64 + count * BINARY_TRIANGLE,
            bytes.len()
        ),
        None => "STL: not ASCII (no `solid` line) and too short for a binary file".to_string(),
    }))
}

/// The triangle count of a binary header, when the file is long enough to have one.
fn binary_count(bytes: &[u8]) -> Option<u64> {
    let c = bytes.get(80..BINARY_HEAD)?;
    Some(u32::from_le_bytes([c[0], c[1], c[2], c[3]]) as u64)
}
