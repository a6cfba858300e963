//! The solver loop: semi-implicit Euler with substeps, forces, colliders and
//! keyframes, handing every frame to a sink.
//!
//! Each step runs in this order: density keyframes compute their leaves'
//! steering from the current positions; keyframes with plausibility testing
//! choose their members' paths when a window begins; then every particle
//! takes its step in parallel (forces, steering, colliders); at keyframe
//! boundaries the control table (which keyframe steers which particle) is
//! rebuilt and finished keyframes are summed up into [`KeyframeStats`].

use crate::assign;
use crate::colliders::Collider;
use crate::density::{self, DensityKeyframe, DensityStats, Refine};
use crate::forces::{Force, ForceField};
use crate::keyframe::{
    arrival_acceleration, Assignment, AttributeKeyframe, AttributeTarget, Hold, PositionKeyframe,
    Scaling, Targets,
};
use crate::particles::Particles;
use crate::plausibility;
use crate::plausibility::{KeyframeStats, PathAcc, PathStats, Plausibility, PlausibilityStats};
use crate::region::{Morph, RegionRef};
use crate::rng::{self, Purpose};
use crate::sink::{Frame, FrameSink, SinkError};
use crate::time::{Timing, Window, WindowSteps};
use glam::{Vec3, Vec4};
use rayon::prelude::*;

#[path = "checkpoint.rs"]
mod checkpoint;
#[path = "kernel.rs"]
mod kernel;

/// Everything a simulation needs, already validated at the scene level.
#[derive(Debug, Clone)]
pub struct SimSpec {
    /// Seed of every random draw.
    pub seed: u64,
    /// Time discretisation.
    pub timing: Timing,
    /// Initial particle state.
    pub particles: Particles,
    /// Group names, indexed by `Particles::group`.
    pub groups: Vec<String>,
    /// Forces, all acting on every particle.
    pub forces: Vec<Force>,
    /// Colliders, resolved in order after every step.
    pub colliders: Vec<Collider>,
    /// Position (and boundary) keyframes.
    pub position_keyframes: Vec<PositionKeyframe>,
    /// Density keyframes.
    pub density_keyframes: Vec<DensityKeyframe>,
    /// Colour, alpha and radius keyframes.
    pub attribute_keyframes: Vec<AttributeKeyframe>,
}

/// Why a simulation cannot run or stopped.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// fps, substeps or frames out of range.
    #[error("invalid timing: {0}")]
    Timing(String),
    /// A keyframe that cannot be honoured.
    #[error("{label}: {message}")]
    Keyframe {
        /// Which keyframe (its label).
        label: String,
        /// What is wrong.
        message: String,
    },
    /// A checkpoint that cannot be restored into this simulation.
    #[error("checkpoint: {0}")]
    Checkpoint(String),
    /// A shard that does not exist, or sharding too late.
    #[error("{0}")]
    Shard(String),
    /// A frame sink failed.
    #[error("writing frame {frame}: {source}")]
    Sink {
        /// Frame number being written.
        frame: u32,
        /// The sink's error.
        source: SinkError,
    },
}

const NONE: u32 = u32::MAX;
/// Control key of a particle a shard no longer needs: it is not stepped at
/// all (see [`Simulation::shard`]).
const DORMANT: u32 = u32::MAX - 1;

/// The state a density keyframe adds to its steering key.
#[derive(Debug)]
struct DensityKey {
    candidates: Vec<u32>,
    source: RegionRef,
    regions: Vec<RegionRef>,
    counts: Vec<u32>,
    refine: Refine,
    /// Member slots of each target: `members[a..b]`.
    ranges: Vec<(u32, u32)>,
    /// Per member: the leaf's steering acceleration for this step.
    steer: Vec<Vec3>,
    /// Per member: where `g(d)` aims (its leaf's destination centre plus the
    /// member's offset from the leaf's centre of mass).
    aim: Vec<Vec3>,
    /// Per member: alone in its leaf this step.
    single: Vec<bool>,
    /// Scratch: slots being partitioned, leaf ranges, leaf results.
    work: Vec<(Vec3, u32)>,
    leaves: Vec<(u32, u32)>,
    leaf_plans: Vec<(Vec3, Vec3, Vec3)>,
    stats: DensityStats,
}

impl DensityKey {
    /// Leaves of more than one particle steer this key's members.
    fn grouped(&self) -> bool {
        self.refine != Refine::Random
    }
}

/// A steering keyframe (position, boundary or density) translated to steps.
#[derive(Debug)]
struct Key {
    label: String,
    members: Vec<u32>,
    /// Per member destination; filled at `start_step` for deferred
    /// assignment and density keyframes, and where each member landed after
    /// a density keyframe's end.
    targets: Vec<Vec3>,
    pending: Option<(Vec<Vec3>, Option<Vec<Vec4>>, Assignment)>,
    /// Per member destination colour and the colour it started from.
    colors: Option<(Vec<Vec4>, Vec<Vec4>)>,
    /// Per member `r_i`.
    r: Vec<f32>,
    randomness: f32,
    start_step: u64,
    end_step: u64,
    hold_end_step: u64,
    hold_mode: Hold,
    scaling: Scaling,
    arrival_velocity: Option<Vec3>,
    priority: i32,
    /// Unique over all keys: position keyframes first, then density ones.
    index: u32,
    plausibility: Option<Plausibility>,
    morph: Option<Morph>,
    /// Sum up the members' actual paths (see [`Simulation::measure_paths`]).
    measure: bool,
    density: Option<Box<DensityKey>>,
    /// Its figures so far; the sums cover the members this run owns.
    stats: KeyframeStats,
}

