//! glb frames (docs/cache-format.md): one scene, one node, one mesh, one
//! POINTS primitive — or, with an instance mesh, the node instancing it
//! ([`instanced`]); written by hand so that every byte is fixed by the frame
//! (serde structs fix the JSON key order whatever serde_json's features).

mod instanced;

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::Path;

use glam::{Quat, Vec3, Vec4};
use gltf::accessor::{DataType, Dimensions};
use serde::Serialize;
use wisp_core::Frame;
use wisp_io::glb;

use crate::encoder::{
    extend_f32_le, orientation_floats, write_file_parts, EncoderConfig, FileInfo, FrameEncoder,
    IdEncoding, F32_EXACT_IDS,
};
use crate::manifest::FormatEntry;
use crate::{ExportError, FrameData};
use wisp_io::gltf_read;

/// The glb file pattern.
pub const GLB_PATTERN: &str = "frame_%04d.glb";

const FLOAT: u32 = 5126;
const UNSIGNED_SHORT: u32 = 5123;
const ARRAY_BUFFER: u32 = 34962;
const POINTS: u32 = 0;
const INSTANCING: &str = "EXT_mesh_gpu_instancing";

/// The `glb` format.
#[derive(Debug)]
pub struct GlbEncoder {
    config: EncoderConfig,
    /// Reused from frame to frame: no allocation once warmed up.
    bin: Vec<u8>,
    out: Vec<u8>,
}

impl GlbEncoder {
    /// An encoder writing the attributes and id encoding of `config`.
    pub fn new(config: &EncoderConfig) -> Self {
        Self {
            config: config.clone(),
            bin: Vec::new(),
            out: Vec::new(),
        }
    }

    /// Encodes `frame` into `out` (cleared first): a complete .glb file.
    ///
    /// # Errors
    /// [`ExportError::InvalidInput`] when the frame's slices differ in length,
    /// a position is not finite, or an id does not fit the id encoding.
    pub fn encode_to(&mut self, frame: &Frame<'_>, out: &mut Vec<u8>) -> Result<(), ExportError> {
        let parts = encode_glb(frame, &self.config, &mut self.bin, out)?;
        for piece in resolve(&parts, &self.bin) {
            out.extend_from_slice(piece);
        }
        Ok(())
    }
}

impl FrameEncoder for GlbEncoder {
    fn name(&self) -> &str {
        "glb"
    }

    fn manifest_entry(&self) -> FormatEntry {
        let mut entry = FormatEntry::new(GLB_PATTERN);
        if let Some(m) = &self.config.instance {
            entry.extra.insert("instance".into(), m.name.clone().into());
            entry.extra.insert("instance_scale".into(), m.scale.into());
        }
        entry
    }

    fn encode(&mut self, frame: &Frame<'_>, dir: &Path) -> Result<Vec<FileInfo>, ExportError> {
        let parts = encode_glb(frame, &self.config, &mut self.bin, &mut self.out)?;
        let name = crate::manifest::expand_pattern(GLB_PATTERN, frame.number).unwrap_or_default();
        // The head, then the attributes straight from the frame: no copy.
        let mut pieces = vec![self.out.as_slice()];
        pieces.extend(resolve(&parts, &self.bin));
        Ok(vec![write_file_parts(dir, &name, &pieces)?])
    }
}

#[derive(Serialize)]
struct Root<'a> {
    asset: Asset<'a>,
    #[serde(rename = "extensionsUsed", skip_serializing_if = "Vec::is_empty")]
    extensions_used: Vec<&'static str>,
    scene: u32,
    scenes: [SceneJ; 1],
    nodes: [NodeJ; 1],
    #[serde(skip_serializing_if = "Vec::is_empty")]
    meshes: Vec<MeshJ>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    accessors: Vec<AccessorJ>,
    #[serde(rename = "bufferViews", skip_serializing_if = "Vec::is_empty")]
    buffer_views: Vec<ViewJ>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    buffers: Vec<BufferJ>,
}

#[derive(Serialize)]
struct Asset<'a> {
    version: &'static str,
    generator: &'a str,
}

