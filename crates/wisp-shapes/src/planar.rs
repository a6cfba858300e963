//! Flat regions bounded by polygons: triangulation with repair, placement in
//! 3D, optional extrusion, inside tests and exact distances.
//!
//! A region is given as rings (closed polylines) filled by the **even-odd**
//! rule: a point is inside when a ray from it crosses the rings an odd number
//! of times. Winding direction is ignored, so holes need no particular
//! orientation and self-intersecting rings are well defined.
//!
//! Repair: edges are first split where they cross or touch (one shared
//! crossing point per pair, repeated until no crossings remain), and pieces
//! that coincide cancel in pairs, as even-odd says (two rings sharing a side).
//! The pieces, which no longer cross, go into spade's constrained Delaunay
//! triangulation (`try_add_constraint`, falling back to
//! `add_constraint_and_split` for the rare piece spade's exact predicates
//! still see crossing; plain `add_constraint_edges` would panic). Each
//! triangle is kept when its centroid is inside by the even-odd rule over the
//! final constraint edges.

use crate::bvh::{Aabb, Bvh};
use crate::sampling::AliasTable;
use crate::{finite, finite3, rng::Stream, Shape, ShapeError};
use glam::{DVec2, DVec3, Vec2, Vec3};
use spade::handles::FixedVertexHandle;
use spade::{ConstrainedDelaunayTriangulation, Point2, Triangulation};
use std::collections::BTreeMap;

/// Triangles and boundary edges of one even-odd filled set of rings (local 2D coordinates).
#[derive(Debug, Clone, Default)]
pub(crate) struct Region {
    pub triangles: Vec<[DVec2; 3]>,
    pub edges: Vec<[DVec2; 2]>,
}

#[inline]
fn tri_area(t: &[DVec2; 3]) -> f64 {
    0.5 * (t[1] - t[0]).perp_dot(t[2] - t[0]).abs()
}

#[inline]
fn seg_box(e: &[DVec2; 2]) -> Aabb {
    Aabb {
        min: e[0].min(e[1]).extend(0.0),
        max: e[0].max(e[1]).extend(0.0),
    }
}

#[inline]
fn tri_box(t: &[DVec2; 3]) -> Aabb {
    Aabb {
        min: t[0].min(t[1]).min(t[2]).extend(0.0),
        max: t[0].max(t[1]).max(t[2]).extend(0.0),
    }
}

