//! Gradient noise with analytic derivatives, and the curl-noise velocity
//! field built from it. The curl of any smooth vector potential is
//! divergence free, so turbulence swirls particles instead of clumping them.

use glam::Vec3;

/// The 12 cube-edge gradient directions of improved Perlin noise.
const GRADIENTS: [Vec3; 16] = [
    Vec3::new(1.0, 1.0, 0.0),
    Vec3::new(-1.0, 1.0, 0.0),
    Vec3::new(1.0, -1.0, 0.0),
    Vec3::new(-1.0, -1.0, 0.0),
    Vec3::new(1.0, 0.0, 1.0),
    Vec3::new(-1.0, 0.0, 1.0),
    Vec3::new(1.0, 0.0, -1.0),
    Vec3::new(-1.0, 0.0, -1.0),
    Vec3::new(0.0, 1.0, 1.0),
    Vec3::new(0.0, -1.0, 1.0),
    Vec3::new(0.0, 1.0, -1.0),
    Vec3::new(0.0, -1.0, -1.0),
    // Padding to 16 repeats four directions, as Perlin's reference does.
    Vec3::new(1.0, 1.0, 0.0),
    Vec3::new(-1.0, 1.0, 0.0),
    Vec3::new(0.0, -1.0, 1.0),
    Vec3::new(0.0, -1.0, -1.0),
];

#[inline]
fn lattice_hash(x: i32, y: i32, z: i32, seed: u32) -> u32 {
    let mut h = seed.wrapping_mul(0x27d4_eb2d);
    h ^= (x as u32).wrapping_mul(0x8da6_b343);
    h ^= (y as u32).wrapping_mul(0xd816_3841);
    h ^= (z as u32).wrapping_mul(0xcb1a_b31f);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2c1b_3c6d);
    h ^= h >> 12;
    h = h.wrapping_mul(0x297a_2d39);
    h ^ (h >> 15)
}

#[inline]
fn grad(x: i32, y: i32, z: i32, seed: u32) -> Vec3 {
    GRADIENTS[(lattice_hash(x, y, z, seed) & 15) as usize]
}

/// Gradient noise at `p` and its gradient, for the field selected by `seed`.
/// Values lie roughly in [-1, 1].
#[inline]
pub fn gradient_noise(p: Vec3, seed: u32) -> (f32, Vec3) {
    let i = p.floor();
    let f = p - i;
    let (ix, iy, iz) = (i.x as i32, i.y as i32, i.z as i32);
    // Quintic fade and its derivative.
    let u = f * f * f * (f * (f * 6.0 - 15.0) + 10.0);
    let du = 30.0 * f * f * (f * (f - 2.0) + 1.0);

    let ga = grad(ix, iy, iz, seed);
    let gb = grad(ix.wrapping_add(1), iy, iz, seed);
    let gc = grad(ix, iy.wrapping_add(1), iz, seed);
    let gd = grad(ix.wrapping_add(1), iy.wrapping_add(1), iz, seed);
    let ge = grad(ix, iy, iz.wrapping_add(1), seed);
    let gf = grad(ix.wrapping_add(1), iy, iz.wrapping_add(1), seed);
    let gg = grad(ix, iy.wrapping_add(1), iz.wrapping_add(1), seed);
    let gh = grad(
        ix.wrapping_add(1),
        iy.wrapping_add(1),
        iz.wrapping_add(1),
        seed,
    );

    let va = ga.dot(f);
    let vb = gb.dot(f - Vec3::new(1.0, 0.0, 0.0));
    let vc = gc.dot(f - Vec3::new(0.0, 1.0, 0.0));
    let vd = gd.dot(f - Vec3::new(1.0, 1.0, 0.0));
    let ve = ge.dot(f - Vec3::new(0.0, 0.0, 1.0));
    let vf = gf.dot(f - Vec3::new(1.0, 0.0, 1.0));
    let vg = gg.dot(f - Vec3::new(0.0, 1.0, 1.0));
    let vh = gh.dot(f - Vec3::new(1.0, 1.0, 1.0));

    let k1 = vb - va;
    let k2 = vc - va;
    let k3 = ve - va;
    let k4 = va - vb - vc + vd;
    let k5 = va - vc - ve + vg;
    let k6 = va - vb - ve + vf;
    let k7 = -va + vb + vc - vd + ve - vf - vg + vh;

    let value = va
        + k1 * u.x
        + k2 * u.y
        + k3 * u.z
        + k4 * u.x * u.y
        + k5 * u.y * u.z
        + k6 * u.z * u.x
        + k7 * u.x * u.y * u.z;

    let g = ga
        + u.x * (gb - ga)
        + u.y * (gc - ga)
        + u.z * (ge - ga)
        + u.x * u.y * (ga - gb - gc + gd)
        + u.y * u.z * (ga - gc - ge + gg)
        + u.z * u.x * (ga - gb - ge + gf)
        + u.x * u.y * u.z * (-ga + gb + gc - gd + ge - gf - gg + gh);
    let d = du
        * Vec3::new(
            k1 + k4 * u.y + k6 * u.z + k7 * u.y * u.z,
            k2 + k5 * u.z + k4 * u.x + k7 * u.z * u.x,
            k3 + k6 * u.x + k5 * u.y + k7 * u.x * u.y,
        );
    (value, g + d)
}

