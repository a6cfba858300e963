//! Argument parsers shared by the subcommands: picture sizes, frame ranges,
//! `--shard I/N`, `x,y,z` vectors and `--threads`.

use std::path::{Path, PathBuf};
use std::str::FromStr;

use crate::error::CliError;

/// `WxH` (`x` or `X`, spaces around the numbers allowed) as two numbers;
/// `None` when it is not of that shape. The callers' value parsers add
/// their own limits and messages.
fn split_size(s: &str) -> Option<(u32, u32)> {
    let (w, h) = s.split_once(['x', 'X'])?;
    Some((w.trim().parse().ok()?, h.trim().parse().ok()?))
}

/// `--size WxH` of `wisp preview`: each 16..8192 pixels (pictures drawn in
/// memory).
pub fn parse_preview_size(s: &str) -> Result<(u32, u32), String> {
    let bad = || format!("\"{s}\": expected WxH, each 16..8192 pixels (e.g. 800x600)");
    let (w, h) = split_size(s).ok_or_else(bad)?;
    let dim = |n: u32| (16..=8192).contains(&n).then_some(n).ok_or_else(bad);
    Ok((dim(w)?, dim(h)?))
}

/// `--size WxH` of `wisp render` and `wisp farm`: each 1..16384 pixels
/// (what the renderers take).
pub fn parse_render_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = split_size(s).ok_or_else(|| format!("expected WxH, got {s:?}"))?;
    if w == 0 || h == 0 || w > 16384 || h > 16384 {
        return Err(format!("{s}: width and height must be 1..16384"));
    }
    Ok((w, h))
}

/// `a..b` or `n`, both ends given (`wisp render`, `wisp farm`).
pub fn parse_frames(s: &str) -> Result<(u32, u32), String> {
    let parse = |t: &str| {
        t.trim()
            .parse::<u32>()
            .map_err(|_| format!("expected a..b or n, got {s:?}"))
    };
    let (a, b) = match s.split_once("..") {
        Some((a, b)) => (parse(a)?, parse(b)?),
        None => {
            let n = parse(s)?;
            (n, n)
        }
    };
    if b < a {
        return Err(format!("{s}: the last frame is before the first"));
    }
    Ok((a, b))
}

/// `a..b`, `a..=b`, `a..`, `..b` or `n`: either end may stay open
/// (`wisp preview`).
pub fn parse_open_frames(s: &str) -> Result<(Option<u32>, Option<u32>), String> {
    let num = |t: &str| -> Result<Option<u32>, String> {
        let t = t.trim();
        if t.is_empty() {
            return Ok(None);
        }
        t.parse::<u32>()
            .map(Some)
            .map_err(|_| format!("\"{t}\" is not a frame number"))
    };
    let (a, b) = match s.split_once("..") {
        Some((a, b)) => (num(a)?, num(b.strip_prefix('=').unwrap_or(b))?),
        None => {
            let n = num(s)?.ok_or("expected a..b or a frame number")?;
            (Some(n), Some(n))
        }
    };
    if let (Some(a), Some(b)) = (a, b) {
        if a > b {
            return Err(format!("{a}..{b}: the first frame is after the last"));
        }
    }
    Ok((a, b))
}

/// Parse `x,y,z`.
pub fn parse_vec3(s: &str) -> Result<[f32; 3], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let [x, y, z] = parts.as_slice() else {
        return Err(format!("expected x,y,z (three numbers), got {s:?}"));
    };
    let n = |t: &str| {
        t.parse::<f32>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("{t:?} is not a finite number"))
    };
    Ok([n(x)?, n(y)?, n(z)?])
}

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

/// Threads per core `--threads` may ask for: results are the same for any
/// count, and beyond a few per core threads only cost (5 000 threads on 2
/// cores took 110 s for a 0.06 s run).
pub const THREADS_PER_CORE: usize = 8;

/// `--threads N`: sizes rayon's global pool (all cores when absent); 0 and
/// more than [`THREADS_PER_CORE`] per core are refused.
pub fn set_threads(threads: Option<usize>) -> Result<(), CliError> {
    if let Some(n) = threads {
        check_threads(n)?;
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .map_err(|e| CliError::internal(format!("cannot start {n} threads: {e}")))?;
    }
    Ok(())
}

/// `--threads N` must be 1 to [`THREADS_PER_CORE`] × the cores this
/// process may use.
pub fn check_threads(n: usize) -> Result<(), CliError> {
    let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
    let most = THREADS_PER_CORE * cores;
    if n == 0 || n > most {
        return Err(CliError::user(format!(
            "--threads {n}: expected 1 to {most} ({THREADS_PER_CORE} per core, {cores} cores \
             here); the cache is the same for any thread count"
        )));
    }
    Ok(())
}

/// Comma-separated `--format` names as given: trimmed, empty ones dropped.
pub fn format_names(given: &[String]) -> Vec<String> {
    given
        .iter()
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .collect()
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

    #[test]
    fn sizes_keep_each_command_s_limits() {
        assert_eq!(parse_preview_size("800x600"), Ok((800, 600)));
        assert_eq!(parse_preview_size(" 800 X 600 "), Ok((800, 600)));
        assert!(parse_preview_size("8x600").is_err());
        assert!(parse_preview_size("800").is_err());
        assert!(parse_preview_size("axb").is_err());
        assert_eq!(parse_render_size("8x6"), Ok((8, 6)));
        assert_eq!(parse_render_size("16384X1"), Ok((16384, 1)));
        assert!(parse_render_size("0x6").is_err());
        assert!(parse_render_size("16385x6").is_err());
    }

    #[test]
    fn frame_ranges() {
        assert_eq!(parse_frames("3..7"), Ok((3, 7)));
        assert_eq!(parse_frames("4"), Ok((4, 4)));
        assert!(parse_frames("7..3").is_err());
        assert_eq!(parse_open_frames("3..9"), Ok((Some(3), Some(9))));
        assert_eq!(parse_open_frames("3..=9"), Ok((Some(3), Some(9))));
        assert_eq!(parse_open_frames("3.."), Ok((Some(3), None)));
        assert_eq!(parse_open_frames("..9"), Ok((None, Some(9))));
        assert_eq!(parse_open_frames("7"), Ok((Some(7), Some(7))));
        assert!(parse_open_frames("9..3").is_err());
        assert!(parse_open_frames("a..b").is_err());
        assert!(parse_open_frames("").is_err());
    }
}
