//! A small bounding-volume hierarchy over primitives given by their boxes.
//!
//! Built once by median splits along the widest centroid axis (O(n log n)),
//! queried by traversal with caller-supplied box and primitive tests, so one
//! structure serves segments, triangles and rectangles in 2D and 3D.

use glam::DVec3;

/// An axis-aligned box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Aabb {
    pub min: DVec3,
    pub max: DVec3,
}

impl Aabb {
    pub const EMPTY: Aabb = Aabb {
        min: DVec3::splat(f64::INFINITY),
        max: DVec3::splat(f64::NEG_INFINITY),
    };

    #[inline]
    pub fn from_points(points: &[DVec3]) -> Aabb {
        points.iter().fold(Aabb::EMPTY, |b, p| b.grow(*p))
    }

    #[inline]
    pub fn grow(self, p: DVec3) -> Aabb {
        Aabb {
            min: self.min.min(p),
            max: self.max.max(p),
        }
    }

    #[inline]
    pub fn union(self, o: Aabb) -> Aabb {
        Aabb {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }

    /// Squared distance from `p` to the box (0 inside).
    #[inline]
    pub fn dist2(&self, p: DVec3) -> f64 {
        let d = (self.min - p).max(p - self.max).max(DVec3::ZERO);
        d.length_squared()
    }

    #[inline]
    pub fn contains(&self, p: DVec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }

    /// Whether the ray `origin + t·dir`, t ≥ 0, meets the box (`inv` = 1/dir).
    #[inline]
    pub fn hit_by_ray(&self, origin: DVec3, inv: DVec3) -> bool {
        let t0 = (self.min - origin) * inv;
        let t1 = (self.max - origin) * inv;
        let tmin = t0.min(t1).max_element();
        let tmax = t0.max(t1).min_element();
        tmax >= tmin.max(0.0)
    }
}

#[derive(Debug, Clone, Copy)]
struct Node {
    bounds: Aabb,
    /// Leaf: first primitive in `order`; inner: index of the left child
    /// (the right child is `left + 1`).
    start: u32,
    /// Leaf: number of primitives; inner: 0.
    count: u32,
}

const LEAF: usize = 4;

/// A node as its users see it: an inner node's two children, or a leaf's
/// primitive ids.
#[derive(Debug, Clone, Copy)]
pub(crate) enum NodeKind<'a> {
    Inner([u32; 2]),
    Leaf(&'a [u32]),
}

/// The hierarchy. Primitive ids are indices into the caller's arrays.
#[derive(Debug, Clone)]
pub(crate) struct Bvh {
    nodes: Vec<Node>,
    order: Vec<u32>,
}

impl Bvh {
    /// Build over primitives with these boxes.
    pub fn build(boxes: &[Aabb]) -> Bvh {
        let mut order: Vec<u32> = (0..boxes.len() as u32).collect();
        let centroids: Vec<DVec3> = boxes.iter().map(|b| (b.min + b.max) * 0.5).collect();
        let mut nodes = Vec::with_capacity(2 * boxes.len() / LEAF + 1);
        nodes.push(Node {
            bounds: Aabb::EMPTY,
            start: 0,
            count: 0,
        });
        if !boxes.is_empty() {
            // Explicit stack: degenerate inputs must not overflow the call stack.
            let mut stack = vec![(0usize, 0usize, boxes.len())];
            while let Some((node, lo, hi)) = stack.pop() {
                let slice = &mut order[lo..hi];
                let bounds = slice
                    .iter()
                    .fold(Aabb::EMPTY, |b, &i| b.union(boxes[i as usize]));
                if hi - lo <= LEAF {
                    nodes[node] = Node {
                        bounds,
                        start: lo as u32,
                        count: (hi - lo) as u32,
                    };
                    continue;
                }
                let cb = slice
                    .iter()
                    .fold(Aabb::EMPTY, |b, &i| b.grow(centroids[i as usize]));
                let ext = cb.max - cb.min;
                let axis = if ext.x >= ext.y && ext.x >= ext.z {
                    0
                } else if ext.y >= ext.z {
                    1
                } else {
                    2
                };
                let mid = slice.len() / 2;
                slice.select_nth_unstable_by(mid, |&a, &b| {
                    centroids[a as usize][axis].total_cmp(&centroids[b as usize][axis])
                });
                let left = nodes.len();
                nodes.push(Node {
                    bounds: Aabb::EMPTY,
                    start: 0,
                    count: 0,
                });
                nodes.push(Node {
                    bounds: Aabb::EMPTY,
                    start: 0,
                    count: 0,
                });
                nodes[node] = Node {
                    bounds,
                    start: left as u32,
                    count: 0,
                };
                stack.push((left, lo, lo + mid));
                stack.push((left + 1, lo + mid, hi));
            }
        }
        Bvh { nodes, order }
    }

