//! `manifest.json`: what a cache holds (docs/cache-format.md), and its reader.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::ExportError;

/// The value of the manifest's `format` field.
pub const FORMAT_NAME: &str = "wisp-cache";
/// The cache format version this crate writes and reads.
pub const FORMAT_VERSION: u32 = 1;
/// The manifest's file name inside a cache directory.
pub const MANIFEST_FILE: &str = "manifest.json";

/// An axis-aligned box, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Bounds {
    /// Smallest x, y, z.
    pub min: [f32; 3],
    /// Largest x, y, z.
    pub max: [f32; 3],
}

impl Bounds {
    /// The box around `points`; `None` when there are none.
    pub fn of(points: &[glam::Vec3]) -> Option<Self> {
        let first = *points.first()?;
        let (lo, hi) = points
            .iter()
            .fold((first, first), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
        Some(Self {
            min: lo.to_array(),
            max: hi.to_array(),
        })
    }

    /// The box around both boxes.
    pub fn union(self, other: Self) -> Self {
        let lo = glam::Vec3::from(self.min).min(other.min.into());
        let hi = glam::Vec3::from(self.max).max(other.max.into());
        Self {
            min: lo.to_array(),
            max: hi.to_array(),
        }
    }
}

/// A named particle group: particles `first .. first + count` by id.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct Group {
    /// The group's name in the scene.
    pub name: String,
    /// Id of the group's first particle.
    pub first: u32,
    /// Number of particles in the group.
    pub count: u32,
}

/// One per-point attribute a cache's frames carry.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct AttributeEntry {
    /// `position`, `color`, `velocity`, `id`, `radius` or `age`.
    pub name: String,
    /// Element type: `f32`, `f32x3`, `f32x4`, `u32`.
    #[serde(rename = "type")]
    pub ty: String,
    /// For `id` only: how glb frames store it, `f32` or `u16x2`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub encoding: Option<String>,
}

/// How one output format names its files, plus anything format-specific.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct FormatEntry {
    /// printf-style file name with one integer conversion: `pattern % frame`.
    pub pattern: String,
    /// Format-specific fields (e.g. a VDB density grid pattern), kept as given.
    #[serde(flatten)]
    pub extra: BTreeMap<String, serde_json::Value>,
}

impl FormatEntry {
    /// An entry with only a pattern.
    pub fn new(pattern: impl Into<String>) -> Self {
        Self {
            pattern: pattern.into(),
            extra: BTreeMap::new(),
        }
    }

    /// The file name of `frame`: `pattern` with its `%d`/`%0Nd` conversion
    /// replaced by the frame number; `None` when the pattern has no such
    /// conversion (or more than one).
    pub fn file_name(&self, frame: u32) -> Option<String> {
        expand_pattern(&self.pattern, frame)
    }
}

/// Expands a printf pattern holding exactly one `%d` or `%0Nd` (and any `%%`);
/// `None` for any other pattern.
///
/// ```
/// use wisp_export::manifest::expand_pattern;
/// assert_eq!(expand_pattern("frame_%04d.glb", 7).as_deref(), Some("frame_0007.glb"));
/// assert_eq!(expand_pattern("f%d_100%%.ply", 12).as_deref(), Some("f12_100%.ply"));
/// assert_eq!(expand_pattern("frame_%4d.glb", 7), None); // space padding: refused
/// assert_eq!(expand_pattern("a%d_%d", 7), None);
/// assert_eq!(expand_pattern("static.glb", 7), None);
/// ```
pub fn expand_pattern(pattern: &str, frame: u32) -> Option<String> {
    let mut out = String::with_capacity(pattern.len() + 8);
    let mut chars = pattern.chars().peekable();
    let mut used = false;
    while let Some(c) = chars.next() {
        if c != '%' {
            out.push(c);
            continue;
        }
        if chars.peek() == Some(&'%') {
            chars.next();
            out.push('%');
            continue;
        }
        let mut spec = String::new();
        while let Some(&d) = chars.peek() {
            if d.is_ascii_digit() {
                spec.push(d);
                chars.next();
            } else {
                break;
            }
        }
        // Only `%d` and `%0Nd`: `%Nd` pads with spaces in printf and Python.
        if chars.next() != Some('d') || used || (!spec.is_empty() && !spec.starts_with('0')) {
            return None;
        }
        let width: usize = if spec.is_empty() {
            0
        } else {
            spec.parse().ok()?
        };
        if width > 32 {
            return None;
        }
        used = true;
        out.push_str(&format!("{frame:0width$}"));
    }
    used.then_some(out)
}

/// One frame's entry in the manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct FrameEntry {
    /// Frame number.
    pub frame: u32,
    /// Simulation time, seconds.
    pub time: f32,
    /// Particles in the frame.
    pub count: u32,
    /// Particles in this frame that were not in the previous one (frame 1:
    /// all of them).
    #[serde(default)]
    pub births: u32,
    /// Particles of the previous frame that are not in this one.
    #[serde(default)]
    pub deaths: u32,
    /// Box around the frame's positions; absent for an empty frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bounds: Option<Bounds>,
}

