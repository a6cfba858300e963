//! What the viewer page reads of a cache: its status, its summary (frames,
//! fps, bounds, keyframe windows) and its frames as glb.

use std::path::{Path, PathBuf};

use std::time::Duration;

use serde_json::{json, Value};
use wisp_export::Manifest;

use super::Source;
use crate::error::CliError;

/// A cache opened for viewing: one generation that never changes.
#[derive(Debug)]
pub struct CacheSource {
    /// The cache folder, canonical: every file served must lie inside it.
    dir: PathBuf,
    manifest: Manifest,
    /// The keyframe windows of the scene the cache was made from, when that
    /// scene is found beside the cache with the recorded hash.
    windows: Vec<Value>,
}

impl CacheSource {
    /// Reads `dir`'s manifest; the cache must have glb frames (what the page loads).
    pub fn open(dir: &Path) -> Result<Self, CliError> {
        let manifest = wisp_export::read_manifest(dir)?;
        if !manifest.formats.contains_key("glb") {
            let formats: Vec<&str> = manifest.formats.keys().map(String::as_str).collect();
            return Err(CliError::user(format!(
                "{}: formats: the cache has no glb frames (it has {}); `wisp convert {} --format glb --out DIR` makes them",
                dir.join("manifest.json").display(),
                formats.join(", "),
                dir.display()
            )));
        }
        let canonical = dir
            .canonicalize()
            .map_err(|e| CliError::user(format!("{}: {e}", dir.display())))?;
        let windows = keyframe_windows(&canonical, &manifest);
        Ok(Self {
            dir: canonical,
            manifest,
            windows,
        })
    }
}

impl Source for CacheSource {
    fn status(&self) -> Value {
        let frames = self.manifest.frames.len();
        json!({"generation": 1, "frames": frames, "simulated": frames, "error": null})
    }

    fn summary(&self) -> Value {
        let m = &self.manifest;
        json!({
            "scene": m.scene,
            "fps": m.fps,
            "frame_start": m.frame_start,
            "frame_end": m.frame_end,
            "particle_count": m.particle_count,
            "bounds": m.bounds,
            "target_bounds": m.target_bounds,
            "floor": m.floor,
            "groups": m.groups,
            "keyframes": self.windows,
            "generation": 1,
        })
    }

    /// The bytes of frame `n`'s glb file, or `None` when there is no such
    /// frame or its file would lie outside the cache folder (a manifest's
    /// file pattern is data, not trusted).
    fn frame(&self, n: u32) -> Option<(u64, Vec<u8>)> {
        if n < self.manifest.frame_start || n > self.manifest.frame_end {
            return None;
        }
        let path = self.manifest.frame_path(&self.dir, "glb", n)?;
        let path = path.canonicalize().ok()?;
        if path.parent() != Some(self.dir.as_path()) {
            return None;
        }
        std::fs::read(path).ok().map(|bytes| (1, bytes))
    }

    fn wait_change(&self, seen: u64, timeout: Duration) -> u64 {
        // A cache never changes.
        std::thread::sleep(timeout);
        seen
    }
}

/// The scene's keyframes as frame ranges, `[{label, kind, group, start, end}]`,
/// when `manifest.scene` lies beside the cache and hashes as recorded (a
/// scene edited since would mark the wrong windows); otherwise none.
fn keyframe_windows(dir: &Path, manifest: &Manifest) -> Vec<Value> {
    let Some(parent) = dir.parent() else {
        return Vec::new();
    };
    let path = parent.join(&manifest.scene);
    if manifest.scene.is_empty() || !path.is_file() {
        return Vec::new();
    }
    let Ok(loaded) = wisp_scene::load(&path) else {
        return Vec::new();
    };
    if loaded.scene_hash != manifest.scene_hash {
        return Vec::new();
    }
    // The first frame at or after time t, by the manifest's own frame times.
    let frame_of = |t: f32| {
        let half_frame = 0.5 / manifest.fps;
        manifest
            .frames
            .iter()
            .find(|f| f.time + half_frame >= t)
            .map_or(manifest.frame_end, |f| f.frame)
    };
    windows(&loaded.scene, frame_of)
}

/// `scene`'s keyframes as `[{label, kind, group, start, end}]`, their times
/// turned into frames by `frame_of`.
pub(crate) fn windows(
    scene: &wisp_scene::types::Scene,
    frame_of: impl Fn(f32) -> u32,
) -> Vec<Value> {
    scene
        .keyframes
        .iter()
        .enumerate()
        .map(|(i, k)| {
            let c = k.common();
            json!({
                "label": format!("keyframes[{i}].{}", k.kind()),
                "kind": k.kind(),
                "group": c.group,
                "start": frame_of(c.start),
                "end": frame_of(c.end),
            })
        })
        .collect()
}
