//! Plausibility testing of paths (paper §6) and the path statistics the
//! solver reports per keyframe: the parameters, the rating and the sums.
//! The solver's side (when windows begin, candidates simulated by the step
//! kernel) is `solver/paths.rs`.
//!
//! For every member of a keyframe with [`Plausibility`], at the keyframe's
//! start and then every `lookahead` steps (the *window*), the solver draws up
//! to `attempts` candidate `r_i` (fresh draws keyed by particle id, window
//! step and attempt), simulates each candidate path `lookahead` steps ahead —
//! or to the keyframe's end when that is nearer, which with a long lookahead
//! means the whole remaining path — with the scene's forces, colliders and
//! the keyframe's steering, and rates it
//!
//! `g = g(d)·g(p)·g(v)`, with
//! - `g(d) = exp(-|pos - dest|² / 2σ_d²) / (σ_d √(2π))` at the path's last step
//!   (for density keyframes on the member's leaf centre of mass);
//! - `g(p) = h_c·h_s`: `h_c = 0` when the path enters a collider at any step,
//!   `h_s = exp(-k·mean sqrdist)` with `sqrdist` the squared distance from
//!   the member's temporary target inside the morph's intermediate shape at
//!   each step ([`crate::morph`]; 1 without a morph);
//! - `g(v) = Π exp(-c·|v_c - v_p|/|v_p|)` over the path's steps (steps that
//!   start below [`V_MIN`] are not rated: the ratio has no meaning at rest).
//!
//! The first candidate is accepted; a later one replaces the current choice
//! when `g(cand)/g(curr) > accept`. With a `target`, a member's search stops
//! at the first candidate whose `g` reaches it (the remaining attempts are
//! not simulated). The chosen `r_i` holds until the next
//! window. Ratings are compared as logarithms (`h_c = 0` is `-∞`), so long
//! paths never underflow.

use glam::Vec3;

/// Speed below which a step is not rated for smoothness, m/s.
pub const V_MIN: f32 = 1e-3;

/// Plausibility parameters; see the [module documentation](self).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plausibility {
    /// Candidate paths per member and window, ≥ 1. Default 4.
    pub attempts: u32,
    /// Steps simulated ahead (and steps between re-draws), ≥ 1. Default 8.
    pub lookahead: u32,
    /// A later candidate wins when `g(cand)/g(curr)` exceeds this, > 0. Default 0.5.
    pub accept: f32,
    /// Width of `g(d)`, m, > 0. Default 0.3.
    pub sigma_d: f32,
    /// Weight of the squared morph distance in `h_s`, 1/m², ≥ 0. Default 10.
    pub k: f32,
    /// Weight of velocity changes in `g(v)`, ≥ 0. Default 1.
    pub c: f32,
    /// Stop a member's search in a window once a candidate's rating `g`
    /// reaches this (the paper's "user specified level of plausibility"),
    /// > 0; `None` always tries every attempt. Default `None`.
    pub target: Option<f32>,
}

impl Default for Plausibility {
    fn default() -> Self {
        Plausibility {
            attempts: 4,
            lookahead: 8,
            accept: 0.5,
            sigma_d: 0.3,
            k: 10.0,
            c: 1.0,
            target: None,
        }
    }
}

impl Plausibility {
    /// Why these parameters cannot be used, if they cannot.
    pub fn check(&self) -> Result<(), String> {
        if self.attempts == 0 || self.lookahead == 0 {
            return Err("plausibility attempts and lookahead must be at least 1".into());
        }
        let positive = |x: f32| x.is_finite() && x > 0.0;
        let non_negative = |x: f32| x.is_finite() && x >= 0.0;
        if !(positive(self.accept) && positive(self.sigma_d)) {
            return Err("plausibility accept and sigma_d must be positive".into());
        }
        if !(non_negative(self.k) && non_negative(self.c)) {
            return Err("plausibility k and c must not be negative".into());
        }
        if self.target.is_some_and(|t| !positive(t)) {
            return Err("plausibility target must be positive".into());
        }
        Ok(())
    }

    /// `ln g(d)` for a distance `d` from the destination.
    #[inline]
    pub fn log_gd(&self, d2: f32) -> f64 {
        let s = self.sigma_d as f64;
        -(d2 as f64) / (2.0 * s * s) - (s * (2.0 * std::f64::consts::PI).sqrt()).ln()
    }
}

/// Running sums of one candidate path's rating terms.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Rating {
    /// The path entered a collider.
    pub entered: bool,
    /// Σ |v_c - v_p| / |v_p| over rated steps.
    pub dv: f64,
    /// Σ squared distance from the temporary target (morphs).
    pub sq: f64,
    /// Steps simulated.
    pub steps: u32,
}