#[derive(Serialize)]
struct SceneJ {
    nodes: [u32; 1],
}

#[derive(Serialize)]
struct NodeJ {
    name: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    mesh: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    extensions: Option<NodeExtensions>,
    extras: NodeExtras,
}

#[derive(Serialize)]
struct NodeExtensions {
    #[serde(rename = "EXT_mesh_gpu_instancing")]
    instancing: Instancing,
}

#[derive(Serialize)]
struct Instancing {
    attributes: BTreeMap<&'static str, u32>,
}

#[derive(Serialize, serde::Deserialize)]
struct NodeExtras {
    wisp_frame: u32,
    time: f32,
}

#[derive(Serialize)]
struct MeshJ {
    primitives: [PrimJ; 1],
}

#[derive(Serialize)]
struct PrimJ {
    attributes: BTreeMap<&'static str, u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    indices: Option<u32>,
    mode: u32,
}

#[derive(Serialize)]
struct AccessorJ {
    #[serde(rename = "bufferView")]
    buffer_view: u32,
    #[serde(rename = "componentType")]
    component_type: u32,
    count: usize,
    #[serde(rename = "type")]
    ty: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    min: Option<[f32; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    max: Option<[f32; 3]>,
}

#[derive(Serialize)]
struct ViewJ {
    buffer: u32,
    #[serde(rename = "byteOffset")]
    byte_offset: usize,
    #[serde(rename = "byteLength")]
    byte_length: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    target: Option<u32>,
}

#[derive(Serialize)]
struct BufferJ {
    #[serde(rename = "byteLength")]
    byte_length: usize,
}

/// Checks that every slice of `frame` has the particle count.
pub(crate) fn check_lengths(frame: &Frame<'_>) -> Result<(), ExportError> {
    let n = frame.len();
    let lens = [
        ("velocity", frame.velocity.len()),
        ("color", frame.color.len()),
        ("radius", frame.radius.len()),
        ("id", frame.id.len()),
        ("age", frame.age.len()),
    ];
    let orientation = match frame.orientation.len() {
        0 => n,
        len => len,
    };
    for (name, len) in lens.into_iter().chain([("orientation", orientation)]) {
        if len != n {
            return Err(ExportError::InvalidInput(format!(
                "frame {}: {name} has {len} values for {n} positions",
                frame.number
            )));
        }
    }
    Ok(())
}

/// The min and max of the positions; an error naming the first non-finite one.
pub(crate) fn position_bounds(frame: &Frame<'_>) -> Result<Option<(Vec3, Vec3)>, ExportError> {
    if frame.position.is_empty() {
        return Ok(None);
    }
    // One branch-free pass over the floats, 8 particles (24 lanes) at a
    // time so it vectorises; lane l holds axis l % 3. `abs() <= MAX` is
    // false for NaN and ±inf.
    const LANES: usize = 24;
    let flat: &[f32] = bytemuck::cast_slice(frame.position);
    let mut lo = [f32::INFINITY; LANES];
    let mut hi = [f32::NEG_INFINITY; LANES];
    let mut finite = [true; LANES];
    let mut take = |l: usize, x: f32| {
        lo[l] = if x < lo[l] { x } else { lo[l] };
        hi[l] = if x > hi[l] { x } else { hi[l] };
        finite[l] &= x.abs() <= f32::MAX;
    };
    // Whole chunks in a loop of known length (it vectorises), then the rest.
    let chunks = flat.chunks_exact(LANES);
    let rest = chunks.remainder();
    for chunk in chunks {
        for (l, &x) in chunk.iter().enumerate().take(LANES) {
            take(l, x);
        }
    }
    for (l, &x) in rest.iter().enumerate() {
        take(l, x);
    }
    let finite = finite.iter().all(|&f| f);
    let (mut lo3, mut hi3) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for l in 0..LANES {
        lo3[l % 3] = lo3[l % 3].min(lo[l]);
        hi3[l % 3] = hi3[l % 3].max(hi[l]);
    }
    let (lo, hi) = (lo3, hi3);
    if !finite {
        let i = frame
            .position
            .iter()
            .position(|p| !p.is_finite())
            .unwrap_or(0);
        return Err(ExportError::InvalidInput(format!(
            "frame {}: particle {i} (id {}) has a non-finite position {}",
            frame.number,
            frame.id.get(i).copied().unwrap_or(0),
            frame.position.get(i).copied().unwrap_or(Vec3::NAN)
        )));
    }
    Ok(Some((Vec3::from(lo), Vec3::from(hi))))
}

/// An attribute's bytes: floats as they are (little-endian), or written by
/// the closure into the encoder's buffer.
enum Data<'f, 'c> {
    Floats(&'f [f32]),
    Encoded(&'c dyn Fn(&mut Vec<u8>)),
}

/// Where a piece of the BIN chunk is: in the frame, or in the encoder's buffer.
enum Part<'f> {
    Frame(&'f [u8]),
    Bin(std::ops::Range<usize>),
}

/// The BIN chunk being laid out: one tightly packed bufferView and accessor
/// per attribute, and where each piece of the chunk's bytes is.
#[derive(Default)]
struct Layout<'f> {
    accessors: Vec<AccessorJ>,
    views: Vec<ViewJ>,
    attributes: BTreeMap<&'static str, u32>,
    /// The instance mesh's primitive, for instanced frames (`attributes`
    /// are then the instances').
    mesh: Option<instanced::MeshPrim>,
    parts: Vec<Part<'f>>,
    /// The chunk's content length so far, bytes.
    length: usize,
    /// The elements of every attribute: the frame's particle count.
    count: usize,
}

impl<'f> Layout<'f> {
    /// Appends attribute `name`: float attributes are the frame's own
    /// bytes on little-endian hosts (the file is written from them, not
    /// from a copy); the rest goes into `bin`.
    fn add(
        &mut self,
        bin: &mut Vec<u8>,
        name: &'static str,
        ty: &'static str,
        component_type: u32,
        data: Data<'f, '_>,
        minmax: Option<(Vec3, Vec3)>,
    ) {
        let accessor = Accessor {
            ty,
            component_type,
            count: self.count,
            minmax,
            target: Some(ARRAY_BUFFER),
        };
        let index = self.push(bin, accessor, data);
        self.attributes.insert(name, index);
    }

