//! `wisp convert`: an existing cache re-encoded into other formats through
//! the same encoders `wisp run` uses, one frame at a time (memory is one
//! frame plus the writer's queue, whatever the frame count).
//!
//! The source frames are the cache's glb frames when it has them (floats
//! exactly as simulated, so `glb → usd` gives the bytes `wisp run --format
//! usd` writes), else its ply frames (colours are 8-bit sRGB there). The
//! manifest supplies the run (scene, seed, timing, groups, attributes,
//! keyframe statistics), so the converted cache's manifest says the same.

use std::fmt;
use std::path::Path;

use glam::Vec3;
use wisp_core::{Frame, FrameSink};

#[cfg(feature = "vdb")]
mod vdb_folder;
#[cfg(feature = "vdb")]
use vdb_folder::DEFAULT_FPS;
#[cfg(not(feature = "vdb"))]
const DEFAULT_FPS: f32 = 24.0;

use crate::manifest::{expand_pattern, Manifest};
use crate::{read_glb_frame, read_manifest, read_ply_frame, Attributes, CacheWriter};
use crate::{ExportError, FrameData, RunInfo};

/// Formats `wisp convert` reads frames from, in order of preference.
pub const SOURCE_FORMATS: [&str; 2] = ["glb", "ply"];

/// Formats that draw every particle at its radius: they need the cache to carry it.
const NEED_RADIUS: [&str; 4] = ["pov", "pov-blob", "pov-smoke", "vdb"];

/// Why a conversion failed.
#[derive(Debug)]
pub enum ConvertError {
    /// The source is not a readable cache, lacks what a format needs, or a
    /// frame file is missing or damaged (the message names the file).
    Source(ExportError),
    /// The output could not be set up (unknown format, unwritable folder,
    /// a folder that is not a cache).
    Setup(ExportError),
    /// Encoding or writing a frame or the manifest failed.
    Write(ExportError),
    /// Any other failure of the cache writer.
    Other(String),
    /// The caller's `stop` asked to stop between frames; nothing was written.
    Stopped,
}

impl fmt::Display for ConvertError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ConvertError::Source(e) | ConvertError::Setup(e) | ConvertError::Write(e) => e.fmt(f),
            ConvertError::Other(m) => f.write_str(m),
            ConvertError::Stopped => f.write_str("interrupted: no cache was written"),
        }
    }
}

impl std::error::Error for ConvertError {}

/// What a conversion did.
#[derive(Debug, Clone)]
pub struct ConvertSummary {
    /// The format frames were read from.
    pub source_format: String,
    /// Frames converted.
    pub frames: u64,
}

fn source_error(path: &Path, message: String) -> ConvertError {
    ConvertError::Source(ExportError::malformed(path, message))
}

/// The cache's optional attributes, checked against what `formats` need.
fn attributes(m: &Manifest, manifest: &Path, formats: &[&str]) -> Result<Attributes, ConvertError> {
    let names = m
        .attributes
        .iter()
        .map(|a| a.name.as_str())
        .filter(|n| *n != "position" && *n != "color");
    let a = Attributes::from_names(names).map_err(ConvertError::Source)?;
    if let Some(f) = formats.iter().find(|f| NEED_RADIUS.contains(f)) {
        if !a.radius {
            return Err(source_error(
                manifest,
                format!("attributes: no radius, which the {f} format draws particles with"),
            ));
        }
    }
    Ok(a)
}

