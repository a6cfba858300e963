//! The CLI's end-to-end tests, one test binary (it builds in about half the
//! CPU time of one binary per file): each module drives the `wisp` binary
//! (`CARGO_BIN_EXE_wisp`) on the samples, sharing the helpers of [`common`].
#![allow(clippy::unwrap_used)]

mod common;
mod docs_commands;

mod bad_scenes;
mod farm;
mod instances;
mod interrupt;
mod life;
mod limits;
mod meshes;
mod messages;
mod motion;
mod preview;
mod render;
mod replace;
mod resume;
mod run_cache;
mod shapes_e2e;
mod shard;
mod usd;
mod vdb;
mod view;
mod warnings;
mod watch;