    /// Appends an accessor of `data` (and its bufferView); returns its index.
    fn push(&mut self, bin: &mut Vec<u8>, a: Accessor, data: Data<'f, '_>) -> u32 {
        let part = match data {
            Data::Floats(f) if cfg!(target_endian = "little") => {
                Part::Frame(bytemuck::cast_slice(f))
            }
            Data::Floats(f) => {
                let start = bin.len();
                extend_f32_le(bin, f);
                Part::Bin(start..bin.len())
            }
            Data::Encoded(write) => {
                let start = bin.len();
                write(bin);
                Part::Bin(start..bin.len())
            }
        };
        let bytes = match &part {
            Part::Frame(b) => b.len(),
            Part::Bin(r) => r.len(),
        };
        let index = self.accessors.len() as u32;
        self.views.push(ViewJ {
            buffer: 0,
            byte_offset: self.length,
            byte_length: bytes,
            target: a.target,
        });
        self.length += bytes;
        self.parts.push(part);
        self.accessors.push(AccessorJ {
            buffer_view: index,
            component_type: a.component_type,
            count: a.count,
            ty: a.ty,
            min: a.minmax.map(|m| m.0.to_array()),
            max: a.minmax.map(|m| m.1.to_array()),
        });
        index
    }
}

/// What an accessor is, beside its data.
struct Accessor {
    ty: &'static str,
    component_type: u32,
    count: usize,
    minmax: Option<(Vec3, Vec3)>,
    /// The bufferView's target: `None` for data that is no vertex
    /// attribute (instance attributes).
    target: Option<u32>,
}

/// Lays out the attributes of a non-empty `frame` that `config` asks for.
/// Every element size is a multiple of 4, so every view stays 4-byte
/// aligned without padding.
fn lay_out<'f>(
    frame: &Frame<'f>,
    config: &EncoderConfig,
    bounds: Option<(Vec3, Vec3)>,
    bin: &mut Vec<u8>,
) -> Result<Layout<'f>, ExportError> {
    let n = frame.len();
    let a = config.attributes;
    let mut l = Layout {
        count: n,
        ..Layout::default()
    };
    if let Some(mesh) = &config.instance {
        instanced::lay_out(&mut l, frame, mesh, bin);
    } else {
        l.add(bin, "POSITION", "VEC3", FLOAT, vec3(frame.position), bounds);
        let color = Data::Floats(bytemuck::cast_slice::<Vec4, f32>(frame.color));
        l.add(bin, "COLOR_0", "VEC4", FLOAT, color, None);
    }
    if a.velocity {
        l.add(bin, "_VELOCITY", "VEC3", FLOAT, vec3(frame.velocity), None);
    }
    if a.id {
        add_ids(&mut l, frame, config.id_encoding, bin)?;
    }
    if a.radius {
        l.add(
            bin,
            "_RADIUS",
            "SCALAR",
            FLOAT,
            Data::Floats(frame.radius),
            None,
        );
    }
    if a.age {
        l.add(bin, "_AGE", "SCALAR", FLOAT, Data::Floats(frame.age), None);
    }
    // Instanced frames carry the orientation as the instances' ROTATION.
    if a.orientation && config.instance.is_none() {
        match orientation_floats(frame) {
            Cow::Borrowed(q) => l.add(bin, "_ORIENTATION", "VEC4", FLOAT, Data::Floats(q), None),
            Cow::Owned(q) => {
                let write = |b: &mut Vec<u8>| extend_f32_le(b, &q);
                l.add(
                    bin,
                    "_ORIENTATION",
                    "VEC4",
                    FLOAT,
                    Data::Encoded(&write),
                    None,
                );
            }
        }
    }
    Ok(l)
}

