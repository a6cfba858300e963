//! The `state` format: every particle attribute of a frame, raw and lossless
//! (`state_%04d.bin`). Shard caches hold it so that `wisp merge` can encode
//! the merged frames with the real encoders, byte for byte as a whole run
//! would; it also suits tools that want the solver's exact numbers.
//!
//! Layout (little-endian): the 8-byte magic `WISPSTAT`, `u32` version,
//! `u32` frame number, `f32` time, `u32` particle count `n`, then `n`
//! positions (3 × f32), velocities (3 × f32), colours (4 × f32), radii (f32),
//! ids (u32) and ages (f32): 24 + 52 n bytes in version 1. Version 2 (frames
//! with orientations) adds `n` orientations (4 × f32, x y z w): 24 + 68 n.
//! Versions 3 and 4 (what this wisp writes) are 1 and 2 closed by the CRC-32
//! (IEEE) of every byte before it, so a flipped bit in a shard frame is
//! found by `wisp merge`, not merged; 1 and 2 are still read, unchecked.

use std::path::Path;

use glam::{Quat, Vec3, Vec4};
use wisp_core::Frame;

use crate::encoder::{write_file_parts, FileInfo, FrameEncoder};
use crate::manifest::FormatEntry;
use crate::ExportError;

/// The state file pattern.
pub const STATE_PATTERN: &str = "state_%04d.bin";
const MAGIC: &[u8; 8] = b"WISPSTAT";
/// Without orientations, no checksum (read only).
const VERSION: u32 = 1;
/// With orientations, no checksum (read only).
const VERSION_ORIENTED: u32 = 2;
/// Without orientations, with the CRC-32 trailer.
const VERSION_SUMMED: u32 = 3;
/// With orientations and the CRC-32 trailer.
const VERSION_ORIENTED_SUMMED: u32 = 4;
const TRAILER: usize = 4;
const HEADER: usize = 24;
const PER_PARTICLE: usize = wisp_core::Particles::FRAME_BYTES;
const PER_ORIENTATION: usize = std::mem::size_of::<Quat>();

/// The `state` format.
#[derive(Debug, Default)]
pub struct StateEncoder {
    head: Vec<u8>,
    body: Vec<u8>,
    sum: [u8; TRAILER],
}

impl StateEncoder {
    /// Encodes `frame` into `head` (the header) and `body` (the arrays).
    fn encode_parts(&mut self, frame: &Frame<'_>) -> Result<(), ExportError> {
        let n = u32::try_from(frame.len()).map_err(|_| {
            ExportError::InvalidInput(format!(
                "frame {}: too many particles for a state file",
                frame.number
            ))
        })?;
        self.head.clear();
        let oriented = !frame.orientation.is_empty();
        let version = if oriented {
            VERSION_ORIENTED_SUMMED
        } else {
            VERSION_SUMMED
        };
        self.head.extend_from_slice(MAGIC);
        self.head.extend_from_slice(&version.to_le_bytes());
        self.head.extend_from_slice(&frame.number.to_le_bytes());
        self.head.extend_from_slice(&frame.time.to_le_bytes());
        self.head.extend_from_slice(&n.to_le_bytes());
        let b = &mut self.body;
        b.clear();
        b.reserve((PER_PARTICLE + PER_ORIENTATION) * frame.len());
        let f32s = |b: &mut Vec<u8>, v: &[f32]| crate::encoder::extend_f32_le(b, v);
        f32s(b, bytemuck::cast_slice(frame.position));
        f32s(b, bytemuck::cast_slice(frame.velocity));
        f32s(b, bytemuck::cast_slice(frame.color));
        f32s(b, frame.radius);
        for id in frame.id {
            b.extend_from_slice(&id.to_le_bytes());
        }
        f32s(b, frame.age);
        f32s(b, bytemuck::cast_slice(frame.orientation));
        let mut crc = crc32fast::Hasher::new();
        crc.update(&self.head);
        crc.update(&self.body);
        self.sum = crc.finalize().to_le_bytes();
        Ok(())
    }
}

impl FrameEncoder for StateEncoder {
    fn name(&self) -> &str {
        "state"
    }

    fn manifest_entry(&self) -> FormatEntry {
        FormatEntry::new(STATE_PATTERN)
    }

    fn encode(&mut self, frame: &Frame<'_>, dir: &Path) -> Result<Vec<FileInfo>, ExportError> {
        crate::glb::check_lengths(frame)?;
        self.encode_parts(frame)?;
        let name = crate::manifest::expand_pattern(STATE_PATTERN, frame.number).unwrap_or_default();
        Ok(vec![write_file_parts(
            dir,
            &name,
            &[&self.head, &self.body, &self.sum],
        )?])
    }
}

