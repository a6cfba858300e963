//! Reusable boundary targets: triangle meshes saved as `.glb` by `wisp boundary`
//! and `wisp text`, read back by `{ "file": "x.glb" }` shapes.
//!
//! A target file is a plain glTF 2.0 binary with one scene, one node and one
//! mesh of indexed triangles (mode 4), so Blender or any glTF viewer shows
//! it. The scene's and the node's `extras` hold
//! `{ "wisp_target": { "fill": "volume" | "surface" | "area", "version": 1 } }`,
//! which says how the triangles become a shape again:
//! - `volume`: the solid a closed mesh encloses (meshes, extruded text);
//! - `surface`: the triangles themselves (a surface coat);
//! - `area`: a flat region given by its triangulation (flat text). Read back
//!   as an even-odd polygon in its plane `z = const`, so it has the exact
//!   in-plane signed distance of the original; a flat mesh that is not in
//!   such a plane (rotated in an editor) is read as a surface.
//!
//! The bytes depend only on the geometry (no time stamps): the same command
//! writes the same file.

use glam::{Vec2, Vec3};
use serde_json::json;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use wisp_shapes::{Fill, Font, MeshShape, PlanarShape, Shape, ShapeError, TextOptions, TriMesh};

/// Version written in (and the newest understood from) `wisp_target.version`.
pub const TARGET_VERSION: u64 = 1;

/// How a target's triangles become a shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TargetFill {
    /// The solid a mesh encloses (an open one's by its winding number).
    Volume,
    /// The triangles themselves.
    Surface,
    /// A flat region given by its triangulation.
    Area,
}

impl TargetFill {
    /// The name written in the file (`"volume"`, `"surface"`, `"area"`).
    pub fn as_str(self) -> &'static str {
        match self {
            TargetFill::Volume => "volume",
            TargetFill::Surface => "surface",
            TargetFill::Area => "area",
        }
    }

    fn parse(s: &str) -> Option<TargetFill> {
        match s {
            "volume" => Some(TargetFill::Volume),
            "surface" => Some(TargetFill::Surface),
            "area" => Some(TargetFill::Area),
            _ => None,
        }
    }
}

/// Why a target (or a mesh file) cannot be made, read or written.
#[derive(Debug, thiserror::Error)]
pub enum TargetError {
    /// A file cannot be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// A file's content is not a usable shape (corrupt, open mesh for volume fill, ...).
    #[error("{}: {source}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// Why.
        source: ShapeError,
    },
    /// A file is readable but not what was expected (not a wisp target, unknown extension, ...).
    #[error("{}: {message}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The parameters do not make a shape (empty text, missing glyph, ...).
    #[error(transparent)]
    Shape(#[from] ShapeError),
}

/// A boundary target: indexed triangles and how they fill.
#[derive(Debug, Clone, PartialEq)]
pub struct Target {
    /// The triangles, m, +Y up; only vertices used by a triangle, no degenerate triangles.
    pub mesh: TriMesh,
    /// How the triangles become a shape.
    pub fill: TargetFill,
}

/// The bytes of `name`, a file a mesh or target in `folder` references (an
/// OBJ's `.mtl`, a glTF buffer): `None` unless it stays in `folder`, by its
/// name (`paths::inner_reference_ok`) and, through links, by where it leads.
fn read_beside(folder: &Path, name: &str) -> Option<Vec<u8>> {
    if !crate::paths::inner_reference_ok(name) {
        return None;
    }
    let folder = if folder.as_os_str().is_empty() {
        Path::new(".")
    } else {
        folder
    };
    let path = folder.join(name);
    if crate::paths::link_escape(folder, &path).is_some() {
        return None;
    }
    wisp_io::input::read_regular(&path, wisp_io::input::MAX_INPUT_BYTES).ok()
}

/// Read a mesh file (`.obj`, `.gltf`, `.glb`, `.stl`, `.ply`, by extension,
/// case-insensitive).
/// Files it references (an OBJ's `.mtl`, a glTF's buffers) resolve against
/// its folder; a missing `.mtl` is not an error.
pub fn load_mesh(path: &Path) -> Result<TriMesh, TargetError> {
    let bytes =
        wisp_io::input::read_regular(path, wisp_io::input::MAX_INPUT_BYTES).map_err(|source| {
            TargetError::Io {
                path: path.to_path_buf(),
                source,
            }
        })?;
    let folder = path.parent().map(Path::to_path_buf).unwrap_or_default();
    // References stay beside the file: a downloaded asset cannot make wisp
    // read `/dev/zero` or `../../private` (see `paths::inner_reference_ok`).
    let resolve = |name: &str| read_beside(&folder, name);
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let mesh = match ext.as_str() {
        "obj" => TriMesh::from_obj(&bytes, resolve),
        "gltf" | "glb" => TriMesh::from_gltf(&bytes, resolve),
        "stl" => TriMesh::from_stl(&bytes),
        "ply" => TriMesh::from_ply(&bytes),
        _ => {
            return Err(TargetError::Format {
                path: path.to_path_buf(),
                message: format!(
                    "unknown mesh format {:?}: expected .obj, .gltf, .glb, .stl or .ply",
                    ext
                ),
            })
        }
    };
    mesh.map_err(|source| TargetError::File {
        path: path.to_path_buf(),
        source,
    })
}

