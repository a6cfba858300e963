//! One frame as a value clip: a crate (`.usdc`) layer with `/wisp/GROUP`
//! prims whose attributes have one time sample, at the frame's number.
//!
//! The layer lists no `primChildren` / `properties`: openusd 0.6 (the newest
//! release that builds with our toolchain) writes those token lists as
//! `token[]` where USD wants a `TfTokenVector`, and USD then refuses the
//! layer. Clips are read by path (USD asks the clip for the samples of
//! `/wisp/GROUP.points`), so the specs serve without the lists; the stage
//! and the clips' manifest (text layers) carry the hierarchy.

use std::borrow::Cow;
use std::cell::RefCell;
use std::io::Cursor;
use std::ops::Range;

use glam::Vec3;
use openusd::gf;
use openusd::sdf::{self, AbstractData, DataError, FieldKey, SpecType, Specifier, Value};
use openusd::usdc::CrateWriter;
use wisp_core::Frame;

use super::instancer::{self, Instancers};
use super::props::{props, Prop};
use super::{usd_error, USD_ROOT_PRIM};
use crate::manifest::Group;
use crate::{Attributes, ExportError};

/// Which of a frame's particles belong to one group.
pub(super) enum Members {
    /// A run of consecutive particles (frames in id order: the usual case).
    Run(Range<usize>),
    /// Particle indices, in frame order.
    Picked(Vec<usize>),
}

impl Members {
    /// `f` of each member's element of `src`, in one pass (no intermediate copy).
    pub(super) fn map<T: Copy, U>(&self, src: &[T], f: impl Fn(T) -> U) -> Vec<U> {
        match self {
            Members::Run(r) => src[r.clone()].iter().map(|&x| f(x)).collect(),
            Members::Picked(ix) => ix.iter().map(|&i| f(src[i])).collect(),
        }
    }