fn vec3<'f>(v: &'f [Vec3]) -> Data<'f, 'static> {
    Data::Floats(bytemuck::cast_slice::<Vec3, f32>(v))
}

/// Appends `_ID` in `encoding`: f32 (exact below 2^24, else an error) or
/// two u16 halves.
fn add_ids<'f>(
    l: &mut Layout<'f>,
    frame: &Frame<'f>,
    encoding: IdEncoding,
    bin: &mut Vec<u8>,
) -> Result<(), ExportError> {
    let n = frame.len();
    match encoding {
        IdEncoding::F32 => {
            if let Some(&id) = frame.id.iter().find(|&&id| id >= F32_EXACT_IDS) {
                return Err(ExportError::InvalidInput(format!(
                    "frame {}: particle id {id} is not below 2^24, so it cannot be \
                     stored exactly in this cache's f32 ids (the run's groups cover \
                     fewer ids than the solver emitted)",
                    frame.number
                )));
            }
            let write = |b: &mut Vec<u8>| {
                b.reserve(n * 4);
                for &id in frame.id {
                    b.extend_from_slice(&(id as f32).to_le_bytes());
                }
            };
            l.add(bin, "_ID", "SCALAR", FLOAT, Data::Encoded(&write), None);
        }
        IdEncoding::U16x2 => {
            let write = |b: &mut Vec<u8>| {
                b.reserve(n * 4);
                for &id in frame.id {
                    b.extend_from_slice(&((id & 0xFFFF) as u16).to_le_bytes());
                    b.extend_from_slice(&((id >> 16) as u16).to_le_bytes());
                }
            };
            l.add(
                bin,
                "_ID",
                "VEC2",
                UNSIGNED_SHORT,
                Data::Encoded(&write),
                None,
            );
        }
    }
    Ok(())
}

