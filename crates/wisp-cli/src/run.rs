//! `wisp run`: simulate a scene and write its cache (or, with `--shard`, a
//! shard cache for `wisp merge`), with checkpoints for `--resume`.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};
use wisp_core::{SimError, Simulation, Timing};
use wisp_export::shard::{ShardInfo, SHARD_FILE, SHARD_VERSION};
use wisp_export::{CacheWriter, Resumed};
use wisp_scene::{LoadedScene, OutputSettings};

use crate::args::{format_names, set_threads, ShardArg};
use crate::cache;
use crate::error::CliError;
use crate::scene::new_simulation;

/// Examples shown by `wisp run --help`.
pub const EXAMPLES: &str = "Examples:
  wisp run samples/drift_and_return.json
  wisp run samples/drift_and_return.json --out /tmp/drift --format glb,ply --threads 2
  wisp run scene.json --quiet";

/// Arguments of `wisp run`.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// The scene file (JSON).
    pub scene: PathBuf,
    /// Cache directory; default: output.dir of the scene, else the scene's name beside it. An existing one is replaced only if it is a wisp cache holding only what wisp wrote.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Comma-separated formats (glb, ply, ...); default: output.formats of the scene.
    #[arg(long, value_delimiter = ',')]
    pub format: Option<Vec<String>>,
    /// Worker threads (default: all cores). Results are identical for any value.
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress output.
    #[arg(long, short)]
    pub quiet: bool,
    /// Run even when the estimated memory or cache size exceeds what is available.
    #[arg(long)]
    pub force: bool,
    /// Compute only shard I of N (0 <= I < N) into a shard cache (default: the cache
    /// folder's name + .shard-I-of-N); `wisp merge` joins the N shards.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<ShardArg>,
    /// Continue the interrupted run of this cache from its last checkpoint (same scene,
    /// --out, --format and --shard); the result is byte-identical to an uninterrupted run.
    /// Without an interrupted run, starts one.
    #[arg(long)]
    pub resume: bool,
    /// Checkpoint every N frames for --resume (0: never); default: every 20 s, further
    /// apart for big runs (checkpoints stay under 5 % of the time).
    #[arg(long, value_name = "N")]
    pub checkpoint_every: Option<u32>,
}

impl RunArgs {
    /// A plain run of `scene` into `out` in `formats`, quiet, without
    /// checkpoints (`wisp bench`'s end-to-end scenarios).
    pub fn quiet_run(scene: &Path, out: &Path, formats: &[&str]) -> Self {
        Self {
            scene: scene.to_path_buf(),
            out: Some(out.to_path_buf()),
            format: Some(formats.iter().map(|f| f.to_string()).collect()),
            threads: None,
            quiet: true,
            force: false,
            shard: None,
            resume: false,
            checkpoint_every: Some(0),
        }
    }
}

/// `wisp run SCENE`: sizes the thread pool, then simulates and writes the cache.
pub fn run(args: &RunArgs) -> Result<(), CliError> {
    set_threads(args.threads)?;
    simulate(args)
}

/// When `wisp run` checkpoints: every `frames` frames, or (by default)
/// whenever [`CHECKPOINT_INTERVAL`] of wall time has passed since the last.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum CheckpointEvery {
    /// Never.
    Never,
    /// Every this many frames.
    Frames(u32),
    /// By wall time.
    Auto,
}

impl CheckpointEvery {
    fn from_arg(n: Option<u32>) -> Self {
        match n {
            None => Self::Auto,
            Some(0) => Self::Never,
            Some(n) => Self::Frames(n),
        }
    }
}

/// The shortest default time between checkpoints.
const CHECKPOINT_INTERVAL: Duration = Duration::from_secs(20);

