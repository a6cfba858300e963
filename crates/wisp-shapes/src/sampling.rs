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
//! batches to complete the set. The set typically completes at
//! `r ≈ 0.65–0.68 d` after about ten candidates per point, so the cost is O(n)
//! (about a second or two for a million points on two cores).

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

/// A uniform grid of point indices (linked lists through `next`).
struct Grid {
    origin: Vec3,
    inv_cell: f32,
    dims: [usize; 3],
    head: Vec<u32>,
    next: Vec<u32>,
}

const NONE: u32 = u32::MAX;

impl Grid {
    /// A grid over `[min, max]` with cells at least `cell` wide and at most
    /// `max_cells` cells (cells grow to respect the cap).
    fn new(min: Vec3, max: Vec3, mut cell: f32, max_cells: usize) -> Grid {
        let ext = (max - min).max(Vec3::ZERO);
        let dims = loop {
            let d = [0, 1, 2].map(|a| ((ext[a] / cell).floor() as usize).saturating_add(1).max(1));
            let total = d[0].saturating_mul(d[1]).saturating_mul(d[2]);
            if total <= max_cells || !cell.is_finite() {
                break d;
            }
            cell *= 1.25;
        };
        Grid {
            origin: min,
            inv_cell: 1.0 / cell,
            dims,
            head: vec![NONE; dims[0] * dims[1] * dims[2]],
            next: Vec::new(),
        }
    }

    #[inline]
    fn coords(&self, p: Vec3) -> [usize; 3] {
        let q = (p - self.origin) * self.inv_cell;
        [0, 1, 2].map(|a| (q[a].max(0.0) as usize).min(self.dims[a] - 1))
    }

    #[inline]
    fn cell_index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }

    fn insert(&mut self, p: Vec3, id: u32) {
        let ci = self.cell_index(self.coords(p));
        self.next.push(self.head[ci]);
        self.head[ci] = id;
    }

    /// Calls `f` for every point id in the 3×3×3 cells around `p`; stops when `f` returns false.
    #[inline]
    fn neighbours(&self, p: Vec3, mut f: impl FnMut(u32) -> bool) -> bool {
        let c = self.coords(p);
        let lo = c.map(|v| v.saturating_sub(1));
        let hi = [0, 1, 2].map(|a| (c[a] + 1).min(self.dims[a] - 1));
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    let mut id = self.head[self.cell_index([x, y, z])];
                    while id != NONE {
                        if !f(id) {
                            return false;
                        }
                        id = self.next[id as usize];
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
    let mut grid = Grid::new(min, max, r, 4 * n + 4096);
    let mut kept: Vec<Vec3> = Vec::with_capacity(n);
    let batch = (n / 4).max(1024) as u64;
    let cand_seed = seed ^ BLUE_NOISE_STREAM;
    let mut first = 0u64;
    loop {
        let mut candidates: Vec<(u64, Vec3)> = (first..first + batch)
            .into_par_iter()
            .map(|i| {
                let p = shape.uniform_point(cand_seed, i);
                (morton(grid.coords(p)), p)
            })
            .collect();
        // Visiting candidates in Morton order keeps grid lookups cache-local;
        // candidates are independent uniform draws, so the order carries no
        // bias in where they are, only in which of two close ones wins.
        candidates.par_sort_by_key(|c| c.0);
        first += batch;
        let r2 = r * r;
        let before = kept.len();
        for (_, c) in candidates {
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
        let mut grid = Grid::new(min, max, cell, 4 * points.len() + 4096);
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
