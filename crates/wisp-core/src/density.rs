//! Density keyframes (paper §4): given numbers of particles move from a
//! source region into target regions, and the adaptive kd-tree that refines
//! their centre-of-mass paths. This module holds the public types and the
//! kd-tree partition; the solver's side (choosing the members when the
//! keyframe starts, steering the leaves every step, the count guarantee at
//! its end) is `solver/density.rs`.
//!
//! **Membership** is decided by the solver when the keyframe starts: the
//! candidates (the scene's group, after `select`) that are inside `source` at
//! that step and not held by a keyframe of higher priority. Positions at
//! `start` are what count, and physics may have moved particles in or out of
//! the source by then.
//!
//! **Selection** is a deterministic random split: the members in a random
//! order keyed by (seed, keyframe), the first `count₀` to target 0, the next
//! `count₁` to target 1, and so on; members left over stay free.
//!
//! **Destinations** are uniform samples inside each target region. With
//! [`Refine::Random`] member `i` of a target gets sample `i` (a random
//! assignment: the samples are independent); otherwise samples are matched to
//! the members' positions by [`crate::assign::nearest`], so that the kd-tree's
//! spatially coherent leaves also have coherent destinations.
//!
//! **Paths.** Every step, each target's members (those this keyframe still
//! controls) are split by a kd-tree over their current positions into
//! [`Refine::leaves`] leaves; a leaf steers its centre of mass toward the
//! centre of mass of its members' destinations with the exact arrival
//! acceleration of position keyframes, and that one `f` is applied to all its
//! members (each keeps its own `r_i s_i F_i`). `"none"` is the one-leaf case,
//! `"random"` the one-particle-per-leaf case (a plain position keyframe).
//!
//! **The count guarantee.** At `end` every member is inside its target region:
//! a member whose leaf is a single particle on the last step lands on its
//! destination exactly, as position keyframes do; any other member that the
//! leaf's path left outside its region is put on its destination, and
//! [`DensityStats::corrections`] counts those (the paper's "detection" of a
//! path that needs refinement). With `leaf: 1` the leaves are single particles
//! on the last step, so refinement lands with no correction at all.

use crate::keyframe::{Hold, Scaling};
use crate::plausibility::Plausibility;
use crate::region::RegionRef;
use crate::time::Window;
use glam::Vec3;

/// How the number of kd-tree leaves grows over a density keyframe.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RefineSchedule {
    /// The leaf count grows linearly in time, `1 + (L-1)·x`.
    #[default]
    Linear,
    /// The tree depth grows linearly in time, `L^x` leaves: coarse for most of
    /// the keyframe, refined near `end`.
    Late,
}

/// Path refinement of a density keyframe.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refine {
    /// One centre-of-mass path per target for all its members (the paper's coarse path).
    None,
    /// Every member its own destination: a position keyframe.
    Random,
    /// The adaptive kd-tree: 1 leaf at `start`, `ceil(members / leaf)` at `end`.
    Tree {
        /// How the leaf count grows.
        schedule: RefineSchedule,
        /// Particles per leaf at `end` (≥ 1).
        leaf: u32,
    },
}

impl Default for Refine {
    fn default() -> Self {
        Refine::Tree {
            schedule: RefineSchedule::Linear,
            leaf: 1,
        }
    }
}

impl Refine {
    /// Leaves for `n` members at progress `x ∈ [0, 1]` through the keyframe
    /// (evaluated at the end of the step, so the last step has the most).
    /// Always in `1..=n` (1 when `n` is 0).
    pub fn leaves(self, n: usize, x: f32) -> usize {
        let n = n.max(1);
        let x = x.clamp(0.0, 1.0) as f64;
        let k = match self {
            Refine::None => 1,
            Refine::Random => n,
            Refine::Tree { schedule, leaf } => {
                let most = n.div_ceil(leaf.max(1) as usize) as f64;
                let k = match schedule {
                    RefineSchedule::Linear => 1.0 + (most - 1.0) * x,
                    RefineSchedule::Late => most.powf(x),
                };
                // Rounding never loses the last leaf at x = 1.
                if x >= 1.0 {
                    most as usize
                } else {
                    k.floor() as usize
                }
            }
        };
        k.clamp(1, n)
    }
}

