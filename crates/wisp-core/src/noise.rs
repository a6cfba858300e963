//! Curl noise: the curl of a vector potential of three simplex-noise
//! fields. The curl of any smooth vector potential is divergence free, so
//! turbulence swirls particles instead of clumping them.
//!
//! Simplex noise (Perlin 2001, in Gustavson's formulation) sums over the 4
//! corners of the tetrahedron around a point instead of the 8 of a cube
//! cell, with a radial kernel `max(0, ½ - r²)⁴` whose derivatives are
//! continuous, so the force is too.
//!
//! Everything is written once over `W` lanes ([`animated_curl_lanes`]): the
//! step kernel evaluates 8 particles at a time, which the compiler turns into
//! AVX2 vectors, and [`animated_curl`] is the same code with one lane. Every
//! lane runs the same IEEE operations in the same order, so both give the
//! same bits.

use glam::Vec3;
use std::ops::{Add, BitXor, Mul, Neg, Shr, Sub};

/// The 12 cube-edge gradient directions of improved Perlin noise (as
/// Gustavson's simplex noise uses too); the padding to 16 repeats four of
/// them, as Perlin's reference does.
const GRADIENTS: [[i32; 3]; 16] = [
    [1, 1, 0],
    [-1, 1, 0],
    [1, -1, 0],
    [-1, -1, 0],
    [1, 0, 1],
    [-1, 0, 1],
    [1, 0, -1],
    [-1, 0, -1],
    [0, 1, 1],
    [0, -1, 1],
    [0, 1, -1],
    [0, -1, -1],
    [1, 1, 0],
    [-1, 1, 0],
    [0, -1, 1],
    [0, -1, -1],
];

/// One axis of [`GRADIENTS`] packed two bits an entry (component + 1), so a
/// lane finds its component with a shift instead of a table gather.
const fn pack_axis(axis: usize) -> u32 {
    let mut bits = 0u32;
    let mut i = 0;
    while i < 16 {
        bits |= ((GRADIENTS[i][axis] + 1) as u32) << (2 * i);
        i += 1;
    }
    bits
}
const PACKED: [u32; 3] = [pack_axis(0), pack_axis(1), pack_axis(2)];

/// `W` floats in lock step.
#[derive(Clone, Copy)]
struct F<const W: usize>([f32; W]);
/// `W` unsigned integers in lock step.
#[derive(Clone, Copy)]
struct U<const W: usize>([u32; W]);

impl<const W: usize> F<W> {
    #[inline(always)]
    fn splat(x: f32) -> Self {
        F([x; W])
    }
    #[inline(always)]
    fn map(self, f: impl Fn(f32) -> f32) -> Self {
        F(lanes(|j| f(self.0[j])))
    }
}

/// `[f(0), …, f(W-1)]` as a plain loop: `array::map` and `from_fn` go
/// through closures the compiler does not always inline, and then the
/// lanes are not vectorised (whether it does changes with unrelated code,
/// so this module uses neither).
#[inline(always)]
fn lanes<T: Copy + Default, const W: usize>(f: impl Fn(usize) -> T) -> [T; W] {
    let mut out = [T::default(); W];
    for (j, o) in out.iter_mut().enumerate() {
        *o = f(j);
    }
    out
}

macro_rules! lanewise {
    ($t:ident, $e:ty, $tr:ident, $m:ident, $op:expr) => {
        impl<const W: usize> $tr for $t<W> {
            type Output = Self;
            #[inline(always)]
            fn $m(self, rhs: Self) -> Self {
                let mut out = self.0;
                for j in 0..W {
                    out[j] = $op(self.0[j], rhs.0[j]);
                }
                $t(out)
            }
        }
        impl<const W: usize> $tr<$e> for $t<W> {
            type Output = Self;
            #[inline(always)]
            fn $m(self, rhs: $e) -> Self {
                self.$m($t([rhs; W]))
            }
        }
    };
}
lanewise!(F, f32, Add, add, |a: f32, b: f32| a + b);
lanewise!(F, f32, Sub, sub, |a: f32, b: f32| a - b);
lanewise!(F, f32, Mul, mul, |a: f32, b: f32| a * b);
lanewise!(U, u32, BitXor, bitxor, |a: u32, b: u32| a ^ b);
lanewise!(U, u32, Mul, mul, |a: u32, b: u32| a.wrapping_mul(b));
lanewise!(U, u32, Add, add, |a: u32, b: u32| a.wrapping_add(b));

