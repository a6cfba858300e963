//! Triangle meshes: loading (OBJ, glTF/GLB, STL, PLY from bytes), closedness,
//! inside tests, exact distances, and volume or surface fill.
//!
//! Vertices are welded by exact position first, so files that split vertices
//! for normals or UVs still count as closed. A mesh is **closed** when every
//! edge is shared by exactly two triangles (their orientations need not
//! agree). The inside test is ray parity over a BVH: the majority of three rays
//! in fixed, axis-skewed directions, so a ray grazing an edge or vertex cannot
//! flip the answer alone. Distances are exact point–triangle distances found
//! through the same BVH. For volume fill the triangles are re-oriented
//! consistently outward (per connected shell), which gives the enclosed volume
//! by the divergence theorem and outward normals for the collider interface.

use crate::bvh::{Aabb, Bvh};
use crate::sampling::AliasTable;
use crate::{rng::Stream, Shape, ShapeError};
use glam::{DMat4, DVec3, Mat4, Vec3};
use std::cell::RefCell;
use std::collections::HashMap;
use std::io::Cursor;
use winding::Winding;
use wisp_io::gltf_read::{check_gltf_bytes, walk_nodes, Order, WalkError};

mod open;
mod ply;
mod stl;
mod winding;

use open::orient_open;

/// The deepest glTF node the mesh reader follows (roots are at depth 0).
const MAX_NODE_DEPTH: usize = 256;

/// The most vertices, and the most indices, a glTF file's mesh instances
/// may hold together (2^25, about 33 M: 0.4 GB of positions and indices
/// before the BVH). Every node can instance the same mesh, so a small file
/// could otherwise ask for far more than it stores.
pub const MAX_GLTF_ELEMENTS: u64 = 1 << 25;

/// A triangle soup: positions (m) and vertex-index triples.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions, m.
    pub positions: Vec<Vec3>,
    /// Triangles as indices into `positions`.
    pub triangles: Vec<[u32; 3]>,
}

/// Whether a mesh shape is its enclosed volume or its surface.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Fill {
    /// The solid the mesh encloses: by ray parity when it is closed, by the
    /// generalized winding number (`w ≥ ½`) when it is not.
    #[default]
    Volume,
    /// The triangles themselves (area-weighted); open meshes are fine.
    Surface,
}

fn mesh_err(msg: impl std::fmt::Display) -> ShapeError {
    ShapeError::Mesh(msg.to_string())
}

/// Decode the payload of a base64 `data:` URI.
fn decode_data_uri(uri: &str) -> Result<Vec<u8>, ShapeError> {
    let (head, data) = uri
        .split_once(',')
        .ok_or_else(|| mesh_err("malformed data URI"))?;
    if !head.ends_with(";base64") {
        return Err(mesh_err("data URI is not base64"));
    }
    let mut out = Vec::with_capacity(data.len() * 3 / 4);
    let (mut acc, mut bits) = (0u32, 0u32);
    for c in data.bytes() {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' | b'-' => 62,
            b'/' | b'_' => 63,
            b'=' | b'\n' | b'\r' | b' ' => continue,
            _ => return Err(mesh_err("invalid character in base64 data URI")),
        } as u32;
        acc = (acc << 6) | v;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    Ok(out)
}

