//! Shard merge: the shard caches of one run (`wisp run --shard I/N`, see
//! [`crate::shard`]) put back together byte for byte.
//!
//! Shard `i` owns the `i`-th contiguous particle range, so reading the
//! shards' `state` frames in shard order concatenates them into the whole
//! run's particle order; each merged frame is encoded with the real
//! encoders, and the keyframe statistics are merged exactly (fixed-point
//! sums, [`KeyframeStats::merge`]): the merged cache equals the
//! single-machine cache byte for byte. See ARCHITECTURE.md, "Sharding".

use std::fmt;
use std::path::{Path, PathBuf};

use wisp_core::{FrameSink, KeyframeStats};

use crate::manifest::{expand_pattern, KeyframeEntry};
use crate::shard::ShardInfo;
use crate::state::{append_state_frame, StateFrame, STATE_PATTERN};
use crate::{Attributes, CacheWriter, ExportError};

/// Why a merge failed.
#[derive(Debug)]
pub enum MergeError {
    /// The folders are not the complete, consistent shards of one run, or
    /// a shard's file is missing or unreadable (the message names it).
    Shards(String),
    /// The merged cache's attributes are not known to this build.
    Attributes(ExportError),
    /// The merged cache could not be set up: an unknown format, an
    /// unwritable folder, a folder that is not a cache.
    Setup(ExportError),
    /// Encoding or writing a merged frame or the manifest failed.
    Write(ExportError),
    /// Any other failure of the cache writer.
    Other(String),
    /// The caller's `stop` asked to stop between frames; nothing was written.
    Stopped,
}

impl fmt::Display for MergeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MergeError::Shards(m) | MergeError::Other(m) => f.write_str(m),
            MergeError::Attributes(e) | MergeError::Setup(e) | MergeError::Write(e) => e.fmt(f),
            MergeError::Stopped => f.write_str("interrupted: no cache was written"),
        }
    }
}

impl std::error::Error for MergeError {}

/// The checked shards of one run, in shard order.
#[derive(Debug)]
pub struct ShardSet {
    shards: Vec<(ShardInfo, PathBuf)>,
}

impl ShardSet {
    /// Reads every folder's `shard.json` and checks that together they are
    /// all shards of one run, each once, covering its particles in order.
    pub fn open(dirs: &[PathBuf]) -> Result<Self, MergeError> {
        let mut shards = Vec::with_capacity(dirs.len());
        for d in dirs {
            shards.push((ShardInfo::read(d).map_err(MergeError::Shards)?, d.clone()));
        }
        shards.sort_by_key(|(s, _)| s.index);
        if shards.is_empty() {
            return Err(MergeError::Shards("merge: no shard folders given".into()));
        }
        let set = Self { shards };
        set.check_one_run()?;
        set.check_each_once()?;
        set.check_ranges()?;
        Ok(set)
    }

    /// The first shard's description: the run, its formats and attributes.
    pub fn info(&self) -> &ShardInfo {
        &self.shards[0].0
    }

    fn check_one_run(&self) -> Result<(), MergeError> {
        let (first, first_dir) = &self.shards[0];
        for (s, d) in &self.shards {
            let differs = |what: &str| {
                MergeError::Shards(format!(
                    "{}: {what} differs from {}'s; the shards are not of one run",
                    d.display(),
                    first_dir.display()
                ))
            };
            if s.count != first.count {
                return Err(differs("the shard count"));
            }
            if s.run != first.run || s.particles != first.particles {
                return Err(differs("the run (scene, seed, timing or wisp version)"));
            }
            if s.formats != first.formats || s.attributes != first.attributes {
                return Err(differs("the output formats or attributes"));
            }
            if s.keyframes.len() != first.keyframes.len() {
                return Err(differs("the keyframe list"));
            }
        }
        Ok(())
    }

    fn check_each_once(&self) -> Result<(), MergeError> {
        let count = self.info().count;
        for w in self.shards.windows(2) {
            if w[0].0.index == w[1].0.index {
                return Err(MergeError::Shards(format!(
                    "{} and {} are both shard {}/{count}",
                    w[0].1.display(),
                    w[1].1.display(),
                    w[0].0.index
                )));
            }
        }
        let missing: Vec<String> = (0..count)
            .filter(|i| !self.shards.iter().any(|(s, _)| s.index == *i))
            .map(|i| format!("{i}/{count}"))
            .collect();
        if !missing.is_empty() {
            return Err(MergeError::Shards(format!(
                "merge: shard {} missing (got {} of {count} shards)",
                missing.join(", "),
                self.shards.len()
            )));
        }
        Ok(())
    }

