//! Matching destinations to particles, deterministically.

use crate::rng;
use glam::Vec3;
use rayon::prelude::*;

/// A permutation of `0..n` drawn from (seed, purpose): the indices sorted by
/// their hash, so it is independent of thread count. O(n log n).
pub fn random_permutation(n: usize, seed: u64, purpose: u64) -> Vec<u32> {
    let mut keyed: Vec<(u64, u32)> = (0..n as u32)
        .into_par_iter()
        .map(|i| (rng::hash(seed, i as u64, 0, purpose), i))
        .collect();
    keyed.par_sort_unstable();
    keyed.into_iter().map(|(_, i)| i).collect()
}

/// Indices of `m` destinations drawn from `n` points in a random order: a
/// random subset when there are more points than needed, the points reused
/// cyclically (each cycle in a fresh order) when there are fewer. `n > 0`.
pub fn fit_indices(n: usize, m: usize, seed: u64, purpose: u64) -> Vec<u32> {
    let mut out = Vec::with_capacity(m);
    let mut cycle = 0u64;
    while out.len() < m {
        let perm = random_permutation(n, seed, purpose ^ (cycle << 48));
        let take = (m - out.len()).min(n);
        out.extend_from_slice(&perm[..take]);
        cycle += 1;
    }
    out
}

/// Index along a 3D Hilbert curve of a point with `BITS`-bit coordinates
/// (Skilling's transpose algorithm).
fn hilbert_index(mut x: [u32; 3]) -> u64 {
    const BITS: u32 = 21;
    let m = 1u32 << (BITS - 1);
    let mut q = m;
    while q > 1 {
        let p = q - 1;
        for i in 0..3 {
            if x[i] & q != 0 {
                x[0] ^= p;
            } else {
                let t = (x[0] ^ x[i]) & p;
                x[0] ^= t;
                x[i] ^= t;
            }
        }
        q >>= 1;
    }
    for i in 1..3 {
        x[i] ^= x[i - 1];
    }
    let mut t = 0;
    q = m;
    while q > 1 {
        if x[2] & q != 0 {
            t ^= q - 1;
        }
        q >>= 1;
    }
    for xi in &mut x {
        *xi ^= t;
    }
    let mut h = 0u64;
    for b in (0..BITS).rev() {
        for xi in &x {
            h = (h << 1) | ((xi >> b) & 1) as u64;
        }
    }
    h
}

/// Order of `points` along a Hilbert curve over the box `[lo, hi]`.
fn hilbert_order(points: &[Vec3], lo: Vec3, hi: Vec3) -> Vec<u32> {
    let scale = ((1u32 << 21) - 1) as f32 / (hi - lo).max(Vec3::splat(1e-9));
    let mut keyed: Vec<(u64, u32)> = points
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let q = ((*p - lo) * scale).clamp(Vec3::ZERO, Vec3::splat(((1u32 << 21) - 1) as f32));
            (
                hilbert_index([q.x as u32, q.y as u32, q.z as u32]),
                i as u32,
            )
        })
        .collect();
    keyed.par_sort_unstable();
    keyed.into_iter().map(|(_, i)| i).collect()
}

