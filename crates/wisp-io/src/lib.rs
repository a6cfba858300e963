//! wisp-io — the file containers every wisp crate reads or writes.
//!
//! A leaf crate (no other wisp crate): wisp-export's cache writers and
//! readers, wisp-shapes' mesh reader and wisp-scene's targets and point sets
//! share it, so each container is framed and guarded in one place.
//!
//! - [`atomic`]: write-then-rename ([`write_atomic`], [`AtomicFile`]): a
//!   file appears whole under its name or not at all.
//! - [`glb`]: the GLB container's framing, lengths checked ([`glb::write_head`],
//!   [`glb::glb_bytes`]).
//! - [`gltf_read`]: glTF and GLB read defensively: the guard against inputs
//!   the `gltf` crate panics on ([`gltf_read::check_gltf_bytes`]), checked
//!   accessor reads, and one node walk bounded by the node count
//!   ([`gltf_read::walk_nodes`]), used by the cache reader and the mesh reader.
//! - [`ply_read`]: a defensive PLY parser (ascii, binary either endian).
//! - [`ply_mesh`]: PLY meshes ([`ply_mesh::read_ply_mesh`]: vertices and
//!   faces, polygons fanned into triangles).
//! - [`points`]: target point sets ([`read_points`]: PLY, glb, gltf).
//!
//! Nothing here panics on file content: every reader returns an [`IoError`]
//! naming the file and the problem.

#![cfg_attr(test, allow(clippy::unwrap_used))]

pub mod atomic;
mod error;
pub mod glb;
pub mod gltf_read;
pub mod input;
pub mod ply_mesh;
pub mod ply_read;
pub mod points;
#[doc(hidden)]
pub mod testing;

pub use atomic::{write_atomic, AtomicFile, Durability};
pub use error::IoError;
pub use points::read_points;
