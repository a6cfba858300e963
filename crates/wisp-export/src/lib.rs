//! wisp-export — the wisp cache: writers, readers and target point sets.
//!
//! The cache layout is specified in `docs/cache-format.md`. This crate:
//!
//! - writes caches: [`CacheWriter`] is the [`wisp_core::FrameSink`] that
//!   encodes frames on a background thread into a hidden folder, writes
//!   `manifest.json` last and moves the folder into place;
//! - defines the encoder interface: a [`FrameEncoder`] per format, made by
//!   name from an [`EncoderRegistry`] (built in: [`GlbEncoder`] `glb`,
//!   [`PlyEncoder`] `ply`, [`pc2::Pc2Encoder`] `pc2`, [`pov::PovEncoder`]
//!   `pov` / `pov-blob` / `pov-smoke`, [`usd::UsdEncoder`] `usd` (a USD stage
//!   with per-frame value clips), and `vdb` with the `vdb` cargo feature:
//!   OpenVDB points and density through `wisp-vdb-sys`);
//! - reads caches back: [`read_manifest`], [`read_glb_frame`], [`read_ply_frame`]
//!   into [`FrameData`];
//! - reads target point sets: [`read_points`] (PLY, glb, gltf);
//! - re-encodes a cache into other formats ([`convert_cache`]);
//! - merges the shard caches of one run ([`merge_shards`], `shard.json` in
//!   [`shard`]) into the cache the whole run would have written.
//!
//! Nothing here panics on file content: every reader returns an
//! [`ExportError`] naming the file and the problem.
//!
//! ```
//! use wisp_core::{Frame, FrameSink, Vec3, Vec4};
//! use wisp_export::{manifest::Group, read_glb_frame, read_manifest, Attributes, CacheWriter, RunInfo};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
//! let tmp = tempfile::tempdir()?;
//! let dir = tmp.path().join("howdy");
//! let run = RunInfo {
//!     scene: "howdy.json".into(),
//!     scene_hash: "sha256:…".into(),
//!     seed: 42,
//!     fps: 24.0,
//!     substeps: 4,
//!     frame_start: 1,
//!     frame_end: 2,
//!     groups: vec![Group { name: "smoke".into(), first: 0, count: 2 }],
//!     wisp_version: "0.1.0".into(),
//!     target_bounds: None,
//!     floor: None,
//! };
//! let mut sink = CacheWriter::new(&dir, &["glb", "ply"], Attributes::default(), run)?;
//! let position = [Vec3::ZERO, Vec3::Y];
//! for number in 1..=2 {
//!     sink.write_frame(&Frame {
//!         number,
//!         time: (number - 1) as f32 / 24.0,
//!         position: &position,
//!         velocity: &[Vec3::ZERO; 2],
//!         color: &[Vec4::ONE; 2],
//!         radius: &[0.01; 2],
//!         id: &[0, 1],
//!         age: &[0.0; 2],
//!         orientation: &[],
//!     })?;
//! }
//! sink.finish()?; // manifest.json last, then the folder is renamed into place
//!
//! let manifest = read_manifest(&dir)?;
//! assert_eq!(manifest.frames.len(), 2);
//! let frame = read_glb_frame(&dir.join("frame_0002.glb"))?;
//! assert_eq!(frame.positions, position);
//! assert_eq!(frame.ids, Some(vec![0, 1]));
//! # Ok(())
//! # }
//! ```

#![cfg_attr(test, allow(clippy::unwrap_used))]

mod checkpoint;
pub mod convert;
mod encoder;
mod error;
mod files;
mod frame_data;
pub mod glb;
mod instance;
pub mod manifest;
pub mod merge;
pub mod pc2;
pub mod ply;
pub mod points;
pub mod pov;
mod replace;
pub mod shard;
pub mod state;
pub mod usd;
pub mod vdb;
mod writer;

pub use checkpoint::CHECKPOINT_FILE;
pub use convert::{convert_cache, ConvertError, ConvertSummary};
pub use encoder::{
    Attributes, EncoderConfig, EncoderFactory, EncoderRegistry, FileInfo, FrameEncoder, IdEncoding,
    RunInfo, F32_EXACT_IDS,
};
pub use error::{ExportError, IoError};
pub use frame_data::FrameData;
pub use glb::{read_glb_frame, GlbEncoder};
pub use instance::InstanceMesh;
pub use manifest::{read_manifest, KeyframeEntry, Manifest};
pub use merge::{merge_shards, reference_shards, MergeError, ReferenceSummary, ShardSet};
pub use ply::{read_ply_frame, PlyEncoder};
pub use points::read_points;
pub use replace::check_not_input;
pub use writer::{CacheSummary, CacheWriter, Resumed, WriterOptions};
