//! Routes around colliders: where a steering keyframe's straight path from
//! a member to its destination comes closer to a collider than the
//! keyframe's clearance, the member follows a *route* instead — the same
//! temporary-target knots a morph follows ([`crate::morph`]), bent around
//! the colliders' signed distance — and still lands exactly, because the
//! tracking plan becomes the ordinary plan to the destination once its
//! look-ahead reaches the end.
//!
//! A route is made once, when the keyframe starts, from the member's start
//! `P` and destination `D` (a pure function of them and the colliders, so
//! shards and resumed runs make the same ones):
//!
//! 1. knots on the straight line, `P + (D − P)·E(i / SEGMENTS)`, `E` the
//!    motion profile of the member's own plan (smoothstep for a soft
//!    landing, `x²` for a free one: what the plan does from rest);
//! 2. [`blocked`] sphere-traces the polyline against the clearance;
//! 3. if blocked, [`bend`] alternates pushing knots and segment midpoints
//!    out along the colliders' normals to the clearance with a light
//!    smoothing, until nothing moves.
//!
//! The clearance wanted at arc length `s` along the path is
//! `min(c, d(P) + s/2, d(D) + (L − s)/2)`: a member that starts or ends on
//! a collider (sand on the floor) may leave or reach it at 30° or steeper,
//! so only paths that run into or along colliders count as blocked.

use crate::colliders::Collider;
use crate::keyframe::Scaling;
use crate::morph::SEGMENTS;
use glam::Vec3;

/// How a steering keyframe's members avoid colliders.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Avoid {
    /// Distance to keep from every collider's surface, m. Default 0.05.
    pub clearance: f32,
    /// How tightly routed members follow their route, 0 to 1 (a morph's
    /// `confine`): 1 aims [`crate::morph::TRACK_HORIZON`] ahead along it,
    /// lower values let physics swirl them further from it. Default 1.
    pub follow: f32,
}

impl Default for Avoid {
    fn default() -> Self {
        Avoid {
            clearance: 0.05,
            follow: 1.0,
        }
    }
}

/// Rounds of [`bend`] at most.
const BEND_ROUNDS: usize = 32;

/// The signed distance to the union of `colliders` at `p` (infinite with
/// none) and the outward normal of the nearest one.
#[inline]
pub fn distance(colliders: &[Collider], p: Vec3) -> (f32, Vec3) {
    let mut best = (f32::INFINITY, Vec3::Y);
    for c in colliders {
        let (d, n) = c.shape.distance_and_normal(p);
        if d < best.0 {
            best = (d, n);
        }
    }
    best
}

/// The clearance wanted along a path: `min(c, d(P) + s/2, d(D) + (L − s)/2)`.
struct Wanted {
    clearance: f32,
    start: f32,
    end: f32,
    length: f32,
}

impl Wanted {
    fn new(colliders: &[Collider], path: &[Vec3], clearance: f32) -> Wanted {
        let length = path.windows(2).map(|w| w[0].distance(w[1])).sum();
        let near = |p: Vec3| distance(colliders, p).0.max(0.0);
        Wanted {
            clearance,
            start: near(path[0]),
            end: near(path[path.len() - 1]),
            length,
        }
    }

    #[inline]
    fn at(&self, s: f32) -> f32 {
        self.clearance
            .min(self.start + 0.5 * s)
            .min(self.end + 0.5 * (self.length - s).max(0.0))
    }
}

/// The straight knots of a member from `start` to `dest` (`SEGMENTS + 1`
/// points into `out`): the positions its plan would pass from rest, with a
/// soft landing (`soft`) or a free one.
pub fn straight(start: Vec3, dest: Vec3, soft: bool, out: &mut [Vec3]) {
    debug_assert_eq!(out.len(), SEGMENTS + 1);
    let profile = if soft {
        Scaling::Smooth
    } else {
        Scaling::EaseIn
    };
    for (i, k) in out.iter_mut().enumerate() {
        *k = start + (dest - start) * profile.ease(i as f32 / SEGMENTS as f32);
    }
    out[SEGMENTS] = dest;
}

/// Whether the polyline `path` comes closer to a collider than the clearance
/// it wants (module documentation). Sphere tracing: the signed distance is a
/// lower bound on the distance to every collider and the wanted clearance
/// grows by at most ½ per metre, so the gap can close by at most 1.5 per
/// metre travelled and a step of half the gap never skips a violation
/// (steps are at least a tenth of the clearance).
pub fn blocked(colliders: &[Collider], path: &[Vec3], clearance: f32) -> bool {
    if colliders.is_empty() || clearance.is_nan() || clearance <= 0.0 {
        return false;
    }
    let wanted = Wanted::new(colliders, path, clearance);
    let least = 0.1 * clearance;
    let mut s0 = 0.0;
    for w in path.windows(2) {
        let len = w[0].distance(w[1]);
        let mut x = 0.0;
        while x <= len {
            let p = if len > 0.0 {
                w[0].lerp(w[1], x / len)
            } else {
                w[0]
            };
            let gap = distance(colliders, p).0 - wanted.at(s0 + x);
            if gap < -1e-4 * clearance {
                return true;
            }
            if len == 0.0 {
                break;
            }
            x += if gap.is_finite() {
                (0.5 * gap).max(least)
            } else {
                len.max(least)
            };
        }
        s0 += len;
    }
    false
}