/// Positions welded by exact bits, only the used ones, and triangles with
/// three distinct vertices.
fn compact(positions: &[Vec3], triangles: &[[u32; 3]]) -> TriMesh {
    let mut index: HashMap<[u32; 3], u32> = HashMap::new();
    let mut out_pos: Vec<Vec3> = Vec::new();
    let mut out_tri = Vec::with_capacity(triangles.len());
    for t in triangles {
        let t = t.map(|i| {
            let p = positions[i as usize] + Vec3::ZERO; // -0.0 and 0.0 are one point
            *index
                .entry(p.to_array().map(f32::to_bits))
                .or_insert_with(|| {
                    out_pos.push(p);
                    out_pos.len() as u32 - 1
                })
        });
        if t[0] != t[1] && t[1] != t[2] && t[0] != t[2] {
            out_tri.push(t);
        }
    }
    // Drop vertices only degenerate triangles used.
    let mut used = vec![u32::MAX; out_pos.len()];
    let mut pos = Vec::new();
    for t in &mut out_tri {
        for i in t.iter_mut() {
            if used[*i as usize] == u32::MAX {
                used[*i as usize] = pos.len() as u32;
                pos.push(out_pos[*i as usize]);
            }
            *i = used[*i as usize];
        }
    }
    TriMesh {
        positions: pos,
        triangles: out_tri,
    }
}

impl Target {
    /// The target of `text` set in `font`: flat (`opts.depth == 0`) it is the
    /// text's triangulation with [`TargetFill::Area`]; extruded it is the
    /// closed prism (caps and side walls, outward-facing) with
    /// [`TargetFill::Volume`].
    pub fn from_text(text: &str, font: &Font, opts: &TextOptions) -> Result<Target, TargetError> {
        let shape = PlanarShape::text(text, font, opts)?;
        Ok(Self::from_planar(&shape))
    }