    /// Number of nodes; node 0 is the root and every child has a larger
    /// index than its parent (so a reverse sweep visits children first).
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Node `i`: its children, or its primitives (none for an empty hierarchy).
    pub fn node(&self, i: u32) -> NodeKind<'_> {
        let n = self.nodes[i as usize];
        if n.count > 0 || self.order.is_empty() {
            NodeKind::Leaf(&self.order[n.start as usize..(n.start + n.count) as usize])
        } else {
            NodeKind::Inner([n.start, n.start + 1])
        }
    }

    /// The primitive nearest `p` and its squared distance, where
    /// `prim_dist2(id)` is the exact squared distance to primitive `id`.
    /// Children are visited nearest first and pruned by their box distance.
    pub fn nearest(&self, p: DVec3, mut prim_dist2: impl FnMut(u32) -> f64) -> Option<(u32, f64)> {
        if self.order.is_empty() {
            return None;
        }
        let mut best: Option<(u32, f64)> = None;
        let mut best_d = f64::INFINITY;
        let mut stack: Vec<(u32, f64)> = Vec::with_capacity(64);
        stack.push((0, self.nodes[0].bounds.dist2(p)));
        while let Some((ni, bd)) = stack.pop() {
            if bd > best_d {
                continue;
            }
            let n = self.nodes[ni as usize];
            if n.count > 0 {
                for &id in &self.order[n.start as usize..(n.start + n.count) as usize] {
                    let d = prim_dist2(id);
                    if d < best_d {
                        best_d = d;
                        best = Some((id, d));
                    }
                }
            } else {
                let (a, b) = (n.start, n.start + 1);
                let da = self.nodes[a as usize].bounds.dist2(p);
                let db = self.nodes[b as usize].bounds.dist2(p);
                // Push the farther child first so the nearer one is popped first.
                if da <= db {
                    stack.push((b, db));
                    stack.push((a, da));
                } else {
                    stack.push((a, da));
                    stack.push((b, db));
                }
            }
        }
        best
    }

    /// Visit every primitive whose node boxes pass `box_test`; `visit`
    /// returns false to stop early.
    pub fn traverse(&self, box_test: impl Fn(&Aabb) -> bool, mut visit: impl FnMut(u32) -> bool) {
        if self.order.is_empty() {
            return;
        }
        let mut stack: Vec<u32> = Vec::with_capacity(64);
        stack.push(0);
        while let Some(ni) = stack.pop() {
            let n = self.nodes[ni as usize];
            if !box_test(&n.bounds) {
                continue;
            }
            if n.count > 0 {
                for &id in &self.order[n.start as usize..(n.start + n.count) as usize] {
                    if !visit(id) {
                        return;
                    }
                }
            } else {
                stack.push(n.start);
                stack.push(n.start + 1);
            }
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn nearest_matches_brute_force() {
        let pts: Vec<DVec3> = (0..500)
            .map(|i| {
                let f = i as f64;
                DVec3::new(
                    (f * 0.37).sin() * 10.0,
                    (f * 0.11).cos() * 7.0,
                    (f * 0.7).sin(),
                )
            })
            .collect();
        let boxes: Vec<Aabb> = pts.iter().map(|p| Aabb { min: *p, max: *p }).collect();
        let bvh = Bvh::build(&boxes);
        for q in [
            DVec3::ZERO,
            DVec3::new(3.0, -2.0, 0.5),
            DVec3::new(-20.0, 4.0, 9.0),
        ] {
            let (id, d) = bvh
                .nearest(q, |i| pts[i as usize].distance_squared(q))
                .unwrap();
            let brute = pts
                .iter()
                .map(|p| p.distance_squared(q))
                .fold(f64::INFINITY, f64::min);
            assert_eq!(d, brute);
            assert_eq!(pts[id as usize].distance_squared(q), brute);
        }
    }
}
