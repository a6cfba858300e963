//! `wisp bench`: fixed scenarios whose figures are tracked over time.
//! Performance targets live here, never in timed tests.
//!
//! Solver scenarios time [`Simulation::run`] into a null sink; end-to-end
//! scenarios run the real `wisp run` pipeline ([`crate::run::run`]) on an
//! embedded scene into a temporary folder, glb output, and report where the
//! time goes. `--all` also measures the machine's memory bandwidth (a
//! stream-like copy) and the bound it sets on the first scenario.

use crate::error::CliError;
use std::path::Path;
use std::time::Instant;
use wisp_core::rng::{Purpose, Stream};
use wisp_core::sink::NullSink;
use wisp_core::*;

/// One measured scenario.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct BenchResult {
    /// Scenario name.
    pub name: String,
    /// Particles simulated.
    pub particles: usize,
    /// Steps taken.
    pub steps: u64,
    /// Particles × steps / wall seconds (of the simulation only for solver
    /// scenarios, of the whole run for end-to-end ones).
    pub particle_substeps_per_second: f64,
    /// Wall seconds of the simulation (solver scenarios) or of the whole
    /// `wisp run` (end-to-end scenarios).
    pub wall_seconds: f64,
    /// Seconds spent building the scenario (emission, targets).
    pub setup_seconds: f64,
    /// Peak resident memory during the scenario, bytes (Linux VmHWM, reset
    /// before each scenario where the kernel allows).
    pub peak_memory_bytes: Option<u64>,
    /// Rayon threads used.
    pub threads: usize,
    /// Scenario-specific figures (phases, ratios, bounds).
    #[serde(skip_serializing_if = "serde_json::Map::is_empty")]
    pub detail: serde_json::Map<String, serde_json::Value>,
}

/// The foundation scenario: `n` particles uniform in the unit ball, destinations
/// uniform in \[-1,1\]×\[0,1\]×\[-0.1,0.1\] assigned randomly, gravity, linear drag 0.5,
/// wind (0.3,0,0) strength 1, a position keyframe from 0.5 s to 2.0 s, 2.5 s at
/// 24 fps × 4 substeps, no output.
pub fn position_keyframe_spec(n: usize, seed: u64) -> SimSpec {
    let fps = 24.0;
    let mut particles = Particles::with_capacity(n);
    let mut targets = Vec::with_capacity(n);
    for i in 0..n {
        let mut s = Stream::new(seed, i as u64, 0, Purpose::EmitPosition as u64);
        particles.push(s.in_unit_ball(), Vec3::ZERO, Vec4::ONE, 0.01, 0);
        let mut d = Stream::new(seed, i as u64, 0, Purpose::Sample as u64);
        targets.push(Vec3::new(
            2.0 * d.uniform() - 1.0,
            d.uniform(),
            0.2 * d.uniform() - 0.1,
        ));
    }
    SimSpec {
        seed,
        timing: Timing {
            fps,
            substeps: 4,
            frames: (2.5 * fps) as u32 + 1,
        },
        particles,
        groups: vec!["bench".into()],
        forces: vec![
            Force::Gravity {
                acceleration: Vec3::new(0.0, -9.81, 0.0),
            },
            Force::Drag {
                linear: 0.5,
                quadratic: 0.0,
            },
            Force::Wind {
                velocity: Vec3::new(0.3, 0.0, 0.0),
                strength: 1.0,
            },
        ],
        colliders: vec![],
        position_keyframes: vec![PositionKeyframe {
            label: "bench".into(),
            members: (0..n as u32).collect(),
            targets: Targets::Points {
                colors: None,
                points: targets,
                assignment: Assignment::Random,
            },
            window: Window {
                start: 0.5,
                end: 2.0,
                hold: 0.0,
            },
            hold_mode: Hold::Pin,
            scaling: Scaling::Linear,
            randomness: 0.5,
            arrival_velocity: None,
            priority: 3,
            plausibility: None,
            morph: None,
            stagger: None,
            confine: 1.0,
            avoid: None,
            motion: None,
        }],
        density_keyframes: vec![],
        velocity_keyframes: vec![],
        attribute_keyframes: vec![],
        spin: wisp_core::rotation::Spin::default(),
        orientation_keyframes: vec![],
        lifespans: None,
    }
}