impl Key {
    fn rank(&self) -> (i32, u64, u32) {
        (self.priority, self.start_step, self.index)
    }

    /// Progress through the keyframe at the end of `step`.
    #[inline]
    fn progress(&self, step: u64) -> f32 {
        (step + 1 - self.start_step) as f32 / (self.end_step - self.start_step) as f32
    }

    /// The constant steering of member `m` when a density leaf steers it.
    #[inline]
    fn leaf_steer(&self, m: usize) -> Option<Vec3> {
        self.density
            .as_ref()
            .filter(|d| d.grouped())
            .map(|d| d.steer[m])
    }

    /// Whether member `m` lands exactly on its destination on the last step.
    #[inline]
    fn snaps(&self, m: usize) -> bool {
        self.density
            .as_ref()
            .is_none_or(|d| !d.grouped() || d.single[m])
    }

    /// Where plausibility's `g(d)` aims for member `m`.
    #[inline]
    fn aim(&self, m: usize) -> Vec3 {
        match &self.density {
            Some(d) if d.grouped() => d.aim[m],
            _ => self.targets[m],
        }
    }

    /// The next step at or after `after` at which this key re-draws paths.
    fn next_window(&self, after: u64) -> Option<u64> {
        let l = self.plausibility?.lookahead as u64;
        let w = if after <= self.start_step {
            self.start_step
        } else {
            self.start_step + (after - self.start_step).div_ceil(l) * l
        };
        (w < self.end_step).then_some(w)
    }
}

#[derive(Debug)]
struct AttributeKey {
    members: Vec<u32>,
    target: AttributeTarget,
    start: f32,
    end: f32,
    scaling: Scaling,
    /// Per member start of its own window (start + delay).
    member_start: Vec<f32>,
    /// Per member value captured when the keyframe began (RGBA or radius in x).
    from: Vec<Vec4>,
    captured: bool,
}

/// Per particle control for the current stretch of steps.
#[derive(Clone, Copy)]
struct Control {
    key: u32,
    member: u32,
}

const FREE: Control = Control {
    key: NONE,
    member: 0,
};

/// A running simulation.
pub struct Simulation {
    seed: u64,
    timing: Timing,
    dt: f32,
    particles: Particles,
    groups: Vec<String>,
    field: ForceField,
    colliders: Vec<Collider>,
    keys: Vec<Key>,
    attrs: Vec<AttributeKey>,
    control: Vec<Control>,
    /// Per particle sums of its path under its current keyframe; empty
    /// (16 bytes a particle saved) while no keyframe measures paths.
    acc: Vec<PathAcc>,
    /// Steps at which the control table must be rebuilt, ascending.
    events: Vec<u64>,
    step: u64,
    frame: u32,
    /// The particles this run computes, writes and sums statistics over: all
    /// of them, or one shard's (see [`Simulation::shard`]).
    owned: std::ops::Range<usize>,
    /// Per particle outside `owned`: the step from which no keyframe needs
    /// it any more, so it goes dormant. Empty when every particle is owned.
    needed_until: Vec<u64>,
}

/// The window of a steering keyframe on the step grid, and its
/// plausibility parameters, checked.
fn check_window(
    t: Timing,
    label: &str,
    window: &Window,
    plausibility: Option<&Plausibility>,
) -> Result<WindowSteps, SimError> {
    let bad = |message: String| SimError::Keyframe {
        label: label.to_string(),
        message,
    };
    let w = window.steps(t).map_err(|e| bad(e.to_string()))?;
    if let Some(p) = plausibility {
        p.check().map_err(bad)?;
    }
    Ok(w)
}

/// `r_i` of each member: `1 - randomness·u`, `u` keyed by (seed, id, key).
fn randomness_draws(
    seed: u64,
    ids: &[u32],
    members: &[u32],
    index: u32,
    randomness: f32,
) -> Vec<f32> {
    members
        .iter()
        .map(|&m| {
            let u = rng::Stream::new(
                seed,
                ids[m as usize] as u64,
                0,
                rng::key(Purpose::Randomness, index),
            )
            .uniform();
            1.0 - randomness.clamp(0.0, 1.0) * u
        })
        .collect()
}