    fn check_ranges(&self) -> Result<(), MergeError> {
        let mut end = 0u64;
        for (s, d) in &self.shards {
            if s.first != end || s.end < s.first {
                return Err(MergeError::Shards(format!(
                    "{}: holds particles {}..{}, expected the range to start at {end}",
                    d.display(),
                    s.first,
                    s.end
                )));
            }
            end = s.end;
        }
        let particles = self.info().particles;
        if end != particles {
            return Err(MergeError::Shards(format!(
                "merge: the shards hold {end} of {particles} particles"
            )));
        }
        Ok(())
    }

    /// Reads frame `number` of every shard into `merged`, in shard order.
    fn read_frame(&self, number: u32, merged: &mut StateFrame) -> Result<(), MergeError> {
        merged.clear();
        let name = expand_pattern(STATE_PATTERN, number).unwrap_or_default();
        for (s, d) in &self.shards {
            let before = merged.position.len() as u64;
            append_state_frame(&d.join(&name), merged)
                .map_err(|e| MergeError::Shards(e.to_string()))?;
            let got = merged.position.len() as u64 - before;
            if let Some(why) = damage(merged, before as usize, s.particles) {
                return Err(MergeError::Shards(format!(
                    "{}: {why}: the shard frame is damaged",
                    d.join(&name).display()
                )));
            }
            // A shard's frame holds its living particles: ids ascending
            // inside its range (all of it when nobody is born or dies).
            let ids = &merged.id[before as usize..];
            let in_range = ids
                .iter()
                .all(|&i| (s.first..s.end).contains(&u64::from(i)))
                && ids.windows(2).all(|w| w[0] < w[1]);
            if merged.number != number || got > s.end - s.first || !in_range {
                return Err(MergeError::Shards(format!(
                    "{}: frame {} with {got} particles, expected frame {number} with at most {} \
                     (ids {}..{}, ascending)",
                    d.join(&name).display(),
                    merged.number,
                    s.end - s.first,
                    s.first,
                    s.end
                )));
            }
        }
        Ok(())
    }

    /// The run's keyframe statistics: each keyframe's shard sums merged.
    pub fn keyframe_stats(&self) -> Result<Vec<KeyframeEntry>, MergeError> {
        let first = self.info();
        let mut stats = Vec::with_capacity(first.keyframes.len());
        for k in 0..first.keyframes.len() {
            let parts: Vec<KeyframeStats> = self
                .shards
                .iter()
                .map(|(s, _)| s.keyframes[k].clone())
                .collect();
            let merged = KeyframeStats::merge(&parts).ok_or_else(|| {
                MergeError::Shards(format!(
                    "merge: keyframe {k} (\"{}\") differs between the shards",
                    first.keyframes[k].label
                ))
            })?;
            stats.push(KeyframeEntry::from(&merged));
        }
        Ok(stats)
    }

    /// Writes the merged cache into `out`: every frame re-encoded in the
    /// run's formats, then the merged statistics and the manifest. `stop`
    /// is asked before each frame; when it says yes, the partial cache is
    /// removed and [`MergeError::Stopped`] returned.
    pub fn write(&self, out: &Path, stop: &dyn Fn() -> bool) -> Result<(), MergeError> {
        let first = self.info();
        let run = first.run.clone();
        let (frame_start, frame_end) = (run.frame_start, run.frame_end);
        let attributes = Attributes::from_names(first.attributes.iter().map(String::as_str))
            .map_err(MergeError::Attributes)?;
        let names: Vec<&str> = first.formats.iter().map(String::as_str).collect();
        let options = crate::WriterOptions {
            instance: first.instance.clone().map(std::sync::Arc::new),
            ..crate::WriterOptions::default()
        };
        let registry = crate::EncoderRegistry::builtin();
        let mut writer =
            CacheWriter::with_registry(out, &names, attributes, run, &registry, options)
                .map_err(MergeError::Setup)?;
        let mut merged = StateFrame::default();
        for number in frame_start..=frame_end {
            self.read_frame(number, &mut merged)?;
            if stop() {
                return Err(MergeError::Stopped);
            }
            writer
                .write_frame(&merged.frame())
                .map_err(|e| match e.downcast::<ExportError>() {
                    Ok(x) => MergeError::Write(*x),
                    Err(e) => MergeError::Other(e.to_string()),
                })?;
        }
        writer.set_keyframe_stats(self.keyframe_stats()?);
        writer.commit().map_err(MergeError::Write)?;
        Ok(())
    }
}

