//! `wisp run --shard I/N` and `wisp merge`: a run split by particles over
//! machines, and put back together byte for byte.
//!
//! A shard cache is an ordinary cache folder whose frames are in the
//! lossless `state` format and which holds `shard.json`: which shard it is,
//! the run it belongs to, the formats the merged cache is to have, and the
//! keyframe statistics' raw sums over its particles. `wisp merge` reads the
//! shards' state frames in shard order (shard `i` owns the `i`-th contiguous
//! particle range, so concatenation is the whole run's particle order),
//! encodes each merged frame with the real encoders, and merges the
//! statistics exactly (fixed-point sums): the merged cache equals the
//! single-machine cache byte for byte. See ARCHITECTURE.md, "Sharding".

use std::path::{Path, PathBuf};
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use wisp_core::KeyframeStats;
use wisp_export::state::{append_state_frame, StateFrame, STATE_PATTERN};
use wisp_export::RunInfo;

use crate::error::CliError;

/// The name of a shard cache's description file.
pub const SHARD_FILE: &str = "shard.json";
/// Version of `shard.json`.
pub const SHARD_VERSION: u32 = 1;

/// `--shard I/N`: shard `index` of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ShardArg {
    /// 0-based shard index, below `count`.
    pub index: u32,
    /// Number of shards, at least 1.
    pub count: u32,
}

impl FromStr for ShardArg {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || format!("\"{s}\": expected I/N with 0 <= I < N, e.g. 0/4");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index: u32 = i.trim().parse().map_err(|_| bad())?;
        let count: u32 = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }
}

impl ShardArg {
    /// The default shard cache folder beside the run's cache folder `dir`.
    pub fn default_dir(self, dir: &Path) -> PathBuf {
        let name = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "cache".into());
        dir.with_file_name(format!("{name}.shard-{}-of-{}", self.index, self.count))
    }
}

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
}

/// Refuse, before simulating, merged-cache formats this wisp cannot write.
pub fn check_formats(formats: &[String]) -> Result<(), CliError> {
    let registry = wisp_export::EncoderRegistry::builtin();
    let known: Vec<&str> = registry.names().collect();
    if formats.is_empty() {
        return Err(CliError::user("--format: no output format asked for"));
    }
    for f in formats {
        if !known.contains(&f.as_str()) {
            return Err(CliError::user(format!(
                "--format: unknown output format \"{f}\" (known: {})",
                known.join(", ")
            )));
        }
    }
    Ok(())
}

fn read_info(dir: &Path) -> Result<ShardInfo, CliError> {
    let path = dir.join(SHARD_FILE);
    let bytes = std::fs::read(&path).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            CliError::user(format!(
                "{}: not a shard cache (no {SHARD_FILE}; make one with wisp run --shard I/N)",
                dir.display()
            ))
        } else {
            CliError::user(format!("{}: {e}", path.display()))
        }
    })?;
    let info: ShardInfo = serde_json::from_slice(&bytes)
        .map_err(|e| CliError::user(format!("{}: {e}", path.display())))?;
    if info.wisp_shard != SHARD_VERSION {
        return Err(CliError::user(format!(
            "{}: shard format version {}; this wisp reads version {SHARD_VERSION}",
            path.display(),
            info.wisp_shard
        )));
    }
    Ok(info)
}

