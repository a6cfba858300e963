//! The solver loop: semi-implicit Euler with substeps, forces, colliders and
//! keyframes, handing every frame to a sink.
//!
//! Each step runs in this order: density keyframes compute their leaves'
//! steering from the current positions; keyframes with plausibility testing
//! choose their members' paths when a window begins; then every particle
//! takes its step in parallel (forces, steering, colliders); at keyframe
//! boundaries the control table (which keyframe steers which particle) is
//! rebuilt and finished keyframes are summed up into [`KeyframeStats`].
//!
//! This module holds [`Simulation`] and its frame and step loop; its
//! children, in the order a run meets them:
//! - `spec`: what a run is made from ([`SimSpec`]) and its errors ([`SimError`]);
//! - `keys`: steering keyframes translated to steps (`Key`), built and checked
//!   once by [`Simulation::new`], resolved when they start, summed up when
//!   they end;
//! - `attributes`: colour, alpha and radius keyframes, applied at frame times;
//! - `arbitrate`: the control table, rebuilt at every keyframe boundary, and
//!   sharding ([`Simulation::shard`]);
//! - `density`: density keyframes as steering keys (member choice, the
//!   kd-tree leaves' steering every step, the count guarantee); the public
//!   density types and the kd-tree partition are [`crate::density`];
//! - `paths`: plausibility's path choice (rated by [`crate::plausibility`])
//!   and path measurement;
//! - `kernel`: the step itself, over blocks of particles in SIMD lanes;
//! - `checkpoint`: the run's changing state as bytes, and back.

mod arbitrate;
mod attributes;
mod checkpoint;
mod density;
mod kernel;
mod keys;
mod life;
mod orientation;
mod paths;
mod spec;

pub use spec::{SimError, SimSpec};

use crate::colliders::Collider;
use crate::forces::ForceField;
use crate::particles::Particles;
use crate::plausibility::{KeyframeStats, PathAcc};
use crate::sink::{Frame, FrameSink};
use crate::time::Timing;
use attributes::AttributeKey;
use keys::Key;
use std::sync::atomic::{AtomicBool, Ordering};

const NONE: u32 = u32::MAX;
/// Control key of a particle a shard no longer needs: it is not stepped at
/// all (see [`Simulation::shard`]).
const DORMANT: u32 = u32::MAX - 1;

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

/// Whether an optional stop flag is set (relaxed: only a signal sets it,
/// and a block more or less does not matter).
pub(super) fn stopped(flag: Option<&AtomicBool>) -> bool {
    flag.is_some_and(|f| f.load(Ordering::Relaxed))
}

/// A running simulation.
pub struct Simulation {
    seed: u64,
    timing: Timing,
    dt: f32,
    particles: Particles,
    groups: Vec<String>,
    field: ForceField,
    /// The colliders as the step being taken sees them (moving ones placed
    /// at its pose), and as the spec gave them when some move.
    colliders: Vec<Collider>,
    moving_colliders: Option<Vec<Collider>>,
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
    /// Spin physics, orientation keys, which key turns each particle (empty
    /// until the first orientation step), the steps where that changes, and
    /// each particle's last aim (a velocity alignment at rest keeps it).
    spin: crate::rotation::Spin,
    orient: Vec<orientation::OrientKey>,
    orient_control: Vec<(u32, u32)>,
    orient_events: Vec<u64>,
    orient_aim: Vec<glam::Quat>,
    /// Set from outside (a signal handler) to stop the run; read between
    /// blocks of particles, so a heavy frame stops within a block's time.
    stop: Option<&'static AtomicBool>,
    /// Births and deaths, in runs whose population changes.
    life: Option<life::Life>,
}

