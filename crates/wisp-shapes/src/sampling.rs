//! Sampling a [`Shape`]: uniform and blue-noise point sets, and the spacing
//! measures the blue-noise guarantee is stated in.
//!
//! **Ideal spacing.** For `n` points in a flat region of area `A` the ideal
//! spacing is that of a hexagonal packing, `d = sqrt(2A / (√3 n))`; in a solid
//! of volume `V` it is that of a face-centred cubic packing,
//! `d = (√2 V / n)^(1/3)`. Blue-noise sets from [`sample`] keep every pair of
//! points at least `0.6 d` apart (typically about `0.7 d`); independent
//! uniform points come much closer (their smallest gap shrinks like `d/√n`).
//!
//! **Blue noise** is dart throwing with a shrinking radius: uniform candidates
//! arrive in batches of `n/4` (generated in parallel, each a pure function of
//! (seed, index)); a candidate is kept when no kept point lies within `r`,
//! checked on a uniform grid (O(1) per candidate). `r` starts at `0.8 d`, just
//! above the density where random sequential packing jams, and shrinks by 3 %
//! whenever the last batch's acceptance rate would need more than ten further
//! batches to complete the set. The set typically completes at `r ≈ 0.67 d`
//! (six shrinks) after about twelve candidates per point. Candidates too close
//! to points of earlier batches are dropped in parallel, and only the
//! survivors go through the sequential pass, so the cost is O(n) with a small
//! sequential part: a few seconds for a million points on two cores.

use crate::{rng::Stream, Shape};
use glam::Vec3;
use rayon::prelude::*;

/// How sample points are distributed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Sampling {
    /// Independent points, uniform in area (flat shapes) or volume (solids): the paper's choice.
    #[default]
    Uniform,
    /// Poisson-disk-like points: uniform density, but no two closer than
    /// 0.6 × [`ideal_spacing`]. Letters look crisp instead of clumpy.
    BlueNoise,
}

/// The ideal spacing of `n` points in a region of `measure` (area when
/// `dimension` is 2, volume when it is 3), as defined in the module docs.
pub fn ideal_spacing(dimension: u8, measure: f32, n: usize) -> f32 {
    let n = n.max(1) as f64;
    let m = measure as f64;
    let d = if dimension == 2 {
        (2.0 * m / (3f64.sqrt() * n)).sqrt()
    } else {
        (std::f64::consts::SQRT_2 * m / n).cbrt()
    };
    d as f32
}

/// `n` points of `shape`, deterministic for `seed` whatever the thread count.
pub fn sample<S: Shape + ?Sized>(shape: &S, n: usize, seed: u64, sampling: Sampling) -> Vec<Vec3> {
    match sampling {
        Sampling::Uniform => uniform(shape, n, seed),
        Sampling::BlueNoise => blue_noise(shape, n, seed),
    }
}

fn uniform<S: Shape + ?Sized>(shape: &S, n: usize, seed: u64) -> Vec<Vec3> {
    (0..n as u64)
        .into_par_iter()
        .map(|i| shape.uniform_point(seed, i))
        .collect()
}

/// A uniform grid of point indices (linked lists through `next`), stored
/// sparsely: cells are grouped in blocks of up to 4×4×4 and a block's heads
/// are allocated when a point first lands in it. Surfaces and thin shapes in
/// large bounds thus cost memory only where they are, while lookups stay two
/// array reads.
struct Grid {
    origin: Vec3,
    inv_cell: f32,
    dims: [usize; 3],
    block: [usize; 3],
    bdims: [usize; 3],
    /// Per block: offset of its heads in `heads`, or NONE.
    block_of: Vec<u32>,
    heads: Vec<u32>,
    next: Vec<u32>,
}

const NONE: u32 = u32::MAX;

impl Grid {
    /// A grid over `[min, max]` with cells at least `cell` wide and at most
    /// `max_blocks` blocks (cells grow to respect the cap).
    fn new(min: Vec3, max: Vec3, mut cell: f32, max_blocks: usize) -> Grid {
        let ext = (max - min).max(Vec3::ZERO);
        loop {
            let dims =
                [0, 1, 2].map(|a| ((ext[a] / cell).floor() as usize).saturating_add(1).max(1));
            let block = dims.map(|d| d.min(4));
            let bdims = [0, 1, 2].map(|a| dims[a].div_ceil(block[a]));
            let total = bdims[0].saturating_mul(bdims[1]).saturating_mul(bdims[2]);
            if total <= max_blocks || !cell.is_finite() {
                return Grid {
                    origin: min,
                    inv_cell: 1.0 / cell,
                    dims,
                    block,
                    bdims,
                    block_of: vec![NONE; total],
                    heads: Vec::new(),
                    next: Vec::new(),
                };
            }
            cell *= 1.25;
        }
    }

    #[inline]
    fn coords(&self, p: Vec3) -> [usize; 3] {
        let q = (p - self.origin) * self.inv_cell;
        [
            (q.x.max(0.0) as usize).min(self.dims[0] - 1),
            (q.y.max(0.0) as usize).min(self.dims[1] - 1),
            (q.z.max(0.0) as usize).min(self.dims[2] - 1),
        ]
    }

