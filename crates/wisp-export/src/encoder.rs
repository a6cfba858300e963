//! The encoder interface: one [`FrameEncoder`] per output format, created by
//! name from an [`EncoderRegistry`]. Adding a format is one `impl` and one
//! `register` call; the [`crate::CacheWriter`] and the manifest need no change.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use wisp_core::Frame;

use crate::manifest::{AttributeEntry, FormatEntry, Group};
use crate::ExportError;

/// Ids at or above this cannot be stored exactly as `f32`.
pub const F32_EXACT_IDS: u32 = 1 << 24;

/// Which optional per-point attributes frames carry, beyond position and colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Attributes {
    /// `velocity`, m/s. Default: on.
    pub velocity: bool,
    /// `id`, the stable particle id. Default: on.
    pub id: bool,
    /// `radius`, metres. Default: off.
    pub radius: bool,
    /// `age`, seconds since emission. Default: off.
    pub age: bool,
    /// `orientation`, unit quaternion x y z w. Default: off.
    pub orientation: bool,
}

impl Default for Attributes {
    fn default() -> Self {
        Self {
            velocity: true,
            id: true,
            radius: false,
            age: false,
            orientation: false,
        }
    }
}

impl Attributes {
    /// Position and colour only.
    pub const NONE: Self = Self {
        velocity: false,
        id: false,
        radius: false,
        age: false,
        orientation: false,
    };
    /// Every optional attribute.
    pub const ALL: Self = Self {
        velocity: true,
        id: true,
        radius: true,
        age: true,
        orientation: true,
    };

    /// The set named by a scene's `output.attributes` (`velocity`, `id`,
    /// `radius`, `age`, `orientation`). `density` is accepted and ignored: it is a grid the
    /// vdb encoder makes, not a per-point attribute.
    ///
    /// # Errors
    /// [`ExportError::InvalidInput`] naming an unknown attribute.
    pub fn from_names<'a>(names: impl IntoIterator<Item = &'a str>) -> Result<Self, ExportError> {
        let mut a = Self::NONE;
        for name in names {
            match name {
                "velocity" => a.velocity = true,
                "id" => a.id = true,
                "radius" => a.radius = true,
                "age" => a.age = true,
                "orientation" => a.orientation = true,
                "density" => {}
                other => {
                    return Err(ExportError::InvalidInput(format!(
                        "unknown attribute \"{other}\" (known: velocity, id, radius, age, \
                         orientation, density)"
                    )))
                }
            }
        }
        Ok(a)
    }
}

/// How glb frames store particle ids (glTF forbids `UNSIGNED_INT` attributes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum IdEncoding {
    /// SCALAR float: exact for ids below 2²⁴.
    F32,
    /// VEC2 unsigned short, `id = x + 65536 · y`: any `u32`.
    U16x2,
}

impl IdEncoding {
    /// The encoding for a cache whose ids are all `< id_limit`.
    pub fn for_id_limit(id_limit: u64) -> Self {
        if id_limit <= u64::from(F32_EXACT_IDS) {
            Self::F32
        } else {
            Self::U16x2
        }
    }

    /// The manifest's spelling, `f32` or `u16x2`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::F32 => "f32",
            Self::U16x2 => "u16x2",
        }
    }
}

/// What the run was, for the manifest: everything it records that frames do not.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunInfo {
    /// File name of the scene (e.g. `howdy.json`).
    pub scene: String,
    /// `sha256:<hex>` of the scene file's bytes.
    pub scene_hash: String,
    /// Random seed.
    pub seed: u64,
    /// Frames per second (> 0).
    pub fps: f32,
    /// Integration steps per frame (≥ 1).
    pub substeps: u32,
    /// First frame number (1 for a whole run; a shard may start later).
    pub frame_start: u32,
    /// Last frame number, inclusive (≥ `frame_start`).
    pub frame_end: u32,
    /// Particle groups by id range; their total bounds the ids.
    pub groups: Vec<Group>,
    /// Version of wisp writing the cache (`env!("CARGO_PKG_VERSION")` of the CLI).
    pub wisp_version: String,
    /// Box around the destinations of every position, boundary and density
    /// keyframe (what `wisp render` frames by default); `None` without any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_bounds: Option<crate::manifest::Bounds>,
    /// Height (y, m) of the scene's floor: its highest plane collider whose
    /// normal points up; `None` without one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub floor: Option<f32>,
}