/// `floor` as an integer without a libm call (baseline x86-64 has no
/// rounding instruction): exact for |x| < 2³¹, saturating beyond.
#[inline(always)]
fn floor_i32(x: f32) -> i32 {
    let i = x as i32;
    i - ((i as f32) > x) as i32
}

/// The lattice cell around a point, shared by every field evaluated there.
#[derive(Clone, Copy)]
struct Cell {
    /// Per axis the hash terms of the cell's two corner coordinates.
    hx: [u32; 2],
    hy: [u32; 2],
    hz: [u32; 2],
    /// Position inside the cell, the quintic fade and its derivative.
    f: Vec3,
    u: Vec3,
    du: Vec3,
}

impl Cell {
    #[inline(always)]
    fn new(p: Vec3) -> Cell {
        let (ix, iy, iz) = (floor_i32(p.x), floor_i32(p.y), floor_i32(p.z));
        let f = p - Vec3::new(ix as f32, iy as f32, iz as f32);
        let term = |i: i32, k: u32| {
            [
                (i as u32).wrapping_mul(k),
                (i.wrapping_add(1) as u32).wrapping_mul(k),
            ]
        };
        Cell {
            hx: term(ix, 0x8da6_b343),
            hy: term(iy, 0xd816_3841),
            hz: term(iz, 0xcb1a_b31f),
            f,
            u: f * f * f * (f * (f * 6.0 - 15.0) + 10.0),
            du: 30.0 * f * f * (f * (f - 2.0) + 1.0),
        }
    }

    /// The gradients of the three potential components (N₀, N₁, N₂) of the
    /// field `seed` at the cell's point. One hash per corner picks all
    /// three corner gradients (bits 0-3, 4-7, 8-11).
    #[inline(always)]
    fn gradients(&self, seed: u32) -> [Vec3; 3] {
        let s = seed.wrapping_mul(0x27d4_eb2d);
        let mut g = [[Vec3::ZERO; 8]; 3];
        for corner in 0..8 {
            let (a, b, c) = (corner & 1, (corner >> 1) & 1, corner >> 2);
            let h = finish_hash(s ^ self.hx[a] ^ self.hy[b] ^ self.hz[c]);
            g[0][corner] = GRADIENTS[(h & 15) as usize];
            g[1][corner] = GRADIENTS[((h >> 4) & 15) as usize];
            g[2][corner] = GRADIENTS[((h >> 8) & 15) as usize];
        }
        [
            self.gradient(&g[0]),
            self.gradient(&g[1]),
            self.gradient(&g[2]),
        ]
    }

    /// The gradient of the noise with corner gradients `g` (corner index
    /// bits: x, y, z), as in [`gradient_noise`].
    #[inline(always)]
    fn gradient(&self, g: &[Vec3; 8]) -> Vec3 {
        let (f, u, du) = (self.f, self.u, self.du);
        let [ga, gb, gc, gd, ge, gf, gg, gh] = *g;
        let va = ga.dot(f);
        let vb = gb.dot(f - Vec3::X);
        let vc = gc.dot(f - Vec3::Y);
        let vd = gd.dot(f - Vec3::new(1.0, 1.0, 0.0));
        let ve = ge.dot(f - Vec3::Z);
        let vf = gf.dot(f - Vec3::new(1.0, 0.0, 1.0));
        let vg = gg.dot(f - Vec3::new(0.0, 1.0, 1.0));
        let vh = gh.dot(f - Vec3::ONE);
        let k1 = vb - va;
        let k2 = vc - va;
        let k3 = ve - va;
        let k4 = va - vb - vc + vd;
        let k5 = va - vc - ve + vg;
        let k6 = va - vb - ve + vf;
        let k7 = -va + vb + vc - vd + ve - vf - vg + vh;
        let grad = ga
            + u.x * (gb - ga)
            + u.y * (gc - ga)
            + u.z * (ge - ga)
            + u.x * u.y * (ga - gb - gc + gd)
            + u.y * u.z * (ga - gc - ge + gg)
            + u.z * u.x * (ga - gb - ge + gf)
            + u.x * u.y * u.z * (-ga + gb + gc - gd + ge - gf - gg + gh);
        grad + du
            * Vec3::new(
                k1 + k4 * u.y + k6 * u.z + k7 * u.y * u.z,
                k2 + k5 * u.z + k4 * u.x + k7 * u.z * u.x,
                k3 + k6 * u.x + k5 * u.y + k7 * u.x * u.y,
            )
    }
}

