//! PC2 point caches for fixed-count runs: what Blender's
//! Mesh Cache modifier (and 3ds Max / Maya point-cache tools) read onto a
//! mesh with one vertex per particle.
//!
//! Layout, all little-endian: `"POINTCACHE2\0"`, i32 version 1, i32 point
//! count, f32 start frame, f32 sampling (frames per sample, 1), i32 sample
//! count, then per sample `points × 3` f32 positions. Positions are wisp's
//! (metres, +Y up); in Blender set the modifier's Up axis to +Y and Forward
//! axis to −Z to get Blender's +Z up. The start is the first frame's number
//! (1 for a whole run); Blender's modifier in Frame mode needs its
//! `frame_start` set to match.
//!
//! One file for the whole run, `particles_from_0001.pc2`, named after its
//! first frame (a shard of a run starting at frame 49 writes
//! `particles_from_0049.pc2`); the manifest entry says `"single_file": true`.
//! It is streamed: the header is written with the first frame and its sample
//! count patched in `finish`.

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use wisp_core::Frame;

use crate::encoder::{extend_f32_le, EncoderConfig, FileInfo, FrameEncoder};
use crate::manifest::FormatEntry;
use crate::ExportError;

/// File pattern of the `pc2` format: `%04d` is the first frame of the file.
pub const PC2_PATTERN: &str = "particles_from_%04d.pc2";

/// The PC2 signature.
pub const PC2_MAGIC: &[u8; 12] = b"POINTCACHE2\0";

/// Byte offset of the sample count in the header.
const SAMPLES_OFFSET: u64 = 28;

/// Header size in bytes.
pub const PC2_HEADER_LEN: usize = 32;

/// The header of a PC2 file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pc2Header {
    /// Points per sample.
    pub points: u32,
    /// Frame of the first sample.
    pub start: f32,
    /// Frames between samples.
    pub sampling: f32,
    /// Number of samples.
    pub samples: u32,
}

impl Pc2Header {
    /// The 32 header bytes.
    pub fn to_bytes(&self) -> [u8; PC2_HEADER_LEN] {
        let mut b = [0u8; PC2_HEADER_LEN];
        b[..12].copy_from_slice(PC2_MAGIC);
        b[12..16].copy_from_slice(&1i32.to_le_bytes());
        b[16..20].copy_from_slice(&(self.points as i32).to_le_bytes());
        b[20..24].copy_from_slice(&self.start.to_le_bytes());
        b[24..28].copy_from_slice(&self.sampling.to_le_bytes());
        b[28..32].copy_from_slice(&(self.samples as i32).to_le_bytes());
        b
    }

    /// Parses a header; `None` unless it starts with the PC2 signature and
    /// version 1 and has non-negative counts.
    pub fn parse(b: &[u8]) -> Option<Self> {
        if b.len() < PC2_HEADER_LEN || &b[..12] != PC2_MAGIC {
            return None;
        }
        let i32_at = |o: usize| i32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
        let f32_at = |o: usize| f32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
        if i32_at(12) != 1 {
            return None;
        }
        Some(Self {
            points: u32::try_from(i32_at(16)).ok()?,
            start: f32_at(20),
            sampling: f32_at(24),
            samples: u32::try_from(i32_at(28)).ok()?,
        })
    }
}

/// Writes one PC2 file for the run.
#[derive(Debug)]
pub struct Pc2Encoder {
    out: Option<(PathBuf, BufWriter<File>)>,
    /// Ids of the first frame: every later frame must repeat them.
    ids: Vec<u32>,
    first_frame: u32,
    samples: u32,
    scratch: Vec<u8>,
}

impl Pc2Encoder {
    /// A PC2 encoder; the cache's first frame number is the file's start.
    pub fn new(config: &EncoderConfig) -> Self {
        Self {
            out: None,
            ids: Vec::new(),
            first_frame: config.run.frame_start,
            samples: 0,
            scratch: Vec::new(),
        }
    }

    fn open(&mut self, dir: &Path, points: u32, start: u32) -> Result<(), ExportError> {
        let path = dir.join(format!("particles_from_{start:04}.pc2"));
        let file = File::create(&path).map_err(|e| ExportError::io(&path, e))?;
        let mut w = BufWriter::new(file);
        let header = Pc2Header {
            points,
            start: start as f32,
            sampling: 1.0,
            samples: 0,
        };
        w.write_all(&header.to_bytes())
            .map_err(|e| ExportError::io(&path, e))?;
        self.out = Some((path, w));
        Ok(())
    }
}