/// Bend the interior knots of `path` (its ends stay) until every knot and
/// segment midpoint keeps the clearance it wants: each round pushes knots
/// out along the nearest collider's normal by what they lack (a midpoint
/// pushes both its knots), then smooths the interior a little so the route
/// does not kink; stops when a round moves nothing, after at most
/// `BEND_ROUNDS` rounds. A knot at a collider's centre leaves along that
/// collider's fallback normal (+Y for a sphere), so paths through the
/// centre split consistently.
pub fn bend(colliders: &[Collider], path: &mut [Vec3], clearance: f32) {
    let n = path.len();
    if n < 3 {
        return;
    }
    let wanted = Wanted::new(colliders, path, clearance);
    let mut arc = [0.0f32; SEGMENTS + 1];
    let mut prev = [Vec3::ZERO; SEGMENTS + 1];
    debug_assert!(n <= arc.len());
    for round in 0..BEND_ROUNDS {
        for i in 1..n {
            arc[i] = arc[i - 1] + path[i - 1].distance(path[i]);
        }
        // Arc lengths of the bent path run longer than the straight one's:
        // measure the wanted clearance on the straight length's scale.
        let scale = if arc[n - 1] > 0.0 {
            wanted.length / arc[n - 1]
        } else {
            0.0
        };
        let mut moved = false;
        for i in 1..n - 1 {
            let (d, normal) = distance(colliders, path[i]);
            let lack = wanted.at(arc[i] * scale) - d;
            if lack > 0.0 && lack.is_finite() {
                path[i] += normal * lack;
                moved = true;
            }
        }
        for i in 0..n - 1 {
            let mid = (path[i] + path[i + 1]) * 0.5;
            let (d, normal) = distance(colliders, mid);
            let lack = wanted.at((arc[i] + arc[i + 1]) * 0.5 * scale) - d;
            if lack > 0.0 && lack.is_finite() {
                let push = normal * lack;
                if i > 0 {
                    path[i] += push;
                }
                if i + 1 < n - 1 {
                    path[i + 1] += push;
                }
                moved = true;
            }
        }
        if !moved || round + 1 == BEND_ROUNDS {
            break;
        }
        prev[..n].copy_from_slice(path);
        for i in 1..n - 1 {
            path[i] = prev[i] + (prev[i - 1] - prev[i] * 2.0 + prev[i + 1]) * 0.25;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::colliders::ColliderShape;

    fn ball(center: Vec3, radius: f32) -> Vec<Collider> {
        vec![Collider {
            shape: ColliderShape::Sphere { center, radius },
            bounce: 0.2,
            friction: 0.3,
            motion: None,
        }]
    }

    #[test]
    fn a_ball_on_the_line_blocks_it_and_a_ball_beside_it_does_not() {
        let c = ball(Vec3::new(0.0, 0.0, 0.0), 0.3);
        let mut k = [Vec3::ZERO; SEGMENTS + 1];
        straight(
            Vec3::new(-2.0, 0.1, 0.0),
            Vec3::new(2.0, 0.0, 0.0),
            true,
            &mut k,
        );
        assert!(blocked(&c, &k, 0.05));
        let far = ball(Vec3::new(0.0, 0.5, 0.0), 0.3);
        assert!(!blocked(&far, &k, 0.05), "0.1 m of gap, 0.05 wanted");
        assert!(blocked(&far, &k, 0.15));
    }

    #[test]
    fn bent_routes_keep_the_clearance_and_their_ends() {
        let c = ball(Vec3::ZERO, 0.3);
        for (i, y) in [0.0f32, 0.02, -0.1, 0.25].into_iter().enumerate() {
            let (a, d) = (Vec3::new(-2.0, y, 0.1 * i as f32), Vec3::new(2.0, -y, 0.0));
            let mut k = [Vec3::ZERO; SEGMENTS + 1];
            straight(a, d, i % 2 == 0, &mut k);
            bend(&c, &mut k, 0.05);
            assert_eq!((k[0], k[SEGMENTS]), (a, d));
            // Dense samples of the bent polyline keep most of the clearance.
            for w in k.windows(2) {
                for j in 0..=20 {
                    let p = w[0].lerp(w[1], j as f32 / 20.0);
                    assert!(distance(&c, p).0 > 0.03, "{y}: {p} too close");
                }
            }
        }
    }

    #[test]
    fn paths_that_start_and_end_on_a_floor_are_not_blocked() {
        let floor = vec![Collider {
            shape: ColliderShape::Plane {
                point: Vec3::ZERO,
                normal: Vec3::Y,
            },
            bounce: 0.2,
            friction: 0.3,
            motion: None,
        }];
        let mut k = [Vec3::ZERO; SEGMENTS + 1];
        // Lifting off and landing steeply: fine; skimming the floor: blocked.
        straight(
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(0.1, 1.0, 0.0),
            true,
            &mut k,
        );
        assert!(!blocked(&floor, &k, 0.05));
        straight(
            Vec3::new(0.0, 0.01, 0.0),
            Vec3::new(2.0, 0.01, 0.0),
            true,
            &mut k,
        );
        assert!(blocked(&floor, &k, 0.05));
    }
}