impl RunInfo {
    /// One past the largest id any group can hold.
    pub fn id_limit(&self) -> u64 {
        self.groups
            .iter()
            .map(|g| u64::from(g.first) + u64::from(g.count))
            .max()
            .unwrap_or(0)
    }

    /// The run a cache's manifest records.
    pub fn from_manifest(m: &crate::Manifest) -> Self {
        Self {
            scene: m.scene.clone(),
            scene_hash: m.scene_hash.clone(),
            seed: m.seed,
            fps: m.fps,
            substeps: m.substeps,
            frame_start: m.frame_start,
            frame_end: m.frame_end,
            groups: m.groups.clone(),
            wisp_version: m.wisp_version.clone(),
            target_bounds: m.target_bounds,
            floor: m.floor,
        }
    }

    /// Number of frames in `frame_start ..= frame_end`.
    pub fn frame_count(&self) -> u64 {
        u64::from(self.frame_end).saturating_sub(u64::from(self.frame_start)) + 1
    }
}

/// Everything an encoder is configured with.
#[derive(Debug, Clone, PartialEq)]
pub struct EncoderConfig {
    /// The optional attributes to write.
    pub attributes: Attributes,
    /// How glb frames store ids.
    pub id_encoding: IdEncoding,
    /// The run's metadata.
    pub run: RunInfo,
    /// The mesh instanced on every particle (`output.instance`): glb frames
    /// are then `EXT_mesh_gpu_instancing` nodes over it.
    pub instance: Option<std::sync::Arc<crate::InstanceMesh>>,
}

impl EncoderConfig {
    /// The manifest's `attributes` list for this configuration.
    pub fn attribute_entries(&self) -> Vec<AttributeEntry> {
        let entry = |name: &str, ty: &str| AttributeEntry {
            name: name.into(),
            ty: ty.into(),
            encoding: None,
        };
        let a = self.attributes;
        let mut v = vec![entry("position", "f32x3"), entry("color", "f32x4")];
        if a.velocity {
            v.push(entry("velocity", "f32x3"));
        }
        if a.id {
            v.push(AttributeEntry {
                encoding: Some(self.id_encoding.as_str().into()),
                ..entry("id", "u32")
            });
        }
        if a.radius {
            v.push(entry("radius", "f32"));
        }
        if a.age {
            v.push(entry("age", "f32"));
        }
        if a.orientation {
            v.push(entry("orientation", "f32x4"));
        }
        v
    }
}

/// The orientations of `frame` as floats x y z w: its own, or identity
/// quaternions when the frame carries none (a scene without orientation
/// whose output still asks for it).
pub(crate) fn orientation_floats<'f>(frame: &Frame<'f>) -> std::borrow::Cow<'f, [f32]> {
    if frame.orientation.len() == frame.len() {
        std::borrow::Cow::Borrowed(bytemuck::cast_slice(frame.orientation))
    } else {
        std::borrow::Cow::Owned([0.0, 0.0, 0.0, 1.0].repeat(frame.len()))
    }
}

/// A file an encoder wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FileInfo {
    /// The file's path.
    pub path: PathBuf,
    /// Its size in bytes.
    pub bytes: u64,
    /// The CRC-32 (IEEE) of its bytes, when they were written whole at once
    /// (the manifest's `crc32` lists it); `None` for files that grow (pc2).
    pub crc32: Option<u32>,
}

/// Writes frames in one output format.
///
/// The [`crate::CacheWriter`] calls `encode` once per frame, in frame order,
/// from its writer thread (encoders of different formats run in parallel),
/// then `finish` once. Output must depend only on the frames and the
/// configuration (no time stamps, no thread-count dependence) so that caches
/// are byte-identical from run to run.
pub trait FrameEncoder: Send {
    /// The format's name, as in `--format` and the manifest (`glb`).
    fn name(&self) -> &str;