impl<const W: usize> Neg for F<W> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.map(|x| -x)
    }
}

impl<const W: usize> Shr<u32> for U<W> {
    type Output = Self;
    #[inline(always)]
    fn shr(self, s: u32) -> Self {
        U(lanes(|j| self.0[j] >> s))
    }
}

impl<const W: usize> U<W> {
    /// Component `axis` of each lane's gradient, whose index (0..16) is
    /// `self >> shift & 15`.
    #[inline(always)]
    fn gradient(self, shift: u32, axis: usize) -> F<W> {
        F(lanes(|j| {
            let index = (self.0[j] >> shift) & 15;
            (((PACKED[axis] >> (index * 2)) & 3) as i32 - 1) as f32
        }))
    }
}

/// `floor(x)` as an integer and as a float, for |x| ≤ 2²² (the turbulence
/// wraps its domain to 2²⁰, and the simplex skew at most doubles that): adding 1.5·2²³ rounds to an integer, which
/// the sum's low mantissa bits then hold. Integer and float operations
/// only, so it vectorises (no saturating float-to-int conversion, and
/// baseline x86-64 has no rounding instruction).
#[inline(always)]
fn floor_both(x: f32) -> (i32, f32) {
    const MAGIC: f32 = 12_582_912.0; // 1.5 · 2²³
    let y = x + MAGIC;
    let rounded = y - MAGIC;
    let above = rounded > x;
    let i = (y.to_bits() as i32).wrapping_sub(MAGIC.to_bits() as i32) - above as i32;
    (i, rounded - if above { 1.0 } else { 0.0 })
}

/// The hash constants that mix a lattice coordinate in, per axis.
const AXIS_HASH: [u32; 3] = [0x8da6_b343, 0xd816_3841, 0xcb1a_b31f];

/// Skew and unskew factors of the 3D simplex lattice.
const F3: f32 = 1.0 / 3.0;
const G3: f32 = 1.0 / 6.0;

/// Brings the curl's RMS to that of the earlier cube-lattice noise
/// (about 1.72), so scenes' amplitudes keep their strength.
const CURL_SCALE: f32 = 30.9;

/// Simplex cells are smaller than cube cells: points are scaled by this
/// before the lattice so features keep the earlier cube noise's size at
/// the same frequency (the curl's correlation falls to ½ about 0.38
/// lattice units away, as it did).
const FEATURE_SCALE: f32 = 0.585;

/// The simplex around each lane's point, shared by every field evaluated
/// there: its 4 corners' hash terms, the offsets from them, and their
/// radial weights.
struct Simplex<const W: usize> {
    /// Per corner the lattice point's hash terms, xor-ed over the axes.
    hash: [U<W>; 4],
    /// Per corner the offset from it to the point, per axis.
    offset: [[F<W>; 3]; 4],
    /// Per corner `t⁴` and `8t³`, `t = max(0, ½ - |offset|²)`.
    t4: [F<W>; 4],
    t3x8: [F<W>; 4],
}