/// The plausibility scenario: the foundation scenario with plausibility
/// testing (attempts 4, lookahead 8, accept 0.5, sigma_d 0.3, k 10, c 1).
pub fn plausibility_spec(n: usize, seed: u64) -> SimSpec {
    let mut spec = position_keyframe_spec(n, seed);
    for kf in &mut spec.position_keyframes {
        kf.plausibility = Some(Plausibility {
            attempts: 4,
            lookahead: 8,
            accept: 0.5,
            sigma_d: 0.3,
            k: 10.0,
            c: 1.0,
            target: None,
        });
    }
    spec
}

/// The morph scenario's shapes: from the unit ball the foundation
/// scenario's particles fill to the box its destinations fill.
struct BallToBox;

impl MorphField for BallToBox {
    fn blend(&self, p: Vec3, w: f32) -> f32 {
        let ball = p.length() - 1.0;
        let q = (p - Vec3::new(0.0, 0.5, 0.0)).abs() - Vec3::new(1.0, 0.5, 0.1);
        let cube = q.max(Vec3::ZERO).length() + q.max_element().min(0.0);
        (1.0 - w) * ball + w * cube
    }

    fn scale(&self) -> f32 {
        2.5
    }
}

/// The morph scenario: the foundation scenario without gravity (its
/// particles stay near the ball until the keyframe starts) as a boundary
/// morph from the ball to the box of its destinations (analytic signed
/// distances, confine 1): the cost of temporary targets and their tracking.
pub fn morph_spec(n: usize, seed: u64) -> SimSpec {
    let mut spec = position_keyframe_spec(n, seed);
    spec.forces.retain(|f| !matches!(f, Force::Gravity { .. }));
    for kf in &mut spec.position_keyframes {
        kf.morph = Some(Morph::new(BallToBox));
        kf.confine = 1.0;
    }
    spec
}

/// The density scenario: the foundation scenario's particles, forces and
/// window, but a density keyframe from the unit ball into two boxes of half
/// each, refined by the kd-tree (linear schedule, leaf 1): the cost of
/// re-partitioning every step.
pub fn density_spec(n: usize, seed: u64) -> SimSpec {
    let mut spec = position_keyframe_spec(n, seed);
    let kf = spec.position_keyframes.remove(0);
    let half = n as u32 / 2;
    let target = |x: f32, count: u32| DensityTarget {
        region: RegionRef::new(Aabb {
            min: Vec3::new(x - 0.4, 0.0, -0.1),
            max: Vec3::new(x + 0.4, 1.0, 0.1),
        }),
        count,
    };
    spec.density_keyframes.push(DensityKeyframe {
        label: "bench".into(),
        candidates: kf.members,
        // Large enough that drift before the start keeps everyone in.
        source: RegionRef::new(Ball {
            center: Vec3::ZERO,
            radius: 10.0,
        }),
        targets: vec![target(-0.5, half), target(0.5, n as u32 - half)],
        refine: Refine::Tree {
            schedule: RefineSchedule::Linear,
            leaf: 1,
        },
        window: Window {
            hold: 0.0,
            ..kf.window
        },
        hold_mode: Hold::Pin,
        scaling: kf.scaling,
        randomness: kf.randomness,
        plausibility: None,
        priority: 1,
        arrival_velocity: None,
    });
    spec
}

/// The emission scenario: the foundation scenario's particles, forces and
/// timing with no keyframe, born evenly over the run (2.5 s) and living half
/// of it (1.25 s): about half of them alive at any time.
pub fn emission_spec(n: usize, seed: u64) -> SimSpec {
    let mut spec = position_keyframe_spec(n, seed);
    spec.position_keyframes.clear();
    let run = 2.5;
    let birth: Vec<f32> = (0..n).map(|i| run * i as f32 / n as f32).collect();
    let death = birth.iter().map(|b| b + run / 2.0).collect();
    spec.lifespans = Some(wisp_core::Lifespans { birth, death });
    spec
}

/// Particle-substeps a spec's run computes: every particle every step, or
/// with births and deaths each particle's steps alive.
fn particle_substeps(spec: &SimSpec) -> f64 {
    let total = spec.timing.total_steps();
    match &spec.lifespans {
        None => spec.particles.len() as f64 * total as f64,
        Some(l) => {
            let s = l.steps(spec.timing);
            let alive = s.birth.iter().zip(&s.death);
            alive
                .map(|(&b, &d)| d.min(total).saturating_sub(b.min(total)) as f64)
                .sum()
        }
    }
}