fn bounds(points: &[Vec3]) -> (Vec3, Vec3) {
    points.iter().fold(
        (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    )
}

/// Pair the i-th source with the i-th destination along Hilbert curves.
fn curve_matching(sources: &[Vec3], destinations: &[Vec3], shared_box: bool) -> Vec<u32> {
    let (slo, shi) = bounds(sources);
    let (dlo, dhi) = bounds(destinations);
    let (so, dord) = if shared_box {
        let (lo, hi) = (slo.min(dlo), shi.max(dhi));
        (
            hilbert_order(sources, lo, hi),
            hilbert_order(destinations, lo, hi),
        )
    } else {
        (
            hilbert_order(sources, slo, shi),
            hilbert_order(destinations, dlo, dhi),
        )
    };
    let mut result = vec![0u32; sources.len()];
    for (s, d) in so.iter().zip(&dord) {
        result[*s as usize] = *d;
    }
    result
}

fn total_cost(sources: &[Vec3], destinations: &[Vec3], m: &[u32]) -> f64 {
    sources
        .iter()
        .zip(m)
        .map(|(s, &d)| s.distance(destinations[d as usize]) as f64)
        .sum()
}

/// Sources per block of the local improvement: each block is improved by
/// pairwise swaps, independently of the others (so in parallel, yet
/// deterministically).
const BLOCK: usize = 48;

/// Improve a matching by 2-exchanges inside blocks of sources that are close
/// along a Hilbert curve; the blocks shift between passes so improvements
/// travel. Each swap strictly lowers the total distance.
fn refine(sources: &[Vec3], destinations: &[Vec3], m: &mut [u32], stop: &dyn Fn() -> bool) {
    let (lo, hi) = bounds(sources);
    let order = hilbert_order(sources, lo, hi);
    let src: Vec<Vec3> = order.iter().map(|&i| sources[i as usize]).collect();
    let mut dst: Vec<u32> = order.iter().map(|&i| m[i as usize]).collect();
    for pass in 0..4 {
        if stop() {
            return;
        }
        let offset = (pass * BLOCK / 3) % BLOCK;
        let split = offset.min(dst.len());
        let (head, tail) = dst.split_at_mut(split);
        let improve = |(s, d): (&[Vec3], &mut [u32])| improve_block(s, d, destinations);
        improve((&src[..head.len()], head));
        src[head.len()..]
            .par_chunks(BLOCK)
            .zip(tail.par_chunks_mut(BLOCK))
            .for_each(improve);
    }
    for (k, &i) in order.iter().enumerate() {
        m[i as usize] = dst[k];
    }
}

fn improve_block(src: &[Vec3], dst: &mut [u32], destinations: &[Vec3]) {
    // Each source's destination point and its distance, kept in step with
    // the swaps: the same f32 values the distances would be recomputed as,
    // so the same swaps, with half the square roots and no gathers.
    debug_assert!(src.len() <= BLOCK);
    let n = src.len().min(BLOCK);
    let mut at = [Vec3::ZERO; BLOCK];
    let mut cost = [0.0f32; BLOCK];
    for i in 0..n {
        at[i] = destinations[dst[i] as usize];
        cost[i] = src[i].distance(at[i]);
    }
    for _sweep in 0..2 {
        let mut changed = false;
        for i in 0..n {
            for j in i + 1..n {
                let now = cost[i] + cost[j];
                let (ci, cj) = (src[i].distance(at[j]), src[j].distance(at[i]));
                if ci + cj < now * (1.0 - 1e-6) {
                    dst.swap(i, j);
                    at.swap(i, j);
                    (cost[i], cost[j]) = (ci, cj);
                    changed = true;
                }
            }
        }
        if !changed {
            break;
        }
    }
}

/// Candidate destinations per source in the sparse auction.
const CANDIDATES: usize = 12;

/// A static kd-tree over points for k-nearest queries. Nodes split the
/// widest axis of their points, so flat (2D) sets stay efficient.
struct KdTree<'a> {
    points: &'a [Vec3],
    /// Bounding box of all points; seeds the incremental cell distance (an
    /// axis no node splits, as z of a flat set, still counts).
    lo: Vec3,
    hi: Vec3,
    /// Point indices, arranged so that every node's median sits mid-range.
    index: Vec<u32>,
    /// Split axis of the node whose median is at the same position.
    axis: Vec<u8>,
}

impl<'a> KdTree<'a> {
    fn new(points: &'a [Vec3]) -> Self {
        let mut index: Vec<u32> = (0..points.len() as u32).collect();
        let mut axis = vec![0u8; points.len()];
        Self::build(points, &mut index, &mut axis);
        let (lo, hi) = bounds(points);
        Self {
            points,
            lo,
            hi,
            index,
            axis,
        }
    }