impl<const W: usize> Simplex<W> {
    #[inline(always)]
    fn new(p: [F<W>; 3]) -> Self {
        let zero = F::splat(0.0);
        // Skew into the cubic lattice, find the cell, unskew its origin.
        let skew = (p[0] + p[1] + p[2]) * F3;
        let mut cell = [U([0; W]); 3];
        let mut origin = [zero; 3];
        for axis in 0..3 {
            let q = p[axis] + skew;
            cell[axis] = U(lanes(|j| floor_both(q.0[j]).0 as u32));
            origin[axis] = F(lanes(|j| floor_both(q.0[j]).1));
        }
        let unskew = (origin[0] + origin[1] + origin[2]) * G3;
        let d0 = [
            p[0] - origin[0] + unskew,
            p[1] - origin[1] + unskew,
            p[2] - origin[2] + unskew,
        ];
        // Rank the offsets: an axis's rank is how many of the others it is
        // at least as large as (ties to the earlier axis); the simplex's
        // second corner steps along the largest, the third along the two
        // largest.
        // Counted in floats: float compares and selects vectorise, where
        // bool-to-integer conversions were scalarised.
        let ge = |a: F<W>, b: F<W>| F::<W>(lanes(|j| if a.0[j] >= b.0[j] { 1.0 } else { 0.0 }));
        let gt = |a: F<W>, b: F<W>| F::<W>(lanes(|j| if a.0[j] > b.0[j] { 1.0 } else { 0.0 }));
        let [x0, y0, z0] = d0;
        let rank = [
            ge(x0, y0) + ge(x0, z0),
            gt(y0, x0) + ge(y0, z0),
            gt(z0, x0) + gt(z0, y0),
        ];
        let mut hash = [U([0; W]); 4];
        let mut offset = [[zero; 3]; 4];
        let mut t4 = [zero; 4];
        let mut t3x8 = [zero; 4];
        for corner in 0..4 {
            let mut h = U([0; W]);
            let need = 3.0 - corner as f32;
            for axis in 0..3 {
                // The corner's step along this axis: 0 or 1.
                let r = rank[axis];
                let step = F(lanes(|j| if r.0[j] >= need { 1.0 } else { 0.0 }));
                let k = AXIS_HASH[axis];
                let stepped = U(lanes(|j| if r.0[j] >= need { k } else { 0 }));
                h = h ^ (cell[axis] * k + stepped);
                offset[corner][axis] = d0[axis] - step + G3 * corner as f32;
            }
            hash[corner] = h;
            let [dx, dy, dz] = offset[corner];
            let t = F::splat(0.5) - (dx * dx + dy * dy + dz * dz);
            let t = t.map(|t| if t > 0.0 { t } else { 0.0 });
            let t2 = t * t;
            t4[corner] = t2 * t2;
            t3x8[corner] = t2 * t * 8.0;
        }
        Simplex {
            hash,
            offset,
            t4,
            t3x8,
        }
    }

    /// The curl at the points of the potential (N₀, N₁, N₂) of field
    /// `seed`: `(∂y N₂ - ∂z N₁, ∂z N₀ - ∂x N₂, ∂x N₁ - ∂y N₀)`. One hash per
    /// corner picks all three corner gradients (bits 0-3, 4-7, 8-11); each
    /// N_k = Σ t⁴ (g · d) over the corners (d the offset), so
    /// ∂N_k/∂a = Σ t⁴ g_a - 8t³ (g · d) d_a, of which the curl needs two
    /// axes per potential.
    #[inline(always)]
    fn curl(&self, seed: u32) -> [F<W>; 3] {
        let s = seed.wrapping_mul(0x27d4_eb2d);
        let zero = F::splat(0.0);
        // d[k][axis] = ∂N_k/∂axis; the unused diagonal stays zero.
        let mut d = [[zero; 3]; 3];
        for corner in 0..4 {
            let h = finish_hash(self.hash[corner] ^ s);
            let [ox, oy, oz] = self.offset[corner];
            let (t4, t3x8) = (self.t4[corner], self.t3x8[corner]);
            for (k, dk) in d.iter_mut().enumerate() {
                let shift = 4 * k as u32;
                let g = [
                    h.gradient(shift, 0),
                    h.gradient(shift, 1),
                    h.gradient(shift, 2),
                ];
                let m = t3x8 * (g[0] * ox + g[1] * oy + g[2] * oz);
                for axis in 0..3 {
                    if axis != k {
                        dk[axis] = dk[axis] + (t4 * g[axis] - m * self.offset[corner][axis]);
                    }
                }
            }
        }
        [
            (d[2][1] - d[1][2]) * CURL_SCALE,
            (d[0][2] - d[2][0]) * CURL_SCALE,
            (d[1][0] - d[0][1]) * CURL_SCALE,
        ]
    }
}

/// The avalanche after the coordinates are mixed in.
#[inline(always)]
fn finish_hash<const W: usize>(mut h: U<W>) -> U<W> {
    h = h ^ (h >> 15);
    h = h * 0x2c1b_3c6d;
    h = h ^ (h >> 12);
    h = h * 0x297a_2d39;
    h ^ (h >> 15)
}