/// Builds a scenario's spec for `n` particles and a seed.
pub type Scenario = fn(usize, u64) -> SimSpec;

/// The solver scenarios, by name, in the order `wisp bench --all` runs them.
pub const SCENARIOS: [(&str, Scenario); 5] = [
    ("position_keyframe", position_keyframe_spec),
    ("plausibility", plausibility_spec),
    ("density_refine", density_spec),
    ("morph", morph_spec),
    ("emission", emission_spec),
];

/// The density scenario re-partitions every member every step (a minute at
/// 1 M): `--all` runs it on at most this many particles.
const DENSITY_MAX: usize = 100_000;

/// Peak resident set size of this process, from /proc (Linux only).
pub fn peak_memory_bytes() -> Option<u64> {
    proc_status_kib("VmHWM:").map(|kb| kb * 1024)
}

fn proc_status_kib(field: &str) -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with(field))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Start a new peak: `5` in clear_refs resets VmHWM to the current RSS
/// (Linux ≥ 4.0). Without it peaks are process-wide, which the figures say.
fn reset_peak_memory() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// Run a spec to the end into a null sink and time it.
pub fn measure(name: &str, build: impl FnOnce() -> SimSpec) -> Result<BenchResult, SimError> {
    reset_peak_memory();
    let t0 = Instant::now();
    let spec = build();
    let n = spec.particles.len();
    let steps = spec.timing.total_steps();
    let work = particle_substeps(&spec);
    let mut sim = Simulation::new(spec)?;
    let setup = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    sim.run(&mut NullSink, &mut |_, _| {})?;
    let wall = t1.elapsed().as_secs_f64();
    Ok(BenchResult {
        name: name.to_string(),
        particles: n,
        steps,
        // Per particle-substep computed: with births and deaths, per living one.
        particle_substeps_per_second: work / wall,
        wall_seconds: wall,
        setup_seconds: setup,
        peak_memory_bytes: peak_memory_bytes(),
        threads: rayon::current_num_threads(),
        detail: Default::default(),
    })
}

/// Examples shown by `wisp bench --help`.
pub const EXAMPLES: &str = "Examples:\n  wisp bench\n  wisp bench --n 100000 --runs 5 --json\n  wisp bench --all --n 100000\n  wisp bench --only letter_s,howdy_1m";

/// Arguments of `wisp bench`.
#[derive(Debug, Clone, clap::Args)]
pub struct BenchArgs {
    /// Particles in the scenario.
    #[arg(long, default_value_t = 1_000_000)]
    pub n: usize,
    /// Repetitions; the median is reported.
    #[arg(long, default_value_t = 3)]
    pub runs: usize,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// One JSON object per scenario instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Every scenario, not only the first: plausibility, density_refine, morph, emission
    /// (births over the run, each living half of it), thread scaling,
    /// cost per particle-substep at 1e4..1e7, letter_s, Howdy and 10 M end to end with glb
    /// output, memory bandwidth and the bound it sets (takes a few minutes).
    #[arg(long)]
    pub all: bool,
    /// Only these scenarios, comma separated: position_keyframe, plausibility,
    /// density_refine, morph, emission, thread_scaling, cost, letter_s, howdy_1m, big_10m, usd_write, bandwidth.
    #[arg(long, value_delimiter = ',', value_name = "NAME")]
    pub only: Vec<String>,
}

/// Every scenario `wisp bench --all` runs, in its order; `--only` takes
/// these names.
pub const SCENARIO_NAMES: [&str; 12] = [
    "position_keyframe",
    "plausibility",
    "density_refine",
    "morph",
    "emission",
    "thread_scaling",
    "cost",
    "letter_s",
    "howdy_1m",
    "big_10m",
    "usd_write",
    "bandwidth",
];

