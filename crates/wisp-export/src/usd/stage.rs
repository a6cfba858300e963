//! The text layers of a usd cache: the stage `NAME.usd` (stage metadata,
//! `/wisp` with its value clips, a `Points` prim per group) and the clips'
//! manifest `usd_manifest.usda`.

use openusd::gf;
use openusd::sdf::{self, AssetPath, ChildrenKey, FieldKey, SpecType, Specifier, Value};
use openusd::usda::TextWriter;

use super::clip::prim_path;
use super::instancer::{self, Instancers};
use super::props::props;
use super::{usd_error, USD_CLIP_PATTERN, USD_MANIFEST, USD_ROOT_PRIM};
use crate::manifest::expand_pattern;
use crate::{Attributes, ExportError, RunInfo};

/// The layer metadata every wisp stage carries: wisp's units and axes
/// (metres, +Y up), frame numbers as time codes at the run's fps.
pub(super) fn stage_metadata(data: &mut sdf::Data, run: &RunInfo, doc: String) {
    let fps = f64::from(run.fps);
    let root = data.create_spec(sdf::Path::abs_root(), SpecType::PseudoRoot);
    root.add(FieldKey::Documentation, Value::String(doc));
    root.add(FieldKey::DefaultPrim, Value::Token(USD_ROOT_PRIM.into()));
    root.add("upAxis", Value::Token("Y".into()));
    root.add("metersPerUnit", Value::Double(1.0));
    root.add(FieldKey::TimeCodesPerSecond, Value::Double(fps));
    root.add(FieldKey::FramesPerSecond, Value::Double(fps));
    root.add(
        FieldKey::StartTimeCode,
        Value::Double(f64::from(run.frame_start)),
    );
    root.add(
        FieldKey::EndTimeCode,
        Value::Double(f64::from(run.frame_end)),
    );
    root.add(
        ChildrenKey::PrimChildren,
        Value::TokenVec(vec![USD_ROOT_PRIM.into()]),
    );
}

/// The `clips` dictionary of `/wisp`: frame `f` is clip `usd_f.usdc`,
/// active from time code `f`, its sample at clip time `f`.
fn clips(run: &RunInfo) -> Value {
    let frames: Vec<u32> = (run.frame_start..=run.frame_end).collect();
    let assets = frames
        .iter()
        .map(|&f| {
            AssetPath::new(format!(
                "./{}",
                expand_pattern(USD_CLIP_PATTERN, f).unwrap_or_default()
            ))
        })
        .collect();
    let pairs = |second: &dyn Fn(usize, u32) -> f64| {
        frames
            .iter()
            .enumerate()
            .map(|(i, &f)| gf::Vec2d {
                x: f64::from(f),
                y: second(i, f),
            })
            .collect::<Vec<_>>()
    };
    let set = [
        ("assetPaths".to_string(), Value::AssetPathVec(assets)),
        (
            "active".to_string(),
            Value::Vec2dVec(pairs(&|i, _| i as f64)),
        ),
        (
            "times".to_string(),
            Value::Vec2dVec(pairs(&|_, f| f64::from(f))),
        ),
        (
            "primPath".to_string(),
            Value::String(format!("/{USD_ROOT_PRIM}")),
        ),
        (
            "manifestAssetPath".to_string(),
            Value::AssetPath(AssetPath::new(format!("./{USD_MANIFEST}"))),
        ),
    ];
    Value::Dictionary(
        [(
            "default".to_string(),
            Value::Dictionary(set.into_iter().collect()),
        )]
        .into_iter()
        .collect(),
    )
}

