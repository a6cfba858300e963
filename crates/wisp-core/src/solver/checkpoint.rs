//! Checkpoints: everything a [`Simulation`] changes while it runs, as bytes,
//! so that an interrupted run can continue from its last checkpoint and
//! produce exactly the frames an uninterrupted run would have.
//!
//! What the spec fixes (forces, colliders, shapes, keyframe windows) is not
//! stored: a checkpoint is restored into a fresh `Simulation` built from the
//! same spec (and shard), which the caller checks (wisp's CLI compares the
//! scene's hash). The encoding is postcard; a checkpoint that does not fit
//! the simulation it is restored into is refused, never half applied.

use glam::{Vec3, Vec4};
use serde::{Deserialize, Serialize};

use super::{Control, Simulation, DORMANT, NONE};
use crate::density::DensityStats;
use crate::particles::Particles;
use crate::plausibility::{KeyframeStats, PathAcc};
use crate::SimError;

/// Layout version: bump when the state below changes.
const VERSION: u32 = 5;

#[derive(Serialize, Deserialize)]
struct DensityState {
    ranges: Vec<(u32, u32)>,
    steer: Vec<Vec3>,
    aim: Vec<Vec3>,
    single: Vec<bool>,
    stats: DensityStats,
}

#[derive(Serialize, Deserialize)]
struct KeyState {
    members: Vec<u32>,
    targets: Vec<Vec3>,
    /// A morph's temporary-target knots or the members' routes (made when
    /// it starts), and which members follow a route.
    knots: Vec<Vec3>,
    routed: Vec<bool>,
    /// A staggered key's end step per member (made when it starts).
    ends: Vec<u64>,
    colors: Option<(Vec<Vec4>, Vec<Vec4>)>,
    r: Vec<f32>,
    measure: bool,
    stats: KeyframeStats,
    density: Option<DensityState>,
}

#[derive(Serialize, Deserialize)]
struct AttributeState {
    from: Vec<Vec4>,
    captured: bool,
}

#[derive(Serialize, Deserialize)]
struct State {
    version: u32,
    seed: u64,
    step: u64,
    frame: u32,
    particles: Particles,
    control: Vec<(u32, u32)>,
    acc: Vec<PathAcc>,
    keys: Vec<KeyState>,
    attrs: Vec<AttributeState>,
    owned: (u64, u64),
    needed_until: Vec<u64>,
    /// Each particle's last orientation aim (scenes with orientations).
    orient_aim: Vec<glam::Quat>,
    /// Each particle's death step (runs with births and deaths: keyframes
    /// postpone deaths as they start).
    death: Vec<u64>,
}

fn bad(message: impl Into<String>) -> SimError {
    SimError::Checkpoint(message.into())
}

impl Simulation {
    /// Frames written so far (the next frame [`Simulation::write_next_frame`]
    /// writes is this plus one).
    pub fn frames_done(&self) -> u32 {
        self.frame
    }

    /// The run's changing state after [`Simulation::frames_done`] frames.
    ///
    /// # Errors
    /// [`SimError::Checkpoint`] if encoding fails (it should not).
    pub fn checkpoint(&self) -> Result<Vec<u8>, SimError> {
        let keys = self
            .keys
            .iter()
            .map(|k| KeyState {
                members: k.members.clone(),
                targets: k.targets.clone(),
                knots: k.knots.clone(),
                routed: k.routed.clone(),
                ends: k.ends.clone(),
                colors: k.colors.clone(),
                r: k.r.clone(),
                measure: k.measure,
                stats: k.stats.clone(),
                density: k.density.as_ref().map(|d| DensityState {
                    ranges: d.ranges.clone(),
                    steer: d.steer.clone(),
                    aim: d.aim.clone(),
                    single: d.single.clone(),
                    stats: d.stats.clone(),
                }),
            })
            .collect();
        let state = State {
            version: VERSION,
            seed: self.seed,
            step: self.step,
            frame: self.frame,
            particles: self.particles.clone(),
            control: self.control.iter().map(|c| (c.key, c.member)).collect(),
            acc: self.acc.clone(),
            keys,
            attrs: self
                .attrs
                .iter()
                .map(|a| AttributeState {
                    from: a.from.clone(),
                    captured: a.captured,
                })
                .collect(),
            owned: (self.owned.start as u64, self.owned.end as u64),
            needed_until: self.needed_until.clone(),
            orient_aim: self.orient_aim.clone(),
            death: self.death_steps(),
        };
        postcard::to_stdvec(&state).map_err(|e| bad(format!("encoding the checkpoint: {e}")))
    }