/// `wisp merge SHARD_DIR... --out DIR`.
pub fn merge(dirs: &[PathBuf], out: &Path, quiet: bool) -> Result<(), CliError> {
    crate::cache::stop_cleanly_on_interrupt();
    let started = std::time::Instant::now();
    let mut shards: Vec<(ShardInfo, &PathBuf)> = Vec::with_capacity(dirs.len());
    for d in dirs {
        shards.push((read_info(d)?, d));
    }
    shards.sort_by_key(|(s, _)| s.index);
    let (first, first_dir) = shards
        .first()
        .ok_or_else(|| CliError::user("merge: no shard folders given"))?;
    let count = first.count;
    for (s, d) in &shards {
        let differs = |what: &str| {
            CliError::user(format!(
                "{}: {what} differs from {}'s; the shards are not of one run",
                d.display(),
                first_dir.display()
            ))
        };
        if s.count != count {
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
    for w in shards.windows(2) {
        if w[0].0.index == w[1].0.index {
            return Err(CliError::user(format!(
                "{} and {} are both shard {}/{count}",
                w[0].1.display(),
                w[1].1.display(),
                w[0].0.index
            )));
        }
    }
    let missing: Vec<String> = (0..count)
        .filter(|i| !shards.iter().any(|(s, _)| s.index == *i))
        .map(|i| format!("{i}/{count}"))
        .collect();
    if !missing.is_empty() {
        return Err(CliError::user(format!(
            "merge: shard {} missing (got {} of {count} shards)",
            missing.join(", "),
            shards.len()
        )));
    }
    let mut end = 0u64;
    for (s, d) in &shards {
        if s.first != end || s.end < s.first {
            return Err(CliError::user(format!(
                "{}: holds particles {}..{}, expected the range to start at {end}",
                d.display(),
                s.first,
                s.end
            )));
        }
        end = s.end;
    }
    if end != first.particles {
        return Err(CliError::user(format!(
            "merge: the shards hold {end} of {} particles",
            first.particles
        )));
    }

    let run = first.run.clone();
    let (frame_start, frame_end) = (run.frame_start, run.frame_end);
    let mut writer = crate::cache::open_run(out, &first.formats, &first.attributes, run)?;
    let mut merged = StateFrame::default();
    let mut sink = crate::cache::FramesOnly(&mut writer);
    for number in frame_start..=frame_end {
        merged.clear();
        for (s, d) in &shards {
            let name =
                wisp_export::manifest::expand_pattern(STATE_PATTERN, number).unwrap_or_default();
            let before = merged.position.len() as u64;
            append_state_frame(&d.join(&name), &mut merged)
                .map_err(|e| CliError::user(e.to_string()))?;
            let got = merged.position.len() as u64 - before;
            if merged.number != number || got != s.end - s.first {
                return Err(CliError::user(format!(
                    "{}: frame {} with {got} particles, expected frame {number} with {}",
                    d.join(&name).display(),
                    merged.number,
                    s.end - s.first
                )));
            }
        }
        use wisp_core::FrameSink;
        sink.write_frame(&merged.frame()).map_err(|e| {
            if e.is::<crate::cache::Interrupted>() {
                CliError::interrupted(e.to_string())
            } else {
                match e.downcast::<wisp_export::ExportError>() {
                    Ok(x) => CliError::user(x.to_string()),
                    Err(e) => CliError::internal(e.to_string()),
                }
            }
        })?;
    }
    let mut stats = Vec::with_capacity(first.keyframes.len());
    for k in 0..first.keyframes.len() {
        let parts: Vec<KeyframeStats> =
            shards.iter().map(|(s, _)| s.keyframes[k].clone()).collect();
        let merged = KeyframeStats::merge(&parts).ok_or_else(|| {
            CliError::user(format!(
                "merge: keyframe {k} (\"{}\") differs between the shards",
                first.keyframes[k].label
            ))
        })?;
        stats.push(crate::cache::stats_json(&merged));
    }
    writer.set_keyframe_stats(stats);
    writer.commit().map_err(|e| CliError::user(e.to_string()))?;
    if !quiet {
        say!(
            "wisp: merged {count} shards into {} ({} frames, {} particles, {}) in {:.2} s",
            out.display(),
            frame_end - frame_start + 1,
            first.particles,
            first.formats.join(", "),
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_arguments_parse_and_refuse_nonsense() {
        assert_eq!(
            "2/7".parse::<ShardArg>(),
            Ok(ShardArg { index: 2, count: 7 })
        );
        for bad in ["7/7", "0/0", "1", "-1/3", "a/b", "1/3/4", ""] {
            assert!(bad.parse::<ShardArg>().is_err(), "{bad}");
        }
        let s = ShardArg { index: 1, count: 3 };
        assert_eq!(
            s.default_dir(Path::new("/x/howdy")),
            PathBuf::from("/x/howdy.shard-1-of-3")
        );
    }
}
