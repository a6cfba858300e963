//! PLY meshes: the `vertex` element's `x`, `y`, `z` and the `face`
//! element's vertex index lists, read through the defensive parser of
//! [`crate::ply_read`] (ascii, binary either endian; counts checked against
//! the bytes before anything is allocated).

use std::path::Path;

use glam::Vec3;

use crate::points::ply_points;
use crate::{ply_read, IoError};

/// A PLY file's triangles: positions (file units) and index triples.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlyMesh {
    /// The `vertex` rows' `x`, `y`, `z`.
    pub positions: Vec<Vec3>,
    /// Each face fanned from its first vertex, `(v0, vk, vk+1)`: the
    /// triangulation OBJ readers (tobj) use, so a polygon mesh saved as
    /// OBJ and as PLY gives the same triangles.
    pub triangles: Vec<[u32; 3]>,
}

/// The names the face index list goes by (the second is what some
/// scanners write).
const INDEX_LISTS: [&str; 2] = ["vertex_indices", "vertex_index"];

/// Read the mesh of a whole PLY file `bytes` (read from `path`, which names
/// it in errors).
///
/// # Errors
/// [`IoError::Malformed`] naming the file and what is wrong: anything
/// [`crate::read_points`] refuses for the vertices, no `face` element, no
/// `vertex_indices` list, a face of fewer than three vertices, an index that
/// is not a whole number or past the vertices. Never panics, whatever the
/// bytes.
pub fn read_ply_mesh(path: &Path, bytes: &[u8]) -> Result<PlyMesh, IoError> {
    let positions = ply_points(path, bytes)?;
    if let Some(i) = positions.iter().position(|p| !p.is_finite()) {
        return Err(IoError::malformed(
            path,
            format!("vertex {} has a non-finite coordinate", i + 1),
        ));
    }
    let header = ply_read::parse_header(path, bytes)?;
    let (fi, face) = header.element("face").ok_or_else(|| {
        IoError::malformed(
            path,
            "no `face` element: a point file, not a mesh (use it as `points` targets)",
        )
    })?;
    let list = face
        .props
        .iter()
        .position(|p| INDEX_LISTS.contains(&p.name.as_str()))
        .filter(|&i| matches!(face.props[i].kind, ply_read::Kind::List { .. }))
        .ok_or_else(|| IoError::malformed(path, "the face element has no `vertex_indices` list"))?;
    let n = positions.len();
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    let mut ids: Vec<u32> = Vec::new();
    ply_read::read_rows_with_list(path, bytes, &header, fi, Some(list), |i, _, items| {
        if i == 0 {
            // Checked against the file size: at least one byte per face.
            triangles.reserve(face.count);
        }
        if items.len() < 3 {
            return Err(IoError::malformed(
                path,
                format!("face {} has {} vertices (at least 3)", i + 1, items.len()),
            ));
        }
        ids.clear();
        for &v in items {
            if v < 0.0 || v.fract() != 0.0 || v >= n as f64 {
                return Err(IoError::malformed(
                    path,
                    format!(
                        "face {}: vertex index {v} is not one of the {n} vertices",
                        i + 1
                    ),
                ));
            }
            ids.push(v as u32);
        }
        triangles.extend((1..ids.len() - 1).map(|k| [ids[0], ids[k], ids[k + 1]]));
        Ok(())
    })?;
    Ok(PlyMesh {
        positions,
        triangles,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const QUAD: &str = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\n\
        property float y\nproperty float z\nelement face 1\n\
        property list uchar int vertex_indices\nend_header\n\
        0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";

    #[test]
    fn a_quad_fans_into_two_triangles() {
        let m = read_ply_mesh(Path::new("q.ply"), QUAD.as_bytes()).unwrap();
        assert_eq!(m.positions.len(), 4);
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    }

    #[test]
    fn binary_faces_match_ascii() {
        let mut b = QUAD
            .replace("ascii", "binary_little_endian")
            .split("end_header\n")
            .next()
            .unwrap()
            .to_string()
            .into_bytes();
        b.extend_from_slice(b"end_header\n");
        for p in [[0f32, 0., 0.], [1., 0., 0.], [1., 1., 0.], [0., 1., 0.]] {
            for x in p {
                b.extend_from_slice(&x.to_le_bytes());
            }
        }
        b.push(4);
        for i in 0i32..4 {
            b.extend_from_slice(&i.to_le_bytes());
        }
        let ascii = read_ply_mesh(Path::new("q.ply"), QUAD.as_bytes()).unwrap();
        assert_eq!(read_ply_mesh(Path::new("q.ply"), &b).unwrap(), ascii);
    }

    #[test]
    fn bad_faces_are_located_errors() {
        let e = |text: &str| {
            read_ply_mesh(Path::new("m.ply"), text.as_bytes())
                .unwrap_err()
                .to_string()
        };
        assert_eq!(
            e(&QUAD.replace("4 0 1 2 3", "4 0 1 2 9")),
            "m.ply: face 1: vertex index 9 is not one of the 4 vertices"
        );
        assert_eq!(
            e(&QUAD.replace("4 0 1 2 3", "2 0 1")),
            "m.ply: face 1 has 2 vertices (at least 3)"
        );
        assert_eq!(
            e(&QUAD
                .replace(
                    "element face 1\nproperty list uchar int vertex_indices\n",
                    ""
                )
                .replace("4 0 1 2 3\n", "")),
            "m.ply: no `face` element: a point file, not a mesh (use it as `points` targets)"
        );
        assert!(e(&QUAD.replace("4 0 1 2 3", "4 0 1")).contains("truncated"));
    }
}
