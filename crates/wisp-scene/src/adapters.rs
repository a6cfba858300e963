//! `wisp-shapes` shapes behind wisp-core's traits: a shape as a density
//! [`Region`], two shapes as a boundary morph's [`MorphField`], and a mesh
//! (closed or open) as a collider's [`SolidSdf`]. Neither crate knows the other; this is
//! the one place they meet.

use glam::Vec3;
use std::sync::Arc;
use wisp_core::colliders::SolidSdf;
use wisp_core::{MorphField, Region};
use wisp_shapes::{MeshShape, Shape};

/// A shape as a density region: inside test and uniform samples.
pub(crate) struct ShapeRegion(pub(crate) Arc<dyn Shape>);

impl Region for ShapeRegion {
    fn contains(&self, p: Vec3) -> bool {
        self.0.contains(p)
    }

    fn sample(&self, n: usize, seed: u64) -> Vec<Vec3> {
        self.0.sample(n, seed, wisp_shapes::Sampling::Uniform)
    }
}

/// A boundary morph: the blended signed distance of two shapes (paper §5).
pub(crate) struct ShapeMorph {
    /// The shape at w = 0 (`morph_from`).
    pub(crate) from: Arc<dyn Shape>,
    /// The shape at w = 1 (the keyframe's `shape`).
    pub(crate) to: Arc<dyn Shape>,
}

impl MorphField for ShapeMorph {
    fn blend(&self, p: Vec3, w: f32) -> f32 {
        let w = if w.is_nan() { 0.0 } else { w.clamp(0.0, 1.0) };
        // At the ends only one shape counts: skip the other's query.
        if w == 0.0 {
            self.from.signed_distance(p)
        } else if w == 1.0 {
            self.to.signed_distance(p)
        } else {
            wisp_shapes::blend(self.from.signed_distance(p), self.to.signed_distance(p), w)
        }
    }

    fn scale(&self) -> f32 {
        let diagonal = |s: &Arc<dyn Shape>| {
            let (lo, hi) = s.bounds();
            (hi - lo).length()
        };
        diagonal(&self.from).max(diagonal(&self.to))
    }

    fn plane(&self) -> Option<f32> {
        // Flat shapes (no depth) are inside only on their plane: a morph
        // between two in the same plane keeps its targets on it.
        let flat = |s: &Arc<dyn Shape>| {
            let (lo, hi) = s.bounds();
            (s.dimension() == 2 && lo.z == hi.z).then_some(lo.z)
        };
        match (flat(&self.from), flat(&self.to)) {
            (Some(a), Some(b)) if a == b => Some(a),
            _ => None,
        }
    }
}

/// A mesh as a collider: its exact distance, signed by the inside test
/// (ray parity when closed, the generalized winding number when open), and
/// the outward normal of the nearest surface point
/// ([`MeshShape::distance_and_normal`]).
pub(crate) struct SolidMesh(pub(crate) MeshShape);

impl SolidSdf for SolidMesh {
    fn distance_and_normal(&self, p: Vec3) -> (f32, Vec3) {
        self.0.distance_and_normal(p)
    }
}