/// One frame of a state file, owned.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StateFrame {
    /// Frame number.
    pub number: u32,
    /// Simulation time, seconds.
    pub time: f32,
    /// Positions, metres.
    pub position: Vec<Vec3>,
    /// Velocities, m/s.
    pub velocity: Vec<Vec3>,
    /// Linear RGBA colours.
    pub color: Vec<Vec4>,
    /// Radii, metres.
    pub radius: Vec<f32>,
    /// Stable ids.
    pub id: Vec<u32>,
    /// Ages, seconds.
    pub age: Vec<f32>,
    /// Orientations: empty for frames without, else one per particle.
    pub orientation: Vec<Quat>,
}

impl StateFrame {
    /// Borrowed as a [`Frame`].
    pub fn frame(&self) -> Frame<'_> {
        Frame {
            number: self.number,
            time: self.time,
            position: &self.position,
            velocity: &self.velocity,
            color: &self.color,
            radius: &self.radius,
            id: &self.id,
            age: &self.age,
            orientation: &self.orientation,
        }
    }

    /// Makes this a copy of `f`, reusing the arrays' memory.
    pub fn fill(&mut self, f: &Frame<'_>) {
        /// The simulation waits for this copy: big arrays are copied by
        /// every thread, into the memory the buffer already has.
        fn copy<T: Copy + Send + Sync>(dst: &mut Vec<T>, src: &[T]) {
            const CHUNK: usize = 1 << 14;
            if dst.len() != src.len() {
                dst.clear();
                dst.extend_from_slice(src);
            } else if src.len() < 4 * CHUNK {
                dst.copy_from_slice(src);
            } else {
                use rayon::prelude::*;
                dst.par_chunks_mut(CHUNK)
                    .zip(src.par_chunks(CHUNK))
                    .for_each(|(d, s)| d.copy_from_slice(s));
            }
        }
        self.number = f.number;
        self.time = f.time;
        copy(&mut self.position, f.position);
        copy(&mut self.velocity, f.velocity);
        copy(&mut self.color, f.color);
        copy(&mut self.radius, f.radius);
        copy(&mut self.id, f.id);
        copy(&mut self.age, f.age);
        copy(&mut self.orientation, f.orientation);
    }

    /// Empties the arrays, keeping their memory.
    pub fn clear(&mut self) {
        self.position.clear();
        self.velocity.clear();
        self.color.clear();
        self.radius.clear();
        self.id.clear();
        self.age.clear();
        self.orientation.clear();
    }
}