    fn build(points: &[Vec3], index: &mut [u32], axes: &mut [u8]) {
        if index.len() <= 1 {
            return;
        }
        let (lo, hi) = index.iter().fold(
            (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)),
            |(lo, hi), &i| (lo.min(points[i as usize]), hi.max(points[i as usize])),
        );
        let e = hi - lo;
        let axis = if e.x >= e.y && e.x >= e.z {
            0
        } else if e.y >= e.z {
            1
        } else {
            2
        };
        let mid = index.len() / 2;
        index.select_nth_unstable_by(mid, |&a, &b| {
            points[a as usize][axis]
                .total_cmp(&points[b as usize][axis])
                .then(a.cmp(&b))
        });
        axes[mid] = axis as u8;
        let (left, right) = index.split_at_mut(mid);
        let (aleft, aright) = axes.split_at_mut(mid);
        Self::build(points, left, aleft);
        Self::build(points, &mut right[1..], &mut aright[1..]);
    }

    /// The `k` nearest points to `q`, nearest first (ties by index).
    fn nearest(&self, q: Vec3, k: usize, out: &mut Vec<(f32, u32)>) {
        out.clear();
        let off = (self.lo - q).max(Vec3::ZERO) + (q - self.hi).max(Vec3::ZERO);
        self.search(
            &self.index,
            &self.axis,
            q,
            k,
            off,
            off.length_squared(),
            out,
        );
        out.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    }

    /// Depth-first search; `off` holds the per-axis distance from `q` to the
    /// node's cell and `rd` its squared length (incremental distance), so a
    /// cell is skipped when it cannot hold a closer point.
    #[allow(clippy::too_many_arguments)]
    fn search(
        &self,
        index: &[u32],
        axes: &[u8],
        q: Vec3,
        k: usize,
        off: Vec3,
        rd: f32,
        best: &mut Vec<(f32, u32)>,
    ) {
        if index.is_empty() {
            return;
        }
        let worst = |best: &Vec<(f32, u32)>| {
            if best.len() < k {
                f32::MAX
            } else {
                best.iter().map(|b| b.0).fold(f32::MIN, f32::max)
            }
        };
        if rd >= worst(best) {
            return;
        }
        let mid = index.len() / 2;
        let i = index[mid];
        let p = self.points[i as usize];
        let d = p.distance_squared(q);
        if best.len() < k {
            best.push((d, i));
        } else if d < worst(best) {
            let w = best
                .iter()
                .enumerate()
                .max_by(|a, b| a.1 .0.total_cmp(&b.1 .0))
                .map(|(j, _)| j)
                .unwrap_or(0);
            best[w] = (d, i);
        }
        let axis = axes[mid] as usize;
        let delta = q[axis] - p[axis];
        let (near, far, near_axes, far_axes) = if delta < 0.0 {
            (
                &index[..mid],
                &index[mid + 1..],
                &axes[..mid],
                &axes[mid + 1..],
            )
        } else {
            (
                &index[mid + 1..],
                &index[..mid],
                &axes[mid + 1..],
                &axes[..mid],
            )
        };
        self.search(near, near_axes, q, k, off, rd, best);
        let mut far_off = off;
        far_off[axis] = delta;
        let far_rd = rd - off[axis] * off[axis] + delta * delta;
        self.search(far, far_axes, q, k, far_off, far_rd, best);
    }
}