    /// `f` of each member's index, in order.
    pub(super) fn each(&self, f: impl FnMut(usize)) {
        match self {
            Members::Run(r) => r.clone().for_each(f),
            Members::Picked(ix) => ix.iter().copied().for_each(f),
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

pub(super) fn vec3f(p: Vec3) -> gf::Vec3f {
    gf::Vec3f {
        x: p.x,
        y: p.y,
        z: p.z,
    }
}

/// The bounds of the points grown by their radii (`widths / 2`), or `None`
/// for a group without points this frame (its extent is left unauthored).
fn extent(frame: &Frame<'_>, m: &Members, radius: bool) -> Option<Value> {
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    let mut grow = |i: usize| {
        let r = if radius {
            frame.radius[i].max(0.0)
        } else {
            0.0
        };
        let p = frame.position[i];
        lo = lo.min(p - Vec3::splat(r));
        hi = hi.max(p + Vec3::splat(r));
    };
    let empty = match m {
        Members::Run(r) => {
            r.clone().for_each(&mut grow);
            r.is_empty()
        }
        Members::Picked(ix) => {
            ix.iter().for_each(|&i| grow(i));
            ix.is_empty()
        }
    };
    (!empty).then(|| Value::Vec3fVec(vec![vec3f(lo), vec3f(hi)]))
}

/// The value of `prop` for the members `m` of `frame` (`None`: not authored).
fn value(prop: &Prop, frame: &Frame<'_>, m: &Members, a: Attributes) -> Option<Value> {
    Some(match prop.name {
        "points" => Value::Vec3fVec(m.map(frame.position, vec3f)),
        "primvars:displayColor" => Value::Vec3fVec(m.map(frame.color, |c| vec3f(c.truncate()))),
        "primvars:displayOpacity" => Value::FloatVec(m.map(frame.color, |c| c.w)),
        "extent" => return extent(frame, m, a.radius),
        "velocities" => Value::Vec3fVec(m.map(frame.velocity, vec3f)),
        "ids" => Value::Int64Vec(m.map(frame.id, i64::from)),
        "widths" => Value::FloatVec(m.map(frame.radius, |r| 2.0 * r)),
        "primvars:age" => Value::FloatVec(m.map(frame.age, |x| x)),
        _ => return None,
    })
}

/// The clip layer of `frame`: `/wisp/NAME` per group (`over`), each listed
/// attribute with the frame's sample at time code `frame.number`, and the
/// groups' point instancers when there are any.
pub(super) fn clip_layer(
    frame: &Frame<'_>,
    groups: &[Group],
    prims: &[String],
    instancers: Option<&Instancers>,
    a: Attributes,
) -> Result<sdf::Data, ExportError> {
    let members = split(frame, groups)?;
    let props = props(a);
    let mut data = sdf::Data::new();
    let root = sdf::Path::abs_root();
    data.create_spec(root.clone(), SpecType::PseudoRoot);
    let top = prim_path(&root, USD_ROOT_PRIM)?;
    let spec = data.create_spec(top.clone(), SpecType::Prim);
    spec.add(FieldKey::Specifier, Value::Specifier(Specifier::Over));
    for (name, m) in prims.iter().zip(&members) {
        let values = props
            .iter()
            .filter_map(|p| value(p, frame, m, a).map(|v| (p, v)));
        add_samples(&mut data, &prim_path(&top, name)?, frame.number, values)?;
    }
    if let Some(inst) = instancers {
        let props = instancer::props(a);
        for (name, m) in inst.names.iter().zip(&members) {
            let values = props
                .iter()
                .filter_map(|p| instancer::value(inst, p, frame, m, a).map(|v| (p, v)));
            add_samples(&mut data, &prim_path(&top, name)?, frame.number, values)?;
        }
    }
    Ok(data)
}

/// The prim `path` (`over`) with one time sample, at `number`, per value.
fn add_samples<'p>(
    data: &mut sdf::Data,
    path: &sdf::Path,
    number: u32,
    values: impl Iterator<Item = (&'p Prop, Value)>,
) -> Result<(), ExportError> {
    let time = f64::from(number);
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
    Ok(())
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

/// Encodes `layer` as a crate file into `out` (cleared first), consuming
/// the layer's time samples (see [`MoveOut`]).
pub(super) fn write_crate(layer: sdf::Data, out: &mut Vec<u8>) -> Result<(), ExportError> {
    out.clear();
    let mut cursor = Cursor::new(std::mem::take(out));
    CrateWriter::write(&MoveOut(RefCell::new(layer)), &mut cursor)
        .map_err(|e| usd_error("writing a clip", e))?;
    *out = cursor.into_inner();
    Ok(())
}

/// A layer whose time samples the crate writer takes rather than copies.
/// The writer asks for each field once and keeps an owned copy
/// (`get_field(..).into_owned()`); handing it the samples by value saves a
/// copy of every frame's arrays (a third of the usd encoder's time at 1 M
/// particles). Everything else is answered as the layer itself would; a
/// test keeps the bytes equal to writing the layer directly.
struct MoveOut(RefCell<sdf::Data>);

impl AbstractData for MoveOut {
    fn has_spec(&self, path: &sdf::Path) -> bool {
        self.0.borrow().has_spec(path)
    }

    fn has_field(&self, path: &sdf::Path, field: &str) -> bool {
        AbstractData::has_field(&*self.0.borrow(), path, field)
    }

    fn spec_type(&self, path: &sdf::Path) -> Option<SpecType> {
        self.0.borrow().spec_type(path)
    }

    fn try_field(
        &self,
        path: &sdf::Path,
        field: &str,
    ) -> Result<Option<Cow<'_, Value>>, DataError> {
        if field == FieldKey::TimeSamples.as_str() {
            let mut data = self.0.borrow_mut();
            let taken = data
                .spec_mut(path)
                .and_then(|s| s.get_mut(field))
                .map(|v| std::mem::replace(v, Value::None));
            return Ok(taken.map(Cow::Owned));
        }
        let data = self.0.borrow();
        Ok(data
            .try_field(path, field)?
            .map(|v| Cow::Owned(v.into_owned())))
    }

    fn list_fields(&self, path: &sdf::Path) -> Option<Vec<String>> {
        self.0.borrow().list_fields(path)
    }

    fn spec_paths(&self) -> Vec<sdf::Path> {
        self.0.borrow().spec_paths()
    }

    fn create_spec(&mut self, path: sdf::Path, ty: SpecType) {
        AbstractData::create_spec(self.0.get_mut(), path, ty);
    }

    fn erase_spec(&mut self, path: &sdf::Path) {
        AbstractData::erase_spec(self.0.get_mut(), path);
    }

    fn set_field(&mut self, path: &sdf::Path, field: &str, value: Value) {
        self.0.get_mut().set_field(path, field, value);
    }

    fn erase_field(&mut self, path: &sdf::Path, field: &str) {
        self.0.get_mut().erase_field(path, field);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec4;

    #[test]
    fn moving_the_samples_out_writes_the_bytes_of_the_layer_itself() {
        let position: Vec<Vec3> = (0..100).map(|i| Vec3::new(i as f32, 0.5, -1.0)).collect();
        let frame = Frame {
            number: 3,
            time: 2.0 / 24.0,
            position: &position,
            velocity: &[Vec3::X; 100],
            color: &[Vec4::new(1.0, 0.5, 0.25, 0.75); 100],
            radius: &[0.01; 100],
            id: &(0..100).collect::<Vec<u32>>(),
            age: &[0.5; 100],
            orientation: &[],
        };
        let groups = [
            Group {
                name: "a".into(),
                first: 0,
                count: 60,
            },
            Group {
                name: "b".into(),
                first: 60,
                count: 40,
            },
        ];
        let prims = ["a".to_string(), "b".to_string()];
        let layer = clip_layer(&frame, &groups, &prims, None, Attributes::ALL).unwrap();
        let mut direct = Cursor::new(Vec::new());
        CrateWriter::write(&layer, &mut direct).unwrap();
        let mut moved = Vec::new();
        write_crate(layer, &mut moved).unwrap();
        assert_eq!(moved, direct.into_inner());
    }

    #[test]
    fn frames_out_of_id_order_are_split_by_group() {
        let frame = Frame {
            number: 1,
            time: 0.0,
            position: &[Vec3::ZERO, Vec3::X, Vec3::Y],
            velocity: &[Vec3::ZERO; 3],
            color: &[Vec4::ONE; 3],
            radius: &[0.1; 3],
            id: &[5, 0, 6],
            age: &[0.0; 3],
            orientation: &[],
        };
        let groups = [
            Group {
                name: "a".into(),
                first: 0,
                count: 5,
            },
            Group {
                name: "b".into(),
                first: 5,
                count: 5,
            },
        ];
        let m = split(&frame, &groups).unwrap();
        assert_eq!(m[0].map(frame.id, |i| i), [0]);
        assert_eq!(m[1].map(frame.id, |i| i), [5, 6]);
        let bad = Frame {
            id: &[5, 0, 99],
            ..frame
        };
        assert!(split(&bad, &groups).is_err());
    }
}
