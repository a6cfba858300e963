//! The referencing stage of a sharded run (`wisp merge --format usd`): a
//! small text stage whose `/wisp/shard_I` prims reference each shard's own
//! stage, so a DCC reads the whole shot without a copy of its points.

use std::path::Path;

use openusd::sdf::{
    self, ChildrenKey, FieldKey, LayerOffset, Reference, ReferenceListOp, SpecType, Specifier,
    Value,
};
use openusd::usda::TextWriter;

use super::clip::prim_path;
use super::stage::stage_metadata;
use super::{usd_error, USD_ROOT_PRIM};
use crate::{ExportError, RunInfo};

/// One shard's stage, as the referencing stage names it.
#[derive(Debug, Clone)]
pub struct ShardStage {
    /// The shard's index (its prim is `/wisp/shard_INDEX`).
    pub index: u32,
    /// The shard stage's path relative to the referencing stage's folder.
    pub asset: String,
}

/// Writes the referencing stage of `run`'s shards to `path` (write then
/// rename: never half-written).
pub fn write_reference_stage(
    path: &Path,
    run: &RunInfo,
    shards: &[ShardStage],
) -> Result<u64, ExportError> {
    let mut data = sdf::Data::new();
    let doc = format!(
        "wisp {} particle cache of {} (seed {}), {} shards referenced",
        run.wisp_version,
        run.scene,
        run.seed,
        shards.len()
    );
    stage_metadata(&mut data, run, doc);
    let top = prim_path(&sdf::Path::abs_root(), USD_ROOT_PRIM)?;
    let names: Vec<String> = shards
        .iter()
        .map(|s| format!("shard_{}", s.index))
        .collect();
    let spec = data.create_spec(top.clone(), SpecType::Prim);
    spec.add(FieldKey::Specifier, Value::Specifier(Specifier::Def));
    spec.add(FieldKey::TypeName, Value::Token("Xform".into()));
    let children = names.iter().map(|n| n.as_str().into()).collect();
    spec.add(ChildrenKey::PrimChildren, Value::TokenVec(children));
    let root_prim = prim_path(&sdf::Path::abs_root(), USD_ROOT_PRIM)?;
    for (s, name) in shards.iter().zip(&names) {
        let spec = data.create_spec(prim_path(&top, name)?, SpecType::Prim);
        spec.add(FieldKey::Specifier, Value::Specifier(Specifier::Def));
        spec.add(FieldKey::TypeName, Value::Token("Xform".into()));
        let reference = Reference {
            asset_path: s.asset.clone(),
            prim_path: root_prim.clone(),
            layer_offset: LayerOffset::default(),
            custom_data: Default::default(),
        };
        let refs = ReferenceListOp {
            prepended_items: vec![reference],
            ..Default::default()
        };
        spec.add(FieldKey::References, Value::ReferenceListOp(refs));
    }
    let text = TextWriter::write_to_string(&data).map_err(|e| usd_error("writing the stage", e))?;
    wisp_io::write_atomic(path, text.as_bytes(), wisp_io::Durability::Fsync)?;
    Ok(text.len() as u64)
}
