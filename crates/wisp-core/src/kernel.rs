//! The step kernel: advances particles through the steps during which the
//! control table is constant. A child module of `solver` so it can read the
//! solver's private key and control tables.

use super::{Control, Key, PathContext, Simulation, DORMANT, NONE};
use crate::colliders::Collider;
use crate::forces::ForceField;
use crate::keyframe::{arrival_acceleration, soft_landing_acceleration, Hold};
use crate::plausibility::{velocity_change, PathAcc};
use glam::Vec3;
use rayon::prelude::*;

/// Particles processed together by one task: long enough to amortise
/// scheduling, short enough to stay in cache through all substeps. Steps
/// run outermost so that the particles of a chunk, independent of each
/// other, overlap in the CPU (a particle's own steps form a dependent chain).
const CHUNK: usize = 2048;

impl Simulation {
    /// Integrate steps `[from, to)` during which the control table is constant.
    pub(super) fn integrate(&mut self, from: u64, to: u64) {
        let dt = self.dt;
        let field = &self.field;
        let colliders = &self.colliders;
        let keys = &self.keys;
        let p = &mut self.particles;
        p.position
            .par_chunks_mut(CHUNK)
            .zip(p.velocity.par_chunks_mut(CHUNK))
            .zip(p.age.par_chunks_mut(CHUNK))
            .zip(self.acc.par_chunks_mut(CHUNK))
            .zip(self.control.par_chunks(CHUNK))
            .for_each(|((((pos, vel), age), acc), ctl)| {
                for step in from..to {
                    for j in 0..pos.len() {
                        step_particle(
                            &mut pos[j],
                            &mut vel[j],
                            &mut acc[j],
                            ctl[j],
                            step,
                            dt,
                            field,
                            colliders,
                            keys,
                        );
                    }
                }
                let elapsed = (to - from) as f32 * dt;
                age.iter_mut().for_each(|a| *a += elapsed);
            });
    }
}

/// One steered step of member `m` of `key` with physics weight `r`, shared by
/// the solver and plausibility's look-ahead so that both follow the same
/// path: `a = r·s·F + f`, colliders after; on the last step contacts are
/// skipped and the member is put on its target when `lands` (its plan, fresh
/// this step, ends there). `leaf` is the steering of a density leaf, else the
/// member's own arrival plan is used. Returns whether a collider was entered.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn steered_step(
    ctx: &PathContext<'_>,
    key: &Key,
    m: usize,
    r: f32,
    leaf: Option<Vec3>,
    lands: bool,
    p: &mut Vec3,
    v: &mut Vec3,
    step: u64,
) -> bool {
    let dt = ctx.dt;
    let force = ctx.field.acceleration(*p, *v, step as f32 * dt);
    let target = key.targets[m];
    let left = key.end_step - step;
    let steer = match (leaf, key.arrival_velocity) {
        (Some(f), _) => f,
        (None, Some(va)) => soft_landing_acceleration(*p, *v, target, va, left, dt),
        (None, None) => arrival_acceleration(*p, *v, target, left, dt),
    };
    if left == 1 {
        *v += steer * dt;
        if lands {
            // The plan lands on the target to float rounding; snap so
            // arrival is exact, and let arrival win over contact.
            debug_assert!(
                (*p + *v * dt - target).length()
                    <= 1e-4 * (1.0 + p.length() + target.length() + v.length() * dt),
                "the arrival plan missed: {} vs {target}",
                *p + *v * dt
            );
            *p = target;
        } else {
            *p += *v * dt;
        }
        return false;
    }
    let s = key.scaling.physics_weight(key.progress(step));
    *v += (r * s * force + steer) * dt;
    *p += *v * dt;
    let mut touched = false;
    for c in ctx.colliders {
        touched |= c.resolve(p, v);
    }
    touched
}

/// One semi-implicit Euler step of one particle.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn step_particle(
    p: &mut Vec3,
    v: &mut Vec3,
    acc: &mut PathAcc,
    ctl: Control,
    step: u64,
    dt: f32,
    field: &ForceField,
    colliders: &[Collider],
    keys: &[Key],
) {
    if ctl.key == DORMANT {
        return;
    }
    if ctl.key == NONE {
        let force = field.acceleration(*p, *v, step as f32 * dt);
        *v += force * dt;
        *p += *v * dt;
        for c in colliders {
            c.resolve(p, v);
        }
        return;
    }
    let key = &keys[ctl.key as usize];
    let m = ctl.member as usize;
    if step < key.end_step {
        let ctx = PathContext {
            seed: 0,
            dt,
            field,
            colliders,
        };
        let before = *v;
        let touched = steered_step(
            &ctx,
            key,
            m,
            key.r[m],
            key.leaf_steer(m),
            key.snaps(m),
            p,
            v,
            step,
        );
        if key.measure {
            acc.touched |= touched as u32;
            if let Some(x) = velocity_change(before, *v) {
                acc.dv += x;
                acc.rated += 1;
            }
            if let Some(morph) = &key.morph {
                let d = morph.distance_outside(*p, key.scaling.ease(key.progress(step)));
                acc.sq += d * d;
            }
        }
        return;
    }
    let target = key.targets[m];
    let a = match key.hold_mode {
        Hold::Pin => {
            *p = target;
            *v = Vec3::ZERO;
            return;
        }
        Hold::Spring { stiffness, damping } => {
            field.acceleration(*p, *v, step as f32 * dt) + stiffness * (target - *p) - damping * *v
        }
    };
    *v += a * dt;
    *p += *v * dt;
    for c in colliders {
        c.resolve(p, v);
    }
}