impl Simulation {
    /// Check the spec and prepare the run.
    pub fn new(spec: SimSpec) -> Result<Self, SimError> {
        let t = spec.timing;
        t.check().map_err(|e| SimError::Timing(e.to_string()))?;
        let dt = t.dt();
        let n = spec.particles.len();
        let mut keys = Vec::with_capacity(spec.position_keyframes.len());
        let mut events = vec![0u64];
        let out_of_range = |label: &str, list: &[u32]| {
            list.iter()
                .find(|&&m| m as usize >= n)
                .map(|m| SimError::Keyframe {
                    label: label.to_string(),
                    message: format!("member {m} out of range ({n} particles)"),
                })
        };
        for (index, kf) in spec.position_keyframes.into_iter().enumerate() {
            let bad = |message: String| SimError::Keyframe {
                label: kf.label.clone(),
                message,
            };
            let w = check_window(t, &kf.label, &kf.window, kf.plausibility.as_ref())?;
            if let Some(e) = out_of_range(&kf.label, &kf.members) {
                return Err(e);
            }
            let (targets, pending) = match kf.targets {
                Targets::Initial => (
                    kf.members
                        .iter()
                        .map(|&m| spec.particles.initial_position[m as usize])
                        .collect(),
                    None,
                ),
                Targets::Points {
                    points,
                    colors,
                    assignment,
                } => {
                    if points.is_empty() && !kf.members.is_empty() {
                        return Err(bad("no target points".into()));
                    }
                    if colors.as_ref().is_some_and(|c| c.len() != points.len()) {
                        return Err(bad("target colours and points differ in number".into()));
                    }
                    if let Some(p) = points.iter().find(|p| !p.is_finite()) {
                        return Err(bad(format!("target point {p} is not finite")));
                    }
                    (Vec::new(), Some((points, colors, assignment)))
                }
            };
            let r = randomness_draws(
                spec.seed,
                &spec.particles.id,
                &kf.members,
                index as u32,
                kf.randomness,
            );
            events.extend([w.start, w.end, w.hold_end]);
            keys.push(Key {
                stats: KeyframeStats {
                    label: kf.label.clone(),
                    members: kf.members.len() as u64,
                    ..KeyframeStats::default()
                },
                label: kf.label,
                members: kf.members,
                targets,
                pending,
                colors: None,
                r,
                randomness: kf.randomness,
                start_step: w.start,
                end_step: w.end,
                hold_end_step: w.hold_end,
                hold_mode: kf.hold_mode,
                scaling: kf.scaling,
                arrival_velocity: kf.arrival_velocity,
                priority: kf.priority,
                index: index as u32,
                measure: kf.plausibility.is_some() || kf.morph.is_some(),
                plausibility: kf.plausibility,
                morph: kf.morph,
                density: None,
            });
        }
        let first_density = keys.len();
        for (di, kf) in spec.density_keyframes.into_iter().enumerate() {
            let bad = |message: String| SimError::Keyframe {
                label: kf.label.clone(),
                message,
            };
            let w = check_window(t, &kf.label, &kf.window, kf.plausibility.as_ref())?;
            if let Some(e) = out_of_range(&kf.label, &kf.candidates) {
                return Err(e);
            }
            if kf.targets.is_empty() {
                return Err(bad("a density keyframe needs at least one target".into()));
            }
            if let Some(i) = kf.targets.iter().position(|t| t.count == 0) {
                return Err(bad(format!("targets[{i}].count must be at least 1")));
            }
            let wanted: u64 = kf.targets.iter().map(|t| t.count as u64).sum();
            if wanted > kf.candidates.len() as u64 {
                return Err(bad(format!(
                    "the targets ask for {wanted} particles but the group has only {}",
                    kf.candidates.len()
                )));
            }
            if let Refine::Tree { leaf: 0, .. } = kf.refine {
                return Err(bad("refine.leaf must be at least 1".into()));
            }
            events.extend([w.start, w.end, w.hold_end]);
            keys.push(Key {
                stats: KeyframeStats {
                    label: kf.label.clone(),
                    ..KeyframeStats::default()
                },
                label: kf.label,
                members: Vec::new(),
                targets: Vec::new(),
                pending: None,
                colors: None,
                r: Vec::new(),
                randomness: kf.randomness,
                start_step: w.start,
                end_step: w.end,
                hold_end_step: w.hold_end,
                hold_mode: kf.hold_mode,
                scaling: kf.scaling,
                arrival_velocity: None,
                priority: kf.priority,
                index: (first_density + di) as u32,
                measure: kf.plausibility.is_some(),
                plausibility: kf.plausibility,
                morph: None,
                density: Some(Box::new(DensityKey {
                    candidates: kf.candidates,
                    source: kf.source,
                    counts: kf.targets.iter().map(|t| t.count).collect(),
                    regions: kf.targets.into_iter().map(|t| t.region).collect(),
                    refine: kf.refine,
                    ranges: Vec::new(),
                    steer: Vec::new(),
                    aim: Vec::new(),
                    single: Vec::new(),
                    work: Vec::new(),
                    leaves: Vec::new(),
                    leaf_plans: Vec::new(),
                    stats: DensityStats::default(),
                })),
            });
        }
        events.sort_unstable();
        events.dedup();

        let mut attrs = Vec::with_capacity(spec.attribute_keyframes.len());
        for (index, kf) in spec.attribute_keyframes.into_iter().enumerate() {
            let bad = |message: String| SimError::Keyframe {
                label: kf.label.clone(),
                message,
            };
            Window::span(kf.start, kf.end)
                .check_span()
                .map_err(|e| bad(e.to_string()))?;
            if let AttributeTarget::RgbaPerMember(v) = &kf.target {
                if v.len() != kf.members.len() {
                    return Err(bad(format!(
                        "{} colours for {} particles",
                        v.len(),
                        kf.members.len()
                    )));
                }
            }
            if let Some(e) = out_of_range(&kf.label, &kf.members) {
                return Err(e);
            }
            let span = kf.end - kf.start;
            let member_start = kf
                .members
                .iter()
                .map(|&m| {
                    let u = rng::Stream::new(
                        spec.seed,
                        spec.particles.id[m as usize] as u64,
                        0,
                        rng::key(Purpose::AttributeDelay, index as u32),
                    )
                    .uniform();
                    kf.start + kf.randomness.clamp(0.0, 1.0) * u * span
                })
                .collect();
            attrs.push(AttributeKey {
                from: Vec::new(),
                captured: false,
                member_start,
                members: kf.members,
                target: kf.target,
                start: kf.start,
                end: kf.end,
                scaling: kf.scaling,
            });
        }

        let mut sim = Simulation {
            seed: spec.seed,
            timing: t,
            dt,
            control: vec![FREE; n],
            acc: Vec::new(),
            particles: spec.particles,
            groups: spec.groups,
            field: ForceField::new(&spec.forces).limit_drag_to_step(dt),
            colliders: spec.colliders,
            keys,
            attrs,
            events,
            step: 0,
            frame: 0,
            owned: 0..n,
            needed_until: Vec::new(),
        };
        sim.allocate_path_sums();
        sim.rebuild_control()?;
        Ok(sim)
    }

