//! The generalized winding number (Jacobson, Kavan and Sorkine-Hornung,
//! "Robust inside-outside segmentation using generalized winding numbers",
//! 2013): `w(q)` = the signed solid angle of the triangles seen from `q`,
//! over 4π. 1 inside a closed outward mesh, 0 outside, and a smooth,
//! harmonic blend across the holes of an open one, so `w ≥ ½` is a robust
//! inside test for meshes that are not watertight.
//!
//! Fast with the mesh's BVH: a node far from `q` (farther than
//! [`BETA`] times its radius) contributes by its second-order far-field
//! expansion (Barill, Dickson, Schmidt, Levin and Jacobson, "Fast winding
//! numbers for soups and clouds", 2018), its Taylor series to third order:
//! the dipole term `∇G(r)·N`, the first moments `M = Σ (cₜ − p̃) ⊗ Aₜ` and
//! the second moments `C = Σ ∫ (x − p̃)(x − p̃)ᵀ dA ⊗ n̂ₜ`, each exact for
//! flat triangles; near nodes are opened down to exact per-triangle solid
//! angles (Van Oosterom and Strackee's formula).

use crate::bvh::{Bvh, NodeKind};
use glam::{DMat3, DVec3};

/// A node is far when `q` is farther from its centre than `BETA` times its
/// radius. Barill et al.'s choice: errors well below 10⁻² at 2.
const BETA: f64 = 2.0;

const INV_4PI: f64 = 1.0 / (4.0 * std::f64::consts::PI);

/// What a BVH node's triangles look like from afar.
#[derive(Debug, Clone, Copy)]
struct Far {
    /// Area-weighted centroid p̃.
    center: DVec3,
    /// Every vertex of the node is within this distance of `center`.
    radius: f64,
    /// Σ area vectors Aₜ (½ (b − a) × (c − a)).
    normal: DVec3,
    /// Σ (cₜ − p̃) ⊗ Aₜ, entry (i, j) = (cₜ − p̃)ᵢ Aₜⱼ.
    moment: DMat3,
    /// `second[i]` = Σ n̂ₜᵢ ∫ₜ (x − p̃)(x − p̃)ᵀ dA (symmetric).
    second: [DMat3; 3],
    /// Σ areas (weights the centroids when nodes merge).
    area: f64,
}

/// The far-field data of every node of a mesh's BVH.
#[derive(Debug, Clone)]
pub(crate) struct Winding {
    far: Vec<Far>,
}

fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

/// The far-field data of one leaf's triangles.
fn leaf(tris: &[[DVec3; 3]], ids: &[u32]) -> Far {
    let mut area = 0.0;
    let mut weighted = DVec3::ZERO;
    let mut normal = DVec3::ZERO;
    let mut mean = DVec3::ZERO;
    for &id in ids {
        let [a, b, c] = tris[id as usize];
        let av = 0.5 * (b - a).cross(c - a);
        let centroid = (a + b + c) / 3.0;
        area += av.length();
        weighted += av.length() * centroid;
        normal += av;
        mean += centroid;
    }
    let center = if area > 0.0 {
        weighted / area
    } else {
        mean / ids.len().max(1) as f64
    };
    let mut moment = DMat3::ZERO;
    let mut second = [DMat3::ZERO; 3];
    let mut radius: f64 = 0.0;
    for &id in ids {
        let [a, b, c] = tris[id as usize];
        let av = 0.5 * (b - a).cross(c - a);
        moment += outer((a + b + c) / 3.0 - center, av);
        let y = [a, b, c].map(|v| v - center);
        let sum = y[0] + y[1] + y[2];
        // ∫ y yᵀ dA = area/12 (Σ yₖ yₖᵀ + (Σ yₖ)(Σ yₖ)ᵀ) (edge-midpoint
        // quadrature, exact for quadratics); area · n̂ᵢ is the area vector's Aᵢ.
        let s = outer(y[0], y[0]) + outer(y[1], y[1]) + outer(y[2], y[2]) + outer(sum, sum);
        for (i, m) in second.iter_mut().enumerate() {
            *m += s * (av[i] / 12.0);
        }
        for v in y {
            radius = radius.max(v.length());
        }
    }
    Far {
        center,
        radius,
        normal,
        moment,
        second,
        area,
    }
}