/// What no run writes in the particles `from..` of `f` (a run of
/// `particles` particles): a non-finite position or velocity, an id past the
/// run's. A flipped bit shows as one of these more often than not, and the
/// cache writer's own error would not name the shard's file.
fn damage(f: &StateFrame, from: usize, particles: u64) -> Option<String> {
    let finite = |v: &glam::Vec3| v.is_finite();
    if let Some(i) = f.position[from..].iter().position(|p| !finite(p)) {
        return Some(format!(
            "particle {i} has the position {}",
            f.position[from + i]
        ));
    }
    if let Some(i) = f.velocity[from..].iter().position(|v| !finite(v)) {
        return Some(format!(
            "particle {i} has the velocity {}",
            f.velocity[from + i]
        ));
    }
    let bad_id = f.id[from..]
        .iter()
        .position(|&id| u64::from(id) >= particles);
    bad_id.map(|i| {
        format!(
            "particle {i} has the id {}, past the run's {particles} particles",
            f.id[from + i]
        )
    })
}

/// `wisp merge`: checks the shard caches in `dirs` ([`ShardSet::open`]) and
/// writes their merged cache into `out` ([`ShardSet::write`]); returns the
/// first shard's description (the run, its formats) for the caller's report.
pub fn merge_shards(
    dirs: &[PathBuf],
    out: &Path,
    stop: &dyn Fn() -> bool,
) -> Result<ShardInfo, MergeError> {
    crate::check_not_input(out, dirs, true).map_err(MergeError::Setup)?;
    let set = ShardSet::open(dirs)?;
    set.write(out, stop)?;
    Ok(set.info().clone())
}

/// What [`reference_shards`] wrote.
#[derive(Debug, Clone)]
pub struct ReferenceSummary {
    /// The shards' description (the run, its formats).
    pub info: ShardInfo,
    /// The referencing stage.
    pub stage: PathBuf,
    /// Its size in bytes.
    pub bytes: u64,
}

/// `wisp merge --format usd`: checks the shard caches in `dirs` like
/// [`merge_shards`], then writes into `out` only a small stage referencing
/// each shard's own USD stage (which `wisp run --shard` writes when the run
/// asks for usd), so no point is copied.
pub fn reference_shards(dirs: &[PathBuf], out: &Path) -> Result<ReferenceSummary, MergeError> {
    // The stage is one file written into `out`, which may hold the shards.
    crate::check_not_input(out, dirs, false).map_err(MergeError::Setup)?;
    let set = ShardSet::open(dirs)?;
    let run = set.info().run.clone();
    let name = crate::usd::stage_name(&run);
    let mut found = Vec::with_capacity(set.shards.len());
    for (s, d) in &set.shards {
        let stage = d.join(&name);
        let has_usd = crate::read_manifest(d)
            .map(|m| m.formats.contains_key("usd"))
            .unwrap_or(false);
        if !has_usd || !stage.is_file() {
            return Err(MergeError::Shards(format!(
                "{}: no USD stage {name} (run the shards with --format usd, or usd in output.formats)",
                d.display()
            )));
        }
        let full = stage
            .canonicalize()
            .map_err(|e| MergeError::Shards(format!("{}: {e}", stage.display())))?;
        found.push((s.index, full));
    }
    // Only now, with every shard checked, is anything created.
    std::fs::create_dir_all(out).map_err(|e| MergeError::Setup(ExportError::io(out, e)))?;
    let base = out
        .canonicalize()
        .map_err(|e| MergeError::Setup(ExportError::io(out, e)))?;
    let stages: Vec<crate::usd::ShardStage> = found
        .iter()
        .map(|(index, full)| crate::usd::ShardStage {
            index: *index,
            asset: relative_asset(&base, full),
        })
        .collect();
    let path = out.join(&name);
    let bytes =
        crate::usd::write_reference_stage(&path, &run, &stages).map_err(MergeError::Write)?;
    Ok(ReferenceSummary {
        info: set.info().clone(),
        stage: path,
        bytes,
    })
}

/// `target` relative to the folder `base` (both absolute), `/`-separated
/// as USD asset paths are: `../howdy.shard-0-of-3/howdy.usd`.
fn relative_asset(base: &Path, target: &Path) -> String {
    let b: Vec<_> = base.components().collect();
    let t: Vec<_> = target.components().collect();
    let common = b.iter().zip(&t).take_while(|(x, y)| x == y).count();
    let mut parts: Vec<String> = vec!["..".to_string(); b.len() - common];
    parts.extend(
        t[common..]
            .iter()
            .map(|c| c.as_os_str().to_string_lossy().into_owned()),
    );
    let joined = parts.join("/");
    if joined.starts_with("..") {
        joined
    } else {
        format!("./{joined}")
    }
}

#[cfg(test)]
mod tests {
    use super::relative_asset;
    use std::path::Path;

    #[test]
    fn asset_paths_are_relative_to_the_stage_folder() {
        let base = Path::new("/shots/merged");
        assert_eq!(
            relative_asset(base, Path::new("/shots/s0/howdy.usd")),
            "../s0/howdy.usd"
        );
        assert_eq!(
            relative_asset(base, Path::new("/shots/merged/s1/howdy.usd")),
            "./s1/howdy.usd"
        );
    }
}