/// The avalanche of [`lattice_hash`] after the coordinates are mixed in.
#[inline(always)]
fn finish_hash(mut h: u32) -> u32 {
    h ^= h >> 15;
    h = h.wrapping_mul(0x2c1b_3c6d);
    h ^= h >> 12;
    h = h.wrapping_mul(0x297a_2d39);
    h ^ (h >> 15)
}

#[inline(always)]
fn curl_of(d: [Vec3; 3]) -> Vec3 {
    let [d0, d1, d2] = d;
    Vec3::new(d2.y - d1.z, d0.z - d2.x, d1.x - d0.y)
}

/// Curl of the vector potential (N₀, N₁, N₂) at `p`, three gradient noise
/// fields selected by `seed` (their corner gradients drawn from one hash).
/// Divergence free by construction.
#[inline]
pub fn curl(p: Vec3, seed: u32) -> Vec3 {
    curl_of(Cell::new(p).gradients(seed))
}

/// Curl noise animated in time: the potential blends smoothly between
/// independent fields at integer values of `tau` (tau = time × evolution).
/// Both fields share the lattice cell of `p`.
#[inline]
pub fn animated_curl(p: Vec3, tau: f32, seed: u32) -> Vec3 {
    let layer = tau.floor();
    let h = tau - layer;
    let base = seed.wrapping_add((layer as i64 as u32).wrapping_mul(0x9e37_79b1));
    let cell = Cell::new(p);
    let c0 = curl_of(cell.gradients(base));
    if h == 0.0 {
        return c0;
    }
    let c1 = curl_of(cell.gradients(base.wrapping_add(0x9e37_79b1)));
    let w = h * h * (3.0 - 2.0 * h);
    c0 + (c1 - c0) * w
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn analytic_gradient_matches_finite_differences() {
        let eps = 1e-3;
        for k in 0..50 {
            let p = Vec3::new(
                0.37 * k as f32,
                1.3 - 0.11 * k as f32,
                0.07 * (k * k) as f32,
            );
            let (_, g) = gradient_noise(p, 9);
            for axis in 0..3 {
                let mut e = Vec3::ZERO;
                e[axis] = eps;
                let fd = (gradient_noise(p + e, 9).0 - gradient_noise(p - e, 9).0) / (2.0 * eps);
                assert!(
                    (fd - g[axis]).abs() < 2e-2,
                    "{k} {axis}: {fd} vs {}",
                    g[axis]
                );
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

    /// The potential behind [`curl`], from `gradient_noise` with the same
    /// corner gradients: the curl must be its finite-difference curl.
    fn potential(p: Vec3, seed: u32) -> Vec3 {
        let i = p.floor();
        let f = p - i;
        let cell = Cell::new(p);
        let s = seed.wrapping_mul(0x27d4_eb2d);
        let mut out = Vec3::ZERO;
        for k in 0..3 {
            let mut value = 0.0;
            for corner in 0..8usize {
                let (a, b, c) = (corner & 1, (corner >> 1) & 1, corner >> 2);
                let h = finish_hash(s ^ cell.hx[a] ^ cell.hy[b] ^ cell.hz[c]);
                let g = GRADIENTS[((h >> (4 * k)) & 15) as usize];
                let offset = Vec3::new(a as f32, b as f32, c as f32);
                let w = |t: f32| t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
                let wx = if a == 1 { w(f.x) } else { 1.0 - w(f.x) };
                let wy = if b == 1 { w(f.y) } else { 1.0 - w(f.y) };
                let wz = if c == 1 { w(f.z) } else { 1.0 - w(f.z) };
                value += wx * wy * wz * g.dot(f - offset);
            }
            out[k] = value;
        }
        out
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

    #[test]
    fn floor_i32_is_floor() {
        for x in [
            -2.5f32,
            -2.0,
            -1e-7,
            -0.0,
            0.0,
            1e-7,
            0.5,
            1.0,
            3.999,
            1e6 + 0.5,
        ] {
            assert_eq!(floor_i32(x), x.floor() as i32, "{x}");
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