    /// Continue from `bytes`, a [`Simulation::checkpoint`] of a run of the
    /// same spec (and shard); `self` must not have run yet.
    ///
    /// # Errors
    /// [`SimError::Checkpoint`] when the bytes are not a checkpoint of this
    /// version or do not fit this simulation (particle, keyframe or member
    /// counts, indices); `self` is then unchanged.
    pub fn restore(&mut self, bytes: &[u8]) -> Result<(), SimError> {
        if self.frame != 0 {
            return Err(bad("a checkpoint is restored before the run starts"));
        }
        let s: State = postcard::from_bytes(bytes)
            .map_err(|e| bad(format!("not a readable checkpoint: {e}")))?;
        if s.version != VERSION {
            return Err(bad(format!(
                "checkpoint layout {} (this wisp reads {VERSION})",
                s.version
            )));
        }
        self.check(&s)?;
        // Everything checked: apply.
        let step = s.step;
        self.step = s.step;
        self.frame = s.frame;
        self.particles = s.particles;
        self.control = s
            .control
            .into_iter()
            .map(|(key, member)| Control { key, member })
            .collect();
        self.acc = s.acc;
        for (key, k) in self.keys.iter_mut().zip(s.keys) {
            key.members = k.members;
            key.targets = k.targets;
            key.knots = k.knots;
            key.routed = k.routed;
            key.ends = k.ends;
            key.colors = k.colors;
            key.r = k.r;
            key.measure = k.measure;
            key.stats = k.stats;
            if key.start_step <= step {
                // Resolved when it started: the checkpoint holds the result.
                key.pending = None;
            }
            if let (Some(d), Some(k)) = (key.density.as_deref_mut(), k.density) {
                d.ranges = k.ranges;
                d.steer = k.steer;
                d.aim = k.aim;
                d.single = k.single;
                d.stats = k.stats;
            }
        }
        for (a, k) in self.attrs.iter_mut().zip(s.attrs) {
            a.from = k.from;
            a.captured = k.captured;
        }
        self.owned = s.owned.0 as usize..s.owned.1 as usize;
        self.needed_until = s.needed_until;
        self.orient_aim = s.orient_aim;
        self.orient_control = Vec::new();
        self.restore_life(s.death);
        Ok(())
    }

    /// Everything [`Simulation::restore`] relies on, checked up front so
    /// that no later index can be out of range.
    fn check(&self, s: &State) -> Result<(), SimError> {
        self.check_same_run(s)?;
        self.check_timing_and_shard(s)?;
        self.check_keys(s)?;
        check_control(s)?;
        self.check_attrs(s)
    }

    /// The checkpoint is of this run: the same particles (counts, ids,
    /// groups, seed), paths and keyframe counts.
    fn check_same_run(&self, s: &State) -> Result<(), SimError> {
        let n = self.particles.len();
        let p = &s.particles;
        let lens = [
            p.position.len(),
            p.velocity.len(),
            p.color.len(),
            p.radius.len(),
            p.id.len(),
            p.age.len(),
            p.group.len(),
            p.initial_position.len(),
            s.control.len(),
        ];
        if lens.iter().any(|&l| l != n) {
            return Err(bad(format!(
                "the checkpoint is of a run with other particles (this scene has {n})"
            )));
        }
        if s.acc.len() != self.acc.len() {
            return Err(bad("the checkpoint measures other paths than this run"));
        }
        if p.id != self.particles.id || p.group != self.particles.group || s.seed != self.seed {
            return Err(bad(
                "the checkpoint is of another run (ids, groups or seed)",
            ));
        }
        if s.keys.len() != self.keys.len() || s.attrs.len() != self.attrs.len() {
            return Err(bad("the checkpoint is of a run with other keyframes"));
        }
        if s.death.len() != self.death_steps().len() {
            return Err(bad(
                "the checkpoint is of a run with other births and deaths",
            ));
        }
        Ok(())
    }