/// The content of `manifest.json` (format version 1).
///
/// Reading ignores fields this version does not know (later versions of
/// format 1 may add some) and refuses any other `format_version`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Manifest {
    /// Always `"wisp-cache"`.
    pub format: String,
    /// Always [`FORMAT_VERSION`] for what this crate writes and reads.
    pub format_version: u32,
    /// Version of wisp that wrote the cache.
    pub wisp_version: String,
    /// File name of the scene the cache was simulated from.
    pub scene: String,
    /// `sha256:<hex>` of the scene file's bytes.
    pub scene_hash: String,
    /// The run's random seed.
    pub seed: u64,
    /// Frames per second.
    pub fps: f32,
    /// Integration steps per frame.
    pub substeps: u32,
    /// First frame number.
    pub frame_start: u32,
    /// Last frame number (inclusive).
    pub frame_end: u32,
    /// The largest particle count of any frame.
    pub particle_count: u32,
    /// True when every frame holds `particle_count` particles with the same
    /// ids in the same, increasing order.
    pub fixed_count: bool,
    /// Always `"+Y"`.
    pub up_axis: String,
    /// Always `"m"`.
    pub units: String,
    /// Particle groups by id range.
    pub groups: Vec<Group>,
    /// Per-point attributes every frame carries.
    pub attributes: Vec<AttributeEntry>,
    /// Output formats by name, with their file patterns.
    pub formats: BTreeMap<String, FormatEntry>,
    /// One entry per frame, in order.
    pub frames: Vec<FrameEntry>,
    /// Box around all frames; absent when every frame is empty.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bounds: Option<Bounds>,
    /// Box around the destinations of every position, boundary and density
    /// keyframe: what `wisp render` frames by default (docs/render.md);
    /// absent without keyframes (and in caches of wisp before 0.2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_bounds: Option<Bounds>,
    /// Height (y, m) of the scene's floor, its highest upward plane collider:
    /// renders put a shadow-catching ground there; absent without one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub floor: Option<f32>,
    /// Per-keyframe statistics of the run (plausibility ratings and
    /// acceptance, collider rejections, density counts), as the solver
    /// reports them; absent when the run recorded none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub keyframes: Vec<KeyframeEntry>,
    /// Every entry of the cache folder but `manifest.json`, sorted: what
    /// wisp wrote, so a later run replaces the folder only while it holds
    /// nothing else (absent in caches of wisp before 0.2).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub files: Vec<String>,
    /// The CRC-32 (IEEE, as Python's `zlib.crc32`) of each of those files
    /// written whole at once (every frame but pc2's and vdb's), by name:
    /// readers check a frame against it before trusting it. Absent in
    /// caches of wisp before 0.2.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub crc32: BTreeMap<String, u32>,
}

// The keyframe entries' fields are declared in alphabetical order: the
// order the manifest has always had them in (they used to be written as
// untyped JSON objects, whose keys serde_json sorts).

fn is_zero(x: &u64) -> bool {
    *x == 0
}

/// One keyframe's statistics in the manifest's `keyframes` list: the
/// figures of wisp-core's `KeyframeStats` without its raw sums.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct KeyframeEntry {
    /// Density keyframes only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub density: Option<DensityEntry>,
    /// True once the keyframe's `end` has passed (the figures are final).
    pub finished: bool,
    /// The keyframe's label (its JSON path in the scene).
    pub keyframe: String,
    /// Members steered.
    pub members: u64,
    /// Members whose straight path ran into a collider and that followed a
    /// route around it (`avoid_colliders`); absent when none did.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub routed: u64,
    /// The members' actual paths, when measured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<PathEntry>,
    /// Plausibility testing, when on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plausibility: Option<PlausibilityEntry>,
}

/// How a keyframe's members actually moved (wisp-core's `PathStats`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PathEntry {
    /// Fraction of members whose path touched a collider.
    pub collider_entry_fraction: f64,
    /// Velocity smoothness: mean `|v_c - v_p| / |v_p|` over the members' steps.
    pub mean_velocity_change: f64,
    /// With a morph: mean squared distance of the members outside the
    /// intermediate shape over the keyframe's steps, m²; `null` without one.
    pub morph_mean_sqdist: Option<f64>,
}

/// Plausibility testing of a keyframe (wisp-core's `PlausibilityStats`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PlausibilityEntry {
    /// Fraction of later candidates that replaced the current path.
    pub acceptance_rate: f64,
    /// Candidate paths simulated.
    pub candidates: u64,
    /// Path choices made (members × windows).
    pub choices: u64,
    /// Candidate paths rejected because they entered a collider.
    pub collider_rejections: u64,
    /// Mean rating of the chosen paths.
    pub mean_rating: f64,
}

/// A density keyframe's counts (wisp-core's `DensityStats`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct DensityEntry {
    /// Members put on their destination on the last step because their
    /// leaf's path left them outside their region.
    pub corrections: u64,
    /// Candidates inside the source at the keyframe's start.
    pub in_source: u64,
    /// Members inside each target region at the keyframe's end, in target order.
    pub region_counts: Vec<u64>,
}