#[inline]
fn seg_dist2(p: DVec2, e: &[DVec2; 2]) -> f64 {
    let ab = e[1] - e[0];
    let l2 = ab.length_squared();
    let t = if l2 > 0.0 {
        ((p - e[0]).dot(ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (e[0] + ab * t).distance_squared(p)
}

/// Number of `edges` (ids from `bvh`) crossed by the ray from `p` towards +x (half-open rule).
fn crossings(p: DVec2, edges: &[[DVec2; 2]], bvh: &Bvh) -> u32 {
    let mut n = 0;
    bvh.traverse(
        |b| b.min.y <= p.y && p.y <= b.max.y && b.max.x >= p.x,
        |id| {
            let [a, b] = edges[id as usize];
            if (a.y > p.y) != (b.y > p.y) {
                let x = a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y);
                if x > p.x {
                    n += 1;
                }
            }
            true
        },
    );
    n
}

/// Remove repeated consecutive points and a closing point equal to the first.
pub(crate) fn clean_ring(ring: &[DVec2]) -> Vec<DVec2> {
    let mut out: Vec<DVec2> = Vec::with_capacity(ring.len());
    for p in ring {
        if out.last() != Some(p) {
            out.push(*p);
        }
    }
    while out.len() > 1 && out.first() == out.last() {
        out.pop();
    }
    out
}

/// Triangulate rings (each already cleaned, ≥ 3 points, finite) under the even-odd rule.
pub(crate) fn triangulate_even_odd(rings: &[Vec<DVec2>]) -> Result<Region, ShapeError> {
    // spade rejects NaN and out-of-range values with an error, and its
    // splitting insertion is designed not to panic; the guard keeps a
    // triangulator bug from taking the caller down with it.
    crate::contain::contain(|| triangulate_inner(rings)).unwrap_or_else(|_| {
        Err(ShapeError::Triangulation(
            "internal triangulator failure (please report this input)".into(),
        ))
    })
}

#[inline]
fn orient(a: DVec2, b: DVec2, c: DVec2) -> f64 {
    (b - a).perp_dot(c - a)
}

/// Whether `p`, known to be on the line through `a` and `b`, lies strictly between them.
#[inline]
fn strictly_between(a: DVec2, b: DVec2, p: DVec2) -> bool {
    let t = (p - a).dot(b - a);
    p != a && p != b && t > 0.0 && t < (b - a).length_squared()
}

#[inline]
fn point_key(p: DVec2) -> (u64, u64) {
    // +0.0 and -0.0 are one point.
    ((p.x + 0.0).to_bits(), (p.y + 0.0).to_bits())
}

type SegKey = ((u64, u64), (u64, u64));

#[inline]
fn seg_key(s: &[DVec2; 2]) -> SegKey {
    let (ka, kb) = (point_key(s[0]), point_key(s[1]));
    if ka <= kb {
        (ka, kb)
    } else {
        (kb, ka)
    }
}

/// Segments (endpoints in canonical order) that occur an odd number of times,
/// in a deterministic order: even-odd cancels pairs of identical edges.
fn odd_segments(segs: impl IntoIterator<Item = [DVec2; 2]>) -> Vec<[DVec2; 2]> {
    let mut count: BTreeMap<SegKey, ([DVec2; 2], u32)> = BTreeMap::new();
    for s in segs {
        let s = if point_key(s[0]) <= point_key(s[1]) {
            s
        } else {
            [s[1], s[0]]
        };
        count.entry(seg_key(&s)).or_insert((s, 0)).1 += 1;
    }
    count
        .into_values()
        .filter(|(_, n)| n % 2 == 1)
        .map(|(s, _)| s)
        .collect()
}

/// Split segments where they touch each other (an endpoint on another
/// segment: T-junctions, collinear overlaps) and, with `crossings`, where they
/// cross, so that no two remaining segments cross. Crossing points are computed once and shared by
/// both segments; rounding of those points can create new near-crossings, so
/// the pass repeats until nothing changes (rarely more than twice).
fn split_segments(mut segs: Vec<[DVec2; 2]>, crossings: bool) -> Vec<[DVec2; 2]> {
    for _round in 0..6 {
        let splits = find_splits(&segs, crossings);
        let (out, any) = cut_at_splits(&segs, splits);
        segs = out;
        if !any {
            break;
        }
    }
    segs
}

/// For each segment, the points where it must be split: where another
/// segment touches it and, with `crossings`, where one crosses it. Only
/// segments whose boxes overlap are compared, each pair once.
fn find_splits(segs: &[[DVec2; 2]], crossings: bool) -> Vec<Vec<DVec2>> {
    let bvh = Bvh::build(&segs.iter().map(seg_box).collect::<Vec<_>>());
    let mut splits: Vec<Vec<DVec2>> = vec![Vec::new(); segs.len()];
    for (i, s) in segs.iter().enumerate() {
        let bi = seg_box(s);
        bvh.traverse(
            |bb| {
                bb.min.x <= bi.max.x
                    && bb.max.x >= bi.min.x
                    && bb.min.y <= bi.max.y
                    && bb.max.y >= bi.min.y
            },
            |j| {
                let j = j as usize;
                if j > i {
                    split_pair(segs, i, j, crossings, &mut splits);
                }
                true
            },
        );
    }
    splits
}

/// Records in `splits` where segments `i` and `j` (`i < j`) split each other.
fn split_pair(segs: &[[DVec2; 2]], i: usize, j: usize, crossings: bool, splits: &mut [Vec<DVec2>]) {
    let [a, b] = segs[i];
    let [c, d] = segs[j];
    let (d1, d2) = (orient(c, d, a), orient(c, d, b));
    let (d3, d4) = (orient(a, b, c), orient(a, b, d));
    if crossings
        && ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        // Compute the point from the canonically smaller segment so that
        // the same geometric pair always yields the same point.
        let x = if seg_key(&segs[i]) <= seg_key(&segs[j]) {
            a + (b - a) * (d1 / (d1 - d2))
        } else {
            c + (d - c) * (d3 / (d3 - d4))
        };
        // Rounding may land the point on an endpoint: then nothing to split.
        if x != a && x != b {
            splits[i].push(x);
        }
        if x != c && x != d {
            splits[j].push(x);
        }
    }
    // Touching (T-junctions, collinear overlaps): split at the touching endpoint.
    if d3 == 0.0 && strictly_between(a, b, c) {
        splits[i].push(c);
    }
    if d4 == 0.0 && strictly_between(a, b, d) {
        splits[i].push(d);
    }
    if d1 == 0.0 && strictly_between(c, d, a) {
        splits[j].push(a);
    }
    if d2 == 0.0 && strictly_between(c, d, b) {
        splits[j].push(b);
    }
}

/// Cuts every segment at its split points (in order along it, dropping
/// repeats); also says whether any segment was cut.
fn cut_at_splits(segs: &[[DVec2; 2]], splits: Vec<Vec<DVec2>>) -> (Vec<[DVec2; 2]>, bool) {
    let mut any = false;
    let mut out = Vec::with_capacity(segs.len());
    for (s, mut pts) in segs.iter().zip(splits) {
        if pts.is_empty() {
            out.push(*s);
            continue;
        }
        any = true;
        let [a, b] = *s;
        let dir = b - a;
        pts.sort_by(|p, q| (*p - a).dot(dir).total_cmp(&(*q - a).dot(dir)));
        let mut prev = a;
        for p in pts.into_iter().chain(std::iter::once(b)) {
            if p != prev {
                out.push([prev, p]);
                prev = p;
            }
        }
    }
    (out, any)
}

fn triangulate_inner(rings: &[Vec<DVec2>]) -> Result<Region, ShapeError> {
    let mut segs = Vec::new();
    for ring in rings {
        for i in 0..ring.len() {
            let (a, b) = (ring[i], ring[(i + 1) % ring.len()]);
            if a != b {
                segs.push([a, b]);
            }
        }
    }
    // Identical edges cancel before splitting (so their crossings are not
    // computed twice); after splitting, overlapping edges have become
    // identical pieces, which cancel in pairs too.
    // Overlaps are resolved before crossings: two overlapping edges would
    // otherwise meet a third edge at two slightly different rounded points.
    let pieces = odd_segments(split_segments(odd_segments(segs), false));
    let pieces = odd_segments(split_segments(pieces, true));
    let mut cdt: ConstrainedDelaunayTriangulation<Point2<f64>> =
        ConstrainedDelaunayTriangulation::new();
    let mut handles: BTreeMap<(u64, u64), FixedVertexHandle> = BTreeMap::new();
    let mut constraints = Vec::new();
    for s in &pieces {
        let mut h = [FixedVertexHandle::from_index(0); 2];
        for (k, p) in s.iter().enumerate() {
            h[k] = match handles.get(&point_key(*p)) {
                Some(h) => *h,
                None => {
                    let v = cdt.insert(Point2::new(p.x, p.y)).map_err(|e| {
                        ShapeError::Triangulation(format!("point ({}, {}): {e:?}", p.x, p.y))
                    })?;
                    handles.insert(point_key(*p), v);
                    v
                }
            };
        }
        constraints.push(h);
    }
    // Segments no longer cross, so plain insertion succeeds; spade's robust
    // predicates may still see a crossing our f64 test missed, and those few
    // edges go through its splitting insertion.
    for [a, b] in constraints {
        if a != b && cdt.try_add_constraint(a, b).is_empty() && !cdt.exists_constraint(a, b) {
            cdt.add_constraint_and_split(a, b, |p| p);
        }
    }
    let edges: Vec<[DVec2; 2]> = cdt
        .undirected_edges()
        .filter(|e| e.is_constraint_edge())
        .map(|e| {
            let [v0, v1] = e.vertices();
            let (p0, p1) = (v0.position(), v1.position());
            [DVec2::new(p0.x, p0.y), DVec2::new(p1.x, p1.y)]
        })
        .collect();
    let bvh = Bvh::build(&edges.iter().map(seg_box).collect::<Vec<_>>());
    let triangles: Vec<[DVec2; 3]> = cdt
        .inner_faces()
        .map(|f| f.positions().map(|p| DVec2::new(p.x, p.y)))
        .filter(|t| tri_area(t) > 0.0)
        .filter(|t| crossings((t[0] + t[1] + t[2]) / 3.0, &edges, &bvh) % 2 == 1)
        .collect();
    Ok(Region { triangles, edges })
}

/// A flat region (polygon with holes, text, ...) placed in the plane
/// `z = center.z` facing +Z, optionally extruded to a slab of `depth`.
///
/// Signed distance is exact: the distance to the nearest boundary edge (a
/// segment BVH), signed by the inside test; extruded shapes use the exact
/// extrusion formula. When the region is a union of overlapping parts (text
/// whose glyphs overlap) the inside magnitude is a lower bound.
#[derive(Debug, Clone)]
pub struct PlanarShape {
    center: DVec3,
    depth: f64,
    triangles: Vec<[DVec2; 3]>,
    /// Area-weighted triangle choice.
    pick: AliasTable,
    area: f64,
    edges: Vec<[DVec2; 2]>,
    edge_bvh: Bvh,
    tri_bvh: Bvh,
    lo: DVec2,
    hi: DVec2,
    /// Boundary tolerance: points this close to the region count as inside,
    /// so f32 rounding of a sample never puts it outside.
    tol: f64,
}

impl PlanarShape {
    /// A polygon with holes, filled by the even-odd rule.
    ///
    /// `outline` and each of `holes` are closed rings of points in metres
    /// relative to `center` (the first point need not be repeated; winding
    /// direction does not matter). The polygon lies in the plane `z = center.z`;
    /// `depth > 0` extrudes it symmetrically into a solid.
    ///
    /// Errors: NaN or infinite coordinates, a ring with fewer than 3 distinct
    /// points, or a region with no area. Self-intersections are repaired.
    pub fn polygon(
        outline: &[Vec2],
        holes: &[Vec<Vec2>],
        center: Vec3,
        depth: f32,
    ) -> Result<PlanarShape, ShapeError> {
        let mut rings = Vec::with_capacity(1 + holes.len());
        for (ri, ring) in std::iter::once(outline)
            .chain(holes.iter().map(|h| h.as_slice()))
            .enumerate()
        {
            for (pi, p) in ring.iter().enumerate() {
                if !p.is_finite() {
                    return Err(ShapeError::NotFinite {
                        what: format!("polygon ring {ri}, point {pi}"),
                    });
                }
                // Before the triangulator: spade's constraint splitting
                // asserts on such coordinates (the `polygon` fuzz target).
                crate::finite(&format!("polygon ring {ri}, point {pi}"), p.max_element())?;
                crate::finite(&format!("polygon ring {ri}, point {pi}"), p.min_element())?;
            }
            let cleaned = clean_ring(&ring.iter().map(|p| p.as_dvec2()).collect::<Vec<_>>());
            if cleaned.len() < 3 {
                return Err(ShapeError::TooFewPoints {
                    ring: ri,
                    points: cleaned.len(),
                });
            }
            rings.push(cleaned);
        }
        let region = triangulate_even_odd(&rings)?;
        PlanarShape::from_regions(vec![region], center, depth, "the polygon")
    }

    /// Assemble a shape from triangulated regions (their union).
    pub(crate) fn from_regions(
        regions: Vec<Region>,
        center: Vec3,
        depth: f32,
        what: &str,
    ) -> Result<PlanarShape, ShapeError> {
        finite3("shape center", center)?;
        finite("shape depth", depth)?;
        if depth < 0.0 {
            return Err(ShapeError::InvalidParameter {
                what: "depth",
                expected: ">= 0",
                got: depth as f64,
            });
        }
        let mut triangles = Vec::new();
        let mut edges = Vec::new();
        for r in regions {
            triangles.extend(r.triangles);
            edges.extend(r.edges);
        }
        let areas: Vec<f64> = triangles.iter().map(tri_area).collect();
        let acc: f64 = areas.iter().sum();
        let (lo, hi) = edges.iter().fold(
            (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)),
            |(lo, hi), e| (lo.min(e[0]).min(e[1]), hi.max(e[0]).max(e[1])),
        );
        if !triangles.is_empty() {
            crate::within_range(what, lo.extend(0.0), hi.extend(0.0))?;
        }
        let extent = (hi - lo).max_element();
        // Zero area, or slivers below f64 noise relative to the extent.
        if triangles.is_empty() || acc <= extent * extent * 1e-12 {
            return Err(ShapeError::ZeroArea {
                what: what.to_string(),
            });
        }
        let center = center.as_dvec3();
        let scale = extent
            .max(center.abs().max_element())
            .max(lo.abs().max_element())
            .max(hi.abs().max_element());
        let tol = scale * 4.0 * f32::EPSILON as f64;
        let edge_bvh = Bvh::build(&edges.iter().map(seg_box).collect::<Vec<_>>());
        let pick = AliasTable::new(&areas);
        let tri_bvh = Bvh::build(&triangles.iter().map(tri_box).collect::<Vec<_>>());
        Ok(PlanarShape {
            center,
            depth: depth as f64,
            triangles,
            pick,
            area: acc,
            edges,
            edge_bvh,
            tri_bvh,
            lo,
            hi,
            tol,
        })
    }

    /// Area of the flat region, m².
    pub fn area(&self) -> f64 {
        self.area
    }

    /// Extrusion depth, m (0 = flat).
    pub fn depth(&self) -> f32 {
        self.depth as f32
    }

    /// Where the region's local origin sits in the world, m.
    pub fn center(&self) -> Vec3 {
        self.center.as_vec3()
    }

    /// The triangles, in local 2D coordinates (m, relative to [`PlanarShape::center`]).
    pub fn triangles(&self) -> impl Iterator<Item = [Vec2; 3]> + '_ {
        self.triangles.iter().map(|t| t.map(|p| p.as_vec2()))
    }

    /// The boundary edges (after repair), in local 2D coordinates.
    pub fn edges(&self) -> impl Iterator<Item = [Vec2; 2]> + '_ {
        self.edges.iter().map(|e| e.map(|p| p.as_vec2()))
    }

    /// Exactly inside a triangle (boundary included), local coordinates.
    fn inside_exact(&self, q: DVec2) -> bool {
        let mut hit = false;
        let p3 = q.extend(0.0);
        self.tri_bvh.traverse(
            |b| b.contains(p3),
            |id| {
                let [a, b, c] = self.triangles[id as usize];
                let d1 = (b - a).perp_dot(q - a);
                let d2 = (c - b).perp_dot(q - b);
                let d3 = (a - c).perp_dot(q - c);
                let neg = d1 < 0.0 || d2 < 0.0 || d3 < 0.0;
                let pos = d1 > 0.0 || d2 > 0.0 || d3 > 0.0;
                hit = !(neg && pos);
                !hit
            },
        );
        hit
    }

    fn edge_distance(&self, q: DVec2) -> f64 {
        let q3 = q.extend(0.0);
        self.edge_bvh
            .nearest(q3, |id| seg_dist2(q, &self.edges[id as usize]))
            .map_or(f64::INFINITY, |(_, d2)| d2.sqrt())
    }

    /// In-plane signed distance of a local point (negative inside).
    fn signed_distance_2d(&self, q: DVec2) -> f64 {
        let d = self.edge_distance(q);
        if self.inside_exact(q) {
            -d
        } else {
            d
        }
    }

    fn contains_2d(&self, q: DVec2) -> bool {
        self.inside_exact(q) || self.edge_distance(q) <= self.tol
    }

    #[inline]
    fn local(&self, p: Vec3) -> (DVec2, f64) {
        let d = p.as_dvec3() - self.center;
        (d.truncate(), d.z)
    }

    /// Whether the local 2D point lies in the region (for tests and previews).
    pub fn contains_local(&self, q: Vec2) -> bool {
        self.contains_2d(q.as_dvec2())
    }
}