/// `wisp bench`: the foundation scenario, or with `all` every scenario (the
/// solver's, thread scaling, cost per particle-substep over sizes, the
/// end-to-end runs, memory bandwidth), or those `only` names; the median of
/// `runs` runs of each, as a table or as one JSON object per scenario.
pub fn run(opts: &BenchArgs) -> Result<(), CliError> {
    crate::args::set_threads(opts.threads)?;
    if opts.n == 0 || opts.runs == 0 {
        return Err(CliError::user("--n and --runs must be at least 1"));
    }
    if let Some(bad) = opts
        .only
        .iter()
        .find(|o| !SCENARIO_NAMES.contains(&o.as_str()))
    {
        return Err(CliError::user(format!(
            "--only: no scenario named '{bad}' (there are: {})",
            SCENARIO_NAMES.join(", ")
        )));
    }
    let mut out = Report::new(opts.json);
    let first_result = solver_scenarios(opts, &mut out)?;
    end_to_end_scenarios(opts, &mut out)?;
    if opts.wanted("bandwidth") {
        let bw = bandwidth(opts.runs.max(3))?;
        // The bandwidth bound compares with the first scenario.
        let first = match first_result {
            Some(r) => r,
            None => first_scenario(opts)?,
        };
        out.row(&bound(&bw, &first))?;
        out.row(&bw)?;
    }
    Ok(())
}

impl BenchArgs {
    /// Whether scenario `name` runs: those `--only` names, else the first
    /// or, with `--all`, every one.
    fn wanted(&self, name: &str) -> bool {
        if self.only.is_empty() {
            self.all || name == SCENARIO_NAMES[0]
        } else {
            self.only.iter().any(|o| o == name)
        }
    }
}

fn internal(e: SimError) -> CliError {
    CliError::internal(e.to_string())
}

/// The first scenario, `position_keyframe`.
fn first_scenario(opts: &BenchArgs) -> Result<BenchResult, CliError> {
    median(opts.runs, || {
        measure("position_keyframe", || position_keyframe_spec(opts.n, 1)).map_err(internal)
    })
}

/// The solver scenarios wanted, thread scaling and cost over sizes; returns
/// the first scenario's result when it ran.
fn solver_scenarios(opts: &BenchArgs, out: &mut Report) -> Result<Option<BenchResult>, CliError> {
    let mut first_result = None;
    if opts.wanted("position_keyframe") {
        let r = first_scenario(opts)?;
        out.row(&r)?;
        first_result = Some(r);
    }
    for (name, build) in &SCENARIOS[1..] {
        if !opts.wanted(name) {
            continue;
        }
        let n = if *name == "density_refine" {
            opts.n.min(DENSITY_MAX)
        } else {
            opts.n
        };
        let r = median(opts.runs, || {
            measure(name, || build(n, 1)).map_err(internal)
        })?;
        out.row(&r)?;
    }
    if opts.wanted("thread_scaling") {
        out.row(&thread_scaling(opts)?)?;
    }
    if opts.wanted("cost") {
        for r in cost_over_sizes(opts)? {
            out.row(&r)?;
        }
    }
    Ok(first_result)
}

/// The end-to-end scenarios wanted, in a scratch folder.
fn end_to_end_scenarios(opts: &BenchArgs, out: &mut Report) -> Result<(), CliError> {
    let dir = Scratch::new()?;
    if opts.wanted("letter_s") {
        out.row(&median(opts.runs, || {
            end_to_end("letter_s", LETTER_S, None, dir.path())
        })?)?;
    }
    if opts.wanted("howdy_1m") {
        out.row(&median_within(opts.runs, LONG_RUN, || {
            end_to_end("howdy_1m", HOWDY, Some((opts.n, 120)), dir.path())
        })?)?;
    }
    if opts.wanted("usd_write") {
        // Once: the usd and glb encoders on the same 48 frames (the ratio is the figure).
        out.row(&crate::write_bench::usd_write(BIG, opts.n, dir.path())?)?;
    }
    if opts.wanted("big_10m") {
        // Once: 10 M particles and about 7 GB of glb per run.
        out.row(&end_to_end(
            "big_10m",
            BIG,
            Some((10_000_000, 24)),
            dir.path(),
        )?)?;
    }
    Ok(())
}

/// The median by throughput of `runs` measurements.
fn median(
    runs: usize,
    mut f: impl FnMut() -> Result<BenchResult, CliError>,
) -> Result<BenchResult, CliError> {
    let mut results = (0..runs).map(|_| f()).collect::<Result<Vec<_>, _>>()?;
    results.sort_by(|a, b| {
        a.particle_substeps_per_second
            .total_cmp(&b.particle_substeps_per_second)
    });
    Ok(results.swap_remove(results.len() / 2))
}

