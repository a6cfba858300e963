//! The run's changing population ([`crate::life`]): particles not yet born
//! and particles that died are [`DORMANT`] (not stepped, not written);
//! births and deaths are events that end a stretch of steps; keyframes keep
//! their members alive through their hold; frames gather the living.

use super::{Control, SimError, Simulation, DORMANT, FREE};
use crate::life::LifeSteps;
use crate::particles::Particles;
use glam::{Quat, Vec3, Vec4};
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// Births and deaths of a run whose population changes.
pub(super) struct Life {
    pub(super) steps: LifeSteps,
    /// Particle indices by birth step (ties by index).
    births: Vec<u32>,
    /// `births[..next_birth]` are born.
    next_birth: usize,
    /// Coming deaths `(step, index)`, earliest first. An entry whose step is
    /// no longer the particle's death (a keyframe postponed it) is stale.
    deaths: BinaryHeap<Reverse<(u64, u32)>>,
    /// The living particles of the frame being written.
    pub(super) frame: Gathered,
}

impl Life {
    /// The population of a run at `step` (0 for a new run).
    pub(super) fn new(steps: LifeSteps, step: u64) -> Life {
        let mut births: Vec<u32> = (0..steps.birth.len() as u32).collect();
        births.sort_by_key(|&i| (steps.birth[i as usize], i));
        let mut life = Life {
            steps,
            births,
            next_birth: 0,
            deaths: BinaryHeap::new(),
            frame: Gathered::default(),
        };
        life.next_birth = life
            .births
            .partition_point(|&i| life.steps.birth[i as usize] <= step);
        life.deaths = (0..life.steps.death.len())
            .filter(|&i| step < life.steps.death[i] && life.steps.death[i] != u64::MAX)
            .map(|i| Reverse((life.steps.death[i], i as u32)))
            .collect();
        life
    }

    /// The first step after `step` at which someone is born or dies.
    pub(super) fn next_event(&self, step: u64) -> u64 {
        let birth =
            (self.births.get(self.next_birth)).map_or(u64::MAX, |&i| self.steps.birth[i as usize]);
        let death = self.deaths.peek().map_or(u64::MAX, |r| r.0 .0);
        birth.min(death).max(step + 1)
    }

    /// Keep particle `i` alive through step `s` (a keyframe steering it).
    pub(super) fn keep_until(&mut self, i: u32, s: u64) {
        if self.steps.keep_until(i as usize, s) {
            self.deaths.push(Reverse((self.steps.death[i as usize], i)));
        }
    }
}

/// The living particles of a frame, gathered from the solver's arrays.
#[derive(Default)]
pub(super) struct Gathered {
    pub(super) position: Vec<Vec3>,
    pub(super) velocity: Vec<Vec3>,
    pub(super) color: Vec<Vec4>,
    pub(super) radius: Vec<f32>,
    pub(super) id: Vec<u32>,
    pub(super) age: Vec<f32>,
    pub(super) orientation: Vec<Quat>,
}

impl Gathered {
    /// Gather the particles `keep` accepts among `range`, in index order:
    /// found once as runs of consecutive indices (the living are mostly a
    /// few long runs), then copied run by run.
    fn fill(&mut self, p: &Particles, range: std::ops::Range<usize>, keep: impl Fn(usize) -> bool) {
        let mut runs: Vec<std::ops::Range<usize>> = Vec::new();
        let mut start = None;
        for i in range.clone() {
            match (keep(i), start) {
                (true, None) => start = Some(i),
                (false, Some(a)) => {
                    runs.push(a..i);
                    start = None;
                }
                _ => {}
            }
        }
        if let Some(a) = start {
            runs.push(a..range.end);
        }
        macro_rules! gather {
            ($($field:ident),*) => {$(
                self.$field.clear();
                if !p.$field.is_empty() {
                    for r in &runs {
                        self.$field.extend_from_slice(&p.$field[r.clone()]);
                    }
                }
            )*};
        }
        gather!(position, velocity, color, radius, id, age, orientation);
    }
}

