//! `wisp bench`: fixed scenarios whose figures are tracked over time.
//! Performance targets live here, never in timed tests.

use std::time::Instant;
use wisp_core::rng::{Purpose, Stream};
use wisp_core::sink::NullSink;
use wisp_core::*;

/// One measured scenario.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BenchResult {
    /// Scenario name.
    pub name: String,
    /// Particles simulated.
    pub particles: usize,
    /// Steps taken.
    pub steps: u64,
    /// Particles × steps / wall seconds (of the simulation only).
    pub particle_substeps_per_second: f64,
    /// Wall seconds of the simulation.
    pub wall_seconds: f64,
    /// Seconds spent building the scenario (emission, targets).
    pub setup_seconds: f64,
    /// Peak resident memory of the process so far, bytes (Linux VmHWM).
    pub peak_memory_bytes: Option<u64>,
    /// Rayon threads used.
    pub threads: usize,
}

/// The foundation scenario: `n` particles uniform in the unit ball, destinations
/// uniform in [-1,1]×[0,1]×[-0.1,0.1] assigned randomly, gravity, linear drag 0.5,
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
            start: 0.5,
            end: 2.0,
            hold: 0.0,
            hold_mode: Hold::Pin,
            scaling: Scaling::Linear,
            randomness: 0.5,
            arrival_velocity: None,
            priority: 3,
            plausibility: None,
            morph: None,
        }],
        density_keyframes: vec![],
        attribute_keyframes: vec![],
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
        });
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
        start: kf.start,
        end: kf.end,
        hold: 0.0,
        hold_mode: Hold::Pin,
        scaling: kf.scaling,
        randomness: kf.randomness,
        plausibility: None,
        priority: 1,
    });
    spec
}

/// Builds a scenario's spec for `n` particles and a seed.
pub type Scenario = fn(usize, u64) -> SimSpec;

/// Every scenario, by name, in the order `wisp bench --all` runs them.
pub const SCENARIOS: [(&str, Scenario); 3] = [
    ("position_keyframe", position_keyframe_spec),
    ("plausibility", plausibility_spec),
    ("density_refine", density_spec),
];

/// Peak resident set size of this process, from /proc (Linux only).
pub fn peak_memory_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Run a spec to the end into a null sink and time it.
pub fn measure(name: &str, build: impl FnOnce() -> SimSpec) -> Result<BenchResult, SimError> {
    let t0 = Instant::now();
    let spec = build();
    let n = spec.particles.len();
    let steps = spec.timing.total_steps();
    let mut sim = Simulation::new(spec)?;
    let setup = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    sim.run(&mut NullSink, &mut |_, _| {})?;
    let wall = t1.elapsed().as_secs_f64();
    Ok(BenchResult {
        name: name.to_string(),
        particles: n,
        steps,
        particle_substeps_per_second: n as f64 * steps as f64 / wall,
        wall_seconds: wall,
        setup_seconds: setup,
        peak_memory_bytes: peak_memory_bytes(),
        threads: rayon::current_num_threads(),
    })
}