    /// Path sums exist once any keyframe measures paths.
    fn allocate_path_sums(&mut self) {
        if self.acc.is_empty() && self.keys.iter().any(|k| k.measure) {
            self.acc = vec![PathAcc::default(); self.particles.len()];
        }
    }

    /// Compute only shard `index` of `count`: the particles in the
    /// `index`-th of `count` equal contiguous index ranges are simulated,
    /// written (frames hold only them) and summed in the statistics. Other
    /// particles are simulated only while a keyframe still couples them to
    /// the owned ones — a `nearest` assignment until it is made, a density
    /// keyframe's candidates until it ends — and are dormant afterwards.
    /// Since every per-particle computation depends only on the particle
    /// (and those couplings), each owned particle follows exactly the path
    /// it follows in the whole run, and the shards' frames and
    /// [`KeyframeStats::merge`]d statistics equal the whole run's bit for bit.
    ///
    /// # Errors
    /// [`SimError::Shard`] when `index >= count` or the run has started.
    pub fn shard(&mut self, index: u32, count: u32) -> Result<(), SimError> {
        if count == 0 || index >= count {
            return Err(SimError::Shard(format!(
                "shard {index}/{count}: the index must be below the count"
            )));
        }
        if self.step != 0 || self.frame != 0 {
            return Err(SimError::Shard(
                "a run is sharded before its first frame".into(),
            ));
        }
        let n = self.particles.len();
        let bound = |i: u32| (n as u64 * u64::from(i) / u64::from(count)) as usize;
        self.owned = bound(index)..bound(index + 1);
        let mut until = vec![0u64; n];
        for key in &self.keys {
            if let Some(d) = &key.density {
                for &i in &d.candidates {
                    until[i as usize] = until[i as usize].max(key.end_step);
                }
            } else if matches!(key.pending, Some((_, _, Assignment::Nearest))) {
                for &i in &key.members {
                    until[i as usize] = until[i as usize].max(key.start_step);
                }
            }
        }
        self.needed_until = until;
        self.put_to_sleep();
        Ok(())
    }

    /// The index range of the particles this run owns (all, unless sharded).
    pub fn owned(&self) -> std::ops::Range<usize> {
        self.owned.clone()
    }

    /// Make dormant the particles outside the owned range that no keyframe
    /// needs from this step on.
    fn put_to_sleep(&mut self) {
        if self.needed_until.is_empty() {
            return;
        }
        let step = self.step;
        let owned = self.owned.clone();
        for (i, (c, &until)) in self.control.iter_mut().zip(&self.needed_until).enumerate() {
            if until <= step && !owned.contains(&i) {
                c.key = DORMANT;
            }
        }
    }

    /// The current particle state.
    pub fn particles(&self) -> &Particles {
        &self.particles
    }

    /// Group names.
    pub fn groups(&self) -> &[String] {
        &self.groups
    }

    /// Time discretisation.
    pub fn timing(&self) -> Timing {
        self.timing
    }

    /// Steps done so far.
    pub fn step(&self) -> u64 {
        self.step
    }