/// Wall seconds past which an end-to-end run is not repeated.
const LONG_RUN: f64 = 30.0;

/// [`median`], but a first run longer than `long` seconds is taken alone
/// (recorded as `runs: 1` in its detail).
fn median_within(
    runs: usize,
    long: f64,
    mut f: impl FnMut() -> Result<BenchResult, CliError>,
) -> Result<BenchResult, CliError> {
    let mut first = f()?;
    if runs == 1 || first.wall_seconds > long {
        first.detail.insert("runs".into(), 1.into());
        return Ok(first);
    }
    let mut results = vec![first];
    for _ in 1..runs {
        results.push(f()?);
    }
    results.sort_by(|a, b| {
        a.particle_substeps_per_second
            .total_cmp(&b.particle_substeps_per_second)
    });
    let mut m = results.swap_remove(results.len() / 2);
    m.detail.insert("runs".into(), runs.into());
    Ok(m)
}

/// Scenario 1 on one thread and on two, each in its own pool.
fn thread_scaling(opts: &BenchArgs) -> Result<BenchResult, CliError> {
    let mut rates = Vec::new();
    let mut last = BenchResult::default();
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| CliError::internal(format!("cannot start {threads} threads: {e}")))?;
        last = pool.install(|| {
            median(opts.runs, || {
                measure("thread_scaling", || position_keyframe_spec(opts.n, 1))
                    .map_err(|e| CliError::internal(e.to_string()))
            })
        })?;
        rates.push(last.particle_substeps_per_second);
    }
    let speedup = rates[1] / rates[0];
    last.detail.insert("rate_1_thread".into(), rates[0].into());
    last.detail.insert("rate_2_threads".into(), rates[1].into());
    last.detail.insert("speedup_1_to_2".into(), speedup.into());
    last.name = format!("thread_scaling {speedup:.2}x");
    Ok(last)
}

/// Scenario 1 at 10⁴ … 10⁷ particles: nanoseconds per particle-substep.
/// Small sizes repeat until about 10⁸ particle-substeps are timed.
fn cost_over_sizes(opts: &BenchArgs) -> Result<Vec<BenchResult>, CliError> {
    let mut rows = Vec::new();
    for n in [10_000usize, 100_000, 1_000_000, 10_000_000] {
        let reps = (1_000_000 / n).max(1);
        let mut r = median(opts.runs, || {
            let mut total = BenchResult::default();
            for _ in 0..reps {
                let r = measure("", || position_keyframe_spec(n, 1))
                    .map_err(|e| CliError::internal(e.to_string()))?;
                total.wall_seconds += r.wall_seconds;
                total.setup_seconds += r.setup_seconds;
                total.steps = r.steps;
                total.peak_memory_bytes = r.peak_memory_bytes;
                total.threads = r.threads;
            }
            total.particles = n;
            total.particle_substeps_per_second =
                (n * reps) as f64 * total.steps as f64 / total.wall_seconds;
            Ok(total)
        })?;
        r.name = format!("cost_n{n:.0e}");
        r.detail.insert(
            "ns_per_particle_substep".into(),
            (1e9 / r.particle_substeps_per_second).into(),
        );
        r.detail.insert("repetitions".into(), reps.into());
        rows.push(r);
    }
    let ns: Vec<f64> = rows
        .iter()
        .map(|r| 1e9 / r.particle_substeps_per_second)
        .collect();
    let (lo, hi) = ns
        .iter()
        .fold((f64::MAX, 0f64), |(lo, hi), &x| (lo.min(x), hi.max(x)));
    for r in &mut rows {
        r.detail
            .insert("spread_max_over_min".into(), (hi / lo).into());
    }
    Ok(rows)
}

