//! `checkpoint.wisp`: what an interrupted cache needs to be continued — the
//! writer's own state (the manifest's frame entries so far, the files
//! written, each encoder's cross-frame state) and the caller's payload (the
//! solver's [`wisp_core::Simulation::checkpoint`]).
//!
//! The writer thread writes it after the frames before it are on disk
//! (`fsync`ed, with their folder), through a temporary name, an `fsync` and
//! a rename, so the file is always whole and never ahead of the frames; it
//! records the length of every file no encoder changes later, and `--resume`
//! refuses a folder where one of them is missing or another length
//! ([`verify`]). Layout: `WISPCKPT`, `u32` version, then a postcard body,
//! then the SHA-256 of everything before it.

use std::path::Path;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use wisp_io::Durability;

use crate::manifest::{Bounds, FrameEntry};
use crate::ExportError;

/// The checkpoint's file name inside the (hidden) cache folder.
pub const CHECKPOINT_FILE: &str = "checkpoint.wisp";
const MAGIC: &[u8; 8] = b"WISPCKPT";
const VERSION: u32 = 3;

/// A manifest frame entry, floats as bits (postcard and exactness).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct EntryBits {
    frame: u32,
    time: u32,
    count: u32,
    births: u32,
    deaths: u32,
    bounds: Option<[u32; 6]>,
}

impl From<&FrameEntry> for EntryBits {
    fn from(e: &FrameEntry) -> Self {
        Self {
            frame: e.frame,
            time: e.time.to_bits(),
            count: e.count,
            births: e.births,
            deaths: e.deaths,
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
            births: e.births,
            deaths: e.deaths,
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
    /// Ids of the last frame when they are not `fixed_ids` (births and
    /// deaths of the next frame are counted against them).
    pub last_ids: Vec<u32>,
    /// Names of the files the encoders reported so far.
    pub written: Vec<String>,
    /// Name and length of each of those no encoder changes after writing it
    /// (the frames of formats without cross-frame state), synced.
    pub sizes: Vec<(String, u64)>,
    /// CRC-32 of the files written whole so far (the manifest's `crc32`).
    pub crc32: Vec<(String, u32)>,
    pub files: u64,
    pub bytes: u64,
    /// Per encoder, in format order: its cross-frame state.
    pub encoder_states: Vec<Vec<u8>>,
    /// The caller's state (the solver's).
    pub payload: Vec<u8>,
}

/// Makes the files `pending` names in `dir` (each with the index of the
/// encoder that wrote it) durable before a checkpoint relies on them, then
/// the folder's entries; the length of each written by an encoder without
/// cross-frame state (an empty entry in `states`) goes into `sizes`.
///
/// # Errors
/// [`ExportError::File`] naming the file that cannot be synced.
pub(crate) fn sync_files(
    dir: &Path,
    pending: &[(String, usize)],
    states: &[Vec<u8>],
    sizes: &mut Vec<(String, u64)>,
) -> Result<(), ExportError> {
    for (name, encoder) in pending {
        let path = dir.join(name);
        let file = std::fs::File::open(&path).map_err(|e| ExportError::io(&path, e))?;
        file.sync_all().map_err(|e| ExportError::io(&path, e))?;
        if states.get(*encoder).is_some_and(Vec::is_empty) {
            let len = file
                .metadata()
                .map_err(|e| ExportError::io(&path, e))?
                .len();
            sizes.push((name.clone(), len));
        }
    }
    let folder = std::fs::File::open(dir).map_err(|e| ExportError::io(dir, e))?;
    folder.sync_all().map_err(|e| ExportError::io(dir, e))
}

/// Checks that every file the checkpoint in `dir` recorded is there with
/// its length: a frame lost or cut after the checkpoint would otherwise be
/// committed as if whole.
///
/// # Errors
/// [`ExportError::File`] (`Malformed`) naming the first file that is not.
pub(crate) fn verify(
    dir: &Path,
    sizes: &[(String, u64)],
    crc32: &[(String, u32)],
) -> Result<(), ExportError> {
    let crcs: std::collections::BTreeMap<&str, u32> =
        crc32.iter().map(|(n, c)| (n.as_str(), *c)).collect();
    for (name, want) in sizes {
        let path = dir.join(name);
        let why = match std::fs::symlink_metadata(&path) {
            // The right length: then the right bytes (a flipped bit).
            Ok(m) if m.is_file() && m.len() == *want => match crcs.get(name.as_str()) {
                None => continue,
                Some(&crc) => match file_crc32(&path) {
                    Ok(got) if got == crc => continue,
                    Ok(got) => {
                        format!("has CRC-32 {got:08x}, {crc:08x} when the checkpoint was written")
                    }
                    Err(e) => e.to_string(),
                },
            },
            Ok(m) => format!(
                "holds {} bytes, {want} when the checkpoint was written",
                m.len()
            ),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                "is missing, though written before the checkpoint".to_string()
            }
            Err(e) => e.to_string(),
        };
        return Err(ExportError::malformed(
            &path,
            format!("{why}: the interrupted run cannot be continued; run without --resume"),
        ));
    }
    Ok(())
}

/// The CRC-32 of a file's bytes, read in 1 MiB pieces.
pub(crate) fn file_crc32(path: &Path) -> std::io::Result<u32> {
    use std::io::Read;
    let mut f = std::fs::File::open(path)?;
    let mut crc = crc32fast::Hasher::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        match f.read(&mut buf)? {
            0 => return Ok(crc.finalize()),
            n => crc.update(&buf[..n]),
        }
    }
}

/// Writes `c` into `dir` atomically and durably (a hidden temporary
/// sibling, an `fsync`, then a rename; the frames before it are synced
/// first, by [`sync_files`]).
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
    wisp_io::write_atomic(&dir.join(CHECKPOINT_FILE), &bytes, Durability::Fsync)?;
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
                    births: 2,
                    deaths: 0,
                    bounds: Some(Bounds {
                        min: [-1.0, 0.3, f32::MIN_POSITIVE],
                        max: [1.0, 2.0, 3.0],
                    }),
                }),
                EntryBits::from(&FrameEntry {
                    frame: 2,
                    time: 0.2,
                    count: 0,
                    births: 0,
                    deaths: 2,
                    bounds: None,
                }),
            ],
            fixed_ids: Some(vec![0, 1]),
            last_ids: vec![],
            written: vec!["frame_0001.glb".into()],
            sizes: vec![("frame_0001.glb".into(), 1234)],
            crc32: vec![("frame_0001.glb".into(), 0xdead_beef)],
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