    /// Also measure the actual paths of keyframes without plausibility
    /// testing or a morph ([`KeyframeStats::path`]), for comparisons. Costs
    /// a few per cent of a plain step; those with either are always measured.
    /// Affects keyframes that have not started yet.
    pub fn measure_paths(&mut self, on: bool) {
        for key in &mut self.keys {
            if key.start_step >= self.step {
                key.measure = on || key.plausibility.is_some() || key.morph.is_some();
            }
        }
        self.allocate_path_sums();
    }

    /// What each steering keyframe did so far: position keyframes in spec
    /// order, then density keyframes. A keyframe's figures are final once
    /// its `finished` is true; deterministic for any thread count.
    pub fn stats(&self) -> Vec<KeyframeStats> {
        self.keys.iter().map(|k| k.stats.clone()).collect()
    }

    /// The current state as a frame numbered `number`.
    fn frame_view(&self, number: u32) -> Frame<'_> {
        let p = &self.particles;
        let r = self.owned.clone();
        Frame {
            number,
            time: self.step as f32 * self.dt,
            position: &p.position[r.clone()],
            velocity: &p.velocity[r.clone()],
            color: &p.color[r.clone()],
            radius: &p.radius[r.clone()],
            id: &p.id[r.clone()],
            age: &p.age[r],
        }
    }

    /// Run every frame into `sink`, calling `progress(frame, frames)` after
    /// each frame is written, then `sink.finish()`.
    pub fn run(
        &mut self,
        sink: &mut dyn FrameSink,
        progress: &mut dyn FnMut(u32, u32),
    ) -> Result<(), SimError> {
        let frames = self.timing.frames;
        while self.frame < frames {
            let number = self.write_next_frame(sink)?;
            progress(number, frames);
        }
        sink.finish().map_err(|source| SimError::Sink {
            frame: frames,
            source,
        })
    }

    /// Simulate up to the next frame and write it into `sink`; returns its
    /// number. [`Simulation::run`] is this for every frame, then `finish`.
    ///
    /// # Errors
    /// A keyframe that cannot start (see [`Simulation::advance_frame`]), the
    /// sink's error, or [`SimError::Timing`] when every frame is written.
    pub fn write_next_frame(&mut self, sink: &mut dyn FrameSink) -> Result<u32, SimError> {
        if self.frame >= self.timing.frames {
            return Err(SimError::Timing(format!(
                "all {} frames are written",
                self.timing.frames
            )));
        }
        if self.frame > 0 {
            self.advance_frame()?;
        }
        self.frame += 1;
        self.apply_attributes();
        let number = self.frame;
        sink.write_frame(&self.frame_view(number))
            .map_err(|source| SimError::Sink {
                frame: number,
                source,
            })?;
        Ok(number)
    }

    /// Advance one frame (`substeps` steps), rebuilding keyframe control at
    /// every keyframe boundary inside it. Fails when a density keyframe that
    /// starts in this frame finds too few particles in its source.
    pub fn advance_frame(&mut self) -> Result<(), SimError> {
        let frame_end = self.step + self.timing.substeps as u64;
        while self.step < frame_end {
            let step = self.step;
            // Density leaves follow the particles: re-plan them every step.
            let grouped = self.plan_density_leaves();
            let window = self.choose_paths();
            let next_event = self
                .events
                .iter()
                .copied()
                .find(|&e| e > step)
                .unwrap_or(u64::MAX);
            let next_window = window
                .then(|| {
                    self.keys
                        .iter()
                        .filter_map(|k| k.next_window(step + 1))
                        .min()
                })
                .flatten()
                .unwrap_or(u64::MAX);
            let mut stop = next_event.min(frame_end).min(next_window);
            if grouped {
                stop = step + 1;
            }
            self.integrate(step, stop);
            self.step = stop;
            if self.events.binary_search(&self.step).is_ok() {
                self.finish_keys();
                self.rebuild_control()?;
            }
        }
        Ok(())
    }

    /// Arbitrate: for every particle, the highest-ranked active key that
    /// lists it (rank: priority, then later start, then later keyframe).
    fn arbitrate(&mut self) {
        let step = self.step;
        self.control.fill(FREE);
        let mut best: Vec<(i32, u64, u32)> = vec![(i32::MIN, 0, 0); self.particles.len()];
        for (k, key) in self.keys.iter().enumerate() {
            if !(key.start_step <= step && step < key.hold_end_step.max(key.end_step)) {
                continue;
            }
            let rank = key.rank();
            for (m, &i) in key.members.iter().enumerate() {
                let c = &mut self.control[i as usize];
                if c.key == NONE || rank > best[i as usize] {
                    best[i as usize] = rank;
                    *c = Control {
                        key: k as u32,
                        member: m as u32,
                    };
                }
            }
        }
    }

    /// Resolve deferred targets of keyframes starting now, pick the members
    /// of density keyframes starting now, and recompute, for every particle,
    /// which keyframe (if any) controls it.
    fn rebuild_control(&mut self) -> Result<(), SimError> {
        let step = self.step;
        for key in &mut self.keys {
            if key.start_step == step {
                if let Some((points, colors, assignment)) = key.pending.take() {
                    let chosen = resolve_targets(
                        self.seed,
                        key.index,
                        &key.members,
                        &points,
                        assignment,
                        &self.particles.position,
                    );
                    key.targets = chosen.iter().map(|&j| points[j as usize]).collect();
                    key.colors = colors.map(|c| {
                        let to = chosen.iter().map(|&j| c[j as usize]).collect();
                        let from = key
                            .members
                            .iter()
                            .map(|&i| self.particles.color[i as usize])
                            .collect();
                        (to, from)
                    });
                }
            }
        }
        self.arbitrate();
        // Density keyframes starting now pick members from what is free of
        // higher-ranked keyframes, the highest-ranked first.
        let mut starting: Vec<usize> = (0..self.keys.len())
            .filter(|&k| self.keys[k].density.is_some() && self.keys[k].start_step == step)
            .collect();
        starting.sort_by_key(|&k| std::cmp::Reverse(self.keys[k].rank()));
        for k in starting {
            self.start_density(k)?;
            self.arbitrate();
        }
        for key in &self.keys {
            if key.start_step == step {
                for &i in &key.members {
                    if let Some(a) = self.acc.get_mut(i as usize) {
                        *a = PathAcc::default();
                    }
                }
            }
        }
        self.put_to_sleep();
        Ok(())
    }

    /// Select, split and give destinations to the members of density key `k`.
    fn start_density(&mut self, k: usize) -> Result<(), SimError> {
        let seed = self.seed;
        let rank = self.keys[k].rank();
        let key = &self.keys[k];
        let Some(d) = key.density.as_ref() else {
            return Ok(());
        };
        let pos = &self.particles.position;
        let free = |i: u32| {
            let c = self.control[i as usize];
            c.key == NONE || self.keys[c.key as usize].rank() < rank
        };
        let eligible: Vec<u32> = d
            .candidates
            .par_iter()
            .copied()
            .filter(|&i| free(i) && d.source.contains(pos[i as usize]))
            .collect();
        let wanted: usize = d.counts.iter().map(|&c| c as usize).sum();
        if eligible.len() < wanted {
            return Err(SimError::Keyframe {
                label: key.label.clone(),
                message: format!(
                    "the source holds {} free particles of the group at start ({:.4} s) \
                     but the targets ask for {wanted}",
                    eligible.len(),
                    key.start_step as f32 * self.dt
                ),
            });
        }
        let index = key.index;
        let order =
            assign::random_permutation(eligible.len(), seed, rng::key(Purpose::Select, index));
        let mut members = Vec::with_capacity(wanted);
        let mut targets = Vec::with_capacity(wanted);
        let mut ranges = Vec::with_capacity(d.counts.len());
        let mut taken = 0usize;
        for (j, (&count, region)) in d.counts.iter().zip(&d.regions).enumerate() {
            let count = count as usize;
            let mut group: Vec<u32> = order[taken..taken + count]
                .iter()
                .map(|&o| eligible[o as usize])
                .collect();
            group.sort_unstable();
            taken += count;
            let sample_seed = rng::hash(
                seed,
                index as u64,
                j as u64,
                rng::key(Purpose::Density, index),
            );
            let dest = region.sample(count, sample_seed);
            if dest.len() != count || dest.iter().any(|p| !p.is_finite()) {
                return Err(SimError::Keyframe {
                    label: key.label.clone(),
                    message: format!(
                        "target region {j} gave {} usable samples, {count} needed",
                        dest.iter().filter(|p| p.is_finite()).count()
                    ),
                });
            }
            let first = members.len() as u32;
            if d.refine == Refine::Random {
                targets.extend_from_slice(&dest);
            } else {
                let src: Vec<Vec3> = group.iter().map(|&i| pos[i as usize]).collect();
                let matched = assign::nearest(&src, &dest);
                targets.extend(matched.iter().map(|&j| dest[j as usize]));
            }
            members.extend_from_slice(&group);
            ranges.push((first, members.len() as u32));
        }
        let in_source = eligible.len() as u64;
        let r = randomness_draws(seed, &self.particles.id, &members, index, key.randomness);
        let key = &mut self.keys[k];
        let m = members.len();
        key.r = r;
        key.targets = targets;
        key.stats.members = m as u64;
        key.members = members;
        if let Some(d) = key.density.as_mut() {
            d.ranges = ranges;
            d.steer = vec![Vec3::ZERO; m];
            d.aim = vec![Vec3::ZERO; m];
            d.single = vec![!d.grouped(); m];
            d.stats.in_source = in_source;
        }
        Ok(())
    }

    /// Plan every active grouped density key's leaves for the current step.
    /// Returns whether any did (then steps must be taken one at a time).
    fn plan_density_leaves(&mut self) -> bool {
        let step = self.step;
        let dt = self.dt;
        let mut any = false;
        for (k, key) in self.keys.iter_mut().enumerate() {
            if !(key.start_step <= step && step < key.end_step) {
                continue;
            }
            let Some(d) = key.density.as_deref_mut() else {
                continue;
            };
            if !d.grouped() {
                continue;
            }
            any = true;
            let left = key.end_step - step;
            let x = (step + 1 - key.start_step) as f32 / (key.end_step - key.start_step) as f32;
            plan_leaves(
                d,
                k as u32,
                &key.members,
                &key.targets,
                &self.control,
                &self.particles.position,
                &self.particles.velocity,
                x,
                left,
                dt,
            );
        }
        any
    }

    /// Choose members' paths for keys whose plausibility window begins at
    /// this step. Returns whether any key tests plausibility at all.
    fn choose_paths(&mut self) -> bool {
        let step = self.step;
        let mut any = false;
        for k in 0..self.keys.len() {
            let key = &self.keys[k];
            let Some(params) = key.plausibility else {
                continue;
            };
            any = true;
            if key.next_window(step) != Some(step) {
                continue;
            }
            let len = (params.lookahead as u64).min(key.end_step - step) as u32;
            let ctx = PathContext {
                seed: self.seed,
                dt: self.dt,
                field: &self.field,
                colliders: &self.colliders,
            };
            let p = &self.particles;
            let control = &self.control;
            let mut choices: Vec<Option<Choice>> = vec![None; key.members.len()];
            choices
                .par_chunks_mut(kernel::LANES)
                .enumerate()
                .for_each(|(b, out)| {
                    let m0 = b * kernel::LANES;
                    kernel::choose_block(
                        &ctx, key, k as u32, &params, m0, control, p, step, len, out,
                    );
                });
            let key = &mut self.keys[k];
            for (m, c) in choices.into_iter().enumerate() {
                let Some(c) = c else { continue };
                key.r[m] = c.r;
                if !self.owned.contains(&(key.members[m] as usize)) {
                    continue;
                }
                let s = &mut key.stats.sums;
                s.choices += 1;
                s.candidates += params.attempts as u64;
                s.later += params.attempts as u64 - 1;
                s.replaced += c.replaced as u64;
                s.rejections += c.rejections as u64;
                s.rating += plausibility::fixed(c.log_g.exp());
            }
            key.stats
                .plausibility
                .get_or_insert_with(PlausibilityStats::default);
            key.stats.derive();
        }
        any
    }

    /// Sum up keys whose steering ends at this step: path statistics, and for
    /// density keys the count guarantee (members their leaf left outside their
    /// region go to their destination) and where each member landed (their
    /// hold target). Uses the control table of the step just taken.
    fn finish_keys(&mut self) {
        let step = self.step;
        for (k, key) in self.keys.iter_mut().enumerate() {
            if key.end_step != step {
                continue;
            }
            let steered_by_k = |i: u32| self.control[i as usize].key == k as u32;
            let owned = |i: u32| self.owned.contains(&(i as usize));
            let sums = &mut key.stats.sums;
            if let Some(d) = key.density.as_deref_mut() {
                let pos = &mut self.particles.position;
                let mut counts = vec![0u64; d.ranges.len()];
                for (j, &(a, b)) in d.ranges.iter().enumerate() {
                    let region = &d.regions[j];
                    for m in a as usize..b as usize {
                        let i = key.members[m];
                        if !steered_by_k(i) {
                            continue;
                        }
                        // Particles this shard does not own still land, but
                        // only owned ones are counted.
                        let p = &mut pos[i as usize];
                        let corrected = !d.single[m] && !region.contains(*p);
                        if corrected {
                            *p = key.targets[m];
                        }
                        key.targets[m] = *p;
                        if owned(i) {
                            sums.corrections += corrected as u64;
                            counts[j] += region.contains(*p) as u64;
                        }
                    }
                }
                sums.region_counts = counts;
                key.stats.density = Some(d.stats.clone());
            }
            for &i in &key.members {
                if !(key.measure && steered_by_k(i) && owned(i)) {
                    continue;
                }
                let a = self.acc[i as usize];
                sums.steered += 1;
                sums.touched += a.touched as u64;
                sums.velocity_change += plausibility::fixed(a.dv as f64);
                sums.rated += a.rated as u64;
                sums.morph_sqdist += plausibility::fixed(a.sq as f64);
            }
            sums.steps = sums.steered * (key.end_step - key.start_step);
            key.stats.finished = true;
            key.stats.path = key.measure.then(|| PathStats {
                morph_mean_sqdist: key.morph.as_ref().map(|_| 0.0),
                ..PathStats::default()
            });
            key.stats.derive();
        }
    }

    /// Set colours, alpha and radius for the current frame time.
    fn apply_attributes(&mut self) {
        let t = self.step as f32 * self.dt;
        let p = &mut self.particles;
        for key in &self.keys {
            let Some((to, from)) = &key.colors else {
                continue;
            };
            if self.step < key.start_step {
                continue;
            }
            let x = (self.step - key.start_step) as f32 / (key.end_step - key.start_step) as f32;
            let w = key.scaling.ease(x);
            for (m, &i) in key.members.iter().enumerate() {
                p.color[i as usize] = from[m].lerp(to[m], w);
            }
        }
        for key in &mut self.attrs {
            if t < key.start {
                continue;
            }
            if !key.captured {
                key.from = key
                    .members
                    .iter()
                    .map(|&i| match key.target {
                        AttributeTarget::Radius(_) => Vec4::splat(p.radius[i as usize]),
                        _ => p.color[i as usize],
                    })
                    .collect();
                key.captured = true;
            }
            for (m, &i) in key.members.iter().enumerate() {
                let s = key.member_start[m];
                let x = if key.end > s {
                    (t - s) / (key.end - s)
                } else {
                    1.0
                };
                let w = if t >= key.end {
                    1.0
                } else {
                    key.scaling.ease(x)
                };
                let from = key.from[m];
                let i = i as usize;
                match &key.target {
                    AttributeTarget::Rgb(c) => {
                        let rgb = from.truncate().lerp(*c, w);
                        p.color[i] = rgb.extend(p.color[i].w);
                    }
                    AttributeTarget::Rgba(c) => p.color[i] = from.lerp(*c, w),
                    AttributeTarget::Alpha(a) => p.color[i].w = from.w + (a - from.w) * w,
                    AttributeTarget::Radius(r) => p.radius[i] = from.x + (r - from.x) * w,
                    AttributeTarget::RgbaPerMember(c) => p.color[i] = from.lerp(c[m], w),
                }
            }
        }
    }
}