/// Two children's far-field data as their parent's, re-centred.
fn merge(l: &Far, r: &Far) -> Far {
    let area = l.area + r.area;
    let center = if area > 0.0 {
        (l.center * l.area + r.center * r.area) / area
    } else {
        (l.center + r.center) * 0.5
    };
    let moment = l.moment
        + outer(l.center - center, l.normal)
        + r.moment
        + outer(r.center - center, r.normal);
    // ∫ (δ + e)(δ + e)ᵀ nᵢ = Cᵢ + e ⊗ Mᵢ + Mᵢ ⊗ e + e eᵀ Nᵢ, with Mᵢ the
    // column i of the moment (entry k = ∫ δₖ nᵢ).
    let mut second = [DMat3::ZERO; 3];
    for (i, out) in second.iter_mut().enumerate() {
        for f in [l, r] {
            let e = f.center - center;
            let mi = f.moment.col(i);
            *out += f.second[i] + outer(e, mi) + outer(mi, e) + outer(e, e) * f.normal[i];
        }
    }
    let radius = (l.center.distance(center) + l.radius).max(r.center.distance(center) + r.radius);
    Far {
        center,
        radius,
        normal: l.normal + r.normal,
        moment,
        second,
        area,
    }
}

/// The solid angle of triangle (a, b, c) seen from `q`, over 4π: positive
/// when `q` is behind it (its vertices run counter-clockwise seen from the
/// side its normal points to).
pub(crate) fn triangle_winding(q: DVec3, [a, b, c]: [DVec3; 3]) -> f64 {
    let (a, b, c) = (a - q, b - q, c - q);
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let num = a.dot(b.cross(c));
    let den = la * lb * lc + a.dot(b) * lc + a.dot(c) * lb + b.dot(c) * la;
    // Ω = 2 atan2(num, den); w = Ω / 4π.
    num.atan2(den) * (0.5 / std::f64::consts::PI)
}

impl Winding {
    /// The far-field data of `bvh`, built over `tris`.
    pub(crate) fn new(bvh: &Bvh, tris: &[[DVec3; 3]]) -> Winding {
        let n = bvh.node_count();
        let empty = Far {
            center: DVec3::ZERO,
            radius: 0.0,
            normal: DVec3::ZERO,
            moment: DMat3::ZERO,
            second: [DMat3::ZERO; 3],
            area: 0.0,
        };
        let mut far = vec![empty; n];
        // Children have larger indices than their parents: sweep backwards.
        for i in (0..n).rev() {
            far[i] = match bvh.node(i as u32) {
                NodeKind::Leaf(ids) => leaf(tris, ids),
                NodeKind::Inner([l, r]) => merge(&far[l as usize], &far[r as usize]),
            };
        }
        Winding { far }
    }

    /// The winding number at `q` of `tris` (the triangles `bvh` and this
    /// were built over). A fixed traversal order: the same `q` gives the
    /// same bits on any thread.
    pub(crate) fn value(&self, bvh: &Bvh, tris: &[[DVec3; 3]], q: DVec3) -> f64 {
        let mut w = 0.0;
        let mut stack: Vec<u32> = Vec::with_capacity(64);
        stack.push(0);
        while let Some(i) = stack.pop() {
            let f = &self.far[i as usize];
            let r = f.center - q;
            let d2 = r.length_squared();
            if d2 > BETA * BETA * f.radius * f.radius {
                w += far_field(f, r, d2);
                continue;
            }
            match bvh.node(i) {
                NodeKind::Leaf(ids) => {
                    for &id in ids {
                        w += triangle_winding(q, tris[id as usize]);
                    }
                }
                NodeKind::Inner([l, r]) => {
                    stack.push(r);
                    stack.push(l);
                }
            }
        }
        w
    }
}

