//! The subcommands. Each parses nothing itself: it calls the libraries and
//! turns their errors into [`CliError`]s.

use crate::error::CliError;
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;
use wisp_scene::{LoadedScene, SceneError};

fn scene_error(e: SceneError) -> CliError {
    CliError::user(e.to_string())
}

/// Load, validate and build a scene; errors are the user's.
pub(crate) fn load_and_build(path: &Path) -> Result<(LoadedScene, wisp_core::SimSpec), CliError> {
    let loaded = wisp_scene::load(path).map_err(scene_error)?;
    let spec = loaded.build().map_err(scene_error)?;
    Ok((loaded, spec))
}

/// Prepare the solver; keyframe problems are located in the scene.
pub(crate) fn new_simulation(
    loaded: &LoadedScene,
    spec: wisp_core::SimSpec,
) -> Result<wisp_core::Simulation, CliError> {
    wisp_core::Simulation::new(spec).map_err(|e| match loaded.locate_sim_error(&e) {
        Some(located) => scene_error(located),
        None => CliError::internal(e.to_string()),
    })
}

/// `wisp validate`.
pub fn validate(scene: &Path) -> Result<(), CliError> {
    let loaded = wisp_scene::load(scene).map_err(scene_error)?;
    // Building emits every particle: refuse what could not fit first.
    crate::limits::check_memory(&loaded)?;
    let spec = loaded.build().map_err(scene_error)?;
    let n = spec.particles.len();
    let frames = spec.timing.frames;
    new_simulation(&loaded, spec)?;
    out!("{}: ok ({n} particles, {frames} frames)", scene.display());
    Ok(())
}

/// `wisp schema`.
pub fn schema() -> Result<(), CliError> {
    let text = serde_json::to_string_pretty(&wisp_scene::json_schema())
        .map_err(|e| CliError::internal(format!("serialising the schema: {e}")))?;
    out!("{text}");
    Ok(())
}

/// Progress on a terminal: a bar; otherwise plain log lines every ~10 %.
struct Progress {
    bar: Option<ProgressBar>,
    quiet: bool,
    started: Instant,
    particles: usize,
    last_logged: u32,
}

impl Progress {
    fn new(frames: u32, particles: usize, quiet: bool) -> Self {
        let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
            let bar = ProgressBar::new(frames as u64);
            if let Ok(style) = ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {bar:40.cyan/blue} frame {pos}/{len} · {msg} · ETA {eta}",
            ) {
                bar.set_style(style.progress_chars("=> "));
            }
            bar.set_message(format!("{particles} particles"));
            bar
        });
        Self {
            bar,
            quiet,
            started: Instant::now(),
            particles,
            last_logged: 0,
        }
    }

    fn frame(&mut self, frame: u32, frames: u32) {
        if let Some(bar) = &self.bar {
            bar.set_position(frame as u64);
        } else if !self.quiet {
            let step = (frames / 10).max(1);
            if frame == frames || frame >= self.last_logged + step {
                self.last_logged = frame;
                say!(
                    "wisp: frame {frame}/{frames} ({} particles, {:.1} s)",
                    self.particles,
                    self.started.elapsed().as_secs_f64()
                );
            }
        }
    }

    fn done(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

/// When `wisp run` checkpoints: every `frames` frames, or (by default)
/// whenever [`CHECKPOINT_INTERVAL`] of wall time has passed since the last.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CheckpointEvery {
    /// Never.
    Never,
    /// Every this many frames.
    Frames(u32),
    /// By wall time.
    Auto,
}

/// The shortest default time between checkpoints.
pub const CHECKPOINT_INTERVAL: std::time::Duration = std::time::Duration::from_secs(20);

