//! wisp-export — the wisp cache: writers, readers and target point sets.
//!
//! The cache layout is specified in `docs/cache-format.md`. This crate:
//!
//! - writes caches: [`CacheWriter`] is the [`wisp_core::FrameSink`] that
//!   encodes frames on a background thread into a hidden folder, writes
//!   `manifest.json` last and moves the folder into place;
//! - defines the encoder interface: a [`FrameEncoder`] per format, made by
//!   name from an [`EncoderRegistry`] (built in: [`GlbEncoder`] `glb`,
//!   [`PlyEncoder`] `ply`);
//! - reads caches back: [`read_manifest`], [`read_glb_frame`], [`read_ply_frame`]
//!   into [`FrameData`];
//! - reads target point sets: [`read_points`] (PLY, glb, gltf).
//!
//! Nothing here panics on file content: every reader returns an
//! [`ExportError`] naming the file and the problem.

mod encoder;
mod error;
mod frame_data;
pub mod glb;
mod gltf_read;
pub mod manifest;
pub mod ply;
mod ply_read;
pub mod points;
mod writer;

pub use encoder::{
    Attributes, EncoderConfig, EncoderFactory, EncoderRegistry, FileInfo, FrameEncoder, IdEncoding,
    RunInfo, F32_EXACT_IDS,
};
pub use error::ExportError;
pub use frame_data::FrameData;
pub use glb::{read_glb_frame, GlbEncoder};
pub use manifest::{read_manifest, Manifest};
pub use ply::{read_ply_frame, PlyEncoder};
pub use points::read_points;
pub use writer::{CacheSummary, CacheWriter, WriterOptions};
