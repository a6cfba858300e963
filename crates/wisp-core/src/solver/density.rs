//! Density keyframes as steering keys: the state a density keyframe adds to
//! its `Key` ([`DensityKey`]), its members chosen and given destinations
//! when it starts, its kd-tree leaves' steering planned every step, and the
//! count guarantee applied at its end.
//!
//! The public density keyframe types and the kd-tree partition itself are
//! [`crate::density`]; this module is the solver's use of them.

use super::keys::randomness_draws;
use super::{Control, SimError, Simulation, DORMANT, NONE};
use crate::assign;
use crate::density::{self, DensityStats, DensityTarget, Refine};
use crate::keyframe::{arrival_acceleration, soft_landing_acceleration};
use crate::region::RegionRef;
use crate::rng::{self, Purpose};
use glam::Vec3;
use rayon::prelude::*;

/// The state a density keyframe adds to its steering key.
#[derive(Debug)]
pub(super) struct DensityKey {
    pub(super) candidates: Vec<u32>,
    pub(super) source: RegionRef,
    pub(super) regions: Vec<RegionRef>,
    pub(super) counts: Vec<u32>,
    pub(super) refine: Refine,
    /// Member slots of each target: `members[a..b]`.
    pub(super) ranges: Vec<(u32, u32)>,
    /// Per member: the leaf's steering acceleration for this step.
    pub(super) steer: Vec<Vec3>,
    /// Per member: where `g(d)` aims (its leaf's destination centre plus the
    /// member's offset from the leaf's centre of mass).
    pub(super) aim: Vec<Vec3>,
    /// Per member: alone in its leaf this step.
    pub(super) single: Vec<bool>,
    /// Scratch: slots being partitioned, leaf ranges, leaf results.
    work: Vec<(Vec3, u32)>,
    leaves: Vec<(u32, u32)>,
    leaf_plans: Vec<(Vec3, Vec3, Vec3)>,
    pub(super) stats: DensityStats,
}

/// The members a density keyframe takes when it starts, each target's in a
/// contiguous range, and their destinations.
struct Split {
    members: Vec<u32>,
    targets: Vec<Vec3>,
    ranges: Vec<(u32, u32)>,
}

impl DensityKey {
    /// The checked targets and refinement of the density keyframe `label`,
    /// no members yet.
    pub(super) fn new(
        label: &str,
        candidates: Vec<u32>,
        source: RegionRef,
        targets: Vec<DensityTarget>,
        refine: Refine,
    ) -> Result<DensityKey, SimError> {
        let bad = |message: String| SimError::keyframe(label, message);
        if targets.is_empty() {
            return Err(bad("a density keyframe needs at least one target".into()));
        }
        if let Some(i) = targets.iter().position(|t| t.count == 0) {
            return Err(bad(format!("targets[{i}].count must be at least 1")));
        }
        let wanted: u64 = targets.iter().map(|t| t.count as u64).sum();
        if wanted > candidates.len() as u64 {
            return Err(bad(format!(
                "the targets ask for {wanted} particles but the group has only {}",
                candidates.len()
            )));
        }
        if let Refine::Tree { leaf: 0, .. } = refine {
            return Err(bad("refine.leaf must be at least 1".into()));
        }
        Ok(DensityKey {
            candidates,
            source,
            counts: targets.iter().map(|t| t.count).collect(),
            regions: targets.into_iter().map(|t| t.region).collect(),
            refine,
            ranges: Vec::new(),
            steer: Vec::new(),
            aim: Vec::new(),
            single: Vec::new(),
            work: Vec::new(),
            leaves: Vec::new(),
            leaf_plans: Vec::new(),
            stats: DensityStats::default(),
        })
    }

    /// Leaves of more than one particle steer this key's members.
    pub(super) fn grouped(&self) -> bool {
        self.refine != Refine::Random
    }