impl Simulation {
    /// Births and deaths at the current step: the newly born wake (unless a
    /// shard does not need them), the dead go dormant.
    pub(super) fn apply_life(&mut self) {
        let step = self.step;
        let Some(life) = self.life.as_mut() else {
            return;
        };
        while let Some(&i) = life.births.get(life.next_birth) {
            if life.steps.birth[i as usize] > step {
                break;
            }
            life.next_birth += 1;
            let i = i as usize;
            let needed = self.owned.contains(&i)
                || self.needed_until.get(i).is_none_or(|&until| until > step);
            if life.steps.alive(i, step) {
                self.control[i] = if needed { FREE } else { dormant() };
            }
        }
        while let Some(&Reverse((s, i))) = life.deaths.peek() {
            if s > step {
                break;
            }
            life.deaths.pop();
            if life.steps.death[i as usize] == s {
                self.control[i as usize] = dormant();
            }
        }
    }

    /// After arbitration: whoever is not alive now is dormant.
    pub(super) fn mask_unborn_and_dead(&mut self) {
        let Some(life) = &self.life else {
            return;
        };
        let step = self.step;
        for (i, c) in self.control.iter_mut().enumerate() {
            if !life.steps.alive(i, step) {
                *c = dormant();
            }
        }
    }

    /// Check that every member of every steering key is alive when the key
    /// starts, and keep it alive through the key's end and hold (keys in
    /// the order they start; density keys choose their members later and
    /// are kept alive by [`Simulation::keep_members_alive`]).
    pub(super) fn keep_keys_alive(&mut self) -> Result<(), SimError> {
        let Some(life) = self.life.as_mut() else {
            return Ok(());
        };
        let mut order: Vec<usize> = (0..self.keys.len()).collect();
        order.sort_by_key(|&k| (self.keys[k].start_step, k));
        for k in order {
            let key = &self.keys[k];
            if key.density.is_some() {
                continue;
            }
            let last = key.hold_end_step.max(key.end_step);
            for &i in &key.members {
                if !life.steps.alive(i as usize, key.start_step) {
                    return Err(SimError::keyframe(
                        &key.label,
                        format!(
                            "particle {} is not alive when the keyframe starts ({:.4} s)",
                            self.particles.id[i as usize],
                            key.start_step as f32 * self.dt
                        ),
                    ));
                }
                life.keep_until(i, last);
            }
        }
        Ok(())
    }

    /// Keep key `k`'s members alive through its end and hold.
    pub(super) fn keep_members_alive(&mut self, k: usize) {
        if let Some(life) = self.life.as_mut() {
            let key = &self.keys[k];
            let last = key.hold_end_step.max(key.end_step);
            key.members.iter().for_each(|&i| life.keep_until(i, last));
        }
    }

    /// Whether particle `i` exists now (always, in a run without births).
    pub(super) fn alive(&self, i: usize) -> bool {
        self.life
            .as_ref()
            .is_none_or(|l| l.steps.alive(i, self.step))
    }

    /// Gather the owned living particles for the frame about to be written.
    pub(super) fn gather_living(&mut self) {
        let step = self.step;
        if let Some(life) = self.life.as_mut() {
            let steps = &life.steps;
            (life.frame).fill(&self.particles, self.owned.clone(), |i| {
                steps.alive(i, step)
            });
        }
    }

    /// Install the death steps of a checkpoint (`self` fresh from the spec;
    /// `death` checked by the checkpoint's `check`).
    pub(super) fn restore_life(&mut self, death: Vec<u64>) {
        let step = self.step;
        if let Some(life) = self.life.as_mut() {
            let mut steps = std::mem::take(&mut life.steps);
            steps.death = death;
            *life = Life::new(steps, step);
        }
    }

    /// The death steps a checkpoint saves (empty in a run without births).
    pub(super) fn death_steps(&self) -> Vec<u64> {
        self.life
            .as_ref()
            .map_or_else(Vec::new, |l| l.steps.death.clone())
    }
}

/// The control of a particle that is not stepped.
const fn dormant() -> Control {
    Control {
        key: DORMANT,
        member: 0,
    }
}