impl TriMesh {
    /// A mesh from positions and triangles. Errors on non-finite positions,
    /// out-of-range indices, or no triangles.
    pub fn new(positions: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> Result<TriMesh, ShapeError> {
        if let Some(i) = positions.iter().position(|p| !p.is_finite()) {
            return Err(ShapeError::NotFinite {
                what: format!("mesh vertex {i}"),
            });
        }
        if let Some(t) = triangles
            .iter()
            .position(|t| t.iter().any(|&i| i as usize >= positions.len()))
        {
            return Err(mesh_err(format!(
                "triangle {t} refers to a vertex past the {} vertices",
                positions.len()
            )));
        }
        if triangles.is_empty() {
            return Err(ShapeError::EmptyMesh);
        }
        Ok(TriMesh {
            positions,
            triangles,
        })
    }

    /// Parse an OBJ file's bytes (all objects, faces triangulated). `resolve`
    /// gets the name of a referenced .mtl file and returns its bytes if it can;
    /// materials are not needed for the geometry, so a missing one is not an error.
    pub fn from_obj(
        bytes: &[u8],
        resolve: impl FnMut(&str) -> Option<Vec<u8>>,
    ) -> Result<TriMesh, ShapeError> {
        let resolve = RefCell::new(resolve);
        let opts = tobj::LoadOptions {
            triangulate: true,
            single_index: true,
            ..Default::default()
        };
        let (models, _materials) = tobj::load_obj_buf(&mut Cursor::new(bytes), &opts, |path| {
            let name = path.to_string_lossy();
            match (resolve.borrow_mut())(&name) {
                Some(mtl) => tobj::load_mtl_buf(&mut Cursor::new(mtl)),
                None => Err(tobj::LoadError::OpenFileFailed),
            }
        })
        .map_err(|e| mesh_err(format!("OBJ: {e}")))?;
        let mut positions = Vec::new();
        let mut triangles = Vec::new();
        for m in &models {
            let base = positions.len() as u32;
            let mesh = &m.mesh;
            positions.extend(
                mesh.positions
                    .chunks_exact(3)
                    .map(|c| Vec3::new(c[0], c[1], c[2])),
            );
            triangles.extend(
                mesh.indices
                    .chunks_exact(3)
                    .map(|c| [base + c[0], base + c[1], base + c[2]]),
            );
        }
        TriMesh::new(positions, triangles)
    }

    /// Parse a glTF (.gltf JSON) or GLB file's bytes: every triangle primitive
    /// (triangles, strips, fans) of every mesh instance in the default scene
    /// (or the first scene; or every mesh untransformed when there is none),
    /// with node transforms applied. `resolve` gets the URI of an external
    /// buffer and returns its bytes; base64 `data:` URIs are decoded here.
    pub fn from_gltf(
        bytes: &[u8],
        resolve: impl FnMut(&str) -> Option<Vec<u8>>,
    ) -> Result<TriMesh, ShapeError> {
        check_gltf_bytes(bytes).map_err(|e| mesh_err(format!("glTF: {e}")))?;
        let gltf = gltf::Gltf::from_slice(bytes).map_err(|e| mesh_err(format!("glTF: {e}")))?;
        let buffers = gltf_buffers(&gltf, resolve)?;
        let instances = gltf_instances(&gltf)?;
        check_instanced_size(&instances)?;
        let mut positions = Vec::new();
        let mut triangles = Vec::new();
        let read = crate::contain::contain(|| -> Result<(), ShapeError> {
            for (mesh, m) in &instances {
                for prim in mesh.primitives() {
                    append_primitive(&prim, m, &buffers, &mut positions, &mut triangles)?;
                }
            }
            Ok(())
        });
        match read {
            Ok(r) => r?,
            Err(_) => {
                return Err(mesh_err(
                    "glTF accessor data is inconsistent with its buffers",
                ));
            }
        }
        TriMesh::new(positions, triangles)
    }

    /// The mesh scaled about the origin (per axis), then translated, m.
    pub fn transformed(&self, scale: Vec3, translate: Vec3) -> TriMesh {
        TriMesh {
            positions: self
                .positions
                .iter()
                .map(|p| *p * scale + translate)
                .collect(),
            triangles: self.triangles.clone(),
        }
    }

    /// Weld vertices with identical positions and drop triangles that collapse.
    fn welded(&self) -> (Vec<DVec3>, Vec<[u32; 3]>) {
        let mut map: HashMap<[u32; 3], u32> = HashMap::with_capacity(self.positions.len());
        let mut positions = Vec::new();
        let remap: Vec<u32> = self
            .positions
            .iter()
            .map(|p| {
                // +0.0 and -0.0 are the same point.
                let key = (*p + Vec3::ZERO).to_array().map(f32::to_bits);
                *map.entry(key).or_insert_with(|| {
                    positions.push(p.as_dvec3());
                    positions.len() as u32 - 1
                })
            })
            .collect();
        let triangles = self
            .triangles
            .iter()
            .map(|t| t.map(|i| remap[i as usize]))
            .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
            .collect();
        (positions, triangles)
    }

    /// Edges (after welding) not shared by exactly two triangles; 0 for a closed mesh.
    pub fn open_edge_count(&self) -> usize {
        let (_, tris) = self.welded();
        open_edges(&tris)
    }
}

/// The bytes of every buffer of `gltf`: the GLB BIN chunk, base64 `data:`
/// URIs, or what `resolve` returns for other URIs; each at least as long as
/// declared.
fn gltf_buffers(
    gltf: &gltf::Gltf,
    mut resolve: impl FnMut(&str) -> Option<Vec<u8>>,
) -> Result<Vec<Vec<u8>>, ShapeError> {
    let mut buffers: Vec<Vec<u8>> = Vec::new();
    for b in gltf.buffers() {
        let data = match b.source() {
            gltf::buffer::Source::Bin => gltf
                .blob
                .clone()
                .ok_or_else(|| mesh_err("glTF buffer refers to a missing GLB binary chunk"))?,
            gltf::buffer::Source::Uri(uri) if uri.starts_with("data:") => decode_data_uri(uri)?,
            gltf::buffer::Source::Uri(uri) => resolve(uri)
                .ok_or_else(|| mesh_err(format!("glTF buffer {uri:?} could not be read")))?,
        };
        if data.len() < b.length() {
            return Err(mesh_err(format!(
                "glTF buffer {} has {} bytes, {} declared",
                b.index(),
                data.len(),
                b.length()
            )));
        }
        buffers.push(data);
    }
    Ok(buffers)
}

/// The mesh instances of the default scene (else the first; else every
/// mesh untransformed) with their world transforms, in the reader's order.
fn gltf_instances(gltf: &gltf::Gltf) -> Result<Vec<(gltf::Mesh<'_>, DMat4)>, ShapeError> {
    // Instances: (mesh, world transform).
    let mut instances: Vec<(gltf::Mesh<'_>, DMat4)> = Vec::new();
    let scene = gltf.default_scene().or_else(|| gltf.scenes().next());
    if let Some(scene) = scene {
        // Last child first (the order triangles, and so samples, have
        // always come in); at most one visit per node, so a file whose
        // nodes list the next one twice cannot blow up.
        let nodes = walk_nodes(
            scene.nodes(),
            gltf.nodes().len(),
            Order::LastFirst,
            Some(MAX_NODE_DEPTH),
            DMat4::IDENTITY,
            |node, parent| parent * Mat4::from_cols_array_2d(&node.transform().matrix()).as_dmat4(),
        )
        .map_err(|e| match e {
            WalkError::TooDeep(_) => mesh_err(format!(
                "glTF node hierarchy is deeper than {MAX_NODE_DEPTH} (a cycle?)"
            )),
            WalkError::NotATree => mesh_err(format!("glTF: {e}")),
        })?;
        instances.extend(
            nodes
                .into_iter()
                .filter_map(|(node, m)| node.mesh().map(|mesh| (mesh, m))),
        );
    } else {
        instances.extend(gltf.meshes().map(|m| (m, DMat4::IDENTITY)));
    }
    Ok(instances)
}

/// Refuses instances that together hold more than [`MAX_GLTF_ELEMENTS`]
/// vertices or indices, from the accessors' declared counts, before any is read.
fn check_instanced_size(instances: &[(gltf::Mesh<'_>, DMat4)]) -> Result<(), ShapeError> {
    let (mut vertices, mut indices) = (0u64, 0u64);
    for (mesh, _) in instances {
        for prim in mesh.primitives() {
            let v = prim
                .get(&gltf::Semantic::Positions)
                .map_or(0, |a| a.count());
            let i = prim.indices().map_or(v, |a| a.count());
            vertices = vertices.saturating_add(v as u64);
            indices = indices.saturating_add(i as u64);
        }
    }
    if vertices.max(indices) > MAX_GLTF_ELEMENTS {
        return Err(mesh_err(format!(
            "glTF: its {} mesh instances hold {vertices} vertices and {indices} indices, more \
             than the {MAX_GLTF_ELEMENTS} wisp reads (one mesh instanced by many nodes?)",
            instances.len()
        )));
    }
    Ok(())
}

/// Appends the triangles of `prim` (triangles, strips, fans; other modes
/// are skipped) transformed by `m`.
fn append_primitive(
    prim: &gltf::Primitive<'_>,
    m: &DMat4,
    buffers: &[Vec<u8>],
    positions: &mut Vec<Vec3>,
    triangles: &mut Vec<[u32; 3]>,
) -> Result<(), ShapeError> {
    let mode = prim.mode();
    if !matches!(
        mode,
        gltf::mesh::Mode::Triangles
            | gltf::mesh::Mode::TriangleStrip
            | gltf::mesh::Mode::TriangleFan
    ) {
        return Ok(());
    }
    // The gltf reader assumes the types the spec requires (with
    // debug assertions, a panic; found by the `gltf_mesh` fuzz target).
    use gltf::accessor::{DataType, Dimensions};
    if let Some(a) = prim.get(&gltf::Semantic::Positions) {
        if a.data_type() != DataType::F32 || a.dimensions() != Dimensions::Vec3 {
            return Err(mesh_err(format!(
                "glTF POSITION accessor {} is {:?} {:?}, expected Vec3 F32",
                a.index(),
                a.dimensions(),
                a.data_type()
            )));
        }
    }
    if let Some(a) = prim.indices() {
        let int = matches!(a.data_type(), DataType::U8 | DataType::U16 | DataType::U32);
        if !int || a.dimensions() != Dimensions::Scalar {
            return Err(mesh_err(format!(
                "glTF index accessor {} is {:?} {:?}, expected Scalar U8, U16 or U32",
                a.index(),
                a.dimensions(),
                a.data_type()
            )));
        }
    }
    let reader = prim.reader(|b| buffers.get(b.index()).map(|d| d.as_slice()));
    let Some(pos) = reader.read_positions() else {
        return Ok(());
    };
    let base = positions.len() as u32;
    let local: Vec<Vec3> = pos
        .map(|p| m.transform_point3(Vec3::from(p).as_dvec3()).as_vec3())
        .collect();
    let count = local.len() as u32;
    positions.extend(local);
    let idx: Vec<u32> = match reader.read_indices() {
        Some(i) => i.into_u32().collect(),
        None => (0..count).collect(),
    };
    if let Some(bad) = idx.iter().find(|&&i| i >= count) {
        return Err(mesh_err(format!(
            "glTF index {bad} past the {count} vertices of its primitive"
        )));
    }
    let tri = |a: u32, b: u32, c: u32| [base + a, base + b, base + c];
    match mode {
        gltf::mesh::Mode::Triangles => {
            triangles.extend(idx.chunks_exact(3).map(|c| tri(c[0], c[1], c[2])))
        }
        gltf::mesh::Mode::TriangleStrip => triangles.extend((2..idx.len()).map(|i| {
            if i % 2 == 0 {
                tri(idx[i - 2], idx[i - 1], idx[i])
            } else {
                tri(idx[i - 1], idx[i - 2], idx[i])
            }
        })),
        _ => triangles.extend((2..idx.len()).map(|i| tri(idx[0], idx[i - 1], idx[i]))),
    }
    Ok(())
}

fn edge_key(a: u32, b: u32) -> u64 {
    ((a.min(b) as u64) << 32) | a.max(b) as u64
}

/// (edge, triangle) for every triangle side, sorted: the triangles sharing an
/// edge are adjacent. A sorted vector is far cheaper than a map of lists for
/// meshes of millions of edges, and its order is deterministic.
fn edge_list(tris: &[[u32; 3]]) -> Vec<(u64, u32)> {
    let mut e: Vec<(u64, u32)> = tris
        .iter()
        .enumerate()
        .flat_map(|(ti, t)| (0..3).map(move |k| (edge_key(t[k], t[(k + 1) % 3]), ti as u32)))
        .collect();
    e.sort_unstable();
    e
}

/// The triangles on edge `key`.
fn edge_triangles(edges: &[(u64, u32)], key: u64) -> impl Iterator<Item = u32> + '_ {
    let start = edges.partition_point(|e| e.0 < key);
    edges[start..]
        .iter()
        .take_while(move |e| e.0 == key)
        .map(|e| e.1)
}

fn open_edges(tris: &[[u32; 3]]) -> usize {
    edge_list(tris)
        .chunk_by(|a, b| a.0 == b.0)
        .filter(|g| g.len() != 2)
        .count()
}

/// Closest point to `p` on triangle (a, b, c): the projection onto the plane
/// when it falls inside (edge tests by the signs of cross products against the
/// normal), else the closest point of the nearest edge.
///
/// Well conditioned on slivers: Ericson's Voronoi-region form (Real-Time
/// Collision Detection 5.1.5) subtracts products of squared edge lengths, and
/// on a 6e6 m × 0.07 m triangle its error reached 285 km (the `obj` fuzz
/// target). Here no product grows beyond edge × distance.
fn closest_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    let n = (b - a).cross(c - a);
    let nn = n.length_squared();
    if nn > 0.0 {
        let inside = (b - a).cross(p - a).dot(n) >= 0.0
            && (c - b).cross(p - b).dot(n) >= 0.0
            && (a - c).cross(p - c).dot(n) >= 0.0;
        if inside {
            return p - n * ((p - a).dot(n) / nn);
        }
    }
    let on_segment = |s: DVec3, e: DVec3| {
        let d = e - s;
        let dd = d.length_squared();
        let t = if dd > 0.0 {
            ((p - s).dot(d) / dd).clamp(0.0, 1.0)
        } else {
            0.0
        };
        s + d * t
    };
    [on_segment(a, b), on_segment(b, c), on_segment(c, a)]
        .into_iter()
        .min_by(|x, y| x.distance_squared(p).total_cmp(&y.distance_squared(p)))
        .unwrap_or(a)
}

/// Ray directions for the parity vote: skewed off the axes so that the
/// axis-aligned edges and vertices common in models are never grazed.
const RAYS: [DVec3; 3] = [
    DVec3::new(0.931_532, 0.346_287, 0.111_337),
    DVec3::new(-0.213_921, 0.925_663, 0.312_194),
    DVec3::new(0.327_104, -0.170_552, 0.929_472),
];

/// Cells along the longest axis of the volume-sampling grid (2 M cells at most).
const CELLS_PER_AXIS: usize = 128;

/// A mesh as a shape: its enclosed volume or its surface.
///
/// Volume: `contains` is ray parity (majority of three rays), `signed_distance`
/// is exact (nearest triangle, signed by `contains`). Surface: `contains` means
/// within a tolerance (1e-6 of the mesh size) of a triangle and
/// `signed_distance` is the exact unsigned distance.
#[derive(Debug, Clone)]
pub struct MeshShape {
    fill: Fill,
    /// Triangles, oriented outward for volume fill.
    tris: Vec<[DVec3; 3]>,
    bvh: Bvh,
    /// Area-weighted triangle choice (surface fill).
    pick: AliasTable,
    area: f64,
    volume: f64,
    bounds: Aabb,
    tol: f64,
    /// Volume fill: a coarse grid over the bounds; cells are 0 outside,
    /// 1 inside, 2 crossed by the surface. Uniform sampling draws cells that
    /// are not outside and tests points only in crossed cells.
    cells: Vec<u8>,
    dims: [usize; 3],
    cell: DVec3,
    /// Volume fill: cells to draw from (inside or crossed).
    draw: Vec<u32>,
    /// A point known to be inside (fallback for pathological sampling).
    interior: DVec3,
    /// Volume fill of an open mesh: the generalized winding number decides
    /// inside (`w ≥ ½`) instead of ray parity.
    winding: Option<Winding>,
    /// Edges not shared by exactly two triangles (volume fill).
    open_edges: usize,
    /// Open volume fill: the volume where `w` is within [`AMBIGUOUS`] of ½,
    /// over the filled volume.
    ambiguity: f64,
}

/// Winding numbers within this of ½ are ambiguous: neither side is clear.
pub const AMBIGUOUS: f64 = 0.25;

/// Proposals drawn to estimate an open mesh's volume and ambiguity (about
/// 1 % error on the volume; deterministic).
const VOLUME_PROBES: u64 = 16_384;

/// Cells along the longest axis of an open mesh's volume grid: each corner
/// costs a winding number, so coarser than [`CELLS_PER_AXIS`].
const WINDING_CELLS_PER_AXIS: usize = 48;

impl MeshShape {
    /// The shape of `mesh` filled as `fill`.
    ///
    /// Volume fill of a closed mesh decides inside by ray parity (exact);
    /// of an open one (holes, separate parts, open seams) by the
    /// generalized winding number, `w ≥ ½` (see [`MeshShape::ambiguity`]).
    ///
    /// Errors: no non-degenerate triangle, a zero-area surface, and for volume
    /// fill a mesh that encloses no volume.
    pub fn new(mesh: &TriMesh, fill: Fill) -> Result<MeshShape, ShapeError> {
        if let Some(i) = mesh.positions.iter().position(|p| !p.is_finite()) {
            return Err(ShapeError::NotFinite {
                what: format!("mesh vertex {i}"),
            });
        }
        let (pos, mut idx) = mesh.welded();
        if idx.is_empty() {
            return Err(ShapeError::EmptyMesh);
        }
        let bounds = Aabb::from_points(&pos);
        crate::within_range("the mesh's vertices", bounds.min, bounds.max)?;
        let diag = (bounds.max - bounds.min).length();
        let mut shape = MeshShape::empty(fill, bounds);
        if fill == Fill::Volume {
            shape.open_edges = open_edges(&idx);
            // Orienting casts rays through (or sums winding over) the
            // triangles as they are.
            shape.set_triangles(&idx, &pos);
            if shape.open_edges == 0 {
                shape.orient_outward(&mut idx, &pos);
            } else {
                orient_open(&mut idx, &pos);
            }
        }
        shape.set_triangles(&idx, &pos);
        let areas: Vec<f64> = shape
            .tris
            .iter()
            .map(|t| 0.5 * (t[1] - t[0]).cross(t[2] - t[0]).length())
            .collect();
        let acc: f64 = areas.iter().sum();
        shape.area = acc;
        if acc <= diag * diag * 1e-12 {
            return Err(ShapeError::ZeroArea {
                what: "the mesh surface".into(),
            });
        }
        match fill {
            Fill::Surface => shape.pick = AliasTable::new(&areas),
            Fill::Volume if shape.open_edges == 0 => shape.fill_closed(diag)?,
            Fill::Volume => shape.fill_open(diag)?,
        }
        Ok(shape)
    }

    /// A shape of no triangles over `bounds`, to be filled in.
    fn empty(fill: Fill, bounds: Aabb) -> MeshShape {
        let diag = (bounds.max - bounds.min).length();
        let scale = diag
            .max(bounds.min.abs().max_element())
            .max(bounds.max.abs().max_element());
        MeshShape {
            fill,
            tris: Vec::new(),
            bvh: Bvh::build(&[]),
            pick: AliasTable::default(),
            area: 0.0,
            volume: 0.0,
            bounds,
            tol: (scale * 1e-6).max(f64::MIN_POSITIVE),
            cells: Vec::new(),
            dims: [1, 1, 1],
            cell: DVec3::ONE,
            draw: Vec::new(),
            interior: (bounds.min + bounds.max) * 0.5,
            winding: None,
            open_edges: 0,
            ambiguity: 0.0,
        }
    }

    /// Volume fill of a closed, outward mesh: the divergence theorem's
    /// volume, the parity-classified grid.
    fn fill_closed(&mut self, diag: f64) -> Result<(), ShapeError> {
        self.volume = self
            .tris
            .iter()
            .map(|t| t[0].dot(t[1].cross(t[2])))
            .sum::<f64>()
            / 6.0;
        if self.volume <= diag * diag * diag * 1e-12 {
            return Err(ShapeError::ZeroArea {
                what: "the mesh (it encloses no volume)".into(),
            });
        }
        self.build_cells();
        self.find_interior()
    }

    /// Volume fill of an open mesh: the winding number's far-field data, a
    /// grid whose cells are skipped only where every corner is clearly
    /// outside, and the volume and ambiguity estimated from proposals.
    fn fill_open(&mut self, diag: f64) -> Result<(), ShapeError> {
        self.winding = Some(Winding::new(&self.bvh, &self.tris));
        self.build_winding_cells();
        let cell_volume = self.cell.x * self.cell.y * self.cell.z;
        let drawable = self.draw.len() as f64 * cell_volume;
        let mut s = Stream::new(0x00F1_11ED, 0);
        let (mut inside, mut ambiguous) = (0u64, 0u64);
        for _ in 0..VOLUME_PROBES {
            let (p, _) = self.volume_proposal(&mut s);
            let w = self.winding_at(p.as_dvec3());
            inside += u64::from(w >= 0.5);
            ambiguous += u64::from((w - 0.5).abs() < AMBIGUOUS);
        }
        self.volume = drawable * inside as f64 / VOLUME_PROBES as f64;
        if inside == 0 || self.volume <= diag * diag * diag * 1e-12 {
            return Err(ShapeError::ZeroArea {
                what: "the mesh (its winding number is below ½ everywhere: it encloses no volume)"
                    .into(),
            });
        }
        self.ambiguity = ambiguous as f64 / inside as f64;
        self.find_interior()
    }

    /// The fill mode.
    pub fn fill(&self) -> Fill {
        self.fill
    }

    /// Surface area, m².
    pub fn area(&self) -> f64 {
        self.area
    }

    /// Enclosed volume, m³ (0 for surface fill).
    pub fn volume(&self) -> f64 {
        self.volume
    }

    /// Edges (after welding) not shared by exactly two triangles; 0 for a
    /// closed mesh and for surface fill.
    pub fn open_edges(&self) -> usize {
        self.open_edges
    }

    /// Volume fill of an open mesh: the volume where the winding number is
    /// within [`AMBIGUOUS`] of ½ (neither clearly inside nor outside), as a
    /// fraction of the filled volume. 0 for closed meshes (parity is exact).
    pub fn ambiguity(&self) -> f64 {
        self.ambiguity
    }

    /// A one-line warning when the winding number is ambiguous over more
    /// than a tenth of the filled volume (a bowl, a sheet, a mesh with big
    /// holes): inside and outside are then guesses there.
    pub fn ambiguity_warning(&self) -> Option<String> {
        (self.ambiguity > 0.1).then(|| {
            format!(
                "the mesh is not closed ({} open edge(s)) and its winding number is \
                 ambiguous (within {AMBIGUOUS} of 1/2) over {:.0} % of the filled volume: \
                 inside and outside are guesses there (close the mesh, or fill its surface)",
                self.open_edges,
                100.0 * self.ambiguity
            )
        })
    }

    /// Number of (welded, non-degenerate) triangles.
    pub fn triangle_count(&self) -> usize {
        self.tris.len()
    }

    /// The triangles `idx` over `pos`, and their BVH.
    fn set_triangles(&mut self, idx: &[[u32; 3]], pos: &[DVec3]) {
        self.tris = idx.iter().map(|t| t.map(|i| pos[i as usize])).collect();
        self.bvh = Bvh::build(
            &self
                .tris
                .iter()
                .map(|t| Aabb::from_points(t))
                .collect::<Vec<_>>(),
        );
    }

    /// Ray parity along one direction.
    fn parity(&self, p: DVec3, dir: DVec3) -> bool {
        let inv = dir.recip();
        let mut inside = false;
        self.bvh.traverse(
            |b| b.hit_by_ray(p, inv),
            |id| {
                let [a, b, c] = self.tris[id as usize];
                // Möller–Trumbore; only hits in front of the origin count.
                let e1 = b - a;
                let e2 = c - a;
                let h = dir.cross(e2);
                let det = e1.dot(h);
                if det.abs() > 1e-300 {
                    let f = 1.0 / det;
                    let s = p - a;
                    let u = f * s.dot(h);
                    if (0.0..=1.0).contains(&u) {
                        let q = s.cross(e1);
                        let v = f * dir.dot(q);
                        if v >= 0.0 && u + v <= 1.0 && f * e2.dot(q) > 0.0 {
                            inside = !inside;
                        }
                    }
                }
                true
            },
        );
        inside
    }

    /// Inside by the majority of the three parity rays.
    fn inside_parity(&self, p: DVec3) -> bool {
        if !self.bounds.contains(p) {
            return false;
        }
        let a = self.parity(p, RAYS[0]);
        let b = self.parity(p, RAYS[1]);
        if a == b {
            a
        } else {
            self.parity(p, RAYS[2])
        }
    }

    /// The winding number at `p` (open meshes; 0 without far-field data).
    fn winding_at(&self, p: DVec3) -> f64 {
        self.winding
            .as_ref()
            .map_or(0.0, |w| w.value(&self.bvh, &self.tris, p))
    }

    /// Inside the volume: ray parity for closed meshes, `w ≥ ½` for open
    /// ones outside the grid cells sampling skips (clearly outside: no
    /// triangle, every corner's `w` below ¼), so the inside test, the
    /// volume and the sampler agree on one solid, and most outside points
    /// cost no winding number.
    fn inside(&self, p: DVec3) -> bool {
        match &self.winding {
            None => self.inside_parity(p),
            Some(_) => self.bounds.contains(p) && self.cell_drawn(p) && self.winding_at(p) >= 0.5,
        }
    }

    /// Whether the volume grid's cell holding `p` is drawn by sampling
    /// (every cell is, before the grid is built).
    fn cell_drawn(&self, p: DVec3) -> bool {
        if self.cells.is_empty() {
            return true;
        }
        let q = (p - self.bounds.min) / self.cell;
        let [x, y, z] = [0, 1, 2].map(|a| (q[a].max(0.0) as usize).min(self.dims[a] - 1));
        self.cells[(z * self.dims[1] + y) * self.dims[0] + x] != 0
    }

    /// Nearest triangle and the closest point on it.
    fn nearest(&self, p: DVec3) -> Option<(u32, DVec3)> {
        self.bvh
            .nearest(p, |id| {
                let [a, b, c] = self.tris[id as usize];
                closest_on_triangle(p, a, b, c).distance_squared(p)
            })
            .map(|(id, _)| {
                let [a, b, c] = self.tris[id as usize];
                (id, closest_on_triangle(p, a, b, c))
            })
    }

    /// Make every triangle of every shell face outward (volume fill; the mesh is closed).
    fn orient_outward(&mut self, idx: &mut [[u32; 3]], pos: &[DVec3]) {
        for shell in consistent_shells(idx) {
            if !self.shell_faces_outward(idx, pos, &shell) {
                flip_shell(idx, &shell);
            }
        }
    }

    /// Whether the consistently wound shell `component` faces outward, decided
    /// by probing just behind and in front of its largest face; a probe that
    /// lands inside becomes `interior`.
    fn shell_faces_outward(&mut self, idx: &[[u32; 3]], pos: &[DVec3], component: &[u32]) -> bool {
        let (big, big_area) = component
            .iter()
            .map(|&t| {
                let [a, b, c] = idx[t as usize].map(|i| pos[i as usize]);
                (t, (b - a).cross(c - a).length())
            })
            .fold(
                (component[0], -1.0),
                |acc, x| if x.1 > acc.1 { x } else { acc },
            );
        let [a, b, c] = idx[big as usize].map(|i| pos[i as usize]);
        let normal = (b - a).cross(c - a).normalize_or_zero();
        let centroid = (a + b + c) / 3.0;
        let eps = (big_area.sqrt() * 1e-3).max(self.tol);
        let behind = self.inside_parity(centroid - normal * eps);
        let front = self.inside_parity(centroid + normal * eps);
        if behind != front {
            if behind {
                self.interior = centroid - normal * eps;
            } else {
                self.interior = centroid + normal * eps;
            }
            behind
        } else {
            // Ambiguous probe (a face inside another solid): fall back to the shell's own volume sign.
            component
                .iter()
                .map(|&t| {
                    let [a, b, c] = idx[t as usize].map(|i| pos[i as usize]);
                    a.dot(b.cross(c))
                })
                .sum::<f64>()
                >= 0.0
        }
    }

    /// A point uniform over the drawable cells, and whether it needs the inside test
    /// (cells crossed by the surface).
    fn volume_proposal(&self, s: &mut Stream) -> (Vec3, bool) {
        let k = ((s.uniform() * self.draw.len() as f64) as usize).min(self.draw.len() - 1);
        let ci = self.draw[k] as usize;
        let (x, y, z) = (
            ci % self.dims[0],
            (ci / self.dims[0]) % self.dims[1],
            ci / (self.dims[0] * self.dims[1]),
        );
        let t = DVec3::new(
            x as f64 + s.uniform(),
            y as f64 + s.uniform(),
            z as f64 + s.uniform(),
        );
        let p = (self.bounds.min + t * self.cell).as_vec3();
        (p, self.cells[ci] != 1)
    }

    /// Make `interior` (what sampling falls back to when proposals keep
    /// missing) a point whose f32 rounding is inside. The probe of
    /// `orient_outward` usually is; when its probe is ambiguous (thin or
    /// self-intersecting shells) `interior` is still the centre of the bounds,
    /// which may be outside. Errors when no proposal is inside.
    fn find_interior(&mut self) -> Result<(), ShapeError> {
        if self.accepts_proposal(self.interior.as_vec3()) {
            return Ok(());
        }
        let mut s = Stream::new(0x1A7E_810B, 0);
        for _ in 0..100_000 {
            let (p, _) = self.volume_proposal(&mut s);
            if self.accepts_proposal(p) {
                self.interior = p.as_dvec3();
                return Ok(());
            }
        }
        Err(ShapeError::ZeroArea {
            what: "the mesh (no point inside it was found: it is self-intersecting or too thin)"
                .into(),
        })
    }

    /// Classify a coarse grid for volume sampling (see the `cells` field).
    fn build_cells(&mut self) {
        let grid = CellGrid::over(&self.bounds, self.tol, CELLS_PER_AXIS);
        let mut cells = self.surface_cells(&grid);
        self.classify_free_cells(&grid, &mut cells);
        self.draw = (0..cells.len() as u32)
            .filter(|&i| cells[i as usize] != 0)
            .collect();
        self.cells = cells;
        self.dims = grid.dims;
        self.cell = grid.cell;
    }

    /// The grid with every cell a triangle's box touches marked 2 (may hold
    /// surface: a conservative test) and the others [`UNKNOWN`].
    fn surface_cells(&self, grid: &CellGrid) -> Vec<u8> {
        let mut cells = vec![UNKNOWN; grid.len()];
        for t in &self.tris {
            let b = Aabb::from_points(t);
            let (lo, hi) = (
                grid.to_cell(b.min - DVec3::splat(self.tol)),
                grid.to_cell(b.max + DVec3::splat(self.tol)),
            );
            for z in lo[2]..=hi[2] {
                for y in lo[1]..=hi[1] {
                    for x in lo[0]..=hi[0] {
                        cells[grid.index(x, y, z)] = 2;
                    }
                }
            }
        }
        cells
    }

    /// Surface-free cells connected to each other lie on one side: flood
    /// fill each such region and classify it (1 inside, 0 outside) by one
    /// parity test at the centre of its first cell.
    fn classify_free_cells(&self, grid: &CellGrid, cells: &mut [u8]) {
        let mut region = vec![u8::MAX; cells.len()];
        for s in 0..cells.len() {
            if cells[s] != UNKNOWN || region[s] != u8::MAX {
                continue;
            }
            let (x, y, z) = grid.coords(s);
            let center = grid.min + (DVec3::new(x as f64, y as f64, z as f64) + 0.5) * grid.cell;
            let side = if self.inside_parity(center) { 1u8 } else { 0u8 };
            let mut stack = vec![s];
            region[s] = side;
            while let Some(c) = stack.pop() {
                grid.for_each_neighbour(c, |ni| {
                    if cells[ni] == UNKNOWN && region[ni] == u8::MAX {
                        region[ni] = side;
                        stack.push(ni);
                    }
                });
            }
        }
        for (c, r) in cells.iter_mut().zip(&region) {
            if *c == UNKNOWN {
                *c = *r;
            }
        }
    }
}

/// Make each edge-connected shell's triangles agree with its first one, in
/// place; returns the shells (triangle indices). Shells share no edge, so
/// what a caller then does to one shell cannot change another's.
pub(super) fn consistent_shells(idx: &mut [[u32; 3]]) -> Vec<Vec<u32>> {
    let edges = edge_list(idx);
    let n = idx.len();
    let mut flip = vec![false; n];
    let mut seen = vec![false; n];
    let mut shells = Vec::new();
    for start in 0..n {
        if seen[start] {
            continue;
        }
        let shell = consistent_shell(idx, &edges, start, &mut flip, &mut seen);
        for &t in &shell {
            if flip[t as usize] {
                idx[t as usize].swap(1, 2);
            }
        }
        shells.push(shell);
    }
    shells
}

/// Turn every triangle of `shell` the other way round.
pub(super) fn flip_shell(idx: &mut [[u32; 3]], shell: &[u32]) {
    for &t in shell {
        idx[t as usize].swap(1, 2);
    }
}

/// Breadth-first over the shell of triangle `start`, setting `flip` on every
/// triangle that must be reversed to agree with `start`'s winding; returns
/// the shell's triangles in visiting order.
fn consistent_shell(
    idx: &[[u32; 3]],
    edges: &[(u64, u32)],
    start: usize,
    flip: &mut [bool],
    seen: &mut [bool],
) -> Vec<u32> {
    let mut component = vec![start as u32];
    seen[start] = true;
    let mut head = 0;
    while head < component.len() {
        let t = component[head] as usize;
        head += 1;
        let tv = if flip[t] {
            [idx[t][0], idx[t][2], idx[t][1]]
        } else {
            idx[t]
        };
        for k in 0..3 {
            let (a, b) = (tv[k], tv[(k + 1) % 3]);
            for o in edge_triangles(edges, edge_key(a, b)) {
                let o = o as usize;
                if o == t || seen[o] {
                    continue;
                }
                // A consistent neighbour runs the shared edge as b → a.
                let ov = idx[o];
                let same_dir = (0..3).any(|j| ov[j] == a && ov[(j + 1) % 3] == b);
                flip[o] = same_dir;
                seen[o] = true;
                component.push(o as u32);
            }
        }
    }
    component
}

/// A cell of the volume grid not yet classified (neither surface nor a side).
const UNKNOWN: u8 = 0;

/// The coarse volume-sampling grid over a mesh's bounds: `dims` cells of
/// size `cell`, x fastest, starting at `min`.
struct CellGrid {
    min: DVec3,
    dims: [usize; 3],
    cell: DVec3,
}

impl CellGrid {
    /// At most `per_axis` near-cubic cells along the longest side of
    /// `bounds` (each side at least `tol` long).
    fn over(bounds: &Aabb, tol: f64, per_axis: usize) -> CellGrid {
        let ext = (bounds.max - bounds.min).max(DVec3::splat(tol));
        let side = ext.max_element() / per_axis as f64;
        let dims = [0, 1, 2].map(|a| ((ext[a] / side).ceil() as usize).clamp(1, per_axis));
        let cell = DVec3::new(
            ext.x / dims[0] as f64,
            ext.y / dims[1] as f64,
            ext.z / dims[2] as f64,
        );
        CellGrid {
            min: bounds.min,
            dims,
            cell,
        }
    }

    fn len(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    fn index(&self, x: usize, y: usize, z: usize) -> usize {
        (z * self.dims[1] + y) * self.dims[0] + x
    }

    fn coords(&self, i: usize) -> (usize, usize, usize) {
        let dims = self.dims;
        (
            i % dims[0],
            (i / dims[0]) % dims[1],
            i / (dims[0] * dims[1]),
        )
    }

    /// The cell holding `p`, clamped into the grid.
    fn to_cell(&self, p: DVec3) -> [usize; 3] {
        let q = (p - self.min) / self.cell;
        [0, 1, 2].map(|a| (q[a].max(0.0) as usize).min(self.dims[a] - 1))
    }

    /// Calls `f` with the index of each face neighbour of cell `c` (−x, +x,
    /// −y, +y, −z, +z) that lies in the grid.
    fn for_each_neighbour(&self, c: usize, mut f: impl FnMut(usize)) {
        let (x, y, z) = self.coords(c);
        let dims = self.dims;
        if x > 0 {
            f(self.index(x - 1, y, z));
        }
        if x + 1 < dims[0] {
            f(self.index(x + 1, y, z));
        }
        if y > 0 {
            f(self.index(x, y - 1, z));
        }
        if y + 1 < dims[1] {
            f(self.index(x, y + 1, z));
        }
        if z > 0 {
            f(self.index(x, y, z - 1));
        }
        if z + 1 < dims[2] {
            f(self.index(x, y, z + 1));
        }
    }
}

impl Shape for MeshShape {
    fn contains(&self, p: Vec3) -> bool {
        let q = p.as_dvec3();
        match self.fill {
            Fill::Volume => {
                self.inside(q)
                    || self
                        .nearest(q)
                        .is_some_and(|(_, c)| c.distance(q) <= self.tol)
            }
            Fill::Surface => self
                .nearest(q)
                .is_some_and(|(_, c)| c.distance(q) <= self.tol),
        }
    }

    fn signed_distance(&self, p: Vec3) -> f32 {
        let q = p.as_dvec3();
        let d = self
            .nearest(q)
            .map_or(f64::INFINITY, |(_, c)| c.distance(q));
        if self.fill == Fill::Volume && self.inside(q) {
            -d as f32
        } else {
            d as f32
        }
    }

    fn bounds(&self) -> (Vec3, Vec3) {
        (self.bounds.min.as_vec3(), self.bounds.max.as_vec3())
    }

    fn measure(&self) -> f32 {
        match self.fill {
            Fill::Volume => self.volume as f32,
            Fill::Surface => self.area as f32,
        }
    }

    fn dimension(&self) -> u8 {
        match self.fill {
            Fill::Volume => 3,
            Fill::Surface => 2,
        }
    }

    fn uniform_point(&self, seed: u64, index: u64) -> Vec3 {
        let mut s = Stream::new(seed, index);
        match self.fill {
            Fill::Surface => {
                let [a, b, c] = self.tris[self.pick.draw(&mut s)];
                let (mut u, mut v) = (s.uniform(), s.uniform());
                if u + v > 1.0 {
                    u = 1.0 - u;
                    v = 1.0 - v;
                }
                (a + (b - a) * u + (c - a) * v).as_vec3()
            }
            Fill::Volume => {
                // Proposals are uniform over the drawable cells; keeping the
                // inside ones is uniform in the volume.
                for _ in 0..100_000 {
                    let (p, test) = self.volume_proposal(&mut s);
                    if !test || self.accepts_proposal(p) {
                        return p;
                    }
                }
                self.interior.as_vec3()
            }
        }
    }

    fn proposal(&self, seed: u64, index: u64) -> (Vec3, bool) {
        match self.fill {
            Fill::Volume => self.volume_proposal(&mut Stream::new(seed, index)),
            Fill::Surface => (self.uniform_point(seed, index), false),
        }
    }

    /// The inside test on the returned f32 point, so rounding cannot put an accepted point outside.
    fn accepts_proposal(&self, p: Vec3) -> bool {
        match self.fill {
            Fill::Volume => self.inside(p.as_dvec3()),
            Fill::Surface => true,
        }
    }
}

impl MeshShape {
    /// Exact signed distance and the outward normal of the nearest surface
    /// point (the face normal when `p` is on the surface). For surface fill
    /// the distance is unsigned (a thin shell).
    pub fn distance_and_normal(&self, p: Vec3) -> (f32, Vec3) {
        let q = p.as_dvec3();
        let Some((id, c)) = self.nearest(q) else {
            return (f32::INFINITY, Vec3::Y);
        };
        let d = c.distance(q);
        let inside = self.fill == Fill::Volume && self.inside(q);
        let [a, b, cc] = self.tris[id as usize];
        let face = (b - a).cross(cc - a).normalize_or(DVec3::Y);
        let n = if d > self.tol * 1e-3 {
            if inside {
                (c - q) / d
            } else {
                (q - c) / d
            }
        } else {
            face
        };
        (if inside { -d as f32 } else { d as f32 }, n.as_vec3())
    }
}