/// `samples/letter_s.json` (6000 particles), as shipped.
const LETTER_S: &str = include_str!("../../../samples/letter_s.json");
/// `samples/howdy.json`; the particle count and frames are set per scenario.
const HOWDY: &str = include_str!("../../../samples/howdy.json");
/// The 10 M scenario: a slab of sand falls and fills a sphere (uniform
/// sampling, random assignment: the memory of the run, not of a matching).
const BIG: &str = r#"{
  "wisp": 1, "seed": 9, "fps": 24, "substeps": 4, "frames": 24,
  "groups": [ { "name": "sand", "count": 1000,
      "emit": { "box": { "min": [-1.0, 0.0, -1.0], "max": [1.0, 0.2, 1.0] } },
      "color": [0.93, 0.78, 0.45, 1.0], "radius": 0.002 } ],
  "forces": [ { "gravity": {} }, { "drag": { "linear": 0.5 } } ],
  "keyframes": [ { "boundary": { "group": "sand", "start": 0.1, "end": 0.9,
      "shape": { "sphere": { "center": [0, 1.0, 0], "radius": 0.6 } },
      "sampling": "uniform", "assignment": "random" } } ],
  "output": { "formats": ["glb"] }
}"#;

/// A scratch folder for the end-to-end runs, removed when dropped.
struct Scratch(std::path::PathBuf);

impl Scratch {
    fn new() -> Result<Self, CliError> {
        let dir = std::env::temp_dir().join(format!("wisp-bench-{}", std::process::id()));
        std::fs::create_dir_all(&dir)
            .map_err(|e| CliError::internal(format!("cannot make {}: {e}", dir.display())))?;
        Ok(Scratch(dir))
    }

    fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Run `scene` (optionally with `(count, frames)` set on its first group and
/// timing) through `wisp run` with glb output into `dir`, and time the
/// phases separately: load and build (parsing, shapes, sampling), preparing
/// the solver, simulating into a null sink (assignment included), and the
/// whole run; writing is what the whole run adds. Process start-up is timed
/// by starting this binary for `--version`.
fn end_to_end(
    name: &str,
    scene: &str,
    size: Option<(usize, u32)>,
    dir: &Path,
) -> Result<BenchResult, CliError> {
    let internal = |e: String| CliError::internal(format!("bench {name}: {e}"));
    let file = write_scene(name, scene, size, dir)?;
    let out = dir.join(name);

    reset_peak_memory();
    let t = Instant::now();
    let (loaded, spec) = crate::scene::load_and_build(&file, false)?;
    let load = t.elapsed().as_secs_f64();
    let (n, steps, frames) = (
        spec.particles.len(),
        spec.timing.total_steps(),
        spec.timing.frames,
    );
    let t = Instant::now();
    let mut sim = crate::scene::new_simulation(&loaded, spec)?;
    let prepare = t.elapsed().as_secs_f64();
    let t = Instant::now();
    sim.run(&mut NullSink, &mut |_, _| {})
        .map_err(|e| internal(e.to_string()))?;
    let simulate = t.elapsed().as_secs_f64();
    drop(sim);
    let solver_peak = peak_memory_bytes();

    reset_peak_memory();
    let base = proc_status_kib("VmRSS:").map(|kb| kb * 1024);
    let t = Instant::now();
    crate::run::run(&crate::run::RunArgs::quiet_run(&file, &out, &["glb"]))?;
    let wall = t.elapsed().as_secs_f64();
    let peak = peak_memory_bytes();
    let cache_bytes = dir_bytes(&out);
    let _ = std::fs::remove_dir_all(&out);

    let startup = process_startup_seconds();
    let mut r = BenchResult {
        name: name.to_string(),
        particles: n,
        steps,
        particle_substeps_per_second: n as f64 * steps as f64 / wall,
        wall_seconds: wall,
        setup_seconds: load + prepare,
        peak_memory_bytes: peak,
        threads: rayon::current_num_threads(),
        detail: Default::default(),
    };
    let d = &mut r.detail;
    d.insert("load_and_build_seconds".into(), load.into());
    d.insert("prepare_seconds".into(), prepare.into());
    d.insert("simulate_seconds".into(), simulate.into());
    d.insert(
        "write_seconds".into(),
        (wall - load - prepare - simulate).max(0.0).into(),
    );
    if let Some(s) = startup {
        d.insert("process_startup_seconds".into(), s.into());
    }
    d.insert("cache_bytes".into(), cache_bytes.into());
    d.insert("frames".into(), frames.into());
    if let (Some(peak), Some(base)) = (peak, base) {
        insert_run_memory(d, peak, base, n);
    }
    if let Some(p) = solver_peak {
        d.insert("solver_peak_bytes".into(), p.into());
    }
    Ok(r)
}

/// The embedded `scene`, with `(count, frames)` set on its first group and
/// timing, written to `dir/NAME.json`.
pub(crate) fn write_scene(
    name: &str,
    scene: &str,
    size: Option<(usize, u32)>,
    dir: &Path,
) -> Result<std::path::PathBuf, CliError> {
    let internal = |e: String| CliError::internal(format!("bench {name}: {e}"));
    let mut json: serde_json::Value =
        serde_json::from_str(scene).map_err(|e| internal(e.to_string()))?;
    if let Some((count, frames)) = size {
        json["groups"][0]["count"] = count.into();
        json["frames"] = frames.into();
    }
    let file = dir.join(format!("{name}.json"));
    let text = serde_json::to_string_pretty(&json).map_err(|e| internal(e.to_string()))?;
    std::fs::write(&file, text).map_err(|e| internal(e.to_string()))?;
    Ok(file)
}

/// Seconds to start this binary for `--version`.
fn process_startup_seconds() -> Option<f64> {
    std::env::current_exe().ok().and_then(|exe| {
        let t = Instant::now();
        let ok = std::process::Command::new(exe)
            .arg("--version")
            .stdout(std::process::Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        ok.then(|| t.elapsed().as_secs_f64())
    })
}

/// The run's memory figures: its peak's growth over `base` (what the
/// process held before it), per particle, with and without output buffers.
fn insert_run_memory(
    d: &mut serde_json::Map<String, serde_json::Value>,
    peak: u64,
    base: u64,
    n: usize,
) {
    // The run's own growth over what the process held before it.
    let grown = peak.saturating_sub(base);
    d.insert("run_peak_growth_bytes".into(), grown.into());
    let per = grown as f64 / n as f64;
    d.insert("run_peak_bytes_per_particle".into(), per.into());
    // Output buffers: the writer's frame copies (every attribute) and
    // the glb encoder's own buffer, the ids as f32 (float attributes
    // are written from the frame copy; the 4 MiB staging buffer of
    // direct writes is not per particle).
    let out = WRITER_FRAME_BUFFERS * FRAME_COPY_BYTES + GLB_BUFFER_BYTES;
    d.insert("output_buffer_bytes_per_particle".into(), out.into());
    d.insert(
        "run_peak_bytes_per_particle_without_output_buffers".into(),
        (per - out).into(),
    );
}

/// Frame copies the cache writer keeps (`queue_depth + 2`, depth 2 by
/// default; see `wisp_export::writer`).
const WRITER_FRAME_BUFFERS: f64 = 4.0;
/// Bytes of one particle in a frame copy: position, velocity, colour,
/// radius, id, age.
const FRAME_COPY_BYTES: f64 = crate::limits::FRAME_COPY_BYTES as f64;
/// Bytes per particle the glb encoder converts into its own buffer: the
/// ids as f32.
const GLB_BUFFER_BYTES: f64 = 4.0;

fn dir_bytes(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .flatten()
                .filter_map(|e| e.metadata().ok())
                .filter(|m| m.is_file())
                .map(|m| m.len())
                .sum()
        })
        .unwrap_or(0)
}

/// Bytes one particle moves to and from memory per stretch of steps in
/// scenario 1 (the kernel takes a block through all steps of a frame in
/// L1): position and velocity read and written (2 × 24), control (8) read,
/// age read and written (8); under the keyframe also its target (12) and
/// `r` (4).
const FREE_BYTES: f64 = 64.0;
const STEERED_BYTES: f64 = 80.0;

/// Bytes per particle-substep of scenario 1: 12 free frames, 36 steered,
/// 12 free, 4 substeps each.
fn scenario1_bytes_per_substep() -> f64 {
    (24.0 * FREE_BYTES + 36.0 * STEERED_BYTES) / (60.0 * 4.0)
}

/// A stream-like copy of 2 × 256 MiB on the current threads: best of `runs`,
/// counting bytes read plus bytes written (as STREAM does).
fn bandwidth(runs: usize) -> Result<BenchResult, CliError> {
    use rayon::prelude::*;
    const WORDS: usize = 32 << 20;
    reset_peak_memory();
    let src: Vec<u64> = (0..WORDS as u64).collect();
    let mut dst = vec![0u64; WORDS];
    let chunk = WORDS / (4 * rayon::current_num_threads());
    let mut best = f64::MAX;
    for _ in 0..runs {
        let t = Instant::now();
        dst.par_chunks_mut(chunk)
            .zip(src.par_chunks(chunk))
            .for_each(|(d, s)| d.copy_from_slice(s));
        best = best.min(t.elapsed().as_secs_f64());
    }
    if dst[WORDS - 1] != WORDS as u64 - 1 {
        return Err(CliError::internal("bandwidth copy went wrong"));
    }
    let bytes = 2.0 * (WORDS * 8) as f64;
    let mut r = BenchResult {
        name: "memory_bandwidth".into(),
        particles: 0,
        steps: 0,
        particle_substeps_per_second: 0.0,
        wall_seconds: best,
        setup_seconds: 0.0,
        peak_memory_bytes: peak_memory_bytes(),
        threads: rayon::current_num_threads(),
        detail: Default::default(),
    };
    r.detail
        .insert("copy_bytes_per_second".into(), (bytes / best).into());
    Ok(r)
}

/// The bound memory bandwidth sets on scenario 1, and how close it came.
fn bound(bw: &BenchResult, first: &BenchResult) -> BenchResult {
    let rate = bw
        .detail
        .get("copy_bytes_per_second")
        .and_then(|v| v.as_f64())
        .unwrap_or(0.0);
    let per = scenario1_bytes_per_substep();
    let limit = rate / per;
    let mut r = BenchResult {
        name: "bandwidth_bound".into(),
        particles: first.particles,
        steps: first.steps,
        particle_substeps_per_second: limit,
        threads: bw.threads,
        ..Default::default()
    };
    r.detail
        .insert("bytes_per_particle_substep".into(), per.into());
    r.detail.insert(
        "position_keyframe_fraction_of_bound".into(),
        (first.particle_substeps_per_second / limit).into(),
    );
    r
}

/// The table (or JSON lines) being printed.
struct Report {
    json: bool,
}

impl Report {
    fn new(json: bool) -> Self {
        if !json {
            out!(
                "{:<24} {:>10} {:>6} {:>16} {:>9} {:>9} {:>7}  detail",
                "scenario",
                "particles",
                "steps",
                "particle-steps/s",
                "wall s",
                "peak MiB",
                "threads"
            );
        }
        Report { json }
    }