    /// Split the `eligible` particles, taken in the random `order`, into
    /// each target's members, and sample their destinations (matched to the
    /// members' positions unless refinement is random).
    fn split(
        &self,
        label: &str,
        (seed, index): (u64, u32),
        eligible: &[u32],
        order: &[u32],
        pos: &[Vec3],
        stop: &dyn Fn() -> bool,
    ) -> Result<Split, SimError> {
        let wanted: usize = self.counts.iter().map(|&c| c as usize).sum();
        let mut members = Vec::with_capacity(wanted);
        let mut targets = Vec::with_capacity(wanted);
        let mut ranges = Vec::with_capacity(self.counts.len());
        let mut taken = 0usize;
        for (j, (&count, region)) in self.counts.iter().zip(&self.regions).enumerate() {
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
                return Err(SimError::keyframe(
                    label,
                    format!(
                        "target region {j} gave {} usable samples, {count} needed",
                        dest.iter().filter(|p| p.is_finite()).count()
                    ),
                ));
            }
            let first = members.len() as u32;
            if self.refine == Refine::Random {
                targets.extend_from_slice(&dest);
            } else {
                let src: Vec<Vec3> = group.iter().map(|&i| pos[i as usize]).collect();
                let matched = assign::nearest_until(&src, &dest, stop).ok_or(SimError::Stopped)?;
                targets.extend(matched.iter().map(|&j| dest[j as usize]));
            }
            members.extend_from_slice(&group);
            ranges.push((first, members.len() as u32));
        }
        Ok(Split {
            members,
            targets,
            ranges,
        })
    }

    /// The count guarantee at the key's end: each member its leaf left
    /// outside its region goes to its destination, and every member's
    /// destination becomes where it landed (its hold target). Particles
    /// this run does not own still land, but only owned ones are counted:
    /// returns the members inside each region and adds the corrections.
    pub(super) fn land(
        &self,
        members: &[u32],
        targets: &mut [Vec3],
        pos: &mut [Vec3],
        steered: &dyn Fn(u32) -> bool,
        owned: &dyn Fn(u32) -> bool,
        corrections: &mut u64,
    ) -> Vec<u64> {
        let mut counts = vec![0u64; self.ranges.len()];
        for (j, &(a, b)) in self.ranges.iter().enumerate() {
            let region = &self.regions[j];
            for m in a as usize..b as usize {
                let i = members[m];
                if !steered(i) {
                    continue;
                }
                let p = &mut pos[i as usize];
                let corrected = !self.single[m] && !region.contains(*p);
                if corrected {
                    *p = targets[m];
                }
                targets[m] = *p;
                if owned(i) {
                    *corrections += corrected as u64;
                    counts[j] += region.contains(*p) as u64;
                }
            }
        }
        counts
    }
}

impl Simulation {
    /// The candidates of density key `k` inside its source now and not held
    /// by a key of higher rank.
    fn eligible(&self, k: usize) -> Vec<u32> {
        let rank = self.keys[k].rank();
        let Some(d) = self.keys[k].density.as_ref() else {
            return Vec::new();
        };
        let pos = &self.particles.position;
        // Dormant here means not yet woken (born at this very step; the dead
        // fail `alive`): free.
        let free = |i: u32| {
            let c = self.control[i as usize];
            c.key == NONE || c.key == DORMANT || self.keys[c.key as usize].rank() < rank
        };
        d.candidates
            .par_iter()
            .copied()
            .filter(|&i| free(i) && self.alive(i as usize) && d.source.contains(pos[i as usize]))
            .collect()
    }