    /// The checkpoint's frame and step fit this run's timing, and it is of
    /// this shard's particles.
    fn check_timing_and_shard(&self, s: &State) -> Result<(), SimError> {
        let n = self.particles.len();
        let frames_end = u64::from(self.timing.frames);
        let steps = u64::from(self.timing.substeps);
        if s.frame == 0
            || u64::from(s.frame) > frames_end
            || s.step != u64::from(s.frame - 1) * steps
        {
            return Err(bad(format!(
                "frame {} at step {} does not fit this run's timing",
                s.frame, s.step
            )));
        }
        let (lo, hi) = s.owned;
        if (lo, hi) != (self.owned.start as u64, self.owned.end as u64)
            || !(s.needed_until.is_empty() || s.needed_until.len() == n)
            || s.orient_aim.len() != self.orient_aim.len()
            || s.particles.orientation.len() != self.particles.orientation.len()
        {
            return Err(bad(format!(
                "the checkpoint is of particles {lo}..{hi}, this run computes {}..{} \
                 (another shard)",
                self.owned.start, self.owned.end
            )));
        }
        Ok(())
    }

    /// Every keyframe's members, targets, radii, colours and density state
    /// fit this run's particles (indices in range, lengths equal).
    fn check_keys(&self, s: &State) -> Result<(), SimError> {
        let n = self.particles.len();
        for (key, k) in self.keys.iter().zip(&s.keys) {
            let m = k.members.len();
            let fits = k.members.iter().all(|&i| (i as usize) < n)
                && (k.targets.is_empty() || k.targets.len() == m)
                && (k.ends.is_empty() || (key.stagger.is_some() && k.ends.len() == m))
                && (k.knots.is_empty()
                    || ((key.morph.is_some() || key.avoid.is_some())
                        && k.knots.len() == m * (crate::morph::SEGMENTS + 1)))
                && (k.routed.is_empty()
                    || (key.morph.is_none() && !k.knots.is_empty() && k.routed.len() == m))
                && (k.r.is_empty() || k.r.len() == m)
                && k.colors
                    .as_ref()
                    .is_none_or(|(a, b)| a.len() == m && b.len() == m)
                && key.density.is_some() == k.density.is_some()
                && k.density.as_ref().is_none_or(|d| {
                    d.ranges.iter().all(|&(a, b)| a <= b && b as usize <= m)
                        && [d.steer.len(), d.aim.len(), d.single.len()]
                            .iter()
                            .all(|&l| l == 0 || l == m)
                });
            if !fits {
                return Err(bad(format!(
                    "keyframe \"{}\" does not fit this run",
                    key.label
                )));
            }
        }
        Ok(())
    }

    /// Every captured attribute keyframe holds a value per member.
    fn check_attrs(&self, s: &State) -> Result<(), SimError> {
        for (a, k) in self.attrs.iter().zip(&s.attrs) {
            if k.captured && k.from.len() != a.members.len() {
                return Err(bad("an attribute keyframe does not fit this run"));
            }
        }
        Ok(())
    }
}

/// Every particle's control names no keyframe or a member of one.
fn check_control(s: &State) -> Result<(), SimError> {
    for (c, k) in s.control.iter().zip(0..) {
        let ok = match c.0 {
            NONE | DORMANT => true,
            key => s
                .keys
                .get(key as usize)
                .is_some_and(|kk| (c.1 as usize) < kk.members.len()),
        };
        if !ok {
            return Err(bad(format!("particle {k}'s control does not fit")));
        }
    }
    Ok(())
}