    /// The target of a flat shape (see [`Target::from_text`]).
    pub fn from_planar(shape: &PlanarShape) -> Target {
        let c = shape.center();
        let h = shape.depth() * 0.5;
        // Local 2D vertices welded by bits; triangles made counter-clockwise
        // (seen from +Z) so their directed edges leave the interior on the left.
        let mut index: HashMap<[u32; 2], u32> = HashMap::new();
        let mut local: Vec<Vec2> = Vec::new();
        let mut tris: Vec<[u32; 3]> = Vec::new();
        for t in shape.triangles() {
            let mut ids = t.map(|p| {
                let p = p + Vec2::ZERO;
                *index
                    .entry(p.to_array().map(f32::to_bits))
                    .or_insert_with(|| {
                        local.push(p);
                        local.len() as u32 - 1
                    })
            });
            if ids[0] == ids[1] || ids[1] == ids[2] || ids[0] == ids[2] {
                continue;
            }
            let [a, b, cc] = ids.map(|i| local[i as usize].as_dvec2());
            let area = (b - a).perp_dot(cc - a);
            if area == 0.0 {
                continue;
            }
            if area < 0.0 {
                ids.swap(1, 2);
            }
            tris.push(ids);
        }
        if h == 0.0 {
            let positions = local.iter().map(|q| c + q.extend(0.0)).collect();
            return Target {
                mesh: TriMesh {
                    positions,
                    triangles: tris,
                },
                fill: TargetFill::Area,
            };
        }
        // Extruded: vertices 0..n on the top face (z + h), n..2n on the bottom.
        let n = local.len() as u32;
        let mut positions: Vec<Vec3> = local.iter().map(|q| c + q.extend(h)).collect();
        positions.extend(local.iter().map(|q| c + q.extend(-h)));
        let directed: std::collections::HashSet<(u32, u32)> = tris
            .iter()
            .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])])
            .collect();
        let mut triangles = Vec::with_capacity(tris.len() * 2 + directed.len());
        triangles.extend(tris.iter().copied());
        triangles.extend(tris.iter().map(|t| [t[0] + n, t[2] + n, t[1] + n]));
        // A directed edge whose reverse no triangle has is on the boundary,
        // interior on its left: its wall faces right, outward.
        for t in &tris {
            for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                if !directed.contains(&(b, a)) {
                    triangles.push([a + n, b + n, b]);
                    triangles.push([a + n, b, a]);
                }
            }
        }
        Target {
            mesh: TriMesh {
                positions,
                triangles,
            },
            fill: TargetFill::Volume,
        }
    }

    /// The target of a mesh filled as `fill`, checked to make a shape (a
    /// volume of an open mesh is decided by its winding number).
    /// Degenerate triangles and unused vertices are dropped.
    pub fn from_mesh(mesh: &TriMesh, fill: Fill) -> Result<Target, ShapeError> {
        Self::from_mesh_warned(mesh, fill).map(|(t, _)| t)
    }

    /// [`Target::from_mesh`] and the shape's one-line warning, if any (an
    /// open mesh whose winding number is ambiguous over much of its volume:
    /// [`MeshShape::ambiguity_warning`]).
    pub fn from_mesh_warned(
        mesh: &TriMesh,
        fill: Fill,
    ) -> Result<(Target, Option<String>), ShapeError> {
        let warning = MeshShape::new(mesh, fill)?.ambiguity_warning();
        let target = Target {
            mesh: compact(&mesh.positions, &mesh.triangles),
            fill: match fill {
                Fill::Volume => TargetFill::Volume,
                Fill::Surface => TargetFill::Surface,
            },
        };
        Ok((target, warning))
    }

    /// The shape the target stands for.
    pub fn shape(&self) -> Result<Arc<dyn Shape>, ShapeError> {
        Ok(match self.fill {
            TargetFill::Volume => Arc::new(MeshShape::new(&self.mesh, Fill::Volume)?),
            TargetFill::Surface => Arc::new(MeshShape::new(&self.mesh, Fill::Surface)?),
            TargetFill::Area => self.area_shape()?,
        })
    }

    fn area_shape(&self) -> Result<Arc<dyn Shape>, ShapeError> {
        let p = &self.mesh.positions;
        let z = p.first().map_or(0.0, |v| v.z);
        if !p.iter().all(|v| v.z == z) {
            return Ok(Arc::new(MeshShape::new(&self.mesh, Fill::Surface)?));
        }
        // Every triangle a ring: under the even-odd rule shared edges cancel
        // in pairs, leaving exactly the union's boundary.
        let mut rings: Vec<Vec<Vec2>> = Vec::with_capacity(self.mesh.triangles.len());
        for t in &self.mesh.triangles {
            let r = t.map(|i| p[i as usize].truncate());
            let (a, b, c) = (r[0].as_dvec2(), r[1].as_dvec2(), r[2].as_dvec2());
            if (b - a).perp_dot(c - a) != 0.0 {
                rings.push(r.to_vec());
            }
        }
        let Some((outline, holes)) = rings.split_first() else {
            return Err(ShapeError::ZeroArea {
                what: "the target".into(),
            });
        };
        let shape = PlanarShape::polygon(outline, holes, Vec3::new(0.0, 0.0, z), 0.0)?;
        Ok(Arc::new(shape))
    }

    /// The target as a `.glb` file's bytes.
    ///
    /// # Errors
    /// [`GlbTooLarge`](wisp_io::glb::GlbTooLarge) when the file would be
    /// 4 GiB or more (glTF's lengths are `u32`).
    pub fn to_glb(&self) -> Result<Vec<u8>, wisp_io::glb::GlbTooLarge> {
        let m = &self.mesh;
        let mut bin = Vec::with_capacity(m.positions.len() * 12 + m.triangles.len() * 12);
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for p in &m.positions {
            lo = lo.min(*p);
            hi = hi.max(*p);
            for x in p.to_array() {
                bin.extend_from_slice(&x.to_le_bytes());
            }
        }
        let pos_len = bin.len();
        for t in &m.triangles {
            for i in t {
                bin.extend_from_slice(&i.to_le_bytes());
            }
        }
        let idx_len = bin.len() - pos_len;
        let extras =
            json!({ "wisp_target": { "fill": self.fill.as_str(), "version": TARGET_VERSION } });
        let doc = json!({
            "asset": { "version": "2.0", "generator": concat!("wisp ", env!("CARGO_PKG_VERSION")) },
            "scene": 0,
            "scenes": [ { "name": "wisp_target", "nodes": [0], "extras": extras } ],
            "nodes": [ { "name": "wisp_target", "mesh": 0, "extras": extras } ],
            "meshes": [ { "name": "wisp_target", "primitives": [ {
                "attributes": { "POSITION": 0 }, "indices": 1, "mode": 4 } ] } ],
            "accessors": [
                { "bufferView": 0, "componentType": 5126, "count": m.positions.len(), "type": "VEC3",
                  "min": lo.to_array(), "max": hi.to_array() },
                { "bufferView": 1, "componentType": 5125, "count": m.triangles.len() * 3, "type": "SCALAR" }
            ],
            "bufferViews": [
                { "buffer": 0, "byteOffset": 0, "byteLength": pos_len, "target": 34962 },
                { "buffer": 0, "byteOffset": pos_len, "byteLength": idx_len, "target": 34963 }
            ],
            "buffers": [ { "byteLength": bin.len() } ]
        });
        // serde_json cannot fail on a Value.
        let text = serde_json::to_vec(&doc).unwrap_or_default();
        wisp_io::glb::glb_bytes(&text, Some(&bin))
    }

    /// Write the target to `path` as `.glb`.
    pub fn write(&self, path: &Path) -> Result<(), TargetError> {
        let bytes = self.to_glb().map_err(|e| TargetError::Format {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        std::fs::write(path, bytes).map_err(|source| TargetError::Io {
            path: path.to_path_buf(),
            source,
        })
    }

    /// Read a target file (`.glb`, or `.gltf` with its buffers beside it).
    /// `wisp_target` extras must be on the default scene or on a node.
    pub fn read(path: &Path) -> Result<Target, TargetError> {
        let bytes = wisp_io::input::read_regular(path, wisp_io::input::MAX_INPUT_BYTES).map_err(
            |source| TargetError::Io {
                path: path.to_path_buf(),
                source,
            },
        )?;
        let folder = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Self::from_glb(&bytes, path, |uri| read_beside(&folder, uri))
    }

    /// A target from a glTF file's bytes; `path` names it in errors and
    /// `resolve` returns the bytes of external buffers by URI.
    pub fn from_glb(
        bytes: &[u8],
        path: &Path,
        resolve: impl FnMut(&str) -> Option<Vec<u8>>,
    ) -> Result<Target, TargetError> {
        let format = |message: String| TargetError::Format {
            path: path.to_path_buf(),
            message,
        };
        wisp_io::gltf_read::check_gltf_bytes(bytes).map_err(|e| TargetError::File {
            path: path.to_path_buf(),
            source: ShapeError::Mesh(format!("glTF: {e}")),
        })?;
        let gltf = gltf::Gltf::from_slice(bytes).map_err(|e| TargetError::File {
            path: path.to_path_buf(),
            source: ShapeError::Mesh(format!("glTF: {e}")),
        })?;
        let mut raw = gltf
            .default_scene()
            .or_else(|| gltf.scenes().next())
            .and_then(|s| s.extras().as_ref().map(|r| r.get().to_string()));
        if raw.is_none() {
            raw = gltf
                .nodes()
                .find_map(|n| n.extras().as_ref().map(|r| r.get().to_string()));
        }
        let info = raw
            .and_then(|r| serde_json::from_str::<serde_json::Value>(&r).ok())
            .and_then(|v| v.get("wisp_target").cloned())
            .ok_or_else(|| {
                format(
                    "not a wisp target (no `wisp_target` in its extras; \
                     write one with `wisp boundary` or `wisp text`, or use a `mesh` shape)"
                        .into(),
                )
            })?;
        let version = info.get("version").and_then(|v| v.as_u64()).unwrap_or(0);
        if version == 0 || version > TARGET_VERSION {
            return Err(format(format!(
                "wisp_target version {} is not one this wisp reads (1)",
                info.get("version").unwrap_or(&serde_json::Value::Null)
            )));
        }
        let fill = info
            .get("fill")
            .and_then(|f| f.as_str())
            .and_then(TargetFill::parse)
            .ok_or_else(|| {
                format(format!(
                    "wisp_target fill {} is not \"volume\", \"surface\" or \"area\"",
                    info.get("fill").unwrap_or(&serde_json::Value::Null)
                ))
            })?;
        let mesh = TriMesh::from_gltf(bytes, resolve).map_err(|source| TargetError::File {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(Target { mesh, fill })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 1.4 KB glTF whose nodes each list the next one twice (2^34 paths)
    /// is refused at once, in one line that names the file.
    #[test]
    fn a_doubling_node_hierarchy_is_one_line_naming_the_file() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("doubling.gltf");
        std::fs::write(&path, wisp_io::testing::doubling_nodes_gltf(34)).expect("write");
        let e = load_mesh(&path).expect_err("refused").to_string();
        assert_eq!(
            e,
            format!(
                "{}: invalid mesh: glTF: the node hierarchy is not a tree \
                 (a cycle, or a node with several parents)",
                path.display()
            )
        );
    }
}