/// One target of a density keyframe.
#[derive(Debug, Clone, PartialEq)]
pub struct DensityTarget {
    /// Where the particles must end.
    pub region: RegionRef,
    /// How many (≥ 1).
    pub count: u32,
}

/// A density keyframe; see the [module documentation](self).
#[derive(Debug, Clone, PartialEq)]
pub struct DensityKeyframe {
    /// Name for messages and statistics, e.g. `keyframes[1].density`.
    pub label: String,
    /// Particles that may take part (indices); those inside `source` at `start` do.
    pub candidates: Vec<u32>,
    /// The source region.
    pub source: RegionRef,
    /// Target regions with counts; their sum may not exceed the members.
    pub targets: Vec<DensityTarget>,
    /// Path mode.
    pub refine: Refine,
    /// From `t0` to `tn` (at least one step later), then `hold` seconds
    /// where each member landed.
    pub window: Window,
    /// Behaviour during the hold.
    pub hold_mode: Hold,
    /// The scaling function `s_i`.
    pub scaling: Scaling,
    /// 0: every `r_i` is 1; 1: `r_i` uniform in (0, 1].
    pub randomness: f32,
    /// Plausibility testing of the paths (`g(d)` on each member's leaf centre of mass).
    pub plausibility: Option<Plausibility>,
    /// Velocity every leaf's centre of mass (and so every single-particle
    /// leaf) arrives with, m/s; `None` leaves it free.
    pub arrival_velocity: Option<glam::Vec3>,
    /// Higher wins when keyframes overlap on a particle (scene default 1,
    /// below position 3 and boundary 2).
    pub priority: i32,
}

/// What a density keyframe did, for the manifest.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DensityStats {
    /// Candidates inside the source at `start` and free to take part.
    pub in_source: u64,
    /// Members inside each target region at `end`, in target order.
    pub region_counts: Vec<u64>,
    /// Members put on their destination on the last step because their
    /// leaf's path left them outside their region.
    pub corrections: u64,
}

/// Below this many points a kd-tree node is split on one thread.
const PARALLEL_SPLIT: usize = 8192;

/// Split `items` (position, member slot) in place into `leaves` contiguous
/// leaves by a kd-tree: each node is cut across its widest extent so that its
/// two halves get `⌊k/2⌋` and `⌈k/2⌉` of its `k` leaves, in proportion to
/// their sizes. Ties are broken by slot, so the result depends only on the
/// data, never on the thread count. Leaf boundaries follow from
/// `(items.len(), leaves)` alone: see [`leaf_ranges`]. O(n log leaves).
pub(crate) fn partition(items: &mut [(Vec3, u32)], leaves: usize) {
    let k = leaves.min(items.len());
    if k <= 1 {
        return;
    }
    let (lo, hi) = items.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), (p, _)| (lo.min(*p), hi.max(*p)),
    );
    let e = hi - lo;
    let axis = if e.x >= e.y && e.x >= e.z {
        0
    } else if e.y >= e.z {
        1
    } else {
        2
    };
    let kl = k / 2;
    let mid = split_point(items.len(), k);
    items.select_nth_unstable_by(mid, |a, b| {
        a.0[axis].total_cmp(&b.0[axis]).then(a.1.cmp(&b.1))
    });
    let (left, right) = items.split_at_mut(mid);
    if left.len() + right.len() >= PARALLEL_SPLIT {
        rayon::join(|| partition(left, kl), || partition(right, k - kl));
    } else {
        partition(left, kl);
        partition(right, k - kl);
    }
}

/// Where a node of `n` items with `k ≥ 2` leaves is cut: the left part gets
/// `⌊k/2⌋` leaves and a share of the items in proportion, at least one item
/// per leaf on each side.
fn split_point(n: usize, k: usize) -> usize {
    let kl = k / 2;
    ((n * kl) / k).clamp(kl, n - (k - kl))
}

