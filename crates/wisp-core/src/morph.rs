//! Morph confinement (paper §5): how a boundary morph keeps its members
//! inside the in-between shape `S(w)` for the whole window.
//!
//! Each member gets a *temporary target* path, made once when the keyframe
//! starts from its start position `P` and its destination `D`:
//!
//! 1. its source point `A`: `P` pulled inside the source shape `S(0)`;
//! 2. at the knot progresses `x_i = i / SEGMENTS` (blend weight
//!    `w_i = scaling.ease(x_i)`), the point `A + (D - A)·w_i` pulled inside
//!    `S(w_i)` along the blended field's gradient ([`Morph::pull_inside`]);
//! 3. the last knot is `D` itself.
//!
//! Between knots the temporary target moves linearly in time. The solver
//! steers each member toward where its temporary target will be a short
//! look-ahead later ([`horizon`]), with the scene's forces weighted by
//! `r_i·s_i` as on any keyframe: the physics swirls the particles around their
//! targets, inside the shape. When the look-ahead reaches the keyframe's end
//! the plan is the ordinary exact-arrival plan, so arrival stays exact.

use crate::keyframe::Scaling;
use crate::region::Morph;
use glam::Vec3;

/// Knot intervals of a member's temporary-target path over its window (the
/// path holds `SEGMENTS + 1` points per member).
pub const SEGMENTS: usize = 12;

/// How far ahead a fully confined member aims along its temporary-target
/// path, seconds: short enough that the cloud follows `S(t)` within a few
/// centimetres under strong turbulence, long enough that it does not jitter.
pub const TRACK_HORIZON: f32 = 0.1;

/// Newton steps of [`Morph::pull_inside`] at most.
const PULL_STEPS: usize = 10;

/// The look-ahead, in steps, of a member with `left` steps to go (this one
/// included) and `since` steps of its keyframe behind it, under confinement
/// `confine` ∈ [0, 1]: `left` at 0 (aim at the destination only, the
/// unconfined plan), [`TRACK_HORIZON`] at 1, and geometrically in between.
/// The track's look-ahead starts at 2 steps and grows by one a step, so that
/// members that drifted out of the source shape before the keyframe began
/// are gathered into it within a frame or two. Never more than `left`,
/// never less than 1.
#[inline]
pub fn horizon(confine: f32, left: u64, since: u64, dt: f32) -> u64 {
    let near = ((TRACK_HORIZON / dt).round() as u64).max(2).min(since + 2);
    if left <= near || confine <= 0.0 {
        return left;
    }
    let c = confine.min(1.0) as f64;
    let h = (left as f64).powf(1.0 - c) * (near as f64).powf(c);
    (h.round() as u64).clamp(1, left)
}

impl Morph {
    /// The gradient of the blend at `p`, where it is `f`, by forward
    /// differences of step `h` (in the plane only for a flat morph).
    fn gradient(&self, p: Vec3, w: f32, f: f32, h: f32, flat: bool) -> Vec3 {
        let d = |e: Vec3| self.blend(p + e, w) - f;
        let z = if flat { 0.0 } else { d(Vec3::Z * h) };
        Vec3::new(d(Vec3::X * h), d(Vec3::Y * h), z) / h
    }

    /// A point inside `S(w)` near `q`: `q` itself when it is inside, else
    /// Newton steps along the blend's gradient toward a level a little
    /// inside (half a percent of the [scale](Morph::scale)), each at most a
    /// quarter of the scale long. Where `S(w)` cannot be reached (it is
    /// empty where the shapes do not overlap, or the gradient vanishes) the
    /// deepest point found is returned, and the search ends as soon as a
    /// step stops gaining. A flat morph (both shapes in one plane `z = c`)
    /// first puts `q` on its plane.
    pub fn pull_inside(&self, q: Vec3, w: f32) -> Vec3 {
        let scale = self.scale();
        let flat = self.0.plane();
        let mut q = match flat {
            Some(z) => Vec3::new(q.x, q.y, z),
            None => q,
        };
        let mut f = self.blend(q, w);
        if f <= 0.0 || !f.is_finite() {
            return q;
        }
        let (depth, h, longest) = (0.005 * scale, 1e-4 * scale, 0.25 * scale);
        let mut best = (f, q);
        for _ in 0..PULL_STEPS {
            let g = self.gradient(q, w, f, h, flat.is_some());
            let g2 = g.length_squared();
            if g2.is_nan() || g2 <= 1e-8 {
                break;
            }
            let step = g * ((f + depth) / g2);
            q -= step.clamp_length_max(longest);
            f = self.blend(q, w);
            if !f.is_finite() {
                break;
            }
            if f <= 0.0 {
                return q;
            }
            if f > best.0 - 1e-3 * scale {
                // No real gain: the shape is out of reach from here.
                if f < best.0 {
                    best = (f, q);
                }
                break;
            }
            best = (f, q);
        }
        best.1
    }
}

/// The temporary-target knots of one member starting at `start` with
/// destination `dest` (module documentation), into `out` (`SEGMENTS + 1`
/// points). A pure function of its inputs: shards and resumed runs make the
/// same knots.
pub fn knots(morph: &Morph, scaling: Scaling, start: Vec3, dest: Vec3, out: &mut [Vec3]) {
    debug_assert_eq!(out.len(), SEGMENTS + 1);
    let a = morph.pull_inside(start, 0.0);
    out[0] = a;
    for (i, k) in out.iter_mut().enumerate().take(SEGMENTS).skip(1) {
        let w = scaling.ease(i as f32 / SEGMENTS as f32);
        *k = morph.pull_inside(a + (dest - a) * w, w);
    }
    out[SEGMENTS] = dest;
}