/// Curl noise animated in time, for `W` points at once (`p[axis][lane]`):
/// the potential blends smoothly between independent fields at integer
/// values of `tau` (tau = time × evolution). Both fields share the simplex
/// around each point. Divergence free by construction.
#[inline(always)]
pub fn animated_curl_lanes<const W: usize>(p: [[f32; W]; 3], tau: f32, seed: u32) -> [[f32; W]; 3] {
    let layer = tau.floor();
    let h = tau - layer;
    let base = seed.wrapping_add((layer as i64 as u32).wrapping_mul(0x9e37_79b1));
    let scaled = |x: [f32; W]| F(x) * FEATURE_SCALE;
    let cell = Simplex::new([scaled(p[0]), scaled(p[1]), scaled(p[2])]);
    let c0 = cell.curl(base);
    if h == 0.0 {
        return [c0[0].0, c0[1].0, c0[2].0];
    }
    let c1 = cell.curl(base.wrapping_add(0x9e37_79b1));
    let w = h * h * (3.0 - 2.0 * h);
    let blend = |k: usize| (c0[k] + (c1[k] - c0[k]) * w).0;
    [blend(0), blend(1), blend(2)]
}

/// [`animated_curl_lanes`] of one point.
#[inline(always)]
pub fn animated_curl(p: Vec3, tau: f32, seed: u32) -> Vec3 {
    let [x, y, z] = animated_curl_lanes([[p.x], [p.y], [p.z]], tau, seed);
    Vec3::new(x[0], y[0], z[0])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The static field `seed` (tau 0 selects it unblended).
    fn curl(p: Vec3, seed: u32) -> Vec3 {
        animated_curl(p, 0.0, seed)
    }

    #[test]
    fn packed_axes_are_the_gradient_table() {
        for (i, g) in GRADIENTS.iter().enumerate() {
            for (axis, &ga) in g.iter().enumerate() {
                let lane = U([i as u32]).gradient(0, axis).0[0];
                assert_eq!(lane, ga as f32, "gradient {i} axis {axis}");
            }
        }
    }

    #[test]
    fn curl_field_is_divergence_free() {
        let eps = 1e-3;
        for k in 0..50 {
            let p = Vec3::new(0.53 * k as f32, -0.29 * k as f32 + 2.0, 0.17 * k as f32);
            let mut div = 0.0;
            for axis in 0..3 {
                let mut e = Vec3::ZERO;
                e[axis] = eps;
                div += (curl(p + e, 4)[axis] - curl(p - e, 4)[axis]) / (2.0 * eps);
            }
            assert!(div.abs() < 5e-2, "divergence {div} at {p}");
        }
    }

    /// The potential behind [`curl`], written out independently after
    /// Gustavson: the simplex's corners by comparisons, per corner its
    /// kernel weight times its gradient's dot with the offset.
    fn potential(p: Vec3, seed: u32) -> Vec3 {
        // The lanes scale the point, then scale the curl taken in scaled
        // coordinates: in the point's own, the potential is this over
        // FEATURE_SCALE.
        let p = p * FEATURE_SCALE;
        let skew = (p.x + p.y + p.z) / 3.0;
        let c = (p + Vec3::splat(skew)).floor();
        let d0 = p - (c - Vec3::splat((c.x + c.y + c.z) / 6.0));
        let (x, y, z) = (d0.x, d0.y, d0.z);
        let (o1, o2) = if x >= y {
            if y >= z {
                ([1, 0, 0], [1, 1, 0])
            } else if x >= z {
                ([1, 0, 0], [1, 0, 1])
            } else {
                ([0, 0, 1], [1, 0, 1])
            }
        } else if y < z {
            ([0, 0, 1], [0, 1, 1])
        } else if x < z {
            ([0, 1, 0], [0, 1, 1])
        } else {
            ([0, 1, 0], [1, 1, 0])
        };
        let s = seed.wrapping_mul(0x27d4_eb2d);
        let mut out = Vec3::ZERO;
        for (corner, o) in [[0, 0, 0], o1, o2, [1, 1, 1]].into_iter().enumerate() {
            let mut h = 0u32;
            for axis in 0..3 {
                let l = c[axis] as i32 + o[axis];
                h ^= (l as u32).wrapping_mul(AXIS_HASH[axis]);
            }
            let h = finish_hash(U([h ^ s])).0[0];
            let d = d0 - Vec3::new(o[0] as f32, o[1] as f32, o[2] as f32)
                + Vec3::splat(corner as f32 / 6.0);
            let t = (0.5 - d.length_squared()).max(0.0);
            for k in 0..3 {
                let g = GRADIENTS[((h >> (4 * k)) & 15) as usize];
                let g = Vec3::new(g[0] as f32, g[1] as f32, g[2] as f32);
                out[k] += t.powi(4) * g.dot(d);
            }
        }
        out * (CURL_SCALE / FEATURE_SCALE)
    }

    #[test]
    fn curl_is_the_curl_of_its_potential() {
        let eps = 1e-3;
        for k in 0..50 {
            let p = Vec3::new(
                0.41 * k as f32 - 3.0,
                0.23 * k as f32,
                -0.31 * k as f32 + 1.0,
            );
            let d = |axis: usize| {
                let mut e = Vec3::ZERO;
                e[axis] = eps;
                (potential(p + e, 5) - potential(p - e, 5)) / (2.0 * eps)
            };
            let (dx, dy, dz) = (d(0), d(1), d(2));
            // curl N = (∂y N₂ - ∂z N₁, ∂z N₀ - ∂x N₂, ∂x N₁ - ∂y N₀)
            let fd = Vec3::new(dy.z - dz.y, dz.x - dx.z, dx.y - dy.x);
            let c = curl(p, 5);
            assert!(
                (fd - c).length() < 2e-2 * (1.0 + c.length()),
                "{k}: {fd} vs {c}"
            );
        }
        assert!(curl(Vec3::new(0.3, 0.7, 0.1), 5).length() > 1e-3);
    }

    /// Scenes' amplitudes were tuned for this strength: the RMS of one
    /// field's curl is about 1.72.
    #[test]
    fn curl_strength_is_calibrated() {
        let n = 20_000;
        let mut sum = 0.0f64;
        for j in 0..n {
            let t = j as f32;
            let p = Vec3::new(0.7548 * t % 97.0, 0.5698 * t % 89.0, 0.3314 * t % 83.0);
            sum += curl(p, 11).length_squared() as f64;
        }
        let rms = (sum / n as f64).sqrt();
        assert!((1.65..1.8).contains(&rms), "rms {rms}");
    }

    /// Scenes' frequencies were tuned for this feature size: the curl's
    /// correlation 0.3 lattice units away is about 0.66, as it was for the
    /// earlier cube noise.
    #[test]
    fn curl_feature_size_is_calibrated() {
        let (mut num, mut den) = (0.0f64, 0.0f64);
        for j in 0..20_000 {
            let t = j as f32;
            let p = Vec3::new(0.7548 * t % 97.0, 0.5698 * t % 89.0, 0.3314 * t % 83.0);
            let a = curl(p, 11);
            num += a.dot(curl(p + Vec3::new(0.3, 0.0, 0.0), 11)) as f64;
            den += a.length_squared() as f64;
        }
        let corr = num / den;
        assert!((0.6..0.72).contains(&corr), "correlation {corr}");
    }

    #[test]
    fn lanes_give_the_bits_of_one_point() {
        let point = |j: usize| {
            let x = j as f32 * 0.731 - 9.0;
            Vec3::new(x.sin() * 7.0, (1.3 * x).cos() * 3.0 - x, 0.37 * x)
        };
        for tau in [0.0, 0.25, 1.7, -3.2] {
            let p: [Vec3; 8] = std::array::from_fn(point);
            let lanes = animated_curl_lanes([0, 1, 2].map(|k| p.map(|q| q[k])), tau, 3);
            for (j, &q) in p.iter().enumerate() {
                let one = animated_curl(q, tau, 3);
                for k in 0..3 {
                    assert_eq!(lanes[k][j].to_bits(), one[k].to_bits(), "{j} {k} {tau}");
                }
            }
        }
    }

    #[test]
    fn floor_both_is_floor() {
        let mut xs = vec![
            -4_194_304.0f32,
            -4_194_303.5,
            -2.5,
            -2.0,
            -1e-7,
            -0.0,
            0.0,
            1e-7,
            0.5,
            1.0,
            1.5,
            3.999,
            1e6 + 0.5,
            4_194_303.5,
            4_194_304.0,
        ];
        xs.extend((0..2000).map(|k| (k as f32 * 0.618_034).sin() * 10f32.powi(k % 7) - 0.5));
        for x in xs {
            let (i, f) = floor_both(x);
            assert_eq!(i, x.floor() as i32, "{x}");
            assert_eq!(f, x.floor(), "{x}");
        }
    }

    #[test]
    fn animation_is_continuous_across_layers() {
        let p = Vec3::new(0.3, 0.4, 0.5);
        let a = animated_curl(p, 0.9999, 1);
        let b = animated_curl(p, 1.0001, 1);
        assert!((a - b).length() < 1e-2);
    }
}