/// Adds `/wisp/NAME` per group with `specifier` and `type_name`, and its
/// attributes (types, and `interpolation = "vertex"` where it applies; the
/// values come from the clips).
fn add_points_prims(
    data: &mut sdf::Data,
    prims: &[String],
    a: Attributes,
    specifier: Specifier,
    type_name: Option<&str>,
) -> Result<(), ExportError> {
    let top = prim_path(&sdf::Path::abs_root(), USD_ROOT_PRIM)?;
    let props = props(a);
    for name in prims {
        let path = prim_path(&top, name)?;
        let spec = data.create_spec(path.clone(), SpecType::Prim);
        spec.add(FieldKey::Specifier, Value::Specifier(specifier));
        if let Some(t) = type_name {
            spec.add(FieldKey::TypeName, Value::Token(t.into()));
        }
        let names = props.iter().map(|p| p.name.into()).collect();
        spec.add(ChildrenKey::PropertyChildren, Value::TokenVec(names));
        for p in &props {
            let attr = path
                .append_property(p.name)
                .map_err(|e| usd_error("attribute path", e))?;
            let spec = data.create_spec(attr, SpecType::Attribute);
            spec.add(FieldKey::TypeName, Value::Token(p.type_name.into()));
            if p.vertex {
                spec.add("interpolation", Value::Token("vertex".into()));
            }
        }
    }
    Ok(())
}

fn text(data: &sdf::Data) -> Result<String, ExportError> {
    TextWriter::write_to_string(data).map_err(|e| usd_error("writing a text layer", e))
}

/// The prims under `/wisp`: the groups' `Points`, then their instancers.
fn children(prims: &[String], instancers: Option<&Instancers>) -> Value {
    let inst = instancers.map_or(&[][..], |i| &i.names[..]);
    Value::TokenVec(
        prims
            .iter()
            .chain(inst)
            .map(|p| p.as_str().into())
            .collect(),
    )
}

/// `NAME.usd`: the stage DCCs open.
pub(super) fn stage_layer(
    run: &RunInfo,
    prims: &[String],
    instancers: Option<&Instancers>,
    a: Attributes,
) -> Result<String, ExportError> {
    let mut data = sdf::Data::new();
    let doc = format!(
        "wisp {} particle cache of {} (seed {}): one Points prim per group, frames as value clips",
        run.wisp_version, run.scene, run.seed
    );
    stage_metadata(&mut data, run, doc);
    let top = prim_path(&sdf::Path::abs_root(), USD_ROOT_PRIM)?;
    let spec = data.create_spec(top, SpecType::Prim);
    spec.add(FieldKey::Specifier, Value::Specifier(Specifier::Def));
    spec.add(FieldKey::TypeName, Value::Token("Xform".into()));
    spec.add(FieldKey::Clips, clips(run));
    spec.add(ChildrenKey::PrimChildren, children(prims, instancers));
    add_points_prims(&mut data, prims, a, Specifier::Def, Some("Points"))?;
    if let Some(inst) = instancers {
        let top = prim_path(&sdf::Path::abs_root(), USD_ROOT_PRIM)?;
        instancer::add_prims(&mut data, &top, inst, a, true)?;
    }
    text(&data)
}

/// `usd_manifest.usda`: the attributes the clips hold (USD reads it instead
/// of opening every clip to find out).
pub(super) fn manifest_layer(
    prims: &[String],
    instancers: Option<&Instancers>,
    a: Attributes,
) -> Result<String, ExportError> {
    let mut data = sdf::Data::new();
    let root = sdf::Path::abs_root();
    data.create_spec(root.clone(), SpecType::PseudoRoot).add(
        ChildrenKey::PrimChildren,
        Value::TokenVec(vec![USD_ROOT_PRIM.into()]),
    );
    let top = prim_path(&root, USD_ROOT_PRIM)?;
    let spec = data.create_spec(top.clone(), SpecType::Prim);
    spec.add(FieldKey::Specifier, Value::Specifier(Specifier::Over));
    spec.add(ChildrenKey::PrimChildren, children(prims, instancers));
    add_points_prims(&mut data, prims, a, Specifier::Over, None)?;
    if let Some(inst) = instancers {
        instancer::add_prims(&mut data, &top, inst, a, false)?;
    }
    text(&data)
}