impl Shape for PlanarShape {
    fn contains(&self, p: Vec3) -> bool {
        let (q, dz) = self.local(p);
        dz.abs() <= self.depth * 0.5 + self.tol && self.contains_2d(q)
    }

    fn signed_distance(&self, p: Vec3) -> f32 {
        let (q, dz) = self.local(p);
        let d2 = self.signed_distance_2d(q);
        let dz = dz.abs() - self.depth * 0.5;
        extruded_distance(d2, dz, self.depth) as f32
    }

    fn bounds(&self) -> (Vec3, Vec3) {
        let h = self.depth * 0.5;
        (
            (self.center + self.lo.extend(-h)).as_vec3(),
            (self.center + self.hi.extend(h)).as_vec3(),
        )
    }

    fn measure(&self) -> f32 {
        if self.depth > 0.0 {
            (self.area * self.depth) as f32
        } else {
            self.area as f32
        }
    }

    fn dimension(&self) -> u8 {
        if self.depth > 0.0 {
            3
        } else {
            2
        }
    }

    fn uniform_point(&self, seed: u64, index: u64) -> Vec3 {
        let mut s = Stream::new(seed, index);
        let [a, b, c] = self.triangles[self.pick.draw(&mut s)];
        let (mut u, mut v) = (s.uniform(), s.uniform());
        if u + v > 1.0 {
            u = 1.0 - u;
            v = 1.0 - v;
        }
        let q = a + (b - a) * u + (c - a) * v;
        let z = if self.depth > 0.0 {
            (s.uniform() - 0.5) * self.depth
        } else {
            0.0
        };
        (self.center + q.extend(z)).as_vec3()
    }
}

/// The signed distance to a flat region extruded to `depth` (0: the flat
/// region itself, which off its plane is the exact positive distance and on
/// it the in-plane signed distance), from the in-plane signed distance `d2`
/// and `dz = |z| - depth / 2`, the signed distance to the nearer cap plane.
pub(crate) fn extruded_distance(d2: f64, dz: f64, depth: f64) -> f64 {
    if depth > 0.0 {
        DVec2::new(d2, dz).max(DVec2::ZERO).length() + d2.max(dz).min(0.0)
    } else {
        let off = DVec2::new(d2.max(0.0), dz).length();
        if off > 0.0 {
            off
        } else {
            d2
        }
    }
}