/// Reads a state file and appends its particles to `out` (whose number and
/// time are set from the file): merging shards is reading them in order into
/// one [`StateFrame`].
///
/// # Errors
/// [`ExportError::File`] (`Io`), or [`ExportError::File`] (`Malformed`) naming the file when the
/// magic, version or size is wrong, or when the file's orientations (or
/// their absence) differ from those of the files already in `out`.
pub fn append_state_frame(path: &Path, out: &mut StateFrame) -> Result<(), ExportError> {
    let bytes = std::fs::read(path).map_err(|e| ExportError::io(path, e))?;
    let bad = |m: String| ExportError::malformed(path, m);
    if bytes.len() < HEADER || &bytes[..8] != MAGIC {
        return Err(bad("not a wisp state file (no WISPSTAT header)".into()));
    }
    let u32_at =
        |o: usize| u32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]);
    let version = u32_at(8);
    let (oriented, trailer) = match version {
        VERSION => (false, 0),
        VERSION_ORIENTED => (true, 0),
        VERSION_SUMMED => (false, TRAILER),
        VERSION_ORIENTED_SUMMED => (true, TRAILER),
        _ => {
            return Err(bad(format!(
                "state format version {version}; this wisp reads versions \
                 {VERSION} to {VERSION_ORIENTED_SUMMED}"
            )))
        }
    };
    if !out.position.is_empty() && oriented == out.orientation.is_empty() {
        return Err(bad(
            "orientations in some shards' frames and not in others'".into(),
        ));
    }
    let n = u32_at(20) as usize;
    let per = PER_PARTICLE + if oriented { PER_ORIENTATION } else { 0 };
    let want = n
        .checked_mul(per)
        .and_then(|b| b.checked_add(HEADER + trailer));
    if want != Some(bytes.len()) {
        return Err(bad(format!(
            "{} bytes, but a state file of {n} particles has {}",
            bytes.len(),
            want.map_or_else(|| "more".to_string(), |w| w.to_string())
        )));
    }
    if trailer > 0 {
        let (content, sum) = bytes.split_at(bytes.len() - TRAILER);
        if crc32fast::hash(content).to_le_bytes() != sum {
            return Err(bad(
                "damaged: its CRC-32 does not match its bytes (a flipped bit?)".into(),
            ));
        }
    }
    out.number = u32_at(12);
    out.time = f32::from_bits(u32_at(16));
    let mut at = HEADER;
    let mut f32s = |count: usize| -> Vec<f32> {
        let v = bytes[at..at + 4 * count]
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        at += 4 * count;
        v
    };
    let pos = f32s(3 * n);
    let vel = f32s(3 * n);
    let col = f32s(4 * n);
    let rad = f32s(n);
    let ids = f32s(n);
    let age = f32s(n);
    out.position
        .extend(pos.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])));
    out.velocity
        .extend(vel.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])));
    out.color.extend(
        col.chunks_exact(4)
            .map(|c| Vec4::new(c[0], c[1], c[2], c[3])),
    );
    out.radius.extend_from_slice(&rad);
    out.id.extend(ids.iter().map(|x| x.to_bits()));
    out.age.extend_from_slice(&age);
    if oriented {
        let q = f32s(4 * n);
        out.orientation
            .extend(q.chunks_exact(4).map(Quat::from_slice));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn state_round_trips_every_bit() {
        let dir = tempfile::tempdir().unwrap();
        let position = [Vec3::new(1.5, -2.0, f32::MIN_POSITIVE), Vec3::splat(1e30)];
        let velocity = [Vec3::X, Vec3::new(-0.0, 3.25, 7.0)];
        let color = [Vec4::new(0.1, 0.2, 0.3, 0.4), Vec4::ONE];
        let frame = Frame {
            number: 7,
            time: 0.25,
            position: &position,
            velocity: &velocity,
            color: &color,
            radius: &[0.01, 0.02],
            id: &[3, u32::MAX],
            age: &[0.5, 0.75],
            orientation: &[],
        };
        let mut enc = StateEncoder::default();
        let files = enc.encode(&frame, dir.path()).unwrap();
        assert_eq!(files[0].bytes, (HEADER + 2 * PER_PARTICLE + TRAILER) as u64);
        let mut back = StateFrame::default();
        append_state_frame(&files[0].path, &mut back).unwrap();
        assert_eq!((back.number, back.time), (7, 0.25));
        assert_eq!(back.position, position);
        assert_eq!(back.velocity, velocity);
        assert_eq!(back.color, color);
        assert_eq!(back.radius, [0.01, 0.02]);
        assert_eq!(back.age, [0.5, 0.75]);
        // Appending a second file concatenates.
        append_state_frame(&files[0].path, &mut back).unwrap();
        assert_eq!(back.id, vec![3, u32::MAX, 3, u32::MAX]);
    }

    #[test]
    fn truncated_or_foreign_files_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("state_0001.bin");
        let mut enc = StateEncoder::default();
        let frame = Frame {
            number: 1,
            time: 0.0,
            position: &[Vec3::ZERO],
            velocity: &[Vec3::ZERO],
            color: &[Vec4::ONE],
            radius: &[0.0],
            id: &[0],
            age: &[0.0],
            orientation: &[],
        };
        enc.encode(&frame, dir.path()).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() - 1]).unwrap();
        let e = append_state_frame(&p, &mut StateFrame::default()).unwrap_err();
        assert!(e.to_string().contains("state_0001.bin"), "{e}");
        std::fs::write(&p, b"glTF....................").unwrap();
        assert!(append_state_frame(&p, &mut StateFrame::default()).is_err());
        let mut big = bytes.clone();
        big[20..24].copy_from_slice(&u32::MAX.to_le_bytes());
        std::fs::write(&p, &big).unwrap();
        assert!(append_state_frame(&p, &mut StateFrame::default()).is_err());
        // One flipped bit anywhere, header or body, is found by the CRC.
        for at in [12, HEADER + 5, bytes.len() - TRAILER - 1] {
            let mut flipped = bytes.clone();
            flipped[at] ^= 0x10;
            std::fs::write(&p, &flipped).unwrap();
            let e = append_state_frame(&p, &mut StateFrame::default()).unwrap_err();
            assert!(e.to_string().contains("state_0001.bin"), "{e}");
            assert!(e.to_string().contains("CRC-32 does not match"), "{e}");
        }
        // A frame of version 1 (no trailer) is still read.
        let mut old = bytes[..bytes.len() - TRAILER].to_vec();
        old[8..12].copy_from_slice(&VERSION.to_le_bytes());
        std::fs::write(&p, &old).unwrap();
        let mut back = StateFrame::default();
        append_state_frame(&p, &mut back).unwrap();
        assert_eq!(back.position, [Vec3::ZERO]);
    }
}