impl Rating {
    /// `ln g` of the path ending at `end`, aiming at `aim`.
    #[inline]
    pub fn log_g(&self, params: &Plausibility, end: Vec3, aim: Vec3) -> f64 {
        if self.entered {
            return f64::NEG_INFINITY;
        }
        let mean_sq = if self.steps > 0 {
            self.sq / self.steps as f64
        } else {
            0.0
        };
        params.log_gd((end - aim).length_squared())
            - params.k as f64 * mean_sq
            - params.c as f64 * self.dv
    }
}

/// `|v_c - v_p| / |v_p|`, or `None` when the step started below [`V_MIN`].
#[inline(always)]
pub fn velocity_change(previous: Vec3, current: Vec3) -> Option<f32> {
    // One root of the squared ratio: this runs for every steered particle and step.
    let vp2 = previous.length_squared();
    (vp2 >= V_MIN * V_MIN).then(|| ((current - previous).length_squared() / vp2).sqrt())
}

/// Per particle sums of its actual path under a keyframe (16 bytes beside
/// the particle arrays, reset when the keyframe starts).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct PathAcc {
    /// Σ velocity change ratio over rated steps.
    pub dv: f32,
    /// Σ squared distance from the morph's temporary target over steps.
    pub sq: f32,
    /// Rated steps (velocity change).
    pub rated: u32,
    /// 1 when the path touched a collider.
    pub touched: u32,
}

/// What the plausibility tests of one keyframe did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlausibilityStats {
    /// Path choices made (members × windows).
    pub choices: u64,
    /// Candidate paths simulated.
    pub candidates: u64,
    /// Mean rating `g` of the chosen paths.
    pub mean_rating: f64,
    /// Fraction of later candidates (all but the first of each choice) that
    /// replaced the current path.
    pub acceptance_rate: f64,
    /// Candidate paths rejected because they entered a collider (`h_c = 0`).
    pub collider_rejections: u64,
}

/// How the members of one keyframe actually moved between `start` and `end`.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PathStats {
    /// Fraction of members whose path touched a collider.
    pub collider_entry_fraction: f64,
    /// Velocity smoothness: mean `|v_c - v_p| / |v_p|` over the members' steps
    /// (steps starting below [`V_MIN`] left out).
    pub mean_velocity_change: f64,
    /// With a morph: mean squared distance of the members from their
    /// temporary targets inside the intermediate shape `S(t)` over the
    /// keyframe's steps, m² (a bound on the squared distance outside `S(t)`).
    pub morph_mean_sqdist: Option<f64>,
}

/// What one steering keyframe did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct KeyframeStats {
    /// The keyframe's label.
    pub label: String,
    /// True once the keyframe's `end` has passed (the figures are final).
    pub finished: bool,
    /// Members steered.
    pub members: u64,
    /// Members whose straight path ran into a collider and that followed a
    /// route around it ([`crate::route`]).
    pub routed: u64,
    /// The members' actual paths: measured for keyframes with plausibility
    /// testing or a morph, and for all with
    /// [`Simulation::measure_paths`](crate::Simulation::measure_paths).
    pub path: Option<PathStats>,
    /// Plausibility testing, when on.
    pub plausibility: Option<PlausibilityStats>,
    /// Density keyframes only.
    pub density: Option<crate::density::DensityStats>,
    /// The raw sums behind the figures above, for [`KeyframeStats::merge`].
    pub sums: KeyframeSums,
}

/// Scale of [`KeyframeSums`]' fixed-point sums: 2⁻⁴⁰ ≈ 1e-12 per term.
const FIXED_SCALE: f64 = (1u64 << 40) as f64;

/// `x` in fixed point. Integer sums are associative, so statistics summed
/// over shards of a run equal those of the whole run bit for bit.
#[inline]
pub fn fixed(x: f64) -> i128 {
    // `as` saturates: an absurd term clips instead of wrapping.
    (x * FIXED_SCALE).round() as i128
}

/// A fixed-point sum back as a number.
#[inline]
pub fn from_fixed(x: i128) -> f64 {
    x as f64 / FIXED_SCALE
}

/// Per keyframe sums over the members a run (or a shard of it) owns; the
/// figures of [`KeyframeStats`] are derived from them. Fractional sums are
/// fixed point ([`fixed`]).
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct KeyframeSums {
    /// Members whose paths were summed.
    pub steered: u64,
    /// Of those, members whose path touched a collider.
    pub touched: u64,
    /// Steps rated for velocity change.
    pub rated: u64,
    /// Σ velocity change ratio (fixed point).
    pub velocity_change: i128,
    /// Member-steps of the keyframe (`steered` × its length).
    pub steps: u64,
    /// Σ squared distance from the morph's temporary targets (fixed point).
    pub morph_sqdist: i128,
    /// Plausibility: path choices, candidates, later candidates, later
    /// candidates that replaced the path, collider rejections.
    pub choices: u64,
    /// See `choices`.
    pub candidates: u64,
    /// See `choices`.
    pub later: u64,
    /// See `choices`.
    pub replaced: u64,
    /// See `choices`.
    pub rejections: u64,
    /// Σ rating `g` of the chosen paths (fixed point).
    pub rating: i128,
    /// Density: members inside each target region at the end.
    pub region_counts: Vec<u64>,
    /// Density: members put on their destination on the last step.
    pub corrections: u64,
    /// Members that followed a route around a collider.
    pub routed: u64,
}

