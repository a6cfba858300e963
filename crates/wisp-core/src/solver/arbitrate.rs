//! The control table: which key steers each particle for the coming stretch
//! of steps, rebuilt at every keyframe boundary (when deferred destinations
//! are matched and density keyframes choose their members), and which
//! particles a shard lets sleep.

use super::{Control, SimError, Simulation, DORMANT, FREE, NONE};
use crate::keyframe::{Assignment, StaggerBy};
use crate::plausibility::PathAcc;

impl Simulation {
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
    /// [`KeyframeStats::merge`]: crate::KeyframeStats::merge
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
            } else if matches!(key.pending, Some((_, _, Assignment::Nearest)))
                || key.stagger.is_some_and(|s| s.by == StaggerBy::Distance)
            {
                // Both rank every member by where they all are at the start.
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
        self.mask_unborn_and_dead();
    }

    /// Resolve deferred targets of keyframes starting now, pick the members
    /// of density keyframes starting now, and recompute, for every particle,
    /// which keyframe (if any) controls it.
    pub(super) fn rebuild_control(&mut self) -> Result<(), SimError> {
        let step = self.step;
        let flag = self.stop;
        let stop = move || super::stopped(flag);
        for key in &mut self.keys {
            if key.start_step == step {
                key.resolve_pending(self.seed, &self.particles, &stop)?;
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
        let (particles, control, colliders) = (&self.particles, &self.control, &self.colliders);
        for key in &mut self.keys {
            if key.start_step == step {
                let routed =
                    key.start_paths(particles, colliders, |i| control[i as usize].key == DORMANT);
                let owned = &self.owned;
                key.stats.sums.routed = (key.members.iter().zip(&routed))
                    .filter(|&(&i, &r)| r && owned.contains(&(i as usize)))
                    .count() as u64;
                key.stats.derive();
                key.start_stagger(self.seed, particles, self.dt);
            }
        }
        Ok(())
    }
}