fn trace(m: &DMat3) -> f64 {
    m.x_axis.x + m.y_axis.y + m.z_axis.z
}

/// The third-order expansion of a node's winding number about its centre,
/// `r` = centre − q, with G = −1/(4π|x − q|) and its derivatives at `r`:
/// ∇G·N + Σᵢⱼ ∂ᵢ∂ⱼG Mᵢⱼ + ½ Σᵢⱼₖ ∂ᵢ∂ⱼ∂ₖG Cᵢⱼₖ.
fn far_field(f: &Far, r: DVec3, d2: f64) -> f64 {
    let d = d2.sqrt();
    let inv_d3 = 1.0 / (d2 * d);
    let inv_d5 = inv_d3 / d2;
    let dipole = r.dot(f.normal) * inv_d3;
    let m = &f.moment;
    let quadrupole = trace(m) * inv_d3 - 3.0 * r.dot(*m * r) * inv_d5;
    // ∂ᵢ∂ⱼ∂ₖG = (−3 (δᵢⱼ rₖ + δᵢₖ rⱼ + δⱼₖ rᵢ) / d⁵ + 15 rᵢ rⱼ rₖ / d⁷) / 4π.
    let (mut traces, mut mixed, mut cubic) = (0.0, 0.0, 0.0);
    for i in 0..3 {
        let c = &f.second[i];
        let cr = *c * r;
        traces += r[i] * trace(c);
        mixed += cr[i];
        cubic += r[i] * r.dot(cr);
    }
    let octupole = 0.5 * (-3.0 * (traces + 2.0 * mixed) * inv_d5 + 15.0 * cubic * inv_d5 / d2);
    (dipole + quadrupole + octupole) * INV_4PI
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh::Aabb;

    /// An open hemisphere-ish soup of many small triangles (a UV sphere cut
    /// at its equator), so the BVH has deep far nodes.
    fn cap(n: usize) -> Vec<[DVec3; 3]> {
        let p = |i: usize, j: usize| {
            let th = std::f64::consts::FRAC_PI_2 * i as f64 / n as f64;
            let ph = std::f64::consts::TAU * j as f64 / n as f64;
            DVec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin())
        };
        let mut t = Vec::new();
        for i in 0..n {
            for j in 0..n {
                t.push([p(i, j), p(i + 1, j), p(i + 1, j + 1)]);
                t.push([p(i, j), p(i + 1, j + 1), p(i, j + 1)]);
            }
        }
        t
    }

    #[test]
    fn the_fast_sum_matches_the_brute_force_sum() {
        let tris = cap(40);
        let bvh = Bvh::build(
            &tris
                .iter()
                .map(|t| Aabb::from_points(t))
                .collect::<Vec<_>>(),
        );
        let fast = Winding::new(&bvh, &tris);
        let mut worst: f64 = 0.0;
        for k in 0..400 {
            let f = k as f64;
            let q = DVec3::new((f * 0.37).sin(), (f * 0.11).cos(), (f * 0.71).sin()) * 1.6;
            let exact: f64 = tris.iter().map(|t| triangle_winding(q, *t)).sum();
            worst = worst.max((fast.value(&bvh, &tris, q) - exact).abs());
        }
        assert!(worst < 2e-3, "largest far-field error {worst}");
    }

    #[test]
    fn a_closed_tetrahedron_is_one_inside_and_zero_outside() {
        let v = [
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(1.0, 0.0, 0.0),
            DVec3::new(0.0, 1.0, 0.0),
            DVec3::new(0.0, 0.0, 1.0),
        ];
        // Outward: counter-clockwise seen from outside.
        let tris = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]].map(|t| t.map(|i| v[i]));
        let w = |q: DVec3| tris.iter().map(|t| triangle_winding(q, *t)).sum::<f64>();
        assert!((w(DVec3::splat(0.1)) - 1.0).abs() < 1e-12);
        assert!(w(DVec3::splat(2.0)).abs() < 1e-12);
    }
}