impl FrameEncoder for Pc2Encoder {
    fn name(&self) -> &str {
        "pc2"
    }

    fn manifest_entry(&self) -> FormatEntry {
        let mut e = FormatEntry::new(PC2_PATTERN);
        e.extra.insert("single_file".into(), true.into());
        e
    }

    fn encode(&mut self, frame: &Frame<'_>, dir: &Path) -> Result<Vec<FileInfo>, ExportError> {
        if self.out.is_none() {
            let points = u32::try_from(frame.len()).map_err(|_| {
                ExportError::InvalidInput(format!("pc2: {} particles is too many", frame.len()))
            })?;
            if points > i32::MAX as u32 {
                return Err(ExportError::InvalidInput(format!(
                    "pc2: {points} particles do not fit the format's 32-bit count"
                )));
            }
            self.first_frame = frame.number;
            self.ids = frame.id.to_vec();
            self.open(dir, points, frame.number)?;
        } else if frame.len() != self.ids.len() {
            return Err(ExportError::InvalidInput(format!(
                "pc2 needs a fixed particle count: frame {} has {} particles, frame {} had {}",
                frame.number,
                frame.len(),
                self.first_frame,
                self.ids.len()
            )));
        } else if frame.id != self.ids.as_slice() {
            return Err(ExportError::InvalidInput(format!(
                "pc2 needs the same particles in the same order in every frame: frame {} \
                 differs from frame {}",
                frame.number, self.first_frame
            )));
        }
        if self.samples == i32::MAX as u32 {
            return Err(ExportError::InvalidInput("pc2: too many frames".into()));
        }
        self.scratch.clear();
        extend_f32_le(&mut self.scratch, bytemuck::cast_slice(frame.position));
        if let Some((path, w)) = self.out.as_mut() {
            w.write_all(&self.scratch)
                .map_err(|e| ExportError::io(&*path, e))?;
        }
        self.samples += 1;
        // The file is reported once, complete, by `finish`.
        Ok(Vec::new())
    }

    fn save_state(&mut self) -> Result<Vec<u8>, ExportError> {
        let Some((path, w)) = self.out.as_mut() else {
            return Ok(Vec::new());
        };
        // On disk before the checkpoint that relies on it.
        w.flush()
            .and_then(|()| w.get_ref().sync_data())
            .map_err(|e| ExportError::io(&*path, e))?;
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let state = (name, self.first_frame, self.samples, &self.ids);
        postcard::to_stdvec(&state)
            .map_err(|e| ExportError::WriterStopped(format!("pc2 state: {e}")))
    }

    fn restore_state(&mut self, state: &[u8], dir: &Path) -> Result<Vec<String>, ExportError> {
        if state.is_empty() {
            return Ok(Vec::new());
        }
        let (name, first_frame, samples, ids): (String, u32, u32, Vec<u32>) =
            postcard::from_bytes(state).map_err(|e| {
                ExportError::malformed(
                    dir.join(crate::checkpoint::CHECKPOINT_FILE),
                    format!("pc2 state: {e}"),
                )
            })?;
        if name.contains(['/', '\\']) || name.starts_with('.') {
            return Err(ExportError::malformed(
                dir,
                format!("pc2 state names \"{name}\""),
            ));
        }
        let path = dir.join(&name);
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(&path)
            .map_err(|e| ExportError::io(&path, e))?;
        // Samples written after the checkpoint are cut off: they come again.
        let len = PC2_HEADER_LEN as u64 + u64::from(samples) * ids.len() as u64 * 12;
        let on_disk = file
            .metadata()
            .map_err(|e| ExportError::io(&path, e))?
            .len();
        if on_disk < len {
            return Err(ExportError::malformed(
                &path,
                format!("{on_disk} bytes, the checkpoint needs {len}"),
            ));
        }
        file.set_len(len)
            .and_then(|_| file.seek(SeekFrom::End(0)).map(|_| ()))
            .map_err(|e| ExportError::io(&path, e))?;
        self.out = Some((path, BufWriter::new(file)));
        self.first_frame = first_frame;
        self.samples = samples;
        self.ids = ids;
        Ok(vec![name])
    }

