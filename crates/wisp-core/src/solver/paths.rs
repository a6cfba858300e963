//! Paths: plausibility's choice of each member's `r_i` when a key's window
//! begins (candidates simulated lane-wise by the kernel's `choose_block`,
//! rated by [`crate::plausibility`]), and the per-particle path sums that
//! keyframe statistics are made of.

use super::{kernel, Simulation};
use crate::colliders::Collider;
use crate::forces::ForceField;
use crate::plausibility::{self, PathAcc, PlausibilityStats};
use rayon::prelude::*;

/// What the per-particle path code needs besides the key.
pub(super) struct PathContext<'a> {
    pub(super) seed: u64,
    pub(super) dt: f32,
    pub(super) field: &'a ForceField,
    pub(super) colliders: &'a [Collider],
}

/// The outcome of one member's plausibility test.
#[derive(Debug, Clone, Copy)]
pub(super) struct Choice {
    pub(super) r: f32,
    pub(super) log_g: f64,
    /// Candidates simulated (fewer than the attempts once one reaches the target level).
    pub(super) attempts: u32,
    pub(super) replaced: u32,
    pub(super) rejections: u32,
}

impl Simulation {
    /// Path sums exist once any keyframe measures paths.
    pub(super) fn allocate_path_sums(&mut self) {
        if self.acc.is_empty() && self.keys.iter().any(|k| k.measure) {
            self.acc = vec![PathAcc::default(); self.particles.len()];
        }
    }

    /// Also measure the actual paths of keyframes without plausibility
    /// testing or a morph ([`KeyframeStats::path`]), for comparisons. Costs
    /// a few per cent of a plain step; those with either are always measured.
    /// Affects keyframes that have not started yet.
    ///
    /// [`KeyframeStats::path`]: crate::KeyframeStats::path
    pub fn measure_paths(&mut self, on: bool) {
        for key in &mut self.keys {
            if key.start_step >= self.step {
                key.measure = on || key.plausibility.is_some() || key.morph.is_some();
            }
        }
        self.allocate_path_sums();
    }

    /// Choose members' paths for keys whose plausibility window begins at
    /// this step. Returns whether any key tests plausibility at all.
    pub(super) fn choose_paths(&mut self) -> bool {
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
            let stop = self.stop;
            let mut choices: Vec<Option<Choice>> = vec![None; key.members.len()];
            choices
                .par_chunks_mut(kernel::LANES)
                .enumerate()
                .for_each(|(b, out)| {
                    if super::stopped(stop) {
                        return; // the frame fails before these are used
                    }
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
                s.candidates += c.attempts as u64;
                s.later += c.attempts.saturating_sub(1) as u64;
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
}
