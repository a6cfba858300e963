//! Independent reference geometry for the tests: brute-force even-odd inside
//! tests and shoelace areas, sharing no code with the crate.
#![allow(dead_code)]

use glam::Vec2;

/// Even-odd point-in-rings by brute-force ray crossing (f64).
pub fn even_odd(rings: &[Vec<Vec2>], p: Vec2) -> bool {
    let (px, py) = (p.x as f64, p.y as f64);
    let mut inside = false;
    for ring in rings {
        let n = ring.len();
        for i in 0..n {
            let (a, b) = (ring[i], ring[(i + 1) % n]);
            let (ax, ay, bx, by) = (a.x as f64, a.y as f64, b.x as f64, b.y as f64);
            if (ay > py) != (by > py) {
                let x = ax + (py - ay) * (bx - ax) / (by - ay);
                if x > px {
                    inside = !inside;
                }
            }
        }
    }
    inside
}

/// Distance from `p` to the rings' edges (f64 brute force).
pub fn edge_distance(rings: &[Vec<Vec2>], p: Vec2) -> f64 {
    let p = p.as_dvec2();
    let mut best = f64::INFINITY;
    for ring in rings {
        for i in 0..ring.len() {
            let (a, b) = (ring[i].as_dvec2(), ring[(i + 1) % ring.len()].as_dvec2());
            let ab = b - a;
            let t = if ab.length_squared() > 0.0 {
                ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0)
            } else {
                0.0
            };
            best = best.min((a + ab * t).distance(p));
        }
    }
    best
}

/// Signed shoelace area of a ring.
pub fn shoelace(ring: &[Vec2]) -> f64 {
    let n = ring.len();
    (0..n)
        .map(|i| {
            let (a, b) = (ring[i].as_dvec2(), ring[(i + 1) % n].as_dvec2());
            a.x * b.y - b.x * a.y
        })
        .sum::<f64>()
        * 0.5
}

/// Even-odd area of non-crossing rings: each ring's |area| counts positive
/// when it is nested in an even number of other rings, negative otherwise.
pub fn even_odd_area(rings: &[Vec<Vec2>]) -> f64 {
    rings
        .iter()
        .enumerate()
        .map(|(i, r)| {
            // Depth: how many other rings contain this ring (tested at its edge midpoint
            // nudged nowhere: a vertex of a non-crossing ring lies strictly inside or outside others).
            let depth = rings
                .iter()
                .enumerate()
                .filter(|(j, o)| *j != i && even_odd(std::slice::from_ref(*o), r[0]))
                .count();
            let a = shoelace(r).abs();
            if depth % 2 == 0 {
                a
            } else {
                -a
            }
        })
        .sum()
}

/// The generalized winding number of a triangle soup at `p` by brute force:
/// the sum of every triangle's signed solid angle (the l'Huilier-free
/// arctangent form, f64), over 4π. No BVH, no far field.
pub fn winding_number(tris: &[[glam::Vec3; 3]], p: glam::Vec3) -> f64 {
    let q = p.as_dvec3();
    tris.iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| v.as_dvec3() - q);
            let (la, lb, lc) = (a.length(), b.length(), c.length());
            let det = a.dot(b.cross(c));
            let div = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
            2.0 * det.atan2(div)
        })
        .sum::<f64>()
        / (4.0 * std::f64::consts::PI)
}