/// Forward auction (Bertsekas) with ε-scaling on a sparse graph: each source
/// may take its [`CANDIDATES`] nearest destinations (found with the
/// destination set moved onto the sources' centroid, so far-apart sets keep
/// their structure) or its destination in `init`, which keeps a perfect
/// matching in the graph. Costs are true distances; the result is within
/// n·ε of the sparse graph's optimum. Sequential, hence deterministic.
/// Returns `None` when the bid budget runs out (a pathological price war)
/// or `stop` says so (asked every 65 536 bids).
fn auction(
    sources: &[Vec3],
    destinations: &[Vec3],
    init: &[u32],
    stop: &dyn Fn() -> bool,
) -> Option<Vec<u32>> {
    let n = sources.len();
    let centroid = |pts: &[Vec3]| {
        pts.iter().fold(glam::DVec3::ZERO, |a, p| a + p.as_dvec3()) / pts.len() as f64
    };
    let shift = (centroid(sources) - centroid(destinations)).as_vec3();
    let moved: Vec<Vec3> = destinations.iter().map(|d| *d + shift).collect();
    let tree = KdTree::new(&moved);
    // In chunks, asking `stop` between them: the search is most of the time.
    const CHUNK: usize = 1 << 14;
    let mut candidates: Vec<Vec<u32>> = Vec::with_capacity(n);
    for (s, i) in sources.chunks(CHUNK).zip(init.chunks(CHUNK)) {
        if stop() {
            return None;
        }
        candidates.par_extend(s.par_iter().zip(i.par_iter()).map_init(
            Vec::new,
            |buf, (s, &j0)| {
                tree.nearest(*s, CANDIDATES, buf);
                let mut c: Vec<u32> = buf.iter().map(|b| b.1).collect();
                if !c.contains(&j0) {
                    c.push(j0);
                }
                c
            },
        ));
    }
    let cost = |i: usize, j: u32| sources[i].distance(destinations[j as usize]) as f64;
    let mean = init
        .iter()
        .enumerate()
        .map(|(i, &j)| cost(i, j))
        .sum::<f64>()
        / n as f64;
    if mean <= 0.0 {
        return Some(init.to_vec());
    }
    const NONE: u32 = u32::MAX;
    let mut price = vec![0.0f64; n];
    let mut owner = vec![NONE; n];
    let mut assigned = vec![NONE; n];
    let mut eps = mean * 0.25;
    // Mean cost ends within final_eps of the sparse optimum (n·ε in total).
    let final_eps = mean * 1e-3;
    let mut budget: u64 = 60 * n as u64 + 10_000;
    loop {
        owner.fill(NONE);
        assigned.fill(NONE);
        let mut queue: std::collections::VecDeque<u32> = (0..n as u32).collect();
        while let Some(i) = queue.pop_front() {
            budget = budget.checked_sub(1)?;
            if budget % 65_536 == 0 && stop() {
                return None;
            }
            let (mut best, mut v1, mut v2) = (NONE, f64::MIN, f64::MIN);
            for &j in &candidates[i as usize] {
                let v = -cost(i as usize, j) - price[j as usize];
                if v > v1 {
                    v2 = v1;
                    v1 = v;
                    best = j;
                } else if v > v2 {
                    v2 = v;
                }
            }
            if v2 == f64::MIN {
                v2 = v1 - mean;
            }
            price[best as usize] += v1 - v2 + eps;
            let previous = owner[best as usize];
            if previous != NONE {
                assigned[previous as usize] = NONE;
                queue.push_back(previous);
            }
            owner[best as usize] = i;
            assigned[i as usize] = best;
        }
        if eps <= final_eps {
            break;
        }
        eps = (eps / 6.0).max(final_eps);
    }
    Some(assigned)
}

/// Largest matching handed to the auction; beyond it the Hilbert pairing
/// with local 2-exchanges is used alone (its cost stays O(n log n)).
const AUCTION_LIMIT: usize = 250_000;

/// A near-optimal matching: `result[j]` is the destination index given to
/// source `j`, aiming at the least total travel with few crossing paths.
/// Starts from the better of two Hilbert-curve pairings (each set in its own
/// box, which keeps the shapes' structure, or both in a shared box) improved
/// by blockwise 2-exchanges, then runs a sparse ε-scaling auction from there
/// and keeps whichever is cheaper. Deterministic for any thread count.
/// `sources` and `destinations` have equal length.
pub fn nearest(sources: &[Vec3], destinations: &[Vec3]) -> Vec<u32> {
    nearest_until(sources, destinations, &|| false).unwrap_or_default()
}

