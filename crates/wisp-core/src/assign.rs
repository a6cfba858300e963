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

/// `m` destinations from `points`, chosen as [`fit_indices`] does.
pub fn fit_destinations(points: &[Vec3], m: usize, seed: u64, purpose: u64) -> Vec<Vec3> {
    fit_indices(points.len(), m, seed, purpose)
        .into_iter()
        .map(|j| points[j as usize])
        .collect()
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

/// A near-optimal matching: `result[j]` is the destination index given to
/// source `j`. Both sets are normalised to their own bounding boxes and
/// ordered along one Hilbert curve, so neighbours go to neighbours and paths
/// rarely cross. O(n log n). `sources` and `destinations` have equal length.
pub fn nearest(sources: &[Vec3], destinations: &[Vec3]) -> Vec<u32> {
    assert_eq!(sources.len(), destinations.len());
    let bounds = |pts: &[Vec3]| {
        pts.iter().fold(
            (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        )
    };
    let (slo, shi) = bounds(sources);
    let (dlo, dhi) = bounds(destinations);
    let so = hilbert_order(sources, slo, shi);
    let dord = hilbert_order(destinations, dlo, dhi);
    let mut result = vec![0u32; sources.len()];
    for (s, d) in so.iter().zip(&dord) {
        result[*s as usize] = *d;
    }
    result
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
        assert_eq!(fit_destinations(&pts, 25, 1, 2).len(), 25);
        let sub = fit_destinations(&pts, 4, 1, 2);
        assert_eq!(sub.len(), 4);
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