/// The default time after a checkpoint of `bytes` before the next: at least
/// [`CHECKPOINT_INTERVAL`], and long enough that writing checkpoints (about
/// 130 bytes a particle) at a modest 100 MB/s stays under 5 % of the run.
fn next_checkpoint_after(bytes: usize) -> Duration {
    let write_seconds = bytes as f64 / 100e6;
    CHECKPOINT_INTERVAL.max(Duration::from_secs_f64(20.0 * write_seconds))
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

/// What a run needs once the scene is loaded and checked.
struct Job {
    loaded: LoadedScene,
    output: OutputSettings,
    /// The formats asked for (of the merged cache, for a shard).
    format_names: Vec<String>,
    /// The formats this run writes: `state` for a shard.
    cache_formats: Vec<String>,
    /// What renders frame (set once the scene is built).
    framing: crate::framing::Framing,
    /// The mesh of instanced glb frames (`output.instance`).
    instance: Option<std::sync::Arc<wisp_export::InstanceMesh>>,
}

/// The scene loaded, its output settings with the arguments applied, and
/// the limits checked: everything refused up front, before emission
/// allocates the particles.
fn prepare(args: &RunArgs) -> Result<Job, CliError> {
    let loaded = wisp_scene::load(&args.scene)?;
    let mut output = loaded.output();
    match (&args.out, args.shard) {
        (Some(dir), _) => output.dir = dir.clone(),
        (None, Some(s)) => output.dir = s.default_dir(&output.dir),
        (None, None) => {}
    }
    let format_names: Vec<String> = match &args.format {
        Some(names) => format_names(names),
        None => output
            .formats
            .iter()
            .map(|f| f.as_str().to_string())
            .collect(),
    };
    // A shard cache holds lossless state frames; `wisp merge` writes the
    // formats asked for here. With usd asked for, a shard also writes its own
    // stage, which `wisp merge --format usd` references instead of copying.
    let cache_formats = match args.shard {
        Some(_) => {
            cache::check_formats(&format_names)?;
            let mut f = vec!["state".to_string()];
            if format_names.iter().any(|n| n == "usd") {
                f.push("usd".to_string());
            }
            f
        }
        None => format_names.clone(),
    };
    crate::limits::check(&loaded, &output, &cache_formats, args.force)?;
    let instance = cache::instance(&loaded)?;
    Ok(Job {
        loaded,
        output,
        format_names,
        cache_formats,
        framing: Default::default(),
        instance,
    })
}

/// The cache writer: a fresh one, or with `--resume` the interrupted run's,
/// whose checkpoint is restored into `sim`.
fn open_writer(
    args: &RunArgs,
    job: &Job,
    sim: &mut Simulation,
    groups: &[(String, u32, u32)],
    timing: Timing,
) -> Result<CacheWriter, CliError> {
    let (loaded, output) = (&job.loaded, &job.output);
    if !args.resume {
        return cache::open(
            loaded,
            output,
            &job.cache_formats,
            groups,
            timing,
            job.framing,
            job.instance.clone(),
        );
    }
    match cache::resume(
        loaded,
        output,
        &job.cache_formats,
        groups,
        timing,
        job.framing,
        job.instance.clone(),
    )? {
        Resumed::Fresh(w) => {
            if !args.quiet {
                say!(
                    "wisp: no interrupted run of {} to resume; starting",
                    output.dir.display()
                );
            }
            Ok(w)
        }
        Resumed::Continue {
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
            if !args.quiet {
                say!(
                    "wisp: resuming {} after frame {frame}",
                    output.dir.display()
                );
            }
            Ok(writer)
        }
    }
}

/// Simulates every frame into `writer` with a checkpoint now and then; the
/// manifest is written once the statistics are known, by the commit after.
fn write_frames(
    sim: &mut Simulation,
    writer: &mut CacheWriter,
    every: CheckpointEvery,
    progress: &mut Progress,
    frames: u32,
) -> Result<(), SimError> {
    let mut last_checkpoint = Instant::now();
    let mut checkpoint_gap = CHECKPOINT_INTERVAL;
    while sim.frames_done() < frames {
        let f = sim.write_next_frame(&mut cache::FramesOnly(writer))?;
        progress.frame(f, frames);
        let due = f < frames
            && match every {
                CheckpointEvery::Never => false,
                CheckpointEvery::Frames(n) => f % n.max(1) == 0,
                CheckpointEvery::Auto => last_checkpoint.elapsed() >= checkpoint_gap,
            };
        if due {
            let bytes = sim.checkpoint()?;
            checkpoint_gap = next_checkpoint_after(bytes.len());
            writer.push_checkpoint(bytes).map_err(|e| SimError::Sink {
                frame: f,
                source: Box::new(e),
            })?;
            last_checkpoint = Instant::now();
        }
    }
    Ok(())
}

/// A failed run's error; an interrupted one keeps its frames for `--resume`
/// when a checkpoint allows.
fn failed(scene: &Path, job: &Job, writer: &mut CacheWriter, e: SimError) -> CliError {
    let e = cache::sim_error(&job.loaded, e);
    if e.is_interrupted() {
        if let Some(at) = writer.keep_for_resume() {
            return CliError::interrupted(format!(
                "interrupted: frames up to {at} are kept in {}; continue with \
                 `wisp run {} --resume` (same --out/--format/--shard)",
                writer.temp_dir().display(),
                scene.display()
            ));
        }
    }
    e
}

/// `wisp run` after the thread pool is sized.
fn simulate(args: &RunArgs) -> Result<(), CliError> {
    // Before anything is written, so a signal can never skip the clean-up.
    cache::stop_cleanly_on_interrupt();
    let started = Instant::now();
    let mut job = prepare(args)?;
    for w in wisp_scene::warnings(&job.loaded) {
        say!("warning: {w}");
    }
    let spec = job.loaded.build()?;
    for w in wisp_scene::build_warnings(&job.loaded) {
        say!("warning: {w}");
    }
    job.framing = crate::framing::Framing::of(&spec);
    let particles = spec.particles.len();
    let frames = spec.timing.frames;
    let groups = group_ranges(&spec);
    let timing = spec.timing;
    let mut sim = new_simulation(&job.loaded, spec)?;
    if let Some(s) = args.shard {
        sim.shard(s.index, s.count)
            .map_err(|e| CliError::user(format!("--shard: {e}")))?;
    }
    // The writer's hidden folder is about to exist: signals now stop the
    // run (between blocks of particles) so that it is removed or kept.
    cache::arm();
    sim.stop_when(cache::stop_flag());
    let mut writer = open_writer(args, &job, &mut sim, &groups, timing)?;
    let mut progress = Progress::new(frames, particles, args.quiet);
    let every = CheckpointEvery::from_arg(args.checkpoint_every);
    let result = write_frames(&mut sim, &mut writer, every, &mut progress, frames);
    progress.done();
    if let Err(e) = result {
        return Err(failed(&args.scene, &job, &mut writer, e));
    }
    let stats = sim.stats();
    writer.set_keyframe_stats(stats.iter().map(Into::into).collect());
    if let Some(s) = args.shard {
        let info = shard_info(&job, &sim, s, particles, &groups, timing);
        let bytes = info
            .to_json()
            .map_err(|e| CliError::internal(format!("writing {SHARD_FILE}: {e}")))?;
        writer
            .add_file(SHARD_FILE, bytes)
            .map_err(|e| CliError::internal(e.to_string()))?;
    }
    writer.commit().map_err(|e| {
        cache::sim_error(
            &job.loaded,
            SimError::Sink {
                frame: frames,
                source: Box::new(e),
            },
        )
    })?;
    for w in wisp_scene::run_warnings(&job.loaded, &stats) {
        say!("warning: {w}");
    }
    if !args.quiet {
        say!(
            "wisp: wrote {} ({frames} frames, {particles} particles, {}) in {:.2} s",
            job.output.dir.display(),
            job.format_names.join(", "),
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// `shard.json` of shard `s` of this run.
fn shard_info(
    job: &Job,
    sim: &Simulation,
    s: ShardArg,
    particles: usize,
    groups: &[(String, u32, u32)],
    timing: Timing,
) -> ShardInfo {
    let owned = sim.owned();
    ShardInfo {
        wisp_shard: SHARD_VERSION,
        index: s.index,
        count: s.count,
        particles: particles as u64,
        first: owned.start as u64,
        end: owned.end as u64,
        formats: job.format_names.clone(),
        attributes: job
            .output
            .attributes
            .iter()
            .map(|a| a.as_str().to_string())
            .collect(),
        run: cache::run_info(&job.loaded, groups, timing, job.framing),
        keyframes: sim.stats(),
        instance: job.instance.as_deref().cloned(),
    }
}

/// Groups as (name, first index, count), assuming particles are grouped
/// contiguously as the scene builder emits them.
pub(crate) fn group_ranges(spec: &wisp_core::SimSpec) -> Vec<(String, u32, u32)> {
    let mut ranges: Vec<(String, u32, u32)> = Vec::new();
    for (i, &g) in spec.particles.group.iter().enumerate() {
        match ranges.last_mut() {
            Some(last) if last.0 == spec.groups[g as usize] => last.2 += 1,
            _ => ranges.push((spec.groups[g as usize].clone(), i as u32, 1)),
        }
    }
    ranges
}
