//! `checkpoint.wisp`: what an interrupted cache needs to be continued — the
//! writer's own state (the manifest's frame entries so far, the files
//! written, each encoder's cross-frame state) and the caller's payload (the
//! solver's [`wisp_core::Simulation::checkpoint`]).
//!
//! The writer thread writes it after the frames before it are on disk,
//! through a temporary name and a rename, so the file is always whole and
//! never ahead of the frames. Layout: `WISPCKPT`, `u32` version, then a
//! postcard body, then the SHA-256 of everything before it.

use std::path::Path;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use wisp_io::Durability;

use crate::manifest::{Bounds, FrameEntry};
use crate::ExportError;

/// The checkpoint's file name inside the (hidden) cache folder.
pub const CHECKPOINT_FILE: &str = "checkpoint.wisp";
const MAGIC: &[u8; 8] = b"WISPCKPT";
const VERSION: u32 = 1;

/// A manifest frame entry, floats as bits (postcard and exactness).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct EntryBits {
    frame: u32,
    time: u32,
    count: u32,
    bounds: Option<[u32; 6]>,
}

impl From<&FrameEntry> for EntryBits {
    fn from(e: &FrameEntry) -> Self {
        Self {
            frame: e.frame,
            time: e.time.to_bits(),
            count: e.count,
            bounds: e.bounds.map(|b| {
                let [a, c, d] = b.min.map(f32::to_bits);
                let [x, y, z] = b.max.map(f32::to_bits);
                [a, c, d, x, y, z]
            }),
        }
    }
}

impl From<&EntryBits> for FrameEntry {
    fn from(e: &EntryBits) -> Self {
        Self {
            frame: e.frame,
            time: f32::from_bits(e.time),
            count: e.count,
            bounds: e.bounds.map(|b| Bounds {
                min: [b[0], b[1], b[2]].map(f32::from_bits),
                max: [b[3], b[4], b[5]].map(f32::from_bits),
            }),
        }
    }
}

/// Everything in a checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct Checkpoint {
    /// What the cache is: formats in order, attributes, id encoding and run,
    /// in words; a resumed writer must be configured identically.
    pub fingerprint: String,
    pub frames: Vec<EntryBits>,
    pub fixed_ids: Option<Vec<u32>>,
    /// Names of the files the encoders reported so far.
    pub written: Vec<String>,
    pub files: u64,
    pub bytes: u64,
    /// Per encoder, in format order: its cross-frame state.
    pub encoder_states: Vec<Vec<u8>>,
    /// The caller's state (the solver's).
    pub payload: Vec<u8>,
}

/// Writes `c` into `dir` atomically (a hidden temporary sibling, then a
/// rename; no `fsync`: the frames before it are not synced either).
pub(crate) fn write(dir: &Path, c: &Checkpoint) -> Result<(), ExportError> {
    let body = postcard::to_stdvec(c).map_err(|e| {
        ExportError::WriterStopped(format!("the checkpoint could not be encoded: {e}"))
    })?;
    let mut bytes = Vec::with_capacity(body.len() + 44);
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&VERSION.to_le_bytes());
    bytes.extend_from_slice(&body);
    let digest = Sha256::digest(&bytes);
    bytes.extend_from_slice(&digest);
    wisp_io::write_atomic(&dir.join(CHECKPOINT_FILE), &bytes, Durability::Rename)?;
    Ok(())
}

/// Reads and verifies `dir`'s checkpoint.
pub(crate) fn read(dir: &Path) -> Result<Checkpoint, ExportError> {
    let path = dir.join(CHECKPOINT_FILE);
    let bytes = std::fs::read(&path).map_err(|e| ExportError::io(&path, e))?;
    let bad = |m: &str| ExportError::malformed(&path, m);
    if bytes.len() < 12 + 32 || &bytes[..8] != MAGIC {
        return Err(bad("not a wisp checkpoint"));
    }
    let (content, digest) = bytes.split_at(bytes.len() - 32);
    if Sha256::digest(content).as_slice() != digest {
        return Err(bad("damaged (checksum mismatch)"));
    }
    let version = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
    if version != VERSION {
        return Err(bad(&format!(
            "checkpoint version {version}; this wisp reads version {VERSION}"
        )));
    }
    postcard::from_bytes(&content[12..]).map_err(|e| bad(&format!("unreadable: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Checkpoint {
        Checkpoint {
            fingerprint: "glb".into(),
            frames: vec![
                EntryBits::from(&FrameEntry {
                    frame: 1,
                    time: 0.1,
                    count: 2,
                    bounds: Some(Bounds {
                        min: [-1.0, 0.3, f32::MIN_POSITIVE],
                        max: [1.0, 2.0, 3.0],
                    }),
                }),
                EntryBits::from(&FrameEntry {
                    frame: 2,
                    time: 0.2,
                    count: 0,
                    bounds: None,
                }),
            ],
            fixed_ids: Some(vec![0, 1]),
            written: vec!["frame_0001.glb".into()],
            files: 1,
            bytes: 10,
            encoder_states: vec![vec![], vec![1, 2, 3]],
            payload: vec![9; 100],
        }
    }

    #[test]
    fn checkpoints_round_trip_and_damage_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let c = sample();
        write(dir.path(), &c).unwrap();
        assert_eq!(read(dir.path()).unwrap(), c);
        assert_eq!(FrameEntry::from(&c.frames[0]).time, 0.1);
        let path = dir.path().join(CHECKPOINT_FILE);
        let mut bytes = std::fs::read(&path).unwrap();
        bytes[40] ^= 1;
        std::fs::write(&path, &bytes).unwrap();
        let e = read(dir.path()).unwrap_err().to_string();
        assert!(e.contains("checksum") && e.contains(CHECKPOINT_FILE), "{e}");
        std::fs::write(&path, &bytes[..20]).unwrap();
        assert!(read(dir.path()).is_err());
    }
}
