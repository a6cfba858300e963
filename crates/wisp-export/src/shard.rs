//! `shard.json`: what a shard cache (`wisp run --shard I/N`) says about
//! itself, so that [`crate::merge`] can put the shards of one run together.
//!
//! A shard cache is an ordinary cache folder whose frames are in the
//! lossless `state` format ([`crate::state`]) and which holds `shard.json`:
//! which shard it is, the run it belongs to, the formats the merged cache is
//! to have, and the keyframe statistics' raw sums over its particles.

use std::path::Path;

use serde::{Deserialize, Serialize};
use wisp_core::KeyframeStats;

use crate::RunInfo;

/// The name of a shard cache's description file.
pub const SHARD_FILE: &str = "shard.json";
/// Version of `shard.json`.
pub const SHARD_VERSION: u32 = 1;

/// `shard.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShardInfo {
    /// Version of this file's layout.
    pub wisp_shard: u32,
    /// Which shard, 0-based.
    pub index: u32,
    /// Of how many.
    pub count: u32,
    /// Particles in the whole run.
    pub particles: u64,
    /// The particle index range this shard holds, `first..end`.
    pub first: u64,
    /// See `first`.
    pub end: u64,
    /// Formats of the merged cache.
    pub formats: Vec<String>,
    /// Optional attributes of the merged cache (`output.attributes`).
    pub attributes: Vec<String>,
    /// The run, as the merged manifest records it.
    pub run: RunInfo,
    /// Per keyframe statistics with their sums over this shard's particles.
    pub keyframes: Vec<KeyframeStats>,
    /// The mesh of the run's instanced glb frames (`output.instance`), so
    /// that the merged cache draws the same instances.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub instance: Option<crate::InstanceMesh>,
}

impl ShardInfo {
    /// The file's bytes as written into a shard cache (pretty JSON).
    pub fn to_json(&self) -> Result<Vec<u8>, serde_json::Error> {
        serde_json::to_vec_pretty(self)
    }

    /// Reads and checks `shard.json` of shard cache `dir`.
    ///
    /// # Errors
    /// A one-line message naming the folder or file: not a shard cache, not
    /// readable, not valid, or another [`SHARD_VERSION`].
    pub fn read(dir: &Path) -> Result<Self, String> {
        let path = dir.join(SHARD_FILE);
        let bytes = std::fs::read(&path).map_err(|e| {
            if e.kind() == std::io::ErrorKind::NotFound {
                format!(
                    "{}: not a shard cache (no {SHARD_FILE}; make one with wisp run --shard I/N)",
                    dir.display()
                )
            } else {
                format!("{}: {e}", path.display())
            }
        })?;
        let info: ShardInfo =
            serde_json::from_slice(&bytes).map_err(|e| format!("{}: {e}", path.display()))?;
        if info.wisp_shard != SHARD_VERSION {
            return Err(format!(
                "{}: shard format version {}; this wisp reads version {SHARD_VERSION}",
                path.display(),
                info.wisp_shard
            ));
        }
        Ok(info)
    }
}