    fn finish(&mut self, dir: &Path) -> Result<Vec<FileInfo>, ExportError> {
        if self.out.is_none() {
            // No frame at all: still a valid, empty cache.
            self.open(dir, 0, self.first_frame)?;
        }
        let Some((path, w)) = self.out.take() else {
            return Ok(Vec::new());
        };
        let mut file = w
            .into_inner()
            .map_err(|e| ExportError::io(&path, e.into_error()))?;
        file.seek(SeekFrom::Start(SAMPLES_OFFSET))
            .and_then(|_| file.write_all(&(self.samples as i32).to_le_bytes()))
            .and_then(|_| file.sync_all())
            .map_err(|e| ExportError::io(&path, e))?;
        let bytes = file
            .metadata()
            .map_err(|e| ExportError::io(&path, e))?
            .len();
        Ok(vec![FileInfo {
            path,
            bytes,
            crc32: None,
        }])
    }
}

/// Factory of format `pc2`.
pub fn factory(config: &EncoderConfig) -> Result<Box<dyn FrameEncoder>, ExportError> {
    Ok(Box::new(Pc2Encoder::new(config)))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use glam::Vec3;

    use super::*;
    use crate::vdb::test_support::{ball, config, unwritable_dir, StateFrame};

    #[test]
    fn header_and_positions_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let frames: Vec<StateFrame> = (0..3)
            .map(|k| StateFrame::test_particles(ball(7, Vec3::new(k as f32, -1.0, 2.5), 0.5), 0.01))
            .collect();
        let mut enc = Pc2Encoder::new(&config(7, 3));
        for (k, p) in frames.iter().enumerate() {
            assert!(enc
                .encode(&p.numbered(k as u32 + 1), dir.path())
                .unwrap()
                .is_empty());
        }
        let files = enc.finish(dir.path()).unwrap();
        assert_eq!(files.len(), 1);
        let path = dir.path().join("particles_from_0001.pc2");
        assert_eq!(files[0].path, path);
        let b = std::fs::read(&path).unwrap();
        assert_eq!(files[0].bytes, b.len() as u64);
        assert_eq!(b.len(), PC2_HEADER_LEN + 3 * 7 * 12);
        let h = Pc2Header::parse(&b).unwrap();
        assert_eq!(
            h,
            Pc2Header {
                points: 7,
                start: 1.0,
                sampling: 1.0,
                samples: 3
            }
        );
        assert_eq!(&b[..12], b"POINTCACHE2\0");
        let data: Vec<f32> = b[PC2_HEADER_LEN..]
            .chunks(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        let want: Vec<f32> = frames
            .iter()
            .flat_map(|p| p.position.iter().flat_map(|v| v.to_array()))
            .collect();
        assert_eq!(data, want);
        assert_eq!(Pc2Header::parse(&h.to_bytes()), Some(h));
        assert_eq!(Pc2Header::parse(&b[..20]), None);
    }

    #[test]
    fn changing_particle_count_or_order_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let a = StateFrame::test_particles(ball(5, Vec3::ZERO, 1.0), 0.1);
        let b = StateFrame::test_particles(ball(4, Vec3::ZERO, 1.0), 0.1);
        let mut enc = Pc2Encoder::new(&config(5, 3));
        enc.encode(&a.numbered(1), dir.path()).unwrap();
        let err = enc.encode(&b.numbered(2), dir.path()).unwrap_err();
        assert!(
            err.to_string()
                .contains("frame 2 has 4 particles, frame 1 had 5"),
            "{err}"
        );
        let mut c = StateFrame::test_particles(ball(5, Vec3::ZERO, 1.0), 0.1);
        c.id.swap(0, 1);
        let err = enc.encode(&c.numbered(2), dir.path()).unwrap_err();
        assert!(err.to_string().contains("same order"), "{err}");
    }

    #[test]
    fn no_frames_gives_an_empty_valid_file() {
        let dir = tempfile::tempdir().unwrap();
        let mut enc = Pc2Encoder::new(&config(5, 1));
        let files = enc.finish(dir.path()).unwrap();
        let b = std::fs::read(&files[0].path).unwrap();
        assert_eq!(
            Pc2Header::parse(&b),
            Some(Pc2Header {
                points: 0,
                start: 1.0,
                sampling: 1.0,
                samples: 0
            })
        );
    }

    #[test]
    fn unwritable_folder_is_an_error() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = unwritable_dir(tmp.path());
        let p = StateFrame::test_particles(ball(5, Vec3::ZERO, 1.0), 0.1);
        let mut enc = Pc2Encoder::new(&config(5, 1));
        let err = enc.encode(&p.numbered(1), &dir).unwrap_err();
        assert!(
            matches!(err, ExportError::File(crate::IoError::Io { .. })),
            "{err}"
        );
        assert!(enc.finish(&dir).is_err());
    }
}