/// The glTF JSON of `frame` with the BIN chunk `layout`. glTF accessors
/// may not have count 0: an empty frame is a node without a mesh.
fn root<'a>(frame: &Frame<'_>, generator: &'a str, layout: Layout<'_>) -> Root<'a> {
    let has_mesh = !frame.is_empty();
    let (prim, extensions) = match layout.mesh {
        Some(m) => (
            PrimJ {
                attributes: m.attributes,
                indices: Some(m.indices),
                mode: instanced::TRIANGLES,
            },
            Some(NodeExtensions {
                instancing: Instancing {
                    attributes: layout.attributes,
                },
            }),
        ),
        None => (
            PrimJ {
                attributes: layout.attributes,
                indices: None,
                mode: POINTS,
            },
            None,
        ),
    };
    Root {
        asset: Asset {
            version: "2.0",
            generator,
        },
        extensions_used: extensions
            .as_ref()
            .map(|_| INSTANCING)
            .into_iter()
            .collect(),
        scene: 0,
        scenes: [SceneJ { nodes: [0] }],
        nodes: [NodeJ {
            name: format!("wisp_frame_{:04}", frame.number),
            mesh: has_mesh.then_some(0),
            extensions,
            extras: NodeExtras {
                wisp_frame: frame.number,
                time: frame.time,
            },
        }],
        meshes: if has_mesh {
            vec![MeshJ { primitives: [prim] }]
        } else {
            Vec::new()
        },
        accessors: layout.accessors,
        buffer_views: layout.views,
        buffers: if has_mesh {
            vec![BufferJ {
                byte_length: layout.length,
            }]
        } else {
            Vec::new()
        },
    }
}

/// Encodes `frame`: everything before the BIN chunk's content (header,
/// JSON chunk, BIN chunk header: [`wisp_io::glb::write_head`]) into `out`,
/// and the content as the pieces returned, some of them in `bin`; the file
/// is `out` then the pieces.
fn encode_glb<'f>(
    frame: &Frame<'f>,
    config: &EncoderConfig,
    bin: &mut Vec<u8>,
    out: &mut Vec<u8>,
) -> Result<Vec<Part<'f>>, ExportError> {
    check_lengths(frame)?;
    let bounds = position_bounds(frame)?;
    let n = frame.len();
    bin.clear();
    let mut layout = if n > 0 {
        lay_out(frame, config, bounds, bin)?
    } else {
        Layout::default()
    };
    let mut parts = std::mem::take(&mut layout.parts);
    let length = layout.length;
    let generator = format!("wisp {}", config.run.wisp_version);
    let json = serde_json::to_vec(&root(frame, &generator, layout))
        .map_err(|e| ExportError::InvalidInput(format!("glb JSON: {e}")))?;
    // Every element size is a multiple of 4: no padding in practice.
    let pad = glb::padding(length);
    if pad > 0 {
        parts.push(Part::Frame(&glb::PADDING[..pad]));
    }
    out.clear();
    glb::write_head(out, &json, (length > 0).then_some(length)).map_err(|e| {
        ExportError::InvalidInput(format!(
            "frame {}: {n} particles make a {}-byte glb, over glTF's 4 GiB limit",
            frame.number, e.bytes
        ))
    })?;
    Ok(parts)
}

/// The bytes of each piece of a BIN chunk.
fn resolve<'a>(parts: &'a [Part<'a>], bin: &'a [u8]) -> impl Iterator<Item = &'a [u8]> + 'a {
    parts.iter().map(move |p| match p {
        Part::Frame(b) => *b,
        Part::Bin(r) => &bin[r.clone()],
    })
}

/// Reads one glb frame written by wisp (or any glTF whose first mesh node's
/// first primitive has a float `POSITION` and `COLOR_0`, and wisp's
/// underscore attributes), points or instanced: the instances' TRANSLATION,
/// ROTATION and `_COLOR_0` read as positions, orientations and colours.
///
/// `_ID` may be SCALAR float (integral, `0 ≤ id < 2²⁴`) or VEC2 unsigned short.
/// A scene whose node has no mesh reads as an empty frame.
///
/// # Errors
/// [`ExportError::File`] (`Io`) or [`ExportError::File`] (`Malformed`) naming the file and the
/// problem. Never panics, whatever the bytes.
pub fn read_glb_frame(path: &Path) -> Result<FrameData, ExportError> {
    let bytes = std::fs::read(path).map_err(|e| ExportError::io(path, e))?;
    parse_glb_frame(path, &bytes)
}