/// The ranges of the leaves [`partition`] made of `n` items, in order.
pub(crate) fn leaf_ranges(n: usize, leaves: usize, out: &mut Vec<(u32, u32)>) {
    out.clear();
    fn walk(start: usize, n: usize, k: usize, out: &mut Vec<(u32, u32)>) {
        if k <= 1 {
            out.push((start as u32, (start + n) as u32));
            return;
        }
        let kl = k / 2;
        let mid = split_point(n, k);
        walk(start, mid, kl, out);
        walk(start + mid, n - mid, k - kl, out);
    }
    if n > 0 {
        walk(0, n, leaves.clamp(1, n), out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn leaf_counts_follow_the_schedules() {
        let lin = Refine::Tree {
            schedule: RefineSchedule::Linear,
            leaf: 1,
        };
        let late = Refine::Tree {
            schedule: RefineSchedule::Late,
            leaf: 1,
        };
        assert_eq!(lin.leaves(1000, 0.0), 1);
        assert_eq!(lin.leaves(1000, 0.5), 500);
        assert_eq!(lin.leaves(1000, 1.0), 1000);
        assert_eq!(late.leaves(1000, 0.0), 1);
        assert_eq!(late.leaves(1000, 0.5), 31);
        assert_eq!(late.leaves(1000, 1.0), 1000);
        let by4 = Refine::Tree {
            schedule: RefineSchedule::Linear,
            leaf: 4,
        };
        assert_eq!(by4.leaves(1001, 1.0), 251);
        assert_eq!(Refine::None.leaves(1000, 1.0), 1);
        assert_eq!(Refine::Random.leaves(1000, 0.0), 1000);
        assert_eq!(lin.leaves(0, 1.0), 1);
    }

    #[test]
    fn partition_makes_spatial_leaves_of_the_planned_sizes() {
        // 1000 points on a line, shuffled: leaves must be contiguous runs.
        let n = 1000u32;
        let pos = |s: u32| Vec3::new(((s * 7919) % n) as f32, 0.0, 0.0);
        for leaves in [1, 2, 3, 7, 64, 999, 1000] {
            let mut items: Vec<(Vec3, u32)> = (0..n).map(|s| (pos(s), s)).collect();
            partition(&mut items, leaves);
            let mut ranges = Vec::new();
            leaf_ranges(n as usize, leaves, &mut ranges);
            assert_eq!(ranges.len(), leaves);
            assert_eq!(ranges.last().map(|r| r.1), Some(n));
            let mut last_max = f32::NEG_INFINITY;
            for &(a, b) in &ranges {
                assert!(b > a, "empty leaf");
                let xs: Vec<f32> = items[a as usize..b as usize]
                    .iter()
                    .map(|(p, s)| {
                        assert_eq!(*p, pos(*s));
                        p.x
                    })
                    .collect();
                let lo = xs.iter().copied().fold(f32::INFINITY, f32::min);
                let hi = xs.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                assert!(lo > last_max, "leaves overlap along the line");
                assert_eq!(hi - lo + 1.0, xs.len() as f32, "leaf is not a run");
                last_max = hi;
            }
            let mut sorted: Vec<u32> = items.iter().map(|i| i.1).collect();
            sorted.sort_unstable();
            assert!(sorted.iter().enumerate().all(|(i, &s)| i as u32 == s));
        }
    }

    #[test]
    fn partition_is_independent_of_the_thread_count() {
        let n = 50_000u32;
        let pos = |s: u32| {
            let mut r = crate::rng::Stream::new(1, s as u64, 0, 0);
            Vec3::new(r.uniform(), r.uniform(), r.uniform())
        };
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("a thread pool");
            let mut items: Vec<(Vec3, u32)> = (0..n).map(|s| (pos(s), s)).collect();
            pool.install(|| partition(&mut items, 777));
            items.iter().map(|i| i.1).collect::<Vec<u32>>()
        };
        assert_eq!(run(1), run(4));
    }
}
