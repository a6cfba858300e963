//! Morphing between two shapes through their blended signed distance.
//!
//! The intermediate shape at weight `w` is the zero level set of
//! `(1-w)·d0 + w·d1` (paper §5 with [SG92]-style distance blending): it works
//! between shapes of different topology ("A" → "B") in 2D and 3D. The blend of
//! two distance functions is not itself a distance, only a field whose sign
//! tells inside from outside; where both inputs are exact, its magnitude is
//! within the range spanned by |d0| and |d1|.

use crate::Shape;
use glam::Vec3;
use std::sync::Arc;

/// The blended signed distance `(1-w)·d0 + w·d1`.
#[inline]
pub fn blend(d0: f32, d1: f32, w: f32) -> f32 {
    (1.0 - w) * d0 + w * d1
}

/// The intermediate shape between `from` (w = 0) and `to` (w = 1).
#[derive(Clone)]
pub struct MorphShape {
    /// The shape at w = 0.
    pub from: Arc<dyn Shape>,
    /// The shape at w = 1.
    pub to: Arc<dyn Shape>,
    /// Blend weight in [0, 1] (clamped when used).
    pub w: f32,
}

impl std::fmt::Debug for MorphShape {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "MorphShape(w = {})", self.w)
    }
}

impl MorphShape {
    /// The morph between two shapes at weight `w`.
    pub fn new(from: Arc<dyn Shape>, to: Arc<dyn Shape>, w: f32) -> MorphShape {
        MorphShape { from, to, w }
    }

    /// The same morph at another weight.
    pub fn at(&self, w: f32) -> MorphShape {
        MorphShape {
            from: self.from.clone(),
            to: self.to.clone(),
            w,
        }
    }

    fn weight(&self) -> f32 {
        if self.w.is_nan() {
            0.0
        } else {
            self.w.clamp(0.0, 1.0)
        }
    }

    /// `(1-w)·d0(p) + w·d1(p)`, negative inside the intermediate shape.
    pub fn signed_distance(&self, p: Vec3) -> f32 {
        let w = self.weight();
        // Skip the other shape's query at the ends: it would be multiplied by zero.
        if w == 0.0 {
            self.from.signed_distance(p)
        } else if w == 1.0 {
            self.to.signed_distance(p)
        } else {
            blend(self.from.signed_distance(p), self.to.signed_distance(p), w)
        }
    }

    /// The blended distance clamped at 0 inside: plausibility's h_s uses its square.
    pub fn distance_to_surface_outside(&self, p: Vec3) -> f32 {
        self.signed_distance(p).max(0.0)
    }

    /// Whether `p` is inside the intermediate shape (blended distance ≤ 0).
    pub fn contains(&self, p: Vec3) -> bool {
        self.signed_distance(p) <= 0.0
    }

    /// Bounds that contain the intermediate shape for any weight: where both
    /// distances are positive (outside both shapes) the blend is positive.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        let (a0, a1) = self.from.bounds();
        let (b0, b1) = self.to.bounds();
        (a0.min(b0), a1.max(b1))
    }
}