fn parse_glb_frame(path: &Path, bytes: &[u8]) -> Result<FrameData, ExportError> {
    let bad = |m: String| ExportError::malformed(path, m);
    let loaded = gltf_read::load(path, bytes)?;
    let (first_node, mesh_node) = frame_nodes(path, &loaded)?;
    let mut data = FrameData::default();
    let node_index = mesh_node.or(first_node);
    if let Some(node) = node_index.and_then(|i| loaded.doc.nodes().nth(i)) {
        if let Some(raw) = node.extras() {
            if let Ok(x) = serde_json::from_str::<NodeExtras>(raw.get()) {
                data.number = Some(x.wisp_frame);
                data.time = Some(x.time);
            }
        }
    }
    let Some(mesh) = mesh_node
        .and_then(|i| loaded.doc.nodes().nth(i))
        .and_then(|n| n.mesh())
    else {
        return Ok(data);
    };
    let prim = mesh
        .primitives()
        .next()
        .ok_or_else(|| bad("the mesh has no primitive".into()))?;
    let node = mesh_node.and_then(|i| loaded.doc.nodes().nth(i));
    let ext = node.as_ref().and_then(|n| n.extension_value(INSTANCING));
    let attributes = match ext {
        Some(ext) => instanced::attributes(path, &loaded.doc, ext)?,
        None => prim.attributes().map(|(s, a)| (s.to_string(), a)).collect(),
    };
    let get = |name: &str| attributes.get(name).cloned();
    let pos = get("POSITION").ok_or_else(|| bad("the primitive has no POSITION".into()))?;
    let p = loaded.read_f32(path, &pos, Dimensions::Vec3, "POSITION")?;
    data.positions = p
        .chunks_exact(3)
        .map(|c| Vec3::new(c[0], c[1], c[2]))
        .collect();
    let n = data.positions.len();
    let same = |len: usize, name: &str| {
        if len == n {
            Ok(())
        } else {
            Err(bad(format!("{name} has {len} elements, POSITION has {n}")))
        }
    };
    let col = get("COLOR_0").ok_or_else(|| bad("the primitive has no COLOR_0".into()))?;
    data.colors = read_colors(path, &loaded, &col)?;
    same(data.colors.len(), "COLOR_0")?;
    if let Some(acc) = get("_VELOCITY") {
        let v = loaded.read_f32(path, &acc, Dimensions::Vec3, "_VELOCITY")?;
        let v: Vec<Vec3> = v
            .chunks_exact(3)
            .map(|c| Vec3::new(c[0], c[1], c[2]))
            .collect();
        same(v.len(), "_VELOCITY")?;
        data.velocities = Some(v);
    }
    if let Some(acc) = get("_ID") {
        let ids = read_ids(path, &loaded, &acc)?;
        same(ids.len(), "_ID")?;
        data.ids = Some(ids);
    }
    for (name, slot) in [("_RADIUS", &mut data.radii), ("_AGE", &mut data.ages)] {
        if let Some(acc) = get(name) {
            let v = loaded.read_f32(path, &acc, Dimensions::Scalar, name)?;
            same(v.len(), name)?;
            *slot = Some(v);
        }
    }
    if let Some(acc) = get("_ORIENTATION") {
        let q = loaded.read_f32(path, &acc, Dimensions::Vec4, "_ORIENTATION")?;
        let q: Vec<Quat> = q.chunks_exact(4).map(Quat::from_slice).collect();
        same(q.len(), "_ORIENTATION")?;
        data.orientations = Some(q);
    }
    Ok(data)
}