/// The knot interval holding progress `x` (clamped to [0, 1]) and where in
/// it `x` lies, 0 to 1.
#[inline(always)]
pub fn knot_interval(x: f32) -> (usize, f32) {
    let s = x.clamp(0.0, 1.0) * SEGMENTS as f32;
    let i = (s as usize).min(SEGMENTS - 1);
    (i, s - i as f32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::region::MorphField;

    /// A ball of radius 1 at the origin blending into a box of half size
    /// (1.5, 0.3, 0.3) at x = 0.5.
    struct BallToSlab;

    fn ball(p: Vec3) -> f32 {
        p.length() - 1.0
    }

    fn slab(p: Vec3) -> f32 {
        let q = (p - Vec3::new(0.5, 0.0, 0.0)).abs() - Vec3::new(1.5, 0.3, 0.3);
        q.max(Vec3::ZERO).length() + q.max_element().min(0.0)
    }

    impl MorphField for BallToSlab {
        fn blend(&self, p: Vec3, w: f32) -> f32 {
            (1.0 - w) * ball(p) + w * slab(p)
        }
        fn scale(&self) -> f32 {
            3.0
        }
    }

    #[test]
    fn pulled_points_are_inside_and_inside_points_stay() {
        let m = Morph::new(BallToSlab);
        for (i, w) in [0.0, 0.2, 0.5, 0.8, 1.0].into_iter().enumerate() {
            for j in 0..200 {
                let t = (i * 200 + j) as f32 * 0.618;
                let q = Vec3::new(2.5 * t.sin(), 2.0 * (1.3 * t).cos(), 1.5 * (0.7 * t).sin());
                let p = m.pull_inside(q, w);
                assert!(m.blend(p, w) <= 0.0, "{q} at w = {w}: {p} is outside");
                if m.blend(q, w) <= 0.0 {
                    assert_eq!(p, q);
                }
            }
        }
    }

    #[test]
    fn flat_morphs_pull_onto_their_plane() {
        // Two discs in the plane z = 0.5: flat, inside only on the plane.
        struct Discs;
        impl MorphField for Discs {
            fn blend(&self, p: Vec3, w: f32) -> f32 {
                let off = (p.z - 0.5).abs();
                let d = |c: f32, r: f32| {
                    let d2 = (p.truncate() - glam::Vec2::new(c, 0.0)).length() - r;
                    if off > 0.0 {
                        glam::Vec2::new(d2.max(0.0), off).length()
                    } else {
                        d2
                    }
                };
                (1.0 - w) * d(0.0, 1.0) + w * d(0.8, 0.5)
            }
            fn plane(&self) -> Option<f32> {
                Some(0.5)
            }
        }
        let m = Morph::new(Discs);
        let p = m.pull_inside(Vec3::new(2.0, 1.0, 0.9), 0.5);
        assert_eq!(p.z, 0.5);
        assert!(m.blend(p, 0.5) <= 0.0, "{p}");
    }

    #[test]
    fn knots_start_in_the_source_and_end_on_the_destination() {
        let m = Morph::new(BallToSlab);
        let mut k = [Vec3::ZERO; SEGMENTS + 1];
        let (start, dest) = (Vec3::new(0.0, 1.4, 0.0), Vec3::new(1.9, 0.1, 0.0));
        knots(&m, Scaling::Smooth, start, dest, &mut k);
        assert!(m.blend(k[0], 0.0) <= 0.0);
        assert_eq!(k[SEGMENTS], dest);
        for (i, p) in k.iter().enumerate() {
            let w = Scaling::Smooth.ease(i as f32 / SEGMENTS as f32);
            assert!(m.blend(*p, w) <= 1e-6, "knot {i} {p} outside S({w})");
        }
        // The temporary target at x blends the knots of `knot_interval(x)`.
        let at = |x: f32| {
            let (i, f) = knot_interval(x);
            k[i] + (k[i + 1] - k[i]) * f
        };
        assert_eq!(at(0.0), k[0]);
        assert_eq!(at(2.0), k[SEGMENTS]);
        let mid = at(0.5 / SEGMENTS as f32);
        assert!((mid - (k[0] + k[1]) * 0.5).length() < 1e-6);
    }

    #[test]
    fn the_horizon_runs_from_the_destination_to_the_track() {
        let dt = 1.0 / 96.0;
        assert_eq!(horizon(0.0, 200, 50, dt), 200);
        assert_eq!(horizon(1.0, 200, 50, dt), 10);
        let mid = horizon(0.5, 200, 50, dt);
        assert!(mid > 10 && mid < 200, "{mid}");
        // The track's look-ahead grows from 2 steps at the start.
        assert_eq!(horizon(1.0, 200, 0, dt), 2);
        assert_eq!(horizon(1.0, 200, 5, dt), 7);
        // Near the end every confinement aims at the destination.
        assert_eq!(horizon(1.0, 7, 50, dt), 7);
        assert_eq!(horizon(1.0, 1, 50, dt), 1);
    }
}