/// Split each target's members (those key `k` controls) into this step's
/// kd-tree leaves and give every member its leaf's steering: the exact
/// arrival acceleration of the leaf's centre of mass toward the centre of
/// mass of its members' destinations. Sums run in leaf order, in f64.
#[allow(clippy::too_many_arguments)]
fn plan_leaves(
    d: &mut DensityKey,
    k: u32,
    members: &[u32],
    targets: &[Vec3],
    control: &[Control],
    position: &[Vec3],
    velocity: &[Vec3],
    x: f32,
    left: u64,
    dt: f32,
) {
    for ti in 0..d.ranges.len() {
        let (a, b) = d.ranges[ti];
        d.work.clear();
        d.work.extend((a..b).filter_map(|m| {
            let i = members[m as usize] as usize;
            (control[i].key == k).then(|| (position[i], m))
        }));
        let n = d.work.len();
        if n == 0 {
            continue;
        }
        let leaves = d.refine.leaves(n, x);
        density::partition(&mut d.work, leaves);
        density::leaf_ranges(n, leaves, &mut d.leaves);
        let work = &d.work;
        d.leaf_plans.clear();
        d.leaf_plans
            .par_extend(d.leaves.par_iter().map(|&(lo, hi)| {
                let (mut c, mut v, mut dest) =
                    (glam::DVec3::ZERO, glam::DVec3::ZERO, glam::DVec3::ZERO);
                for &(p, m) in &work[lo as usize..hi as usize] {
                    c += p.as_dvec3();
                    v += velocity[members[m as usize] as usize].as_dvec3();
                    dest += targets[m as usize].as_dvec3();
                }
                let inv = 1.0 / (hi - lo) as f64;
                let (c, v, dest) = (
                    (c * inv).as_vec3(),
                    (v * inv).as_vec3(),
                    (dest * inv).as_vec3(),
                );
                (arrival_acceleration(c, v, dest, left, dt), dest, c)
            }));
        for (&(lo, hi), &(f, dest, c)) in d.leaves.iter().zip(&d.leaf_plans) {
            for &(p, m) in &work[lo as usize..hi as usize] {
                let m = m as usize;
                d.steer[m] = f;
                d.aim[m] = dest + (p - c);
                d.single[m] = hi - lo == 1;
            }
        }
    }
}

