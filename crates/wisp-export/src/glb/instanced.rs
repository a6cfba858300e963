//! Instanced glb frames (docs/cache-format.md, "Instanced glb frames"): the
//! instance mesh as the node's mesh, and the particles as its
//! `EXT_mesh_gpu_instancing` instances (TRANSLATION, ROTATION, SCALE, `_COLOR_0`).

use std::borrow::Cow;
use std::collections::BTreeMap;

use glam::{Vec3, Vec4};
use wisp_core::Frame;

use super::{Accessor, Data, Layout, ARRAY_BUFFER, FLOAT};
use crate::encoder::{extend_f32_le, orientation_floats};
use crate::{ExportError, InstanceMesh};

/// glTF's TRIANGLES primitive mode.
pub(super) const TRIANGLES: u32 = 4;
const UNSIGNED_INT: u32 = 5125;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;

/// The instance mesh's primitive: its vertex attributes and index accessor.
pub(super) struct MeshPrim {
    pub(super) attributes: BTreeMap<&'static str, u32>,
    pub(super) indices: u32,
}

/// Lays out the instance mesh, then the instances' TRANSLATION, ROTATION,
/// SCALE and `_COLOR_0` (the optional attributes follow, added by the caller).
pub(super) fn lay_out<'f>(
    l: &mut Layout<'f>,
    frame: &Frame<'f>,
    mesh: &InstanceMesh,
    bin: &mut Vec<u8>,
) {
    let vertices = mesh.positions.len();
    let floats = |v: &[Vec3]| -> Vec<f32> { bytemuck::cast_slice(v).to_vec() };
    let (positions, normals) = (floats(&mesh.positions), floats(&mesh.normals));
    let vertex = |minmax| Accessor {
        ty: "VEC3",
        component_type: FLOAT,
        count: vertices,
        minmax,
        target: Some(ARRAY_BUFFER),
    };
    let write_positions = |b: &mut Vec<u8>| extend_f32_le(b, &positions);
    let write_normals = |b: &mut Vec<u8>| extend_f32_le(b, &normals);
    let write_indices = |b: &mut Vec<u8>| {
        for &i in &mesh.indices {
            b.extend_from_slice(&i.to_le_bytes());
        }
    };
    let mut attributes = BTreeMap::new();
    let p = l.push(
        bin,
        vertex(Some(mesh.bounds())),
        Data::Encoded(&write_positions),
    );
    attributes.insert("POSITION", p);
    let n = l.push(bin, vertex(None), Data::Encoded(&write_normals));
    attributes.insert("NORMAL", n);
    let index = Accessor {
        ty: "SCALAR",
        component_type: UNSIGNED_INT,
        count: mesh.indices.len(),
        minmax: None,
        target: Some(ELEMENT_ARRAY_BUFFER),
    };
    let indices = l.push(bin, index, Data::Encoded(&write_indices));
    l.mesh = Some(MeshPrim {
        attributes,
        indices,
    });
    instances(l, frame, mesh.scale, bin);
}

/// The per-instance attributes every instanced frame has.
fn instances<'f>(l: &mut Layout<'f>, frame: &Frame<'f>, scale: f32, bin: &mut Vec<u8>) {
    add(l, bin, "TRANSLATION", "VEC3", super::vec3(frame.position));
    match orientation_floats(frame) {
        Cow::Borrowed(q) => add(l, bin, "ROTATION", "VEC4", Data::Floats(q)),
        Cow::Owned(q) => {
            let write = |b: &mut Vec<u8>| extend_f32_le(b, &q);
            add(l, bin, "ROTATION", "VEC4", Data::Encoded(&write));
        }
    }
    let write_scale = |b: &mut Vec<u8>| {
        b.reserve(12 * frame.len());
        for &r in frame.radius {
            let s = (r * scale).to_le_bytes();
            b.extend_from_slice(&s);
            b.extend_from_slice(&s);
            b.extend_from_slice(&s);
        }
    };
    add(l, bin, "SCALE", "VEC3", Data::Encoded(&write_scale));
    let color = Data::Floats(bytemuck::cast_slice::<Vec4, f32>(frame.color));
    add(l, bin, "_COLOR_0", "VEC4", color);
}

/// Appends float instance attribute `name`: one element per particle, in a
/// bufferView without a target (it is no vertex attribute).
fn add<'f>(
    l: &mut Layout<'f>,
    bin: &mut Vec<u8>,
    name: &'static str,
    ty: &'static str,
    data: Data<'f, '_>,
) {
    let accessor = Accessor {
        ty,
        component_type: FLOAT,
        count: l.count,
        minmax: None,
        target: None,
    };
    let i = l.push(bin, accessor, data);
    l.attributes.insert(name, i);
}

/// The accessors of an instanced node's `EXT_mesh_gpu_instancing` value
/// `ext`, named as a point frame's attributes (TRANSLATION as `POSITION`,
/// ROTATION as `_ORIENTATION`, `_COLOR_0` as `COLOR_0`; SCALE is the radius
/// times the instance scale, not read back).
pub(super) fn attributes<'a>(
    path: &std::path::Path,
    doc: &'a gltf::Document,
    ext: &serde_json::Value,
) -> Result<BTreeMap<String, gltf::Accessor<'a>>, ExportError> {
    let bad = |m: String| ExportError::malformed(path, format!("{}: {m}", super::INSTANCING));
    let map = ext
        .get("attributes")
        .and_then(|a| a.as_object())
        .ok_or_else(|| bad("no `attributes` object".into()))?;
    let mut out = BTreeMap::new();
    for (name, index) in map {
        let accessor = index
            .as_u64()
            .and_then(|i| doc.accessors().nth(usize::try_from(i).ok()?))
            .ok_or_else(|| bad(format!("`{name}` is not an accessor index")))?;
        let as_point = match name.as_str() {
            "TRANSLATION" => "POSITION",
            "ROTATION" => "_ORIENTATION",
            "_COLOR_0" => "COLOR_0",
            "SCALE" => continue,
            other => other,
        };
        out.insert(as_point.to_string(), accessor);
    }
    Ok(out)
}