    /// (block index, cell index within the block).
    #[inline(always)]
    fn locate(&self, c: [usize; 3]) -> (usize, usize) {
        let [bx, by, bz] = self.block;
        let b = ((c[2] / bz) * self.bdims[1] + c[1] / by) * self.bdims[0] + c[0] / bx;
        let l = ((c[2] % bz) * by + c[1] % by) * bx + c[0] % bx;
        (b, l)
    }

    #[inline(always)]
    fn head(&self, c: [usize; 3]) -> u32 {
        let (b, l) = self.locate(c);
        match self.block_of[b] {
            NONE => NONE,
            off => self.heads[off as usize + l],
        }
    }

    fn insert(&mut self, p: Vec3, id: u32) {
        let (b, l) = self.locate(self.coords(p));
        if self.block_of[b] == NONE {
            self.block_of[b] = self.heads.len() as u32;
            let size = self.block[0] * self.block[1] * self.block[2];
            self.heads.resize(self.heads.len() + size, NONE);
        }
        let slot = self.block_of[b] as usize + l;
        self.next.push(self.heads[slot]);
        self.heads[slot] = id;
    }

    /// Calls `f` for every point id in the 3×3×3 cells around `p`; stops when
    /// `f` returns false. The cell of `p` comes first: a conflicting point is
    /// most likely there, and most candidates late in sampling conflict.
    #[inline]
    fn neighbours(&self, p: Vec3, mut f: impl FnMut(u32) -> bool) -> bool {
        let c = self.coords(p);
        let mut walk = |cell: [usize; 3]| {
            let mut id = self.head(cell);
            while id != NONE {
                if !f(id) {
                    return false;
                }
                id = self.next[id as usize];
            }
            true
        };
        if !walk(c) {
            return false;
        }
        let lo = [
            c[0].saturating_sub(1),
            c[1].saturating_sub(1),
            c[2].saturating_sub(1),
        ];
        let hi = [
            (c[0] + 1).min(self.dims[0] - 1),
            (c[1] + 1).min(self.dims[1] - 1),
            (c[2] + 1).min(self.dims[2] - 1),
        ];
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    if [x, y, z] != c && !walk([x, y, z]) {
                        return false;
                    }
                }
            }
        }
        true
    }
}

/// Seed offset so blue-noise candidates are not the uniform set's first points.
const BLUE_NOISE_STREAM: u64 = 0xb10e_5e1e_c7ed_0001;

fn blue_noise<S: Shape + ?Sized>(shape: &S, n: usize, seed: u64) -> Vec<Vec3> {
    if n <= 1 {
        return uniform(shape, n, seed);
    }
    let d = ideal_spacing(shape.dimension(), shape.measure(), n);
    if !(d.is_finite() && d > 0.0) {
        return uniform(shape, n, seed);
    }
    let (min, max) = shape.bounds();
    let mut r = 0.8 * d;
    let mut grid = Grid::new(min, max, r, 2 * n + 4096);
    let mut kept: Vec<Vec3> = Vec::with_capacity(n);
    let batch = (n / 4).max(1024) as u64;
    let cand_seed = seed ^ BLUE_NOISE_STREAM;
    let mut first = 0u64;
    loop {
        let mut candidates: Vec<(u64, Vec3, bool)> = (first..first + batch)
            .into_par_iter()
            .map(|i| {
                let (p, test) = shape.proposal(cand_seed, i);
                (morton(grid.coords(p)), p, test)
            })
            .collect();
        // Visiting candidates in Morton order keeps grid lookups cache-local;
        // candidates are independent uniform draws, so the order carries no
        // bias in where they are, only in which of two close ones wins.
        candidates.par_sort_unstable_by_key(|c| c.0);
        first += batch;
        let r2 = r * r;
        let before = kept.len();
        // In parallel, drop candidates too close to points kept in earlier
        // batches (the set only grows, so they would be dropped anyway) and
        // those failing the inside test; the sequential pass then only checks
        // spacing against this batch. Same result as one sequential pass.
        let survivors: Vec<Vec3> = candidates
            .par_iter()
            .filter(|(_, c, test)| {
                grid.neighbours(*c, |id| kept[id as usize].distance_squared(*c) >= r2)
                    && (!test || shape.accepts_proposal(*c))
            })
            .map(|(_, c, _)| *c)
            .collect();
        for c in survivors {
            let free = grid.neighbours(c, |id| kept[id as usize].distance_squared(c) >= r2);
            if free {
                grid.insert(c, kept.len() as u32);
                kept.push(c);
                if kept.len() == n {
                    return kept;
                }
            }
        }
        // Shrink only when this radius would need more than SHRINK_AFTER further
        // batches at the current acceptance rate: packing close to jamming
        // first is what keeps the final radius large.
        let accepted = kept.len() - before;
        if accepted * SHRINK_AFTER < n - kept.len() {
            r *= 0.97;
        }
    }
}