/// [`nearest`], given up (`None`) once `stop` says so: it is asked between
/// the phases and every 65 536 bids of the auction, so an interrupt is
/// honoured within milliseconds whatever the size.
pub fn nearest_until(
    sources: &[Vec3],
    destinations: &[Vec3],
    stop: &dyn Fn() -> bool,
) -> Option<Vec<u32>> {
    assert_eq!(sources.len(), destinations.len());
    if sources.is_empty() {
        return Some(Vec::new());
    }
    let own = curve_matching(sources, destinations, false);
    let shared = curve_matching(sources, destinations, true);
    let mut m =
        if total_cost(sources, destinations, &shared) < total_cost(sources, destinations, &own) {
            shared
        } else {
            own
        };
    if stop() {
        return None;
    }
    refine(sources, destinations, &mut m, stop);
    if sources.len() <= AUCTION_LIMIT && !stop() {
        if let Some(a) = auction(sources, destinations, &m, stop) {
            if total_cost(sources, destinations, &a) < total_cost(sources, destinations, &m) {
                m = a;
            }
        }
    }
    (!stop()).then_some(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn permutation_is_a_permutation() {
        let mut p = random_permutation(1000, 3, 5);
        p.sort_unstable();
        assert!(p.iter().enumerate().all(|(i, &j)| i as u32 == j));
    }

    #[test]
    fn fit_reuses_and_subsets() {
        let pts: Vec<Vec3> = (0..10).map(|i| Vec3::splat(i as f32)).collect();
        assert_eq!(fit_indices(pts.len(), 25, 1, 2).len(), 25);
        let sub = fit_indices(pts.len(), 4, 1, 2);
        assert_eq!(sub.len(), 4);
    }

    /// Mean travel of `nearest` against the exact optimum (Hungarian, from
    /// the pathfinding crate) on point sets where assignment matters.
    #[test]
    fn nearest_is_close_to_the_optimal_matching() {
        for (case, n) in [(0u64, 200usize), (1, 500), (2, 1000)] {
            let mut s = crate::rng::Stream::new(case, 0, 0, 0);
            // A blob beside a ring: overlapping, differently shaped sets.
            let src: Vec<Vec3> = (0..n)
                .map(|_| s.in_unit_ball() * 0.8 + Vec3::new(0.3, 0.0, 0.0))
                .collect();
            let dst: Vec<Vec3> = (0..n)
                .map(|_| {
                    let a = s.uniform() * std::f32::consts::TAU;
                    Vec3::new(a.cos(), a.sin(), 0.2 * s.uniform() - 0.1) * (1.0 + 0.2 * s.uniform())
                })
                .collect();
            check_against_optimal(n, case, &src, &dst);
        }
        // Nearly the same cloud, shuffled: the optimum is tiny, random is not.
        for (case, n) in [(3u64, 400usize), (4, 1000)] {
            let mut s = crate::rng::Stream::new(case, 0, 0, 0);
            let src: Vec<Vec3> = (0..n).map(|_| s.in_unit_ball()).collect();
            let perm = random_permutation(n, case, 1);
            let dst: Vec<Vec3> = perm
                .iter()
                .map(|&j| src[j as usize] + s.in_unit_ball() * 0.05)
                .collect();
            check_against_optimal(n, case, &src, &dst);
        }
    }

    fn check_against_optimal(n: usize, case: u64, src: &[Vec3], dst: &[Vec3]) {
        {
            let (src, dst) = (src.to_vec(), dst.to_vec());
            let m = nearest(&src, &dst);
            let mut seen = m.clone();
            seen.sort_unstable();
            assert!(
                seen.iter().enumerate().all(|(i, &j)| i as u32 == j),
                "not a permutation"
            );
            let ours = total_cost(&src, &dst, &m) / n as f64;
            let weights = pathfinding::matrix::Matrix::from_fn(n, n, |(i, j)| {
                (src[i].distance(dst[j]) as f64 * 1e6) as i64
            });
            let (total, _) = pathfinding::kuhn_munkres::kuhn_munkres_min(&weights);
            let optimal = total as f64 / 1e6 / n as f64;
            let perm = random_permutation(n, case, 9);
            let random = total_cost(&src, &dst, &perm) / n as f64;
            println!("n={n}: nearest {ours:.4} m, optimal {optimal:.4} m, random {random:.4} m");
            assert!(ours <= 1.3 * optimal, "n={n}: {ours} vs optimal {optimal}");
            assert!(ours < 0.7 * random, "n={n}: {ours} vs random {random}");
        }
    }

    #[test]
    fn nearest_beats_random_on_travel() {
        let src: Vec<Vec3> = (0..4096)
            .map(|i| Vec3::new((i % 64) as f32, (i / 64) as f32, 0.0))
            .collect();
        let dst: Vec<Vec3> = src
            .iter()
            .map(|p| *p * 1.1 + Vec3::new(3.0, 0.0, 0.0))
            .collect();
        let m = nearest(&src, &dst);
        let near: f32 = src
            .iter()
            .zip(&m)
            .map(|(s, &j)| s.distance(dst[j as usize]))
            .sum();
        let perm = random_permutation(src.len(), 1, 1);
        let rand: f32 = src
            .iter()
            .zip(&perm)
            .map(|(s, &j)| s.distance(dst[j as usize]))
            .sum();
        assert!(near * 4.0 < rand, "{near} vs {rand}");
    }
}
