//! Plausibility testing of paths (paper §6) and the path statistics the
//! solver reports per keyframe.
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
//!   `h_s = exp(-k·mean sqrdist)` with `sqrdist` the squared distance outside
//!   the morph's intermediate shape at each step (1 without a morph);
//! - `g(v) = Π exp(-c·|v_c - v_p|/|v_p|)` over the path's steps (steps that
//!   start below [`V_MIN`] are not rated: the ratio has no meaning at rest).
//!
//! The first candidate is accepted; a later one replaces the current choice
//! when `g(cand)/g(curr) > accept`. The chosen `r_i` holds until the next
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
    /// Σ squared distance outside the morph shape.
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
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct PathAcc {
    /// Σ velocity change ratio over rated steps.
    pub dv: f32,
    /// Σ squared distance outside the morph shape over steps.
    pub sq: f32,
    /// Rated steps (velocity change).
    pub rated: u32,
    /// 1 when the path touched a collider.
    pub touched: u32,
}

/// What the plausibility tests of one keyframe did.
#[derive(Debug, Clone, Default, PartialEq)]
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
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PathStats {
    /// Fraction of members whose path touched a collider.
    pub collider_entry_fraction: f64,
    /// Velocity smoothness: mean `|v_c - v_p| / |v_p|` over the members' steps
    /// (steps starting below [`V_MIN`] left out).
    pub mean_velocity_change: f64,
    /// With a morph: mean squared distance of the members outside the
    /// intermediate shape `S(t)` over the keyframe's steps, m².
    pub morph_mean_sqdist: Option<f64>,
}

/// What one steering keyframe did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct KeyframeStats {
    /// The keyframe's label.
    pub label: String,
    /// True once the keyframe's `end` has passed (the figures are final).
    pub finished: bool,
    /// Members steered.
    pub members: u64,
    /// The members' actual paths: measured for keyframes with plausibility
    /// testing or a morph, and for all with
    /// [`Simulation::measure_paths`](crate::Simulation::measure_paths).
    pub path: Option<PathStats>,
    /// Plausibility testing, when on.
    pub plausibility: Option<PlausibilityStats>,
    /// Density keyframes only.
    pub density: Option<crate::density::DensityStats>,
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
