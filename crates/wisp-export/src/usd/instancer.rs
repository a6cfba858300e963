//! One `UsdGeomPointInstancer` per group beside its `Points` prim, when the
//! cache has orientations or an instance mesh: `/wisp/NAME_instances` draws
//! the instance mesh (its prototype, `Prototypes/mesh`) at every particle,
//! rotated by its orientation and scaled by `radius × scale`, time-varying
//! through the same clips as the points. The prototype and the
//! `prototypes` relationship do not change: they live in the stage only.

use std::collections::BTreeSet;
use std::sync::Arc;

use glam::{Quat, Vec3};
use openusd::gf;
use openusd::sdf::{
    self, AbstractData, ChildrenKey, FieldKey, PathListOp, SpecType, Specifier, Value,
};

use super::clip::{prim_path, vec3f, Members};
use super::props::{prop, Prop};
use super::usd_error;
use crate::{Attributes, ExportError, InstanceMesh};

/// The point instancers of a stage: their prim names (one per group, in
/// group order) and the mesh they instance.
#[derive(Debug, Clone)]
pub(crate) struct Instancers {
    pub names: Vec<String>,
    pub mesh: Arc<InstanceMesh>,
    /// The farthest mesh vertex from the origin, for extents that hold any rotation.
    reach: f32,
}

impl Instancers {
    /// Instancers for `points` (the groups' `Points` prim names) drawing
    /// `mesh`: `NAME_instances`, with `_2`, `_3`... where that is taken.
    pub fn new(points: &[String], mesh: Arc<InstanceMesh>) -> Self {
        let mut taken: BTreeSet<String> = points.iter().cloned().collect();
        let names = points
            .iter()
            .map(|p| {
                let base = format!("{p}_instances");
                let mut name = base.clone();
                let mut n = 2;
                while !taken.insert(name.clone()) {
                    name = format!("{base}_{n}");
                    n += 1;
                }
                name
            })
            .collect();
        let reach = mesh
            .positions
            .iter()
            .map(|p| p.length())
            .fold(0.0, f32::max);
        Self { names, mesh, reach }
    }
}

/// The time-varying attributes of an instancer, in the order of the file:
/// what every frame carries, then the optional ones as the cache lists
/// them. `scales` needs the radius (unauthored, 1, without it).
pub(crate) fn props(a: Attributes) -> Vec<Prop> {
    let mut v = vec![
        prop("protoIndices", "int[]", false),
        prop("positions", "point3f[]", false),
        prop("primvars:displayColor", "color3f[]", true),
        prop("primvars:displayOpacity", "float[]", true),
        prop("extent", "float3[]", false),
    ];
    if a.orientation {
        v.push(prop("orientations", "quath[]", false));
    }
    if a.radius {
        v.push(prop("scales", "float3[]", false));
    }
    if a.id {
        v.push(prop("ids", "int64[]", false));
    }
    if a.velocity {
        v.push(prop("velocities", "vector3f[]", false));
    }
    v
}

/// USD's `GfQuath` of a unit quaternion: the real part is its own field,
/// and the crate writer lays it out as USD does on disk.
fn quath(q: Quat) -> gf::Quath {
    let h = gf::f16::from_f32;
    gf::Quath {
        w: h(q.w),
        x: h(q.x),
        y: h(q.y),
        z: h(q.z),
    }
}

