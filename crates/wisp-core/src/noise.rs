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

/// Curl of the vector potential (N₀, N₁, N₂) at `p`, three independent noise
/// fields derived from `seed`. Divergence free by construction.
#[inline]
pub fn curl(p: Vec3, seed: u32) -> Vec3 {
    let (_, d0) = gradient_noise(p, seed.wrapping_mul(3));
    let (_, d1) = gradient_noise(p, seed.wrapping_mul(3).wrapping_add(1));
    let (_, d2) = gradient_noise(p, seed.wrapping_mul(3).wrapping_add(2));
    Vec3::new(d2.y - d1.z, d0.z - d2.x, d1.x - d0.y)
}

/// Curl noise animated in time: the potential blends smoothly between
/// independent fields at integer values of `tau` (tau = time × evolution).
#[inline]
pub fn animated_curl(p: Vec3, tau: f32, seed: u32) -> Vec3 {
    let layer = tau.floor();
    let h = tau - layer;
    let base = seed.wrapping_add((layer as i64 as u32).wrapping_mul(0x9e37_79b1));
    let c0 = curl(p, base);
    if h == 0.0 {
        return c0;
    }
    let c1 = curl(p, base.wrapping_add(0x9e37_79b1));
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

    #[test]
    fn animation_is_continuous_across_layers() {
        let p = Vec3::new(0.3, 0.4, 0.5);
        let a = animated_curl(p, 0.9999, 1);
        let b = animated_curl(p, 1.0001, 1);
        assert!((a - b).length() < 1e-2);
    }
}