/// Converts the cache `src` into `formats` in the new cache `out`. `src` may
/// also be a folder of OpenVDB points files (`NAME_0001.vdb` …, needs the
/// `vdb` feature), read at `fps` frames per second (default 24); `fps` is
/// refused for a wisp cache, which has its own.
pub fn convert_cache(
    src: &Path,
    formats: &[&str],
    out: &Path,
    fps: Option<f32>,
    stop: &dyn Fn() -> bool,
) -> Result<ConvertSummary, ConvertError> {
    crate::check_not_input(out, &[src.to_path_buf()], true).map_err(ConvertError::Setup)?;
    if is_vdb_folder(src) {
        return convert_vdb(src, formats, out, fps.unwrap_or(DEFAULT_FPS), stop);
    }
    if fps.is_some() {
        return Err(ConvertError::Setup(ExportError::InvalidInput(format!(
            "--fps: {} is a wisp cache, which has its own fps (--fps is for a folder of .vdb files)",
            src.display()
        ))));
    }
    let manifest = read_manifest(src).map_err(ConvertError::Source)?;
    let manifest_path = src.join("manifest.json");
    let (source, pattern) = SOURCE_FORMATS
        .iter()
        .find_map(|f| manifest.formats.get(*f).map(|e| (*f, e.pattern.clone())))
        .ok_or_else(|| {
            source_error(
                &manifest_path,
                format!(
                    "formats: none that wisp convert reads ({}); the cache has {}",
                    SOURCE_FORMATS.join(", "),
                    manifest
                        .formats
                        .keys()
                        .cloned()
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            )
        })?;
    let attrs = attributes(&manifest, &manifest_path, formats)?;
    let frames: Vec<(u32, f32)> = manifest.frames.iter().map(|e| (e.frame, e.time)).collect();
    let mut read = |number: u32, time: f32| {
        let name = expand_pattern(&pattern, number).unwrap_or_default();
        let path = src.join(&name);
        check_crc(&path, manifest.crc32.get(&name).copied())?;
        let data = match source {
            "glb" => read_glb_frame(&path),
            _ => read_ply_frame(&path),
        }
        .map_err(ConvertError::Source)?;
        let count = manifest
            .frames
            .iter()
            .find(|f| f.frame == number)
            .map(|f| f.count);
        if count != Some(data.len() as u32) {
            return Err(source_error(
                &path,
                format!("{} particles, the manifest says {count:?}", data.len()),
            ));
        }
        Filled::new(data, number, time, &path, |n| ids_from_groups(&manifest, n))
    };
    let job = Job {
        formats,
        out,
        attrs,
        run: RunInfo::from_manifest(&manifest),
        stop,
    };
    job.write(&frames, &mut read, manifest.keyframes.clone())?;
    Ok(ConvertSummary {
        source_format: source.to_string(),
        frames: frames.len() as u64,
    })
}

/// A folder of VDB points files into a cache.
#[cfg(feature = "vdb")]
fn convert_vdb(
    src: &Path,
    formats: &[&str],
    out: &Path,
    fps: f32,
    stop: &dyn Fn() -> bool,
) -> Result<ConvertSummary, ConvertError> {
    if !(fps.is_finite() && fps > 0.0) {
        return Err(ConvertError::Setup(ExportError::InvalidInput(format!(
            "--fps {fps}: must be above 0"
        ))));
    }
    let folder = vdb_folder::open(src, fps)?;
    if let Some(f) = formats.iter().find(|f| NEED_RADIUS.contains(f)) {
        if !folder.attributes.radius {
            return Err(source_error(
                &folder.frames[0].1,
                format!("no pscale, which the {f} format draws particles with"),
            ));
        }
    }
    let frames: Vec<(u32, f32)> = folder
        .frames
        .iter()
        .map(|(n, _)| (*n, (*n as f32 - 1.0) / fps))
        .collect();
    let a = folder.attributes;
    let mut read = |number: u32, time: f32| {
        let path = &folder.frames[(number - folder.run.frame_start) as usize].1;
        let data = vdb_folder::read_frame(path, number, fps, a)?;
        Filled::new(data, number, time, path, |n| Some((0..n as u32).collect()))
    };
    let job = Job {
        formats,
        out,
        attrs: a,
        run: folder.run.clone(),
        stop,
    };
    job.write(&frames, &mut read, Vec::new())?;
    Ok(ConvertSummary {
        source_format: "vdb points".into(),
        frames: frames.len() as u64,
    })
}

#[cfg(not(feature = "vdb"))]
fn convert_vdb(
    src: &Path,
    _: &[&str],
    _: &Path,
    _: f32,
    _: &dyn Fn() -> bool,
) -> Result<ConvertSummary, ConvertError> {
    Err(ConvertError::Setup(ExportError::InvalidInput(format!(
        "{}: a folder of .vdb files; reading VDB points needs wisp built with --features vdb",
        src.display()
    ))))
}

#[cfg(feature = "vdb")]
fn is_vdb_folder(dir: &Path) -> bool {
    vdb_folder::is_vdb_folder(dir)
}

#[cfg(not(feature = "vdb"))]
fn is_vdb_folder(dir: &Path) -> bool {
    !dir.join("manifest.json").exists()
        && std::fs::read_dir(dir).is_ok_and(|mut d| {
            d.any(|e| e.is_ok_and(|e| e.path().extension().is_some_and(|x| x == "vdb")))
        })
}

/// Where and how the converted cache is written.
struct Job<'a> {
    formats: &'a [&'a str],
    out: &'a Path,
    attrs: Attributes,
    run: RunInfo,
    stop: &'a dyn Fn() -> bool,
}