/// The value of instancer attribute `prop` for the members `m` of `frame`
/// (`None`: not authored this frame).
pub(super) fn value(
    inst: &Instancers,
    prop: &Prop,
    frame: &wisp_core::Frame<'_>,
    m: &Members,
    a: Attributes,
) -> Option<Value> {
    let scale = inst.mesh.scale;
    Some(match prop.name {
        "protoIndices" => Value::IntVec(m.map(frame.id, |_| 0)),
        "positions" => Value::Vec3fVec(m.map(frame.position, vec3f)),
        "primvars:displayColor" => Value::Vec3fVec(m.map(frame.color, |c| vec3f(c.truncate()))),
        "primvars:displayOpacity" => Value::FloatVec(m.map(frame.color, |c| c.w)),
        "extent" => return extent(inst, frame, m, a.radius),
        "orientations" => {
            let q = crate::encoder::orientation_floats(frame);
            let q: &[Quat] = bytemuck::cast_slice(&q);
            Value::QuathVec(m.map(q, quath))
        }
        "scales" => Value::Vec3fVec(m.map(frame.radius, |r| vec3f(Vec3::splat(r * scale)))),
        "ids" => Value::Int64Vec(m.map(frame.id, i64::from)),
        "velocities" => Value::Vec3fVec(m.map(frame.velocity, vec3f)),
        _ => return None,
    })
}

/// The box around every instance in any rotation: each position grown by
/// the mesh's reach times the instance's scale; `None` without members.
fn extent(
    inst: &Instancers,
    frame: &wisp_core::Frame<'_>,
    m: &Members,
    radius: bool,
) -> Option<Value> {
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    let mut any = false;
    m.each(|i| {
        let s = if radius {
            frame.radius[i].max(0.0) * inst.mesh.scale
        } else {
            1.0
        };
        let d = Vec3::splat(inst.reach * s);
        lo = lo.min(frame.position[i] - d);
        hi = hi.max(frame.position[i] + d);
        any = true;
    });
    any.then(|| Value::Vec3fVec(vec![vec3f(lo), vec3f(hi)]))
}

/// An attribute spec of `prim` with `type_name` (and `value` as its default).
fn attribute(
    data: &mut sdf::Data,
    prim: &sdf::Path,
    name: &str,
    type_name: &str,
    value: Option<Value>,
) -> Result<(), ExportError> {
    let path = prim
        .append_property(name)
        .map_err(|e| usd_error("attribute path", e))?;
    let spec = data.create_spec(path, SpecType::Attribute);
    spec.add(FieldKey::TypeName, Value::Token(type_name.into()));
    if let Some(v) = value {
        spec.add(FieldKey::Default, v);
    }
    Ok(())
}

/// Adds the instancer prims under `top`: in the stage (`def`) with their
/// prototype and `prototypes`, in the clip manifest (`over`) with the
/// time-varying attributes only. Returns nothing; `top` lists them itself.
pub(super) fn add_prims(
    data: &mut sdf::Data,
    top: &sdf::Path,
    inst: &Instancers,
    a: Attributes,
    stage: bool,
) -> Result<(), ExportError> {
    let props = props(a);
    for name in &inst.names {
        let path = prim_path(top, name)?;
        let spec = data.create_spec(path.clone(), SpecType::Prim);
        let mut names: Vec<String> = props.iter().map(|p| p.name.to_string()).collect();
        if stage {
            spec.add(FieldKey::Specifier, Value::Specifier(Specifier::Def));
            spec.add(FieldKey::TypeName, Value::Token("PointInstancer".into()));
            spec.add(
                ChildrenKey::PrimChildren,
                Value::TokenVec(vec!["Prototypes".into()]),
            );
            names.insert(0, "prototypes".into());
        } else {
            spec.add(FieldKey::Specifier, Value::Specifier(Specifier::Over));
        }
        let list = names.iter().map(|n| n.as_str().into()).collect();
        spec.add(ChildrenKey::PropertyChildren, Value::TokenVec(list));
        for p in &props {
            attribute(data, &path, p.name, p.type_name, None)?;
            if p.vertex {
                let attr = path
                    .append_property(p.name)
                    .map_err(|e| usd_error("attribute path", e))?;
                data.set_field(&attr, "interpolation", Value::Token("vertex".into()));
            }
        }
        if stage {
            add_prototype(data, &path, &inst.mesh)?;
        }
    }
    Ok(())
}