impl From<&wisp_core::KeyframeStats> for KeyframeEntry {
    fn from(s: &wisp_core::KeyframeStats) -> Self {
        Self {
            density: s.density.as_ref().map(|d| DensityEntry {
                corrections: d.corrections,
                in_source: d.in_source,
                region_counts: d.region_counts.clone(),
            }),
            finished: s.finished,
            keyframe: s.label.clone(),
            members: s.members,
            routed: s.routed,
            path: s.path.as_ref().map(|p| PathEntry {
                collider_entry_fraction: p.collider_entry_fraction,
                mean_velocity_change: p.mean_velocity_change,
                morph_mean_sqdist: p.morph_mean_sqdist,
            }),
            plausibility: s.plausibility.as_ref().map(|p| PlausibilityEntry {
                acceptance_rate: p.acceptance_rate,
                candidates: p.candidates,
                choices: p.choices,
                collider_rejections: p.collider_rejections,
                mean_rating: p.mean_rating,
            }),
        }
    }
}

/// The JSON Schema (draft 2020-12) of `manifest.json`, generated from
/// [`Manifest`]; committed as `docs/manifest.schema.json`, which a test keeps
/// equal to this.
pub fn json_schema() -> serde_json::Value {
    let schema = schemars::generate::SchemaSettings::draft2020_12()
        .for_serialize()
        .into_generator()
        .into_root_schema_for::<Manifest>();
    let mut value = schema.to_value();
    if let Some(obj) = value.as_object_mut() {
        obj.insert("title".into(), "wisp cache manifest, format v1".into());
    }
    value
}

impl Manifest {
    /// The attribute entry called `name`.
    pub fn attribute(&self, name: &str) -> Option<&AttributeEntry> {
        self.attributes.iter().find(|a| a.name == name)
    }

    /// The path of `frame`'s file in `format`, inside cache directory `dir`.
    pub fn frame_path(&self, dir: &Path, format: &str, frame: u32) -> Option<PathBuf> {
        Some(dir.join(self.formats.get(format)?.file_name(frame)?))
    }

    /// Serialises the manifest as written to disk (pretty JSON, newline-terminated).
    pub fn to_json(&self) -> Result<String, ExportError> {
        let mut s = serde_json::to_string_pretty(self).map_err(|e| {
            ExportError::InvalidInput(format!("manifest cannot be serialised: {e}"))
        })?;
        s.push('\n');
        Ok(s)
    }
}

/// Reads and checks `manifest.json` of cache directory `dir` (or the manifest
/// file itself, when `dir` is a file).
///
/// # Errors
/// [`ExportError::File`] (`Io`) when it cannot be read, [`ExportError::UnsupportedVersion`]
/// for another `format_version`, [`ExportError::File`] (`Malformed`) naming the JSON
/// path of a missing or mistyped field, or a pattern without its frame number.
pub fn read_manifest(dir: &Path) -> Result<Manifest, ExportError> {
    let path = if dir.is_file() {
        dir.to_path_buf()
    } else {
        dir.join(MANIFEST_FILE)
    };
    let text = std::fs::read_to_string(&path).map_err(|e| ExportError::io(&path, e))?;
    parse_manifest(&path, &text)
}

/// Parses manifest text read from `path` (named in errors).
pub fn parse_manifest(path: &Path, text: &str) -> Result<Manifest, ExportError> {
    let value: serde_json::Value = serde_json::from_str(text)
        .map_err(|e| ExportError::malformed(path, format!("not JSON: {e}")))?;
    // Check identity and version before the fields, so a newer cache gets a
    // version error rather than a confusing field error.
    match value.get("format").and_then(|f| f.as_str()) {
        Some(FORMAT_NAME) => {}
        other => {
            return Err(ExportError::malformed(
                path,
                format!(
                    "format: expected \"{FORMAT_NAME}\", got {}",
                    other.map_or("nothing".to_string(), |o| format!("\"{o}\""))
                ),
            ))
        }
    }
    let version = value
        .get("format_version")
        .and_then(|v| v.as_u64())
        .ok_or_else(|| {
            ExportError::malformed(path, "format_version: expected a non-negative integer")
        })?;
    if version != u64::from(FORMAT_VERSION) {
        return Err(ExportError::UnsupportedVersion {
            path: path.to_path_buf(),
            found: version,
            supported: FORMAT_VERSION,
        });
    }
    let manifest: Manifest = serde_path_to_error::deserialize(value)
        .map_err(|e| ExportError::malformed(path, format!("{}: {}", e.path(), e.inner())))?;
    for (name, f) in &manifest.formats {
        if f.pattern.contains(['/', '\\']) || f.pattern.starts_with('.') {
            return Err(ExportError::malformed(
                path,
                format!(
                    "formats.{name}.pattern: \"{}\" must be a plain file name inside the cache",
                    f.pattern
                ),
            ));
        }
        if f.file_name(manifest.frame_start).is_none() {
            return Err(ExportError::malformed(
                path,
                format!(
                    "formats.{name}.pattern: \"{}\" must hold one %d or %0Nd conversion",
                    f.pattern
                ),
            ));
        }
    }
    Ok(manifest)
}
