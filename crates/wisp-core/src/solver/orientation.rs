//! Orientation keyframes as keys and the orientation step ([`crate::rotation`]):
//! run once per step after the position kernel, particle by particle, so
//! that aligned targets (normals, velocity) see the step's new positions.

use super::{keys, SimError, Simulation, DORMANT};
use crate::particles::Particles;
use crate::rng::{self, Purpose};
use crate::rotation::{self, OrientationKeyframe, OrientationTarget, Spin};
use crate::time::Timing;
use glam::{Quat, Vec3};
use rayon::prelude::*;

/// An orientation keyframe translated to steps.
#[derive(Debug)]
pub(super) struct OrientKey {
    members: Vec<u32>,
    to: OrientationTarget,
    start_step: u64,
    end_step: u64,
    hold_end_step: u64,
    scaling: crate::keyframe::Scaling,
    /// Per member physics weight `r_i`.
    r: Vec<f32>,
    /// The staggered position (or boundary) key this one lands with, and
    /// each member's index in it: members land at their own arrival there.
    paired: Option<Paired>,
}

#[derive(Debug)]
struct Paired {
    key: usize,
    member: Vec<u32>,
}

impl OrientKey {
    /// Member `m`'s end step: its arrival in the paired staggered key once
    /// that key has started (and spread its ends), else the key's end.
    fn end_of(&self, m: usize, keys: &[keys::Key]) -> u64 {
        match &self.paired {
            Some(p) => keys[p.key].end_of(p.member[m] as usize),
            None => self.end_step,
        }
    }
}

/// Pair each orientation key with the last staggered position or boundary
/// key that ends at the same step and whose members include all of its
/// own: its members then land their orientation when they land.
pub(super) fn pair(orient: &mut [OrientKey], keys: &[keys::Key]) {
    for o in orient {
        o.paired = keys.iter().enumerate().rev().find_map(|(k, key)| {
            if key.stagger.is_none() || key.end_step != o.end_step || key.density.is_some() {
                return None;
            }
            let index: std::collections::HashMap<u32, u32> = key
                .members
                .iter()
                .enumerate()
                .map(|(m, &i)| (i, m as u32))
                .collect();
            let member: Option<Vec<u32>> =
                o.members.iter().map(|i| index.get(i).copied()).collect();
            member.map(|member| Paired { key: k, member })
        });
    }
}

/// Build and check the orientation keys of a spec.
pub(super) fn build(
    t: Timing,
    seed: u64,
    particles: &Particles,
    keyframes: Vec<OrientationKeyframe>,
) -> Result<Vec<OrientKey>, SimError> {
    if !keyframes.is_empty() && !particles.has_orientation() {
        return Err(SimError::Keyframe {
            label: keyframes[0].label.clone(),
            message: "orientation keyframes need particles with orientations \
                      (Particles::set_orientations)"
                .into(),
        });
    }
    let mut keys = Vec::with_capacity(keyframes.len());
    for (index, kf) in keyframes.into_iter().enumerate() {
        let steps = keys::check_window(t, &kf.label, &kf.window, None)?;
        keys::check_members(&kf.label, &kf.members, particles.len())?;
        let purpose = rng::key(Purpose::Spin, index as u32);
        let r = keys::weight_draws(seed, &particles.id, &kf.members, purpose, kf.randomness);
        keys.push(OrientKey {
            members: kf.members,
            to: kf.to,
            start_step: steps.start,
            end_step: steps.end,
            hold_end_step: steps.hold_end,
            scaling: kf.scaling,
            r,
            paired: None,
        });
    }
    Ok(keys)
}

/// Which orientation key (and member) turns particle `i` at `step`: the
/// last listed key active then (`u32::MAX`: none).
fn control(keys: &[OrientKey], n: usize, step: u64) -> Vec<(u32, u32)> {
    let mut c = vec![(u32::MAX, 0); n];
    for (k, key) in keys.iter().enumerate() {
        if key.start_step <= step && step < key.hold_end_step.max(key.end_step) {
            for (m, &i) in key.members.iter().enumerate() {
                c[i as usize] = (k as u32, m as u32);
            }
        }
    }
    c
}