/// Reads frame `(number, time)` of the source.
type ReadFrame<'a> = dyn FnMut(u32, f32) -> Result<Filled, ConvertError> + 'a;

impl Job<'_> {
    /// Every frame through the cache writer, then the statistics and the manifest.
    fn write(
        &self,
        frames: &[(u32, f32)],
        read: &mut ReadFrame<'_>,
        keyframes: Vec<crate::manifest::KeyframeEntry>,
    ) -> Result<(), ConvertError> {
        let mut writer = CacheWriter::new(self.out, self.formats, self.attrs, self.run.clone())
            .map_err(ConvertError::Setup)?;
        for &(number, time) in frames {
            let frame = read(number, time)?;
            if (self.stop)() {
                return Err(ConvertError::Stopped);
            }
            writer
                .write_frame(&frame.frame())
                .map_err(|e| match e.downcast::<ExportError>() {
                    Ok(x) => ConvertError::Write(*x),
                    Err(e) => ConvertError::Other(e.to_string()),
                })?;
        }
        writer.set_keyframe_stats(keyframes);
        writer.commit().map_err(ConvertError::Write)?;
        Ok(())
    }
}

/// Refuses the frame at `path` when the manifest gives its CRC-32 (`want`)
/// and its bytes no longer have it (a cut or flipped frame is not converted).
fn check_crc(path: &Path, want: Option<u32>) -> Result<(), ConvertError> {
    let Some(want) = want else {
        return Ok(());
    };
    let bytes = wisp_io::input::read_regular(path, wisp_io::input::MAX_INPUT_BYTES << 4)
        .map_err(|e| ConvertError::Source(ExportError::io(path, e)))?;
    let got = crc32fast::hash(&bytes);
    if got == want {
        return Ok(());
    }
    Err(source_error(
        path,
        format!("damaged: its CRC-32 is {got:08x}, the manifest's {want:08x}"),
    ))
}

/// A frame read back, with the attributes the cache does not carry filled
/// in (zeros; ids from the groups): encoders only write what the cache's
/// attributes list, so the filler never reaches a file as data.
struct Filled {
    number: u32,
    time: f32,
    data: FrameData,
    velocity: Vec<Vec3>,
    ids: Vec<u32>,
    radii: Vec<f32>,
    ages: Vec<f32>,
}

impl Filled {
    fn new(
        data: FrameData,
        number: u32,
        time: f32,
        path: &Path,
        ids: impl Fn(usize) -> Option<Vec<u32>>,
    ) -> Result<Self, ConvertError> {
        let n = data.len();
        let ids = match &data.ids {
            Some(_) => Vec::new(),
            None => ids(n).ok_or_else(|| {
                source_error(
                    path,
                    "no ids, and the groups do not say which particle is which".into(),
                )
            })?,
        };
        let zeros = |present: bool| if present { Vec::new() } else { vec![0.0; n] };
        Ok(Self {
            number,
            time,
            velocity: if data.velocities.is_some() {
                Vec::new()
            } else {
                vec![Vec3::ZERO; n]
            },
            radii: zeros(data.radii.is_some()),
            ages: zeros(data.ages.is_some()),
            ids,
            data,
        })
    }

    fn frame(&self) -> Frame<'_> {
        let d = &self.data;
        Frame {
            number: self.number,
            time: self.time,
            position: &d.positions,
            velocity: d.velocities.as_deref().unwrap_or(&self.velocity),
            color: &d.colors,
            radius: d.radii.as_deref().unwrap_or(&self.radii),
            id: d.ids.as_deref().unwrap_or(&self.ids),
            age: d.ages.as_deref().unwrap_or(&self.ages),
            // None reads as identities in the encoders that write it.
            orientation: d.orientations.as_deref().unwrap_or(&[]),
        }
    }
}

/// Ids of a frame of `n` particles without stored ids: a fixed-count cache
/// holds every group's ids in order; a one-group cache numbers from its first.
fn ids_from_groups(m: &Manifest, n: usize) -> Option<Vec<u32>> {
    let all: u64 = m.groups.iter().map(|g| u64::from(g.count)).sum();
    if m.fixed_count && all == n as u64 {
        return Some(
            m.groups
                .iter()
                .flat_map(|g| g.first..g.first + g.count)
                .collect(),
        );
    }
    match m.groups.as_slice() {
        [g] if n as u64 <= u64::from(g.count) => Some((g.first..g.first + n as u32).collect()),
        _ => None,
    }
}
