//! `usd` output (docs/cache-format.md, "usd"): one stage per cache,
//! `NAME.usd` (text), whose `/wisp` prim holds one `UsdGeomPoints` per
//! particle group and takes its time samples from per-frame value clips,
//! `usd_NNNN.usdc` (USD's binary crate format).
//!
//! Why clips: a frame's clip is written as soon as the frame arrives, so
//! memory stays one frame whatever the frame count, a frame costs a copy of
//! its arrays (no text formatting of floats), and the frames are
//! independent files like every other per-frame format (checkpoints,
//! resume and merge need nothing new). Layers are written with the
//! `openusd` crate (pure Rust): no C++ USD build is needed.

mod clip;
mod props;
mod reference;
mod stage;

use std::path::Path;

use wisp_core::Frame;

use crate::encoder::{write_file, Attributes, EncoderConfig, FileInfo, FrameEncoder};
use crate::manifest::FormatEntry;
use crate::{ExportError, RunInfo};

pub use props::prim_names;
pub use reference::{write_reference_stage, ShardStage};

/// File pattern of the per-frame value clips.
pub const USD_CLIP_PATTERN: &str = "usd_%04d.usdc";
/// The clips' manifest layer: which attributes the clips hold.
pub const USD_MANIFEST: &str = "usd_manifest.usda";
/// The prim that holds the groups' `Points` prims.
pub const USD_ROOT_PRIM: &str = "wisp";

/// The stage's file name: the scene's file stem (`howdy.json` → `howdy.usd`).
pub fn stage_name(run: &RunInfo) -> String {
    let stem = Path::new(&run.scene)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .filter(|s| !s.is_empty() && !s.starts_with('.'))
        .unwrap_or_else(|| "wisp".to_string());
    format!("{stem}.usd")
}

/// The `usd` format.
#[derive(Debug)]
pub struct UsdEncoder {
    attributes: Attributes,
    run: RunInfo,
    prims: Vec<String>,
    /// The encoded clip, reused from frame to frame.
    out: Vec<u8>,
}

impl UsdEncoder {
    /// An encoder writing the attributes of `config`.
    pub fn new(config: &EncoderConfig) -> Self {
        Self {
            attributes: config.attributes,
            run: config.run.clone(),
            prims: prim_names(&config.run.groups),
            out: Vec::new(),
        }
    }
}

impl FrameEncoder for UsdEncoder {
    fn name(&self) -> &str {
        "usd"
    }

    fn manifest_entry(&self) -> FormatEntry {
        let mut e = FormatEntry::new(USD_CLIP_PATTERN);
        e.extra.insert("stage".into(), stage_name(&self.run).into());
        e.extra.insert("clip_manifest".into(), USD_MANIFEST.into());
        e
    }

    fn encode(&mut self, frame: &Frame<'_>, dir: &Path) -> Result<Vec<FileInfo>, ExportError> {
        crate::glb::check_lengths(frame)?;
        let layer = clip::clip_layer(frame, &self.run.groups, &self.prims, self.attributes)?;
        clip::write_crate(&layer, &mut self.out)?;
        let name =
            crate::manifest::expand_pattern(USD_CLIP_PATTERN, frame.number).unwrap_or_default();
        Ok(vec![write_file(dir, &name, &self.out)?])
    }

    /// The stage and the clips' manifest: both depend only on the run.
    fn finish(&mut self, dir: &Path) -> Result<Vec<FileInfo>, ExportError> {
        let manifest = stage::manifest_layer(&self.prims, self.attributes)?;
        let stage = stage::stage_layer(&self.run, &self.prims, self.attributes)?;
        Ok(vec![
            write_file(dir, USD_MANIFEST, manifest.as_bytes())?,
            write_file(dir, &stage_name(&self.run), stage.as_bytes())?,
        ])
    }
}

/// Maps the USD library's errors (anyhow) into ours.
fn usd_error(what: &str, e: impl std::fmt::Display) -> ExportError {
    ExportError::InvalidInput(format!("usd: {what}: {e}"))
}