    fn row(&mut self, r: &BenchResult) -> Result<(), CliError> {
        if self.json {
            let line = serde_json::to_string(r).map_err(|e| CliError::internal(e.to_string()))?;
            out!("{line}");
            return Ok(());
        }
        let detail: Vec<String> = r
            .detail
            .iter()
            .map(|(k, v)| match v.as_f64() {
                Some(x) if x.fract() != 0.0 => format!("{k}={x:.4}"),
                _ => format!("{k}={v}"),
            })
            .collect();
        out!(
            "{:<24} {:>10} {:>6} {:>16.3e} {:>9.3} {:>9.1} {:>7}  {}",
            r.name,
            r.particles,
            r.steps,
            r.particle_substeps_per_second,
            r.wall_seconds,
            r.peak_memory_bytes.unwrap_or(0) as f64 / (1024.0 * 1024.0),
            r.threads,
            detail.join(" ")
        );
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scenario1_moves_18_4_bytes_per_particle_substep() {
        assert!((scenario1_bytes_per_substep() - 18.4).abs() < 1e-9);
    }

    #[test]
    fn embedded_scenes_are_valid_scenes_with_a_count_to_set() {
        for (name, text) in [("letter_s", LETTER_S), ("howdy", HOWDY), ("big", BIG)] {
            let v: serde_json::Value = serde_json::from_str(text).expect("valid json");
            assert!(v["groups"][0]["count"].as_u64().is_some_and(|c| c > 0));
            let file = Path::new(name).with_extension("json");
            let loaded = wisp_scene::LoadedScene::from_bytes(text.as_bytes().to_vec(), &file)
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            let spec = loaded.build().unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(spec.particles.len() >= 1000, "{name}");
            assert_eq!(spec.position_keyframes.len(), 1, "{name}");
        }
    }
}
