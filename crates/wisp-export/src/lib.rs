//! wisp-export — the wisp cache: writers, readers and target point sets.
//!
//! - [`read_points`]: the points of a PLY or glTF file, used as keyframe targets.
//!
//! The cache layout is specified in `docs/cache-format.md`.

mod error;
mod gltf_read;
mod ply_read;
pub mod points;

pub use error::ExportError;
pub use points::read_points;