impl KeyframeSums {
    /// Add `other`'s sums to these.
    pub fn add(&mut self, other: &Self) {
        self.steered += other.steered;
        self.touched += other.touched;
        self.rated += other.rated;
        self.velocity_change = self.velocity_change.saturating_add(other.velocity_change);
        self.steps += other.steps;
        self.morph_sqdist = self.morph_sqdist.saturating_add(other.morph_sqdist);
        self.choices += other.choices;
        self.candidates += other.candidates;
        self.later += other.later;
        self.replaced += other.replaced;
        self.rejections += other.rejections;
        self.rating = self.rating.saturating_add(other.rating);
        if self.region_counts.len() < other.region_counts.len() {
            self.region_counts.resize(other.region_counts.len(), 0);
        }
        for (a, b) in self.region_counts.iter_mut().zip(&other.region_counts) {
            *a += b;
        }
        self.corrections += other.corrections;
        self.routed += other.routed;
    }
}

impl KeyframeStats {
    /// Recompute the figures from [`KeyframeStats::sums`]; which figures
    /// exist (`path`, `plausibility`, `density`) is kept as it is.
    pub fn derive(&mut self) {
        let s = &self.sums;
        self.routed = s.routed;
        if let Some(p) = &mut self.path {
            p.collider_entry_fraction = s.touched as f64 / s.steered.max(1) as f64;
            p.mean_velocity_change = from_fixed(s.velocity_change) / s.rated.max(1) as f64;
            if p.morph_mean_sqdist.is_some() {
                p.morph_mean_sqdist = Some(from_fixed(s.morph_sqdist) / s.steps.max(1) as f64);
            }
        }
        if let Some(p) = &mut self.plausibility {
            *p = PlausibilityStats {
                choices: s.choices,
                candidates: s.candidates,
                mean_rating: from_fixed(s.rating) / s.choices.max(1) as f64,
                acceptance_rate: s.replaced as f64 / s.later.max(1) as f64,
                collider_rejections: s.rejections,
            };
        }
        if let Some(d) = &mut self.density {
            d.region_counts.clone_from(&s.region_counts);
            d.corrections = s.corrections;
        }
    }

    /// The statistics of a whole run from those of its shards (each shard's
    /// sums cover the members it owns), or `None` when the parts are not the
    /// same keyframe. Exact: equal to the unsharded run's statistics.
    pub fn merge(parts: &[KeyframeStats]) -> Option<KeyframeStats> {
        let (first, rest) = parts.split_first()?;
        let mut out = first.clone();
        for p in rest {
            let same = p.label == out.label
                && p.finished == out.finished
                && p.members == out.members
                && p.path.is_some() == out.path.is_some()
                && p.plausibility.is_some() == out.plausibility.is_some()
                && p.density.as_ref().map(|d| d.in_source)
                    == out.density.as_ref().map(|d| d.in_source);
            if !same {
                return None;
            }
            out.sums.add(&p.sums);
        }
        out.derive();
        Some(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_rating_matches_the_paper() {
        let p = Plausibility {
            sigma_d: 0.3,
            k: 10.0,
            c: 1.0,
            ..Plausibility::default()
        };
        let r = Rating {
            entered: false,
            dv: 0.25,
            sq: 0.02,
            steps: 2,
        };
        let d = Vec3::new(0.1, 0.0, 0.0);
        let gd = (-(0.01f64) / (2.0 * 0.09)).exp() / (0.3 * (2.0 * std::f64::consts::PI).sqrt());
        let expected = gd * (-10.0f64 * 0.01).exp() * (-0.25f64).exp();
        let got = r.log_g(&p, d, Vec3::ZERO).exp();
        assert!(
            (got - expected).abs() < 1e-6 * expected,
            "{got} vs {expected}"
        );
        let entered = Rating { entered: true, ..r };
        assert_eq!(entered.log_g(&p, d, Vec3::ZERO), f64::NEG_INFINITY);
    }

    #[test]
    fn velocity_change_skips_rest() {
        assert_eq!(velocity_change(Vec3::ZERO, Vec3::X), None);
        assert_eq!(velocity_change(Vec3::X, Vec3::X * 1.5), Some(0.5));
    }

    #[test]
    fn parameters_are_checked() {
        assert!(Plausibility::default().check().is_ok());
        let bad = Plausibility {
            attempts: 0,
            ..Plausibility::default()
        };
        assert!(bad.check().is_err());
        let bad = Plausibility {
            sigma_d: f32::NAN,
            ..Plausibility::default()
        };
        assert!(bad.check().is_err());
    }
}