impl Simulation {
    /// Check the spec and prepare the run.
    pub fn new(spec: SimSpec) -> Result<Self, SimError> {
        let t = spec.timing;
        t.check().map_err(|e| SimError::Timing(e.to_string()))?;
        let dt = t.dt();
        let n = spec.particles.len();
        let (seed, particles) = (spec.seed, &spec.particles);
        let keys = keys::build(
            t,
            seed,
            particles,
            spec.position_keyframes,
            spec.density_keyframes,
            spec.velocity_keyframes,
        )?;
        let attrs = attributes::build(seed, particles, spec.attribute_keyframes)?;
        let mut orient = orientation::build(t, seed, particles, spec.orientation_keyframes)?;
        orientation::pair(&mut orient, &keys);
        let orient_aim = particles.orientation.clone();
        let life = match &spec.lifespans {
            Some(l) if l.birth.len() != n || l.death.len() != n => {
                return Err(SimError::Timing(format!(
                    "{} births and {} deaths for {n} particles",
                    l.birth.len(),
                    l.death.len()
                )))
            }
            Some(l) => Some(life::Life::new(l.steps(t), 0)),
            None => None,
        };
        let mut sim = Simulation {
            seed,
            timing: t,
            dt,
            control: vec![FREE; n],
            acc: Vec::new(),
            particles: spec.particles,
            groups: spec.groups,
            field: ForceField::new(&spec.forces).limit_drag_to_step(dt),
            moving_colliders: (spec.colliders.iter().any(|c| c.motion.is_some()))
                .then(|| spec.colliders.clone()),
            colliders: spec.colliders.iter().map(|c| c.posed(0.0, dt)).collect(),
            events: keys::events(&keys),
            keys,
            attrs,
            step: 0,
            frame: 0,
            owned: 0..n,
            needed_until: Vec::new(),
            spin: spec.spin,
            orient_events: orientation::events(&orient),
            orient,
            orient_control: Vec::new(),
            orient_aim,
            stop: None,
            life,
        };
        sim.keep_keys_alive()?;
        sim.allocate_path_sums();
        sim.rebuild_control()?;
        Ok(sim)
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

    /// What each steering keyframe did so far: position keyframes in spec
    /// order, then density keyframes. A keyframe's figures are final once
    /// its `finished` is true; deterministic for any thread count.
    pub fn stats(&self) -> Vec<KeyframeStats> {
        self.keys.iter().map(|k| k.stats.clone()).collect()
    }

    /// The current state as a frame numbered `number`.
    fn frame_view(&self, number: u32) -> Frame<'_> {
        if let Some(life) = self.life.as_ref().filter(|l| l.frame.runs.len() > 1) {
            let g = &life.frame;
            return Frame {
                number,
                time: self.step as f32 * self.dt,
                position: &g.position,
                velocity: &g.velocity,
                color: &g.color,
                radius: &g.radius,
                id: &g.id,
                age: &g.age,
                orientation: &g.orientation,
            };
        }
        let p = &self.particles;
        // Everyone owned, or the one run of the living (or none).
        let r = match &self.life {
            None => self.owned.clone(),
            Some(l) => l.frame.runs.first().cloned().unwrap_or(0..0),
        };
        Frame {
            number,
            time: self.step as f32 * self.dt,
            position: &p.position[r.clone()],
            velocity: &p.velocity[r.clone()],
            color: &p.color[r.clone()],
            radius: &p.radius[r.clone()],
            id: &p.id[r.clone()],
            age: &p.age[r.clone()],
            orientation: if p.has_orientation() {
                &p.orientation[r]
            } else {
                &[]
            },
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
        self.gather_living();
        let number = self.frame;
        sink.write_frame(&self.frame_view(number))
            .map_err(|source| SimError::Sink {
                frame: number,
                source,
            })?;
        Ok(number)
    }

    /// Stop the run soon after `flag` becomes true: the step loops and
    /// plausibility's candidates skip their remaining blocks, and the frame
    /// in progress fails with [`SimError::Stopped`]. The state is then
    /// between steps and must not be written or checkpointed.
    pub fn stop_when(&mut self, flag: &'static AtomicBool) {
        self.stop = Some(flag);
    }

    /// Whether the flag of [`Simulation::stop_when`] is set.
    pub(super) fn stopped(&self) -> bool {
        stopped(self.stop)
    }

    /// Advance one frame (`substeps` steps), rebuilding keyframe control at
    /// every keyframe boundary inside it. Fails when a density keyframe that
    /// starts in this frame finds too few particles in its source, or with
    /// [`SimError::Stopped`] once the flag of [`Simulation::stop_when`] is set.
    pub fn advance_frame(&mut self) -> Result<(), SimError> {
        let frame_end = self.step + self.timing.substeps as u64;
        while self.step < frame_end {
            if self.stopped() {
                return Err(SimError::Stopped);
            }
            let step = self.step;
            // Density leaves follow the particles: re-plan them every step.
            let moving = self.pose_colliders(step);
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
            // Density leaves re-plan, orientations turn and moving colliders
            // move every step.
            if grouped || moving || self.particles.has_orientation() {
                stop = step + 1;
            }
            self.wake_born(stop);
            self.integrate(step, stop);
            if self.stopped() {
                return Err(SimError::Stopped);
            }
            self.turn(step);
            self.step = stop;
            self.bury_dead();
            if self.events.binary_search(&self.step).is_ok() {
                self.finish_keys();
                self.rebuild_control()?;
            }
        }
        Ok(())
    }

    /// Place the moving colliders for the step from `step`; false when none move.
    fn pose_colliders(&mut self, step: u64) -> bool {
        let Some(rest) = &self.moving_colliders else {
            return false;
        };
        let t = (step + 1) as f32 * self.dt;
        self.colliders = rest.iter().map(|c| c.posed(t, self.dt)).collect();
        true
    }

    /// Sum up keys whose steering ends at this step (see `Key::finish`).
    /// Uses the control table of the step just taken.
    fn finish_keys(&mut self) {
        let step = self.step;
        for (k, key) in self.keys.iter_mut().enumerate() {
            if key.end_step == step {
                key.finish(
                    k as u32,
                    &self.control,
                    &self.owned,
                    &mut self.particles.position,
                    &self.acc,
                );
            }
        }
    }
}