/// The default time after a checkpoint of `bytes` before the next: at least
/// [`CHECKPOINT_INTERVAL`], and long enough that writing checkpoints (about
/// 130 bytes a particle) at a modest 100 MB/s stays under 5 % of the run.
fn next_checkpoint_after(bytes: usize) -> std::time::Duration {
    let write_seconds = bytes as f64 / 100e6;
    CHECKPOINT_INTERVAL.max(std::time::Duration::from_secs_f64(20.0 * write_seconds))
}

/// The options of `wisp run` beyond the scene.
pub struct RunOptions {
    /// `--out`.
    pub out: Option<PathBuf>,
    /// `--format`.
    pub formats: Option<Vec<String>>,
    /// `--quiet`.
    pub quiet: bool,
    /// `--force`.
    pub force: bool,
    /// `--shard I/N`.
    pub shard: Option<crate::shard::ShardArg>,
    /// `--resume`.
    pub resume: bool,
    /// `--checkpoint-every`.
    pub checkpoint_every: CheckpointEvery,
}

/// `wisp run`.
pub fn run(scene: &Path, opts: RunOptions) -> Result<(), CliError> {
    let RunOptions {
        out,
        formats,
        quiet,
        force,
        shard,
        resume,
        checkpoint_every,
    } = opts;
    // Before anything is written, so a signal can never skip the clean-up.
    crate::cache::stop_cleanly_on_interrupt();
    let started = Instant::now();
    let loaded = wisp_scene::load(scene).map_err(scene_error)?;
    let mut output = loaded.output();
    match (out, shard) {
        (Some(dir), _) => output.dir = dir,
        (None, Some(s)) => output.dir = s.default_dir(&output.dir),
        (None, None) => {}
    }
    let format_names: Vec<String> = match formats {
        Some(names) => names
            .into_iter()
            .map(|s| s.trim().to_string())
            .filter(|s| !s.is_empty())
            .collect(),
        None => output
            .formats
            .iter()
            .map(|f| f.as_str().to_string())
            .collect(),
    };
    // A shard cache holds lossless state frames; `wisp merge` writes the
    // formats asked for here.
    let cache_formats = match shard {
        Some(_) => {
            crate::shard::check_formats(&format_names)?;
            vec!["state".to_string()]
        }
        None => format_names.clone(),
    };
    // Refused up front, before emission allocates the particles.
    crate::limits::check(&loaded, &output, &cache_formats, force)?;
    let spec = loaded.build().map_err(scene_error)?;
    let particles = spec.particles.len();
    let frames = spec.timing.frames;
    let groups = group_ranges(&spec);
    let timing = spec.timing;
    let mut sim = new_simulation(&loaded, spec)?;
    if let Some(s) = shard {
        sim.shard(s.index, s.count)
            .map_err(|e| CliError::user(format!("--shard: {e}")))?;
    }
    let mut writer = if resume {
        match crate::cache::resume(&loaded, &output, &cache_formats, &groups, timing)? {
            wisp_export::Resumed::Fresh(w) => {
                if !quiet {
                    say!(
                        "wisp: no interrupted run of {} to resume; starting",
                        output.dir.display()
                    );
                }
                w
            }
            wisp_export::Resumed::Continue {
                writer,
                frame,
                payload,
            } => {
                sim.restore(&payload).map_err(|e| {
                    CliError::user(format!(
                        "{}: {e}; run without --resume to start over",
                        output.dir.display()
                    ))
                })?;
                if !quiet {
                    say!(
                        "wisp: resuming {} after frame {frame}",
                        output.dir.display()
                    );
                }
                writer
            }
        }
    } else {
        crate::cache::open(&loaded, &output, &cache_formats, &groups, timing)?
    };
    let mut progress = Progress::new(frames, particles, quiet);
    // Frames go to the writer with a checkpoint now and then; the manifest
    // is written once the statistics are known, by the commit below.
    let mut last_checkpoint = Instant::now();
    let mut checkpoint_gap = CHECKPOINT_INTERVAL;
    let mut result = Ok(());
    while sim.frames_done() < frames {
        let f = match sim.write_next_frame(&mut crate::cache::FramesOnly(&mut writer)) {
            Ok(f) => f,
            Err(e) => {
                result = Err(e);
                break;
            }
        };
        progress.frame(f, frames);
        let due = f < frames
            && match checkpoint_every {
                CheckpointEvery::Never => false,
                CheckpointEvery::Frames(n) => f % n.max(1) == 0,
                CheckpointEvery::Auto => last_checkpoint.elapsed() >= checkpoint_gap,
            };
        if due {
            let pushed = sim.checkpoint().and_then(|bytes| {
                checkpoint_gap = next_checkpoint_after(bytes.len());
                writer
                    .push_checkpoint(bytes)
                    .map_err(|e| wisp_core::SimError::Sink {
                        frame: f,
                        source: Box::new(e),
                    })
            });
            if let Err(e) = pushed {
                result = Err(e);
                break;
            }
            last_checkpoint = Instant::now();
        }
    }
    progress.done();
    if let Err(e) = result {
        let e = crate::cache::sim_error(&loaded, e);
        if e.is_interrupted() {
            if let Some(at) = writer.keep_for_resume() {
                return Err(CliError::interrupted(format!(
                    "interrupted: frames up to {at} are kept in {}; continue with \
                     `wisp run {} --resume` (same --out/--format/--shard)",
                    writer.temp_dir().display(),
                    scene.display()
                )));
            }
        }
        return Err(e);
    }
    writer.set_keyframe_stats(sim.stats().iter().map(crate::cache::stats_json).collect());
    if let Some(s) = shard {
        let owned = sim.owned();
        let info = crate::shard::ShardInfo {
            wisp_shard: crate::shard::SHARD_VERSION,
            index: s.index,
            count: s.count,
            particles: particles as u64,
            first: owned.start as u64,
            end: owned.end as u64,
            formats: format_names.clone(),
            attributes: output
                .attributes
                .iter()
                .map(|a| a.as_str().to_string())
                .collect(),
            run: crate::cache::run_info(&loaded, &groups, timing),
            keyframes: sim.stats(),
        };
        let bytes = serde_json::to_vec_pretty(&info).map_err(|e| {
            CliError::internal(format!("writing {}: {e}", crate::shard::SHARD_FILE))
        })?;
        writer
            .add_file(crate::shard::SHARD_FILE, bytes)
            .map_err(|e| CliError::internal(e.to_string()))?;
    }
    writer.commit().map_err(|e| {
        crate::cache::sim_error(
            &loaded,
            wisp_core::SimError::Sink {
                frame: frames,
                source: Box::new(e),
            },
        )
    })?;
    if !quiet {
        say!(
            "wisp: wrote {} ({frames} frames, {particles} particles, {}) in {:.2} s",
            output.dir.display(),
            format_names.join(", "),
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// Groups as (name, first index, count), assuming particles are grouped
/// contiguously as the scene builder emits them.
fn group_ranges(spec: &wisp_core::SimSpec) -> Vec<(String, u32, u32)> {
    let mut ranges: Vec<(String, u32, u32)> = Vec::new();
    for (i, &g) in spec.particles.group.iter().enumerate() {
        match ranges.last_mut() {
            Some(last) if last.0 == spec.groups[g as usize] => last.2 += 1,
            _ => ranges.push((spec.groups[g as usize].clone(), i as u32, 1)),
        }
    }
    ranges
}

/// `wisp inspect`: the manifest's summary and, with `--frame`, what that
/// frame's files actually hold.
pub fn inspect(dir: &Path, frame: Option<u32>, json: bool) -> Result<(), CliError> {
    let manifest = wisp_export::read_manifest(dir).map_err(|e| CliError::user(e.to_string()))?;
    let mut frame_report = Vec::new();
    if let Some(n) = frame {
        if n < manifest.frame_start || n > manifest.frame_end {
            return Err(CliError::user(format!(
                "--frame {n}: the cache holds frames {}..{}",
                manifest.frame_start, manifest.frame_end
            )));
        }
        for format in manifest.formats.keys() {
            let Some(path) = manifest.frame_path(dir, format, n) else {
                continue;
            };
            let data = match format.as_str() {
                "glb" => wisp_export::read_glb_frame(&path),
                "ply" => wisp_export::read_ply_frame(&path),
                _ => continue,
            }
            .map_err(|e| CliError::user(e.to_string()))?;
            let bounds = wisp_export::manifest::Bounds::of(&data.positions);
            let mut attrs = vec!["position", "color"];
            for (name, present) in [
                ("velocity", data.velocities.is_some()),
                ("id", data.ids.is_some()),
                ("radius", data.radii.is_some()),
                ("age", data.ages.is_some()),
            ] {
                if present {
                    attrs.push(name);
                }
            }
            frame_report.push(serde_json::json!({
                "format": format, "file": path.file_name().map(|f| f.to_string_lossy().into_owned()),
                "count": data.len(), "bounds": bounds, "attributes": attrs,
            }));
        }
    }
    if json {
        let v = serde_json::json!({
            "dir": dir, "scene": manifest.scene, "wisp_version": manifest.wisp_version,
            "fps": manifest.fps, "frame_start": manifest.frame_start, "frame_end": manifest.frame_end,
            "particle_count": manifest.particle_count, "fixed_count": manifest.fixed_count,
            "groups": manifest.groups, "attributes": manifest.attributes,
            "formats": manifest.formats, "bounds": manifest.bounds, "frame": frame_report,
        });
        out!(
            "{}",
            serde_json::to_string_pretty(&v).map_err(|e| CliError::internal(e.to_string()))?
        );
        return Ok(());
    }
    let fmt_bounds = |b: &Option<wisp_export::manifest::Bounds>| match b {
        Some(b) => format!(
            "[{:.3}, {:.3}, {:.3}] .. [{:.3}, {:.3}, {:.3}]",
            b.min[0], b.min[1], b.min[2], b.max[0], b.max[1], b.max[2]
        ),
        None => "empty".to_string(),
    };
    out!("cache       {}", dir.display());
    out!("scene       {} ({})", manifest.scene, manifest.scene_hash);
    out!("written by  wisp {}", manifest.wisp_version);
    out!(
        "frames      {}..{} at {} fps ({:.2} s), {} substeps",
        manifest.frame_start,
        manifest.frame_end,
        manifest.fps,
        (manifest.frame_end - manifest.frame_start) as f32 / manifest.fps,
        manifest.substeps
    );
    out!(
        "particles   {}{}",
        manifest.particle_count,
        if manifest.fixed_count {
            " (fixed count)"
        } else {
            " (varying)"
        }
    );
    for g in &manifest.groups {
        out!(
            "  group     {} (ids {}..{})",
            g.name,
            g.first,
            g.first as u64 + g.count as u64
        );
    }
    let attrs: Vec<String> = manifest
        .attributes
        .iter()
        .map(|a| match &a.encoding {
            Some(enc) => format!("{} {} ({enc})", a.name, a.ty),
            None => format!("{} {}", a.name, a.ty),
        })
        .collect();
    out!("attributes  {}", attrs.join(", "));
    for (name, f) in &manifest.formats {
        out!("format      {name}: {}", f.pattern);
    }
    out!("bounds      {}", fmt_bounds(&manifest.bounds));
    for r in frame_report {
        out!(
            "frame {}    {}: {} particles, bounds {}, attributes {}",
            frame.unwrap_or(0),
            r["file"].as_str().unwrap_or(""),
            r["count"],
            serde_json::to_string(&r["bounds"]).unwrap_or_default(),
            serde_json::to_string(&r["attributes"]).unwrap_or_default()
        );
    }
    Ok(())
}