    /// This format's entry in the manifest's `formats` (at least the file
    /// pattern; format-specific fields go in `extra`).
    fn manifest_entry(&self) -> FormatEntry;

    /// Writes `frame` into directory `dir`; returns the files written.
    fn encode(&mut self, frame: &Frame<'_>, dir: &Path) -> Result<Vec<FileInfo>, ExportError>;

    /// Called once after the last frame, before the manifest is written:
    /// formats that keep one file for the whole run (pc2) write it here.
    fn finish(&mut self, dir: &Path) -> Result<Vec<FileInfo>, ExportError> {
        let _ = dir;
        Ok(Vec::new())
    }

    /// The state this encoder carries from frame to frame, for a checkpoint
    /// (called between frames; files it keeps open are flushed). Empty for
    /// formats whose frames are independent files.
    fn save_state(&mut self) -> Result<Vec<u8>, ExportError> {
        Ok(Vec::new())
    }

    /// Continue from [`FrameEncoder::save_state`]'s bytes in the folder
    /// `dir` of an interrupted run; returns the names of files in `dir` it
    /// owns beyond those its `encode` reported (they are kept).
    fn restore_state(&mut self, state: &[u8], dir: &Path) -> Result<Vec<String>, ExportError> {
        let _ = (state, dir);
        Ok(Vec::new())
    }
}

/// Makes an encoder from its configuration.
pub type EncoderFactory = fn(&EncoderConfig) -> Result<Box<dyn FrameEncoder>, ExportError>;

/// Output formats by name.
#[derive(Clone)]
pub struct EncoderRegistry {
    factories: BTreeMap<String, EncoderFactory>,
}

impl std::fmt::Debug for EncoderRegistry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.factories.keys()).finish()
    }
}

impl Default for EncoderRegistry {
    fn default() -> Self {
        Self::builtin()
    }
}

impl EncoderRegistry {
    /// A registry with no format.
    pub fn empty() -> Self {
        Self {
            factories: BTreeMap::new(),
        }
    }

    /// The formats this crate implements: `glb`, `ply`, `pc2`, `pov`,
    /// `pov-blob`, `pov-smoke`, `usd` and `vdb` (an error without the `vdb` feature).
    pub fn builtin() -> Self {
        let mut r = Self::empty();
        r.register("glb", |c| Ok(Box::new(crate::glb::GlbEncoder::new(c))));
        r.register("ply", |c| Ok(Box::new(crate::ply::PlyEncoder::new(c))));
        r.register("pc2", crate::pc2::factory);
        r.register("pov", crate::pov::factory);
        r.register("pov-blob", crate::pov::factory_blob);
        r.register("pov-smoke", crate::pov::factory_smoke);
        r.register("usd", |c| Ok(Box::new(crate::usd::UsdEncoder::new(c))));
        r.register("state", |_| {
            Ok(Box::new(crate::state::StateEncoder::default()))
        });
        // Registered even without the `vdb` feature, to say how to enable it.
        r.register("vdb", crate::vdb::factory);
        r
    }

    /// Adds (or replaces) format `name`.
    pub fn register(&mut self, name: &str, factory: EncoderFactory) {
        self.factories.insert(name.to_string(), factory);
    }

    /// The known format names, sorted.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.factories.keys().map(String::as_str)
    }

    /// Makes the encoder for `name`.
    ///
    /// # Errors
    /// [`ExportError::UnknownFormat`] listing the known names, or the factory's error.
    pub fn create(
        &self,
        name: &str,
        config: &EncoderConfig,
    ) -> Result<Box<dyn FrameEncoder>, ExportError> {
        let factory = self
            .factories
            .get(name)
            .ok_or_else(|| ExportError::UnknownFormat {
                name: name.to_string(),
                known: self.names().collect::<Vec<_>>().join(", "),
            })?;
        factory(config)
    }
}

pub(crate) use crate::files::{write_file, write_file_parts};

/// Appends `values` as little-endian bytes (a memcpy on little-endian hosts).
pub(crate) fn extend_f32_le(out: &mut Vec<u8>, values: &[f32]) {
    if cfg!(target_endian = "little") {
        out.extend_from_slice(bytemuck::cast_slice(values));
    } else {
        for v in values {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
}
