//! Target point sets: read the points of a PLY or glTF file, to use as
//! keyframe destinations (`{ "points": "file.ply" }` in a scene).

use std::path::Path;

use glam::Vec3;

use crate::{gltf_read, ply_read, IoError};

/// Reads the points of a PLY (`.ply`) or glTF (`.glb`, `.gltf`) file.
///
/// - **PLY**: ascii, binary little or big endian. The `x`, `y`, `z` scalar
///   properties (float, double or any integer type) of the `vertex` element;
///   every other property and element is skipped.
/// - **glTF**: the `POSITION` of every primitive of every mesh node of the
///   default scene (else the first scene), whatever the primitive mode, with
///   node transforms applied, in depth-first node order. Buffers may be the
///   GLB `BIN` chunk, `data:` URIs or files next to `path`. wisp's own glb
///   frames read this way too.
///
/// The format is recognised by the file's first bytes (`ply`, `glTF`), else
/// by its extension. Every coordinate must be finite.
///
/// # Errors
/// [`IoError::Io`] when the file cannot be read; [`IoError::Malformed`]
/// naming the file and what is wrong (truncated, no vertex element, no `x`
/// property, count mismatch, non-finite coordinate, no `POSITION`, ...).
/// Never panics, whatever the bytes.
pub fn read_points(path: &Path) -> Result<Vec<Vec3>, IoError> {
    let bytes = crate::input::read_regular(path, crate::input::MAX_INPUT_BYTES)
        .map_err(|e| IoError::io(path, e))?;
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let points = if bytes.starts_with(b"ply") {
        ply_points(path, &bytes)?
    } else if bytes.starts_with(b"glTF") || matches!(ext.as_deref(), Some("gltf" | "glb")) {
        gltf_points(path, &bytes)?
    } else if ext.as_deref() == Some("ply") {
        // Let the PLY parser say what is wrong with the magic.
        ply_points(path, &bytes)?
    } else {
        return Err(IoError::malformed(
            path,
            "not a point file: expected PLY (.ply) or glTF (.glb, .gltf)",
        ));
    };
    if let Some(i) = points.iter().position(|p| !p.is_finite()) {
        return Err(IoError::malformed(
            path,
            format!(
                "point {} has a non-finite coordinate {:?}",
                i + 1,
                points[i]
            ),
        ));
    }
    Ok(points)
}

/// The `x`, `y`, `z` of every `vertex` row of a PLY file (also the mesh
/// reader's vertices).
pub(crate) fn ply_points(path: &Path, bytes: &[u8]) -> Result<Vec<Vec3>, IoError> {
    let header = ply_read::parse_header(path, bytes)?;
    let (vi, vertex) = header
        .element("vertex")
        .ok_or_else(|| IoError::malformed(path, "no `vertex` element in the header"))?;
    let mut cols = [0usize; 3];
    for (c, name) in cols.iter_mut().zip(["x", "y", "z"]) {
        *c = match vertex.property(name).map(|p| &p.kind) {
            None => {
                return Err(IoError::malformed(
                    path,
                    format!("vertex element has no `{name}` property"),
                ))
            }
            Some(ply_read::Kind::List { .. }) => {
                return Err(IoError::malformed(
                    path,
                    format!("vertex property `{name}` is a list, expected a number"),
                ))
            }
            Some(ply_read::Kind::Scalar(_)) => vertex.scalar_index(name).unwrap_or(0),
        };
    }
    let mut points = Vec::new();
    ply_read::read_rows(path, bytes, &header, vi, |i, row| {
        if i == 0 {
            points.reserve_exact(vertex.count);
        }
        points.push(Vec3::new(
            row[cols[0]] as f32,
            row[cols[1]] as f32,
            row[cols[2]] as f32,
        ));
        Ok(())
    })?;
    Ok(points)
}

fn gltf_points(path: &Path, bytes: &[u8]) -> Result<Vec<Vec3>, IoError> {
    let loaded = gltf_read::load(path, bytes)?;
    let scene = gltf_read::main_scene(path, &loaded.doc)?;
    let mut points = Vec::new();
    let mut primitives = 0usize;
    for (node, world) in gltf_read::scene_nodes(path, &loaded.doc, &scene)? {
        let Some(mesh) = node.mesh() else {
            continue;
        };
        for prim in mesh.primitives() {
            let Some(acc) = prim.get(&gltf::Semantic::Positions) else {
                continue;
            };
            primitives += 1;
            let what = format!(
                "POSITION of mesh {} primitive {}",
                mesh.index(),
                prim.index()
            );
            let v = loaded.read_f32(path, &acc, gltf::accessor::Dimensions::Vec3, &what)?;
            points.extend(
                v.chunks_exact(3)
                    .map(|c| world.transform_point3(Vec3::new(c[0], c[1], c[2]))),
            );
        }
    }
    if primitives == 0 {
        return Err(IoError::malformed(
            path,
            "the default scene has no mesh primitive with a POSITION attribute",
        ));
    }
    Ok(points)
}