    /// Select, split and give destinations to the members of density key `k`.
    pub(super) fn start_density(&mut self, k: usize) -> Result<(), SimError> {
        let seed = self.seed;
        let key = &self.keys[k];
        let Some(d) = key.density.as_ref() else {
            return Ok(());
        };
        let eligible = self.eligible(k);
        let wanted: usize = d.counts.iter().map(|&c| c as usize).sum();
        if eligible.len() < wanted {
            return Err(SimError::keyframe(
                &key.label,
                format!(
                    "the source holds {} free particles of the group at start ({:.4} s) \
                     but the targets ask for {wanted}",
                    eligible.len(),
                    key.start_step as f32 * self.dt
                ),
            ));
        }
        let index = key.index;
        let order =
            assign::random_permutation(eligible.len(), seed, rng::key(Purpose::Select, index));
        let pos = &self.particles.position;
        let flag = self.stop;
        let stop = move || super::stopped(flag);
        let split = d.split(&key.label, (seed, index), &eligible, &order, pos, &stop)?;
        let in_source = eligible.len() as u64;
        let r = randomness_draws(
            seed,
            &self.particles.id,
            &split.members,
            index,
            key.randomness,
        );
        let key = &mut self.keys[k];
        let m = split.members.len();
        key.r = r;
        key.targets = split.targets;
        key.stats.members = m as u64;
        key.members = split.members;
        if let Some(d) = key.density.as_mut() {
            d.ranges = split.ranges;
            d.steer = vec![Vec3::ZERO; m];
            d.aim = vec![Vec3::ZERO; m];
            d.single = vec![!d.grouped(); m];
            d.stats.in_source = in_source;
        }
        self.keep_members_alive(k);
        Ok(())
    }

    /// Plan every active grouped density key's leaves for the current step.
    /// Returns whether any did (then steps must be taken one at a time).
    pub(super) fn plan_density_leaves(&mut self) -> bool {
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
            let moving = Moving {
                k: k as u32,
                arrival: key.arrival_velocity,
                members: &key.members,
                targets: &key.targets,
                control: &self.control,
                position: &self.particles.position,
                velocity: &self.particles.velocity,
            };
            d.plan_leaves(&moving, x, left, dt);
        }
        any
    }
}

/// What a density key's leaves are planned from: key `k`'s members and
/// destinations, and where the particles it controls are.
struct Moving<'a> {
    k: u32,
    /// The soft landing of every leaf's centre of mass, if any.
    arrival: Option<Vec3>,
    members: &'a [u32],
    targets: &'a [Vec3],
    control: &'a [Control],
    position: &'a [Vec3],
    velocity: &'a [Vec3],
}

impl DensityKey {
    /// Split each target's members (those key `k` controls) into this step's
    /// kd-tree leaves and give every member its leaf's steering: the exact
    /// arrival acceleration of the leaf's centre of mass toward the centre of
    /// mass of its members' destinations (a soft landing there with an
    /// arrival velocity). Sums run in leaf order, in f64.
    fn plan_leaves(&mut self, at: &Moving<'_>, x: f32, left: u64, dt: f32) {
        let (members, targets, velocity) = (at.members, at.targets, at.velocity);
        for ti in 0..self.ranges.len() {
            let (a, b) = self.ranges[ti];
            self.work.clear();
            self.work.extend((a..b).filter_map(|m| {
                let i = members[m as usize] as usize;
                (at.control[i].key == at.k).then(|| (at.position[i], m))
            }));
            let n = self.work.len();
            if n == 0 {
                continue;
            }
            let leaves = self.refine.leaves(n, x);
            density::partition(&mut self.work, leaves);
            density::leaf_ranges(n, leaves, &mut self.leaves);
            let work = &self.work;
            self.leaf_plans.clear();
            self.leaf_plans
                .par_extend(self.leaves.par_iter().map(|&(lo, hi)| {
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
                    let f = match at.arrival {
                        Some(va) => soft_landing_acceleration(c, v, dest, va, left, dt),
                        None => arrival_acceleration(c, v, dest, left, dt),
                    };
                    (f, dest, c)
                }));
            for (&(lo, hi), &(f, dest, c)) in self.leaves.iter().zip(&self.leaf_plans) {
                for &(p, m) in &work[lo as usize..hi as usize] {
                    let m = m as usize;
                    self.steer[m] = f;
                    self.aim[m] = dest + (p - c);
                    self.single[m] = hi - lo == 1;
                }
            }
        }
    }
}