/// `PATH.prototypes` → `PATH/Prototypes/mesh`, the instance mesh (a plain
/// polygon mesh, no subdivision) under a `Scope`, so it is drawn only
/// through the instancer.
fn add_prototype(
    data: &mut sdf::Data,
    path: &sdf::Path,
    mesh: &InstanceMesh,
) -> Result<(), ExportError> {
    let scope = prim_path(path, "Prototypes")?;
    let target = prim_path(&scope, "mesh")?;
    let rel = path
        .append_property("prototypes")
        .map_err(|e| usd_error("relationship path", e))?;
    let targets = PathListOp {
        explicit: true,
        explicit_items: vec![target.clone()],
        ..Default::default()
    };
    data.create_spec(rel, SpecType::Relationship)
        .add(FieldKey::TargetPaths, Value::PathListOp(targets));
    let spec = data.create_spec(scope, SpecType::Prim);
    spec.add(FieldKey::Specifier, Value::Specifier(Specifier::Def));
    spec.add(FieldKey::TypeName, Value::Token("Scope".into()));
    spec.add(
        ChildrenKey::PrimChildren,
        Value::TokenVec(vec!["mesh".into()]),
    );
    let spec = data.create_spec(target.clone(), SpecType::Prim);
    spec.add(FieldKey::Specifier, Value::Specifier(Specifier::Def));
    spec.add(FieldKey::TypeName, Value::Token("Mesh".into()));
    let names = [
        "extent",
        "faceVertexCounts",
        "faceVertexIndices",
        "normals",
        "points",
        "subdivisionScheme",
    ];
    let list = names.iter().map(|n| (*n).into()).collect();
    spec.add(ChildrenKey::PropertyChildren, Value::TokenVec(list));
    let (lo, hi) = mesh.bounds();
    let v3 = |v: &[Vec3]| Value::Vec3fVec(v.iter().map(|&p| vec3f(p)).collect());
    let indices = mesh.indices.iter().map(|&i| i as i32).collect();
    let counts = vec![3; mesh.indices.len() / 3];
    attribute(data, &target, "extent", "float3[]", Some(v3(&[lo, hi])))?;
    attribute(
        data,
        &target,
        "faceVertexCounts",
        "int[]",
        Some(Value::IntVec(counts)),
    )?;
    attribute(
        data,
        &target,
        "faceVertexIndices",
        "int[]",
        Some(Value::IntVec(indices)),
    )?;
    attribute(
        data,
        &target,
        "normals",
        "normal3f[]",
        Some(v3(&mesh.normals)),
    )?;
    attribute(
        data,
        &target,
        "points",
        "point3f[]",
        Some(v3(&mesh.positions)),
    )?;
    let normals = target
        .append_property("normals")
        .map_err(|e| usd_error("attribute path", e))?;
    data.set_field(&normals, "interpolation", Value::Token("vertex".into()));
    let scheme = target
        .append_property("subdivisionScheme")
        .map_err(|e| usd_error("attribute path", e))?;
    let spec = data.create_spec(scheme, SpecType::Attribute);
    spec.add(FieldKey::TypeName, Value::Token("token".into()));
    spec.add(FieldKey::Default, Value::Token("none".into()));
    spec.add(
        FieldKey::Variability,
        Value::Variability(sdf::Variability::Uniform),
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn instancer_names_never_take_a_points_name() {
        let points = ["a_instances".to_string(), "a".to_string(), "b".to_string()];
        let i = Instancers::new(&points, Arc::new(InstanceMesh::quad(2.0)));
        assert_eq!(
            i.names,
            ["a_instances_instances", "a_instances_2", "b_instances"]
        );
        assert_eq!(i.reach, 2f32.sqrt());
    }

    #[test]
    fn quath_keeps_the_real_part_apart() {
        let q = Quat::from_xyzw(0.5, -0.5, 0.5, 0.5);
        let h = quath(q);
        let f = |x: gf::f16| x.to_f32();
        assert_eq!((f(h.w), f(h.x), f(h.y), f(h.z)), (0.5, 0.5, -0.5, 0.5));
    }
}
