//! The run's changing population ([`crate::life`]): particles not yet born
//! and particles that died are [`DORMANT`] (not stepped, not written). A
//! stretch of steps wakes the free particles born inside it, which the kernel
//! steps only from their birth (and only until their death), and puts to
//! sleep at its end those that died; births and deaths never cut a stretch.
//! Keyframes keep their members alive through their hold; frames gather the
//! living.

use super::{Control, SimError, Simulation, DORMANT, FREE, NONE};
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
    /// `births[..next_birth]`, born before `awake_until`, have been woken.
    next_birth: usize,
    awake_until: u64,
    /// Coming deaths `(step, index)` in order, from `next_death` on, and
    /// those keyframes postponed, earliest first. An entry whose step is no
    /// longer the particle's death (it was postponed) is stale.
    deaths: Vec<(u64, u32)>,
    next_death: usize,
    postponed: BinaryHeap<Reverse<(u64, u32)>>,
    /// The particles born or dying inside the current stretch, ascending.
    pub(super) changing: Vec<u32>,
    /// The living particles of the frame being written.
    pub(super) frame: Gathered,
}

impl Life {
    /// The population of a run at the end of a stretch at `step` (0 for a
    /// new run): those born before it are awake.
    pub(super) fn new(steps: LifeSteps, step: u64) -> Life {
        let mut births: Vec<u32> = (0..steps.birth.len() as u32).collect();
        births.sort_by_key(|&i| (steps.birth[i as usize], i));
        let mut life = Life {
            steps,
            births,
            next_birth: 0,
            awake_until: step,
            deaths: Vec::new(),
            next_death: 0,
            postponed: BinaryHeap::new(),
            changing: Vec::new(),
            frame: Gathered::default(),
        };
        life.next_birth = life
            .births
            .partition_point(|&i| life.steps.birth[i as usize] < step);
        life.deaths = (0..life.steps.death.len())
            .filter(|&i| step < life.steps.death[i] && life.steps.death[i] != u64::MAX)
            .map(|i| (life.steps.death[i], i as u32))
            .collect();
        life.deaths.sort_unstable();
        life
    }

    /// Keep particle `i` alive through step `s` (a keyframe steering it).
    pub(super) fn keep_until(&mut self, i: u32, s: u64) {
        if self.steps.keep_until(i as usize, s) {
            self.postponed
                .push(Reverse((self.steps.death[i as usize], i)));
        }
    }
}

/// The living particles of a frame: the runs of consecutive indices they
/// make up, and, when there are several, their attributes gathered.
#[derive(Default)]
pub(super) struct Gathered {
    pub(super) runs: Vec<std::ops::Range<usize>>,
    pub(super) position: Vec<Vec3>,
    pub(super) velocity: Vec<Vec3>,
    pub(super) color: Vec<Vec4>,
    pub(super) radius: Vec<f32>,
    pub(super) id: Vec<u32>,
    pub(super) age: Vec<f32>,
    pub(super) orientation: Vec<Quat>,
}

impl Gathered {
    /// Find the living among `range` at `step` as runs; gather them unless
    /// they are one run (the frame then borrows the solver's arrays).
    fn fill(&mut self, p: &Particles, range: std::ops::Range<usize>, l: &LifeSteps, step: u64) {
        self.runs.clear();
        let (birth, death) = (&l.birth[range.clone()], &l.death[range.clone()]);
        // 64 particles at a time as a bit mask of the living (the compares
        // vectorise), whole words skipped or taken at once.
        let mut start: Option<usize> = None;
        for (w, (b, d)) in birth.chunks(64).zip(death.chunks(64)).enumerate() {
            let mut m: u64 = 0;
            for (k, (&b, &d)) in b.iter().zip(d).enumerate() {
                m |= u64::from(b <= step && step < d) << k;
            }
            let base = w * 64;
            let full = if b.len() == 64 {
                u64::MAX
            } else {
                (1u64 << b.len()) - 1
            };
            if (m == full && start.is_some()) || (m == 0 && start.is_none()) {
                continue;
            }
            for k in 0..b.len() {
                match (m >> k & 1 == 1, start) {
                    (true, None) => start = Some(base + k),
                    (false, Some(a)) => {
                        self.runs.push(range.start + a..range.start + base + k);
                        start = None;
                    }
                    _ => {}
                }
            }
        }
        if let Some(a) = start {
            self.runs.push(range.start + a..range.end);
        }
        let runs = if self.runs.len() > 1 {
            &self.runs[..]
        } else {
            &[]
        };
        macro_rules! gather {
            ($($field:ident),*) => {$(
                self.$field.clear();
                if !p.$field.is_empty() {
                    for r in runs {
                        self.$field.extend_from_slice(&p.$field[r.clone()]);
                    }
                }
            )*};
        }
        gather!(position, velocity, color, radius, id, age, orientation);
    }
}

impl Simulation {
    /// Before the stretch of steps up to `stop`: wake the particles born in
    /// it (unless a shard does not need them); the kernel steps each from its
    /// birth.
    pub(super) fn wake_born(&mut self, stop: u64) {
        let step = self.step;
        let Some(life) = self.life.as_mut() else {
            return;
        };
        life.changing.clear();
        while let Some(&i) = life.births.get(life.next_birth) {
            let i = i as usize;
            if life.steps.birth[i] >= stop {
                break;
            }
            life.next_birth += 1;
            if life.steps.birth[i] > step {
                life.changing.push(i as u32);
            }
            let needed = self.owned.contains(&i)
                || self.needed_until.get(i).is_none_or(|&until| until > step);
            if life.steps.death[i] > life.steps.birth[i] && self.control[i].key == DORMANT && needed
            {
                self.control[i] = FREE;
            }
        }
        life.awake_until = stop;
        let dying = life.deaths[life.next_death..]
            .iter()
            .take_while(|d| d.0 < stop);
        life.changing.extend(dying.map(|d| d.1));
        let postponed = life.postponed.iter().filter(|r| r.0 .0 < stop);
        life.changing.extend(postponed.map(|r| r.0 .1));
        life.changing.sort_unstable();
    }

    /// After a stretch, at the current step: those who died in it sleep.
    pub(super) fn bury_dead(&mut self) {
        let step = self.step;
        let Some(life) = self.life.as_mut() else {
            return;
        };
        let control = &mut self.control;
        let mut bury = |s: u64, i: u32| {
            if life.steps.death[i as usize] == s {
                control[i as usize] = dormant();
            }
        };
        while let Some(&(s, i)) = life.deaths.get(life.next_death) {
            if s > step {
                break;
            }
            life.next_death += 1;
            bury(s, i);
        }
        while let Some(&Reverse((s, i))) = life.postponed.peek() {
            if s > step {
                break;
            }
            life.postponed.pop();
            bury(s, i);
        }
    }

    /// After arbitration: a free particle that is dead, or not yet woken
    /// (born at or after the stretch that woke the last), sleeps.
    pub(super) fn mask_unborn_and_dead(&mut self) {
        let Some(life) = &self.life else {
            return;
        };
        let step = self.step;
        let s = &life.steps;
        for (i, c) in self.control.iter_mut().enumerate() {
            if c.key == NONE && (s.death[i] <= step || s.birth[i] >= life.awake_until) {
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
            (life.frame).fill(&self.particles, self.owned.clone(), &life.steps, step);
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
