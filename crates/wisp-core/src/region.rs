//! Regions and morph fields: the two geometric questions the solver asks of
//! shapes built elsewhere (`wisp-shapes`, adapted in `wisp-scene`).
//!
//! The solver never needs a full shape: density keyframes ask a region
//! whether it holds a point and for uniform samples inside it; a boundary
//! morph asks for the blended signed distance of its two shapes.

use crate::rng::Stream;
use glam::Vec3;
use std::fmt;
use std::sync::Arc;

/// A region of space that density keyframes take particles from or send them to.
pub trait Region: Send + Sync {
    /// Whether `p` is inside (boundary points count as inside).
    fn contains(&self, p: Vec3) -> bool;

    /// `n` points uniform inside the region, a pure function of `(n, seed)`;
    /// every point must satisfy [`Region::contains`].
    fn sample(&self, n: usize, seed: u64) -> Vec<Vec3>;
}

/// The signed-distance blend of a morph (paper §5): the intermediate shape
/// `S(w)` is the zero level set of `(1-w)·d0 + w·d1`, where `d0` and `d1`
/// are the signed distances of the from- and to-shapes and `w` is the
/// keyframe's easing of its progress. Boundary morphs steer their members
/// through `S(w)` along temporary targets made from it ([`crate::morph`]).
pub trait MorphField: Send + Sync {
    /// `(1-w)·d0(p) + w·d1(p)`, metres, negative inside `S(w)`.
    fn blend(&self, p: Vec3, w: f32) -> f32;

    /// The size of the shapes, metres (for example the larger diagonal of
    /// their bounds): sets the finite-difference step of the blend's
    /// gradient and how far inside temporary targets are placed.
    fn scale(&self) -> f32 {
        1.0
    }

    /// `Some(c)` when both shapes are flat in the plane `z = c` (flat shapes
    /// are inside only on their plane): temporary targets are then kept on
    /// it and pulled inside within it.
    fn plane(&self) -> Option<f32> {
        None
    }
}

/// A shared [`MorphField`]; compares by identity, so keyframes holding one
/// stay comparable.
#[derive(Clone)]
pub struct Morph(pub Arc<dyn MorphField>);

impl Morph {
    /// Wrap a morph field.
    pub fn new(field: impl MorphField + 'static) -> Self {
        Morph(Arc::new(field))
    }

    /// [`MorphField::blend`] of the wrapped field.
    #[inline]
    pub fn blend(&self, p: Vec3, w: f32) -> f32 {
        self.0.blend(p, w)
    }

    /// How far `p` lies outside `S(w)`, metres: `max(0, blend)`.
    #[inline]
    pub fn distance_outside(&self, p: Vec3, w: f32) -> f32 {
        self.0.blend(p, w).max(0.0)
    }

    /// [`MorphField::scale`] of the wrapped field, at least 1 mm.
    #[inline]
    pub fn scale(&self) -> f32 {
        let s = self.0.scale();
        if s.is_finite() {
            s.max(1e-3)
        } else {
            1.0
        }
    }
}

impl fmt::Debug for Morph {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("Morph")
    }
}

impl PartialEq for Morph {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

/// Any `Fn(p, w) -> signed blend` works as a morph field (of scale 1 m).
impl<F: Fn(Vec3, f32) -> f32 + Send + Sync> MorphField for F {
    fn blend(&self, p: Vec3, w: f32) -> f32 {
        self(p, w)
    }
}

/// A shared [`Region`]; compares by identity.
#[derive(Clone)]
pub struct RegionRef(pub Arc<dyn Region>);

impl RegionRef {
    /// Wrap a region.
    pub fn new(region: impl Region + 'static) -> Self {
        RegionRef(Arc::new(region))
    }
}

impl std::ops::Deref for RegionRef {
    type Target = dyn Region;
    fn deref(&self) -> &Self::Target {
        &*self.0
    }
}

impl fmt::Debug for RegionRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("Region")
    }
}

impl PartialEq for RegionRef {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

/// A solid ball (tests, benchmarks, and scenes that need no `wisp-shapes`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ball {
    /// Centre, m.
    pub center: Vec3,
    /// Radius, m (> 0).
    pub radius: f32,
}

impl Region for Ball {
    fn contains(&self, p: Vec3) -> bool {
        (p - self.center).length_squared() <= self.radius * self.radius
    }

    fn sample(&self, n: usize, seed: u64) -> Vec<Vec3> {
        (0..n as u64)
            .map(|i| {
                let q = Stream::new(seed, i, 0, 0).in_unit_ball();
                // Pull rounding back inside: `contains` must hold for every sample.
                self.center + q * (self.radius * (1.0 - 1e-6))
            })
            .collect()
    }
}

/// A solid axis-aligned box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Minimum corner, m.
    pub min: Vec3,
    /// Maximum corner, m.
    pub max: Vec3,
}

impl Region for Aabb {
    fn contains(&self, p: Vec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }

    fn sample(&self, n: usize, seed: u64) -> Vec<Vec3> {
        (0..n as u64)
            .map(|i| {
                let mut s = Stream::new(seed, i, 0, 0);
                let u = Vec3::new(s.uniform(), s.uniform(), s.uniform());
                (self.min + (self.max - self.min) * u).clamp(self.min, self.max)
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_lie_inside_and_are_deterministic() {
        let b = Ball {
            center: Vec3::new(1.0, 2.0, 3.0),
            radius: 0.25,
        };
        let s = b.sample(500, 9);
        assert!(s.iter().all(|p| b.contains(*p)));
        assert_eq!(s, b.sample(500, 9));
        assert_ne!(s, b.sample(500, 10));
        let a = Aabb {
            min: Vec3::splat(-1.0),
            max: Vec3::new(1.0, 0.0, 0.5),
        };
        assert!(a.sample(500, 3).iter().all(|p| a.contains(*p)));
    }

    #[test]
    fn closures_are_morph_fields_clamped_at_zero() {
        let m = Morph::new(|p: Vec3, w: f32| (1.0 - w) * (p.x - 1.0) + w * (p.x - 3.0));
        assert_eq!(m.distance_outside(Vec3::ZERO, 0.0), 0.0);
        assert_eq!(m.distance_outside(Vec3::new(2.0, 0.0, 0.0), 0.0), 1.0);
        assert_eq!(m.distance_outside(Vec3::new(2.0, 0.0, 0.0), 1.0), 0.0);
        assert_eq!(m.distance_outside(Vec3::new(2.5, 0.0, 0.0), 0.5), 0.5);
    }
}
