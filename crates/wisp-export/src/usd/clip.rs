//! One frame as a value clip: a crate (`.usdc`) layer with `/wisp/GROUP`
//! prims whose attributes have one time sample, at the frame's number.
//!
//! The layer lists no `primChildren` / `properties`: openusd 0.6 (the newest
//! release that builds with our toolchain) writes those token lists as
//! `token[]` where USD wants a `TfTokenVector`, and USD then refuses the
//! layer. Clips are read by path (USD asks the clip for the samples of
//! `/wisp/GROUP.points`), so the specs serve without the lists; the stage
//! and the clips' manifest (text layers) carry the hierarchy.

use std::io::Cursor;
use std::ops::Range;

use glam::Vec3;
use openusd::gf;
use openusd::sdf::{self, FieldKey, SpecType, Specifier, Value};
use openusd::usdc::CrateWriter;
use wisp_core::Frame;

use super::props::{props, Prop};
use super::{usd_error, USD_ROOT_PRIM};
use crate::manifest::Group;
use crate::{Attributes, ExportError};

/// Which of a frame's particles belong to one group.
enum Members {
    /// A run of consecutive particles (frames in id order: the usual case).
    Run(Range<usize>),
    /// Particle indices, in frame order.
    Picked(Vec<usize>),
}

impl Members {
    fn take<T: Copy>(&self, src: &[T]) -> Vec<T> {
        match self {
            Members::Run(r) => src[r.clone()].to_vec(),
            Members::Picked(ix) => ix.iter().map(|&i| src[i]).collect(),
        }
    }
}

fn group_range(g: &Group) -> Range<u64> {
    u64::from(g.first)..u64::from(g.first) + u64::from(g.count)
}

/// Each group's members in `frame`; an id outside every group is an error.
fn split(frame: &Frame<'_>, groups: &[Group]) -> Result<Vec<Members>, ExportError> {
    let ids = frame.id;
    let sorted = ids.windows(2).all(|w| w[0] <= w[1]);
    if sorted {
        let runs: Vec<Members> = groups
            .iter()
            .map(|g| {
                let r = group_range(g);
                let a = ids.partition_point(|&i| u64::from(i) < r.start);
                let b = ids.partition_point(|&i| u64::from(i) < r.end);
                Members::Run(a..b)
            })
            .collect();
        let held: usize = runs
            .iter()
            .map(|m| match m {
                Members::Run(r) => r.len(),
                Members::Picked(v) => v.len(),
            })
            .sum();
        if held == ids.len() {
            return Ok(runs);
        }
    }
    let mut picked: Vec<Vec<usize>> = vec![Vec::new(); groups.len()];
    for (i, &id) in ids.iter().enumerate() {
        let g = groups
            .iter()
            .position(|g| group_range(g).contains(&u64::from(id)))
            .ok_or_else(|| {
                ExportError::InvalidInput(format!(
                    "frame {}: particle id {id} is in no group",
                    frame.number
                ))
            })?;
        picked[g].push(i);
    }
    Ok(picked.into_iter().map(Members::Picked).collect())
}

fn vec3f(v: &[Vec3]) -> Vec<gf::Vec3f> {
    v.iter()
        .map(|p| gf::Vec3f {
            x: p.x,
            y: p.y,
            z: p.z,
        })
        .collect()
}

/// The bounds of the points grown by their radii (`widths / 2`), or `None`
/// for a group without points this frame (its extent is left unauthored).
fn extent(points: &[Vec3], radii: Option<&[f32]>) -> Option<Vec<gf::Vec3f>> {
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for (i, &p) in points.iter().enumerate() {
        let r = radii.map_or(0.0, |r| r[i].max(0.0));
        lo = lo.min(p - Vec3::splat(r));
        hi = hi.max(p + Vec3::splat(r));
    }
    (!points.is_empty()).then(|| vec3f(&[lo, hi]))
}

/// The value of `prop` for the members `m` of `frame` (`None`: not authored).
fn value(prop: &Prop, frame: &Frame<'_>, m: &Members, a: Attributes) -> Option<Value> {
    Some(match prop.name {
        "points" => Value::Vec3fVec(vec3f(&m.take(frame.position))),
        "primvars:displayColor" => Value::Vec3fVec(
            m.take(frame.color)
                .iter()
                .map(|c| gf::Vec3f {
                    x: c.x,
                    y: c.y,
                    z: c.z,
                })
                .collect(),
        ),
        "primvars:displayOpacity" => {
            Value::FloatVec(m.take(frame.color).iter().map(|c| c.w).collect())
        }
        "extent" => {
            let radii = a.radius.then(|| m.take(frame.radius));
            Value::Vec3fVec(extent(&m.take(frame.position), radii.as_deref())?)
        }
        "velocities" => Value::Vec3fVec(vec3f(&m.take(frame.velocity))),
        "ids" => Value::Int64Vec(m.take(frame.id).iter().map(|&i| i64::from(i)).collect()),
        "widths" => Value::FloatVec(m.take(frame.radius).iter().map(|r| 2.0 * r).collect()),
        "primvars:age" => Value::FloatVec(m.take(frame.age)),
        _ => return None,
    })
}

/// The clip layer of `frame`: `/wisp/NAME` per group (`over`), each listed
/// attribute with the frame's sample at time code `frame.number`.
pub(super) fn clip_layer(
    frame: &Frame<'_>,
    groups: &[Group],
    prims: &[String],
    a: Attributes,
) -> Result<sdf::Data, ExportError> {
    let members = split(frame, groups)?;
    let props = props(a);
    let time = f64::from(frame.number);
    let mut data = sdf::Data::new();
    let root = sdf::Path::abs_root();
    data.create_spec(root.clone(), SpecType::PseudoRoot);
    let top = prim_path(&root, USD_ROOT_PRIM)?;
    let spec = data.create_spec(top.clone(), SpecType::Prim);
    spec.add(FieldKey::Specifier, Value::Specifier(Specifier::Over));
    for (name, m) in prims.iter().zip(&members) {
        let path = prim_path(&top, name)?;
        let values: Vec<(&Prop, Value)> = props
            .iter()
            .filter_map(|p| value(p, frame, m, a).map(|v| (p, v)))
            .collect();
        let spec = data.create_spec(path.clone(), SpecType::Prim);
        spec.add(FieldKey::Specifier, Value::Specifier(Specifier::Over));
        for (p, v) in values {
            let attr = path
                .append_property(p.name)
                .map_err(|e| usd_error("attribute path", e))?;
            let spec = data.create_spec(attr, SpecType::Attribute);
            spec.add(FieldKey::TypeName, Value::Token(p.type_name.into()));
            spec.add(FieldKey::TimeSamples, Value::TimeSamples(vec![(time, v)]));
        }
    }
    Ok(data)
}

/// `parent/name` as a prim path.
pub(super) fn prim_path(parent: &sdf::Path, name: &str) -> Result<sdf::Path, ExportError> {
    let text = if parent.as_str() == "/" {
        format!("/{name}")
    } else {
        format!("{}/{name}", parent.as_str())
    };
    sdf::path(&text).map_err(|e| usd_error("prim path", e))
}

/// Encodes `layer` as a crate file into `out` (cleared first).
pub(super) fn write_crate(layer: &sdf::Data, out: &mut Vec<u8>) -> Result<(), ExportError> {
    out.clear();
    let mut cursor = Cursor::new(std::mem::take(out));
    CrateWriter::write(layer, &mut cursor).map_err(|e| usd_error("writing a clip", e))?;
    *out = cursor.into_inner();
    Ok(())
}