/// Interleave the bits of cell coordinates (21 bits each): cells close in
/// space get close keys.
fn morton(c: [usize; 3]) -> u64 {
    fn spread(v: usize) -> u64 {
        let mut x = (v as u64) & 0x1f_ffff;
        x = (x | (x << 32)) & 0x1f_0000_0000_ffff;
        x = (x | (x << 16)) & 0x1f_0000_ff00_00ff;
        x = (x | (x << 8)) & 0x100f_00f0_0f00_f00f;
        x = (x | (x << 4)) & 0x10c3_0c30_c30c_30c3;
        x = (x | (x << 2)) & 0x1249_2492_4924_9249;
        x
    }
    spread(c[0]) | (spread(c[1]) << 1) | (spread(c[2]) << 2)
}

/// See [`blue_noise`]: batches allowed per radius before it shrinks.
const SHRINK_AFTER: usize = 10;

/// The smallest distance between two of `points` (∞ for fewer than two).
/// Grid-based, O(n) for evenly spread sets; used to check spacing.
pub fn min_pairwise_distance(points: &[Vec3]) -> f32 {
    if points.len() < 2 {
        return f32::INFINITY;
    }
    let (min, max) = points.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(a, b), p| (a.min(*p), b.max(*p)),
    );
    let ext = max - min;
    let nonflat: Vec<f32> = [ext.x, ext.y, ext.z]
        .into_iter()
        .filter(|e| *e > 0.0)
        .collect();
    if nonflat.is_empty() {
        return 0.0; // all points coincide
    }
    let vol: f32 = nonflat.iter().product();
    let mut cell = (vol / points.len() as f32).powf(1.0 / nonflat.len() as f32);
    loop {
        let mut grid = Grid::new(min, max, cell, 2 * points.len() + 4096);
        let mut best = f32::INFINITY;
        for (i, p) in points.iter().enumerate() {
            grid.neighbours(*p, |j| {
                best = best.min(points[j as usize].distance_squared(*p));
                true
            });
            grid.insert(*p, i as u32);
        }
        let best = best.sqrt();
        // Pairs in non-adjacent cells are at least one cell apart, so a gap
        // below the cell width is the true minimum.
        if best <= cell || cell >= ext.max_element() {
            return best;
        }
        cell *= 2.0;
    }
}

/// A point uniform in the unit ball drawn from `s`.
pub(crate) fn in_unit_ball(s: &mut Stream) -> glam::DVec3 {
    let z = 2.0 * s.uniform() - 1.0;
    let phi = std::f64::consts::TAU * s.uniform();
    let rho = (1.0 - z * z).max(0.0).sqrt();
    let r = s.uniform().cbrt();
    glam::DVec3::new(rho * phi.cos(), rho * phi.sin(), z) * r
}

/// Walker's alias table: draws index `i` with probability `w[i] / Σw` in O(1)
/// (one uniform picks a column, a second picks it or its alias), instead of a
/// binary search over cumulative weights that misses the cache on large meshes.
#[derive(Debug, Clone, Default)]
pub(crate) struct AliasTable {
    prob: Vec<f64>,
    alias: Vec<u32>,
}

impl AliasTable {
    /// The table for non-negative weights with a positive sum (Vose's construction).
    pub fn new(weights: &[f64]) -> AliasTable {
        let n = weights.len();
        let total: f64 = weights.iter().sum();
        let mut prob: Vec<f64> = weights.iter().map(|w| w * n as f64 / total).collect();
        let mut alias: Vec<u32> = (0..n as u32).collect();
        let (mut small, mut large): (Vec<usize>, Vec<usize>) = (0..n).partition(|&i| prob[i] < 1.0);
        while let (Some(s), Some(&l)) = (small.pop(), large.last()) {
            alias[s] = l as u32;
            prob[l] -= 1.0 - prob[s];
            if prob[l] < 1.0 {
                large.pop();
                small.push(l);
            }
        }
        // Leftovers are 1 up to rounding.
        for i in small.into_iter().chain(large) {
            prob[i] = 1.0;
        }
        AliasTable { prob, alias }
    }

    /// An index drawn from `s`.
    #[inline]
    pub fn draw(&self, s: &mut Stream) -> usize {
        let n = self.prob.len();
        let i = ((s.uniform() * n as f64) as usize).min(n - 1);
        if s.uniform() < self.prob[i] {
            i
        } else {
            self.alias[i] as usize
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alias_table_matches_weights() {
        let w = [1.0, 0.0, 3.0, 6.0];
        let t = AliasTable::new(&w);
        let mut counts = [0usize; 4];
        for i in 0..200_000 {
            counts[t.draw(&mut Stream::new(3, i))] += 1;
        }
        assert_eq!(counts[1], 0);
        for (c, w) in counts.iter().zip(w) {
            assert!(
                (*c as f64 / 200_000.0 - w / 10.0).abs() < 0.005,
                "{counts:?}"
            );
        }
    }
}
