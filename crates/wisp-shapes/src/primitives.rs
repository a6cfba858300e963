//! Analytic solids: a ball and an axis-aligned box. Both have exact signed distances.

use crate::{finite, finite3, rng::Stream, sampling::in_unit_ball, Shape, ShapeError};
use glam::Vec3;

/// A solid ball.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sphere {
    center: Vec3,
    radius: f32,
}

impl Sphere {
    /// A ball of `radius` (m, > 0) around `center` (m).
    pub fn new(center: Vec3, radius: f32) -> Result<Sphere, ShapeError> {
        finite3("sphere center", center)?;
        finite("sphere radius", radius)?;
        if radius <= 0.0 {
            return Err(ShapeError::InvalidParameter {
                what: "sphere radius",
                expected: "> 0",
                got: radius as f64,
            });
        }
        Ok(Sphere { center, radius })
    }

    /// Centre, m.
    pub fn center(&self) -> Vec3 {
        self.center
    }

    /// Radius, m.
    pub fn radius(&self) -> f32 {
        self.radius
    }
}

impl Shape for Sphere {
    fn contains(&self, p: Vec3) -> bool {
        p.distance_squared(self.center) <= self.radius * self.radius
    }
    fn signed_distance(&self, p: Vec3) -> f32 {
        p.distance(self.center) - self.radius
    }
    fn bounds(&self) -> (Vec3, Vec3) {
        (
            self.center - Vec3::splat(self.radius),
            self.center + Vec3::splat(self.radius),
        )
    }
    fn measure(&self) -> f32 {
        4.0 / 3.0 * std::f32::consts::PI * self.radius.powi(3)
    }
    fn dimension(&self) -> u8 {
        3
    }
    fn uniform_point(&self, seed: u64, index: u64) -> Vec3 {
        let mut s = Stream::new(seed, index);
        // Scale by slightly less than r so f32 rounding cannot land a point outside.
        let q = in_unit_ball(&mut s) * (self.radius as f64 * (1.0 - 1e-6));
        self.center + q.as_vec3()
    }
}

/// A solid axis-aligned box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cuboid {
    min: Vec3,
    max: Vec3,
}

impl Cuboid {
    /// The box between the corners `min` and `max` (m; `min < max` on every axis).
    pub fn new(min: Vec3, max: Vec3) -> Result<Cuboid, ShapeError> {
        finite3("box min", min)?;
        finite3("box max", max)?;
        let ext = max - min;
        if ext.min_element() <= 0.0 {
            return Err(ShapeError::InvalidParameter {
                what: "box max - min",
                expected: "> 0 on every axis",
                got: ext.min_element() as f64,
            });
        }
        Ok(Cuboid { min, max })
    }
}

impl Shape for Cuboid {
    fn contains(&self, p: Vec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }
    fn signed_distance(&self, p: Vec3) -> f32 {
        let c = (self.min + self.max) * 0.5;
        let h = (self.max - self.min) * 0.5;
        let q = (p - c).abs() - h;
        q.max(Vec3::ZERO).length() + q.max_element().min(0.0)
    }
    fn bounds(&self) -> (Vec3, Vec3) {
        (self.min, self.max)
    }
    fn measure(&self) -> f32 {
        (self.max - self.min).element_product()
    }
    fn dimension(&self) -> u8 {
        3
    }
    fn uniform_point(&self, seed: u64, index: u64) -> Vec3 {
        let mut s = Stream::new(seed, index);
        let t = Vec3::new(s.uniform() as f32, s.uniform() as f32, s.uniform() as f32);
        (self.min + (self.max - self.min) * t).clamp(self.min, self.max)
    }
}