/// What the per-particle path code needs besides the key.
struct PathContext<'a> {
    seed: u64,
    dt: f32,
    field: &'a ForceField,
    colliders: &'a [Collider],
}

/// The outcome of one member's plausibility test.
#[derive(Debug, Clone, Copy)]
struct Choice {
    r: f32,
    log_g: f64,
    replaced: u32,
    rejections: u32,
}

/// Match destinations to members when a keyframe starts: the index of the
/// destination point each member gets.
fn resolve_targets(
    seed: u64,
    index: u32,
    members: &[u32],
    points: &[Vec3],
    assignment: Assignment,
    positions: &[Vec3],
) -> Vec<u32> {
    let purpose = rng::key(Purpose::Assign, index);
    match assignment {
        Assignment::InOrder if points.len() >= members.len() => (0..members.len() as u32).collect(),
        Assignment::InOrder | Assignment::Random => {
            assign::fit_indices(points.len(), members.len(), seed, purpose)
        }
        Assignment::Nearest => {
            let chosen = assign::fit_indices(points.len(), members.len(), seed, purpose);
            let dest: Vec<Vec3> = chosen.iter().map(|&j| points[j as usize]).collect();
            let src: Vec<Vec3> = members.iter().map(|&i| positions[i as usize]).collect();
            assign::nearest(&src, &dest)
                .iter()
                .map(|&k| chosen[k as usize])
                .collect()
        }
    }
}
