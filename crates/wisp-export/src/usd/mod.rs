//! `usd` output (docs/cache-format.md, "usd"): one stage per cache,
//! `NAME.usd` (text), whose `/wisp` prim holds one `UsdGeomPoints` per
//! particle group (and, with orientations or an instance mesh, one
//! `UsdGeomPointInstancer` per group, `instancer.rs`) and takes its time
//! samples from per-frame value clips, `usd_NNNN.usdc` (USD's binary crate
//! format).
//!
//! Why clips: a frame's clip is written as soon as the frame arrives, so
//! memory stays one frame whatever the frame count, a frame costs a copy of
//! its arrays (no text formatting of floats), and the frames are
//! independent files like every other per-frame format (checkpoints,
//! resume and merge need nothing new). Layers are written with the
//! `openusd` crate (pure Rust): no C++ USD build is needed.

mod clip;
mod instancer;
mod props;
mod reference;
mod stage;

use std::path::Path;
use std::thread::JoinHandle;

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

/// A clip being written on its own thread: its buffer comes back for reuse.
type PendingWrite = JoinHandle<Result<Vec<u8>, ExportError>>;

/// The `usd` format.
///
/// A frame's clip file is written on a thread of its own while the next
/// frame's clip is encoded (the file write and the encoding take about as
/// long each); at most one write is in flight, and it is waited for before
/// the next one starts, before a checkpoint ([`FrameEncoder::save_state`])
/// and in [`FrameEncoder::finish`], so its error fails the run as any other.
#[derive(Debug)]
pub struct UsdEncoder {
    attributes: Attributes,
    run: RunInfo,
    prims: Vec<String>,
    /// The groups' point instancers, when the cache has orientations or an
    /// instance mesh.
    instancers: Option<instancer::Instancers>,
    /// The write in flight, if any.
    pending: Option<PendingWrite>,
    /// The encoded clip's buffer when no write holds it.
    spare: Vec<u8>,
}

impl UsdEncoder {
    /// An encoder writing the attributes of `config`; with `orientation`
    /// among them or an instance mesh, point instancers too (of the quad
    /// without a mesh).
    pub fn new(config: &EncoderConfig) -> Self {
        let prims = prim_names(&config.run.groups);
        let instancers = (config.attributes.orientation || config.instance.is_some()).then(|| {
            let mesh = config
                .instance
                .clone()
                .unwrap_or_else(|| std::sync::Arc::new(crate::InstanceMesh::quad(1.0)));
            instancer::Instancers::new(&prims, mesh)
        });
        Self {
            attributes: config.attributes,
            run: config.run.clone(),
            instancers,
            prims,
            pending: None,
            spare: Vec::new(),
        }
    }

    /// Waits for the write in flight; returns its buffer (or the spare one).
    fn wait(&mut self) -> Result<Vec<u8>, ExportError> {
        match self.pending.take() {
            None => Ok(std::mem::take(&mut self.spare)),
            Some(h) => h
                .join()
                .map_err(|_| ExportError::WriterStopped("the usd clip writer panicked".into()))?,
        }
    }
}

impl Drop for UsdEncoder {
    /// A failed run drops its encoders: the write in flight ends first.
    fn drop(&mut self) {
        if let Some(h) = self.pending.take() {
            let _ = h.join();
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
        let layer = clip::clip_layer(
            frame,
            &self.run.groups,
            &self.prims,
            self.instancers.as_ref(),
            self.attributes,
        )?;
        let mut buf = self.wait()?;
        clip::write_crate(layer, &mut buf)?;
        let name =
            crate::manifest::expand_pattern(USD_CLIP_PATTERN, frame.number).unwrap_or_default();
        let info = FileInfo {
            path: dir.join(&name),
            bytes: buf.len() as u64,
            crc32: Some(crc32fast::hash(&buf)),
        };
        let dir = dir.to_path_buf();
        self.pending = Some(std::thread::spawn(move || {
            write_file(&dir, &name, &buf)?;
            Ok(buf)
        }));
        Ok(vec![info])
    }

    /// No state crosses frames; the write in flight is finished first.
    fn save_state(&mut self) -> Result<Vec<u8>, ExportError> {
        self.spare = self.wait()?;
        Ok(Vec::new())
    }

    /// The stage and the clips' manifest: both depend only on the run.
    fn finish(&mut self, dir: &Path) -> Result<Vec<FileInfo>, ExportError> {
        self.spare = self.wait()?;
        let inst = self.instancers.as_ref();
        let manifest = stage::manifest_layer(&self.prims, inst, self.attributes)?;
        let stage = stage::stage_layer(&self.run, &self.prims, inst, self.attributes)?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::manifest::Group;
    use glam::{Vec3, Vec4};

    fn config() -> EncoderConfig {
        EncoderConfig {
            attributes: Attributes::default(),
            id_encoding: crate::IdEncoding::F32,
            instance: None,
            run: RunInfo {
                scene: "shots/howdy.json".into(),
                scene_hash: "sha256:0".into(),
                seed: 1,
                fps: 24.0,
                substeps: 1,
                frame_start: 1,
                frame_end: 2,
                groups: vec![Group {
                    name: "smoke".into(),
                    first: 0,
                    count: 2,
                }],
                wisp_version: "0.1.0".into(),
                target_bounds: None,
                floor: None,
            },
        }
    }

    fn frame(number: u32) -> Frame<'static> {
        Frame {
            number,
            time: 0.0,
            position: &[Vec3::ZERO, Vec3::Y],
            velocity: &[Vec3::ZERO; 2],
            color: &[Vec4::ONE; 2],
            radius: &[0.1; 2],
            id: &[0, 1],
            age: &[0.0; 2],
            orientation: &[],
        }
    }

    #[test]
    fn the_stage_is_named_after_the_scene() {
        assert_eq!(stage_name(&config().run), "howdy.usd");
    }

    #[test]
    fn a_failed_clip_write_fails_the_next_call() {
        let tmp = tempfile::tempdir().unwrap();
        let gone = tmp.path().join("gone");
        let mut e = UsdEncoder::new(&config());
        // The write happens on its own thread: its error comes with the next call.
        let files = e.encode(&frame(1), &gone).unwrap();
        assert_eq!(files[0].path, gone.join("usd_0001.usdc"));
        assert!(e.finish(&gone).is_err());
        let mut e = UsdEncoder::new(&config());
        e.encode(&frame(1), tmp.path()).unwrap();
        e.encode(&frame(2), tmp.path()).unwrap();
        let written = e.finish(tmp.path()).unwrap();
        assert!(tmp.path().join("usd_0002.usdc").is_file());
        assert_eq!(written.len(), 2);
        assert!(tmp.path().join("howdy.usd").is_file());
    }
}