/// The first node of the frame's scene and its first node with a mesh.
fn frame_nodes(
    path: &Path,
    loaded: &gltf_read::Loaded,
) -> Result<(Option<usize>, Option<usize>), ExportError> {
    let scene = gltf_read::main_scene(path, &loaded.doc)?;
    let mut first_node = None;
    let mut mesh_node = None;
    for (node, _) in gltf_read::scene_nodes(path, &loaded.doc, &scene)? {
        if first_node.is_none() {
            first_node = Some(node.index());
        }
        if mesh_node.is_none() && node.mesh().is_some() {
            mesh_node = Some(node.index());
        }
    }
    Ok((first_node, mesh_node))
}

/// `COLOR_0` as RGBA: float RGB (alpha 1) or RGBA.
fn read_colors(
    path: &Path,
    loaded: &gltf_read::Loaded,
    col: &gltf::Accessor<'_>,
) -> Result<Vec<Vec4>, ExportError> {
    Ok(if col.dimensions() == Dimensions::Vec3 {
        let c = loaded.read_f32(path, col, Dimensions::Vec3, "COLOR_0")?;
        c.chunks_exact(3)
            .map(|c| Vec4::new(c[0], c[1], c[2], 1.0))
            .collect()
    } else {
        let c = loaded.read_f32(path, col, Dimensions::Vec4, "COLOR_0")?;
        c.chunks_exact(4)
            .map(|c| Vec4::new(c[0], c[1], c[2], c[3]))
            .collect()
    })
}

/// `_ID` as u32: VEC2 unsigned short halves, or integral floats below 2^24.
fn read_ids(
    path: &Path,
    loaded: &gltf_read::Loaded,
    acc: &gltf::Accessor<'_>,
) -> Result<Vec<u32>, ExportError> {
    if acc.dimensions() == Dimensions::Vec2 && acc.data_type() == DataType::U16 {
        if acc.normalized() {
            return Err(ExportError::malformed(
                path,
                "_ID: u16x2 ids must not be normalized",
            ));
        }
        let b = loaded.accessor_bytes(path, acc)?;
        Ok(b.chunks_exact(4)
            .map(|c| {
                u32::from(u16::from_le_bytes([c[0], c[1]]))
                    | (u32::from(u16::from_le_bytes([c[2], c[3]])) << 16)
            })
            .collect())
    } else {
        let f = loaded.read_f32(path, acc, Dimensions::Scalar, "_ID (or u16x2)")?;
        let mut ids = Vec::with_capacity(f.len());
        for (i, v) in f.into_iter().enumerate() {
            if !(0.0..F32_EXACT_IDS as f32).contains(&v) || v.fract() != 0.0 {
                return Err(ExportError::malformed(
                    path,
                    format!("_ID {i} is {v}: f32 ids must be integers in 0..2^24"),
                ));
            }
            ids.push(v as u32);
        }
        Ok(ids)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame_of(position: &[Vec3]) -> Frame<'_> {
        Frame {
            number: 3,
            time: 0.0,
            position,
            velocity: &[],
            color: &[],
            radius: &[],
            id: &[],
            age: &[],
            orientation: &[],
        }
    }

    /// The lane-wise pass gives the plain min and max for every count
    /// (whole chunks of 8 particles and remainders) and names the first
    /// non-finite position.
    #[test]
    fn bounds_are_the_plain_min_and_max() {
        for n in 0..40usize {
            let p: Vec<Vec3> = (0..n)
                .map(|i| {
                    let t = i as f32;
                    Vec3::new((t * 1.7).sin() * 9.0, (t * 0.3).cos() - t, t * t - 30.0)
                })
                .collect();
            let got = position_bounds(&frame_of(&p)).expect("finite");
            let want = (n > 0).then(|| {
                p.iter()
                    .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &q| {
                        (lo.min(q), hi.max(q))
                    })
            });
            assert_eq!(got, want, "{n} particles");
            for bad in [f32::NAN, f32::INFINITY] {
                if n > 5 {
                    let mut q = p.clone();
                    q[n - 2].y = bad;
                    q[n - 1].x = bad;
                    let e = position_bounds(&frame_of(&q)).expect_err("non-finite");
                    assert!(
                        e.to_string().contains(&format!("particle {}", n - 2)),
                        "{e}"
                    );
                }
            }
        }
    }
}
