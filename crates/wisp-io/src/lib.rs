//! wisp-io — the file containers every wisp crate reads or writes.
//!
//! A leaf crate (no other wisp crate): wisp-export's cache writers and
//! readers, wisp-shapes' mesh reader and wisp-scene's targets and point sets
//! share it, so each container is framed and guarded in one place.
//!
//! - [`atomic`]: write-then-rename ([`write_atomic`], [`AtomicFile`]): a
//!   file appears whole under its name or not at all.
//!
//! Nothing here panics on file content: every reader returns an [`IoError`]
//! naming the file and the problem.

#![cfg_attr(test, allow(clippy::unwrap_used))]

pub mod atomic;
mod error;

pub use atomic::{write_atomic, AtomicFile, Durability};
pub use error::IoError;