/// The orientation member `m` of `key` aims at, at `p` moving at `v`
/// (`last`: its previous aim, kept by a velocity alignment at rest).
fn aim(key: &OrientKey, i: usize, p: Vec3, v: Vec3, last: Quat, initial: &[Quat]) -> Quat {
    match &key.to {
        OrientationTarget::Fixed(q) => q.normalize(),
        OrientationTarget::Initial => initial[i],
        OrientationTarget::Normal { normal, up } => rotation::look_along(normal(p), *up),
        OrientationTarget::Velocity { up } => {
            if v.length_squared() > 1e-6 {
                rotation::look_along(v, *up)
            } else {
                last
            }
        }
    }
}

/// What the orientation step of one particle reads.
struct Turn<'a> {
    spin: &'a Spin,
    keys: &'a [OrientKey],
    /// The position keys, for the arrival steps of paired keys.
    position_keys: &'a [keys::Key],
    colliders: &'a [crate::colliders::Collider],
    initial: &'a [Quat],
    step: u64,
    dt: f32,
}

impl Turn<'_> {
    /// One step of particle `i` (under `(key, member)` or free).
    #[allow(clippy::too_many_arguments)]
    fn particle(
        &self,
        i: usize,
        c: (u32, u32),
        p: Vec3,
        v: Vec3,
        q: &mut Quat,
        w: &mut Vec3,
        last: &mut Quat,
    ) {
        let t = self.step as f32 * self.dt;
        let Some(key) = self.keys.get(c.0 as usize) else {
            let alpha = rotation::physics(self.spin, p, *w, t);
            rotation::step(q, w, alpha, self.dt);
            self.damp(p, w, 1.0);
            return;
        };
        let target = aim(key, i, p, v, *last, self.initial);
        *last = target;
        let end = key.end_of(c.1 as usize, self.position_keys);
        let left = end.saturating_sub(self.step);
        if left <= 1 {
            // The last step (or the hold): on the target, at rest.
            *q = target;
            *w = Vec3::ZERO;
            return;
        }
        // Physics off for the last two steps, as a soft landing's.
        let x = (self.step + 2 - key.start_step) as f32 / (end - key.start_step) as f32;
        let s = key.r[c.1 as usize] * key.scaling.physics_weight(x);
        let theta = rotation::remaining(*q, target);
        let alpha = s * rotation::physics(self.spin, p, *w, t)
            + rotation::plan(theta, *w, left as f32, self.dt);
        rotation::step(q, w, alpha, self.dt);
        self.damp(p, w, s);
    }

    /// A collider contact takes the collider's friction (times `weight`)
    /// of the spin.
    fn damp(&self, p: Vec3, w: &mut Vec3, weight: f32) {
        if self.colliders.is_empty() {
            return;
        }
        let d = rotation::contact_friction(self.colliders, p) * weight;
        if d > 0.0 {
            *w *= 1.0 - d.min(1.0);
        }
    }
}

impl Simulation {
    /// The orientation step of `step` (after the position step): free spin
    /// physics, or each orientation key's plan. Particles are independent,
    /// so any chunking gives the same bits.
    pub(super) fn turn(&mut self, step: u64) {
        if !self.particles.has_orientation() {
            return;
        }
        if self.orient_control.is_empty() || self.orient_events.binary_search(&step).is_ok() {
            self.orient_control = control(&self.orient, self.particles.len(), step);
        }
        let p = &mut self.particles;
        let turn = Turn {
            spin: &self.spin,
            keys: &self.orient,
            position_keys: &self.keys,
            colliders: &self.colliders,
            initial: &p.initial_orientation,
            step,
            dt: self.dt,
        };
        const CHUNK: usize = 4096;
        let (pos, vel, ctl) = (&p.position, &p.velocity, &self.control);
        p.orientation
            .par_chunks_mut(CHUNK)
            .zip(p.spin.par_chunks_mut(CHUNK))
            .zip(self.orient_aim.par_chunks_mut(CHUNK))
            .zip(self.orient_control.par_chunks(CHUNK))
            .enumerate()
            .for_each(|(b, (((q, w), last), oc))| {
                for j in 0..q.len() {
                    let i = b * CHUNK + j;
                    if ctl[i].key == DORMANT {
                        continue;
                    }
                    turn.particle(i, oc[j], pos[i], vel[i], &mut q[j], &mut w[j], &mut last[j]);
                }
            });
    }
}

/// The steps at which orientation control changes, ascending.
pub(super) fn events(keys: &[OrientKey]) -> Vec<u64> {
    let mut e: Vec<u64> = keys
        .iter()
        .flat_map(|k| [k.start_step, k.end_step, k.hold_end_step])
        .collect();
    e.sort_unstable();
    e.dedup();
    e
}
