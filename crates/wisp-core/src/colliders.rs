//! Colliders: solid obstacles particles bounce off or slide along.

use crate::motion::{Pose, PoseTrack};
use glam::Vec3;
use std::fmt;
use std::sync::Arc;

/// A solid given by its signed distance (negative inside), for shapes built
/// outside this crate (for example triangle meshes in `wisp-shapes`).
pub trait SolidSdf: Send + Sync {
    /// Signed distance in metres (negative inside the solid) and the outward
    /// unit normal of the nearest surface point.
    fn distance_and_normal(&self, p: Vec3) -> (f32, Vec3);
}

/// The geometry of a collider.
#[derive(Clone)]
pub enum ColliderShape {
    /// The solid half-space below the plane (opposite the normal).
    Plane {
        /// A point on the plane, m.
        point: Vec3,
        /// Normal pointing out of the solid (normalised when compiled).
        normal: Vec3,
    },
    /// A solid ball.
    Sphere {
        /// m.
        center: Vec3,
        /// m.
        radius: f32,
    },
    /// A solid axis-aligned box.
    Box {
        /// Minimum corner, m.
        min: Vec3,
        /// Maximum corner, m.
        max: Vec3,
    },
    /// Any solid with a signed distance.
    Solid(Arc<dyn SolidSdf>),
    /// A moving collider's shape at rest placed at one step's pose (made by
    /// the solver every step from [`Collider::motion`]).
    Posed(Arc<Posed>),
}

/// A moving collider at one step: its shape at rest, and its pose at the
/// step's end (`now`) and start (`prev`), whose difference is the velocity
/// of the collider's surface in contacts.
#[derive(Debug)]
pub struct Posed {
    /// The shape at rest.
    pub rest: ColliderShape,
    /// The motion the poses come from.
    pub track: Arc<PoseTrack>,
    /// Pose at the end of the step.
    pub now: Pose,
    /// Pose at the start of the step.
    pub prev: Pose,
    /// 1 / the step, 1/s.
    pub inv_dt: f32,
}

impl Posed {
    /// Distance and outward normal of world point `p` at the step's end,
    /// and `p` at rest (for [`Posed::velocity_at`]).
    #[inline]
    fn distance_normal_rest(&self, p: Vec3) -> (f32, Vec3, Vec3) {
        let local = self.track.unplace(&self.now, p);
        let (d, n) = self.rest.distance_and_normal(local);
        (d * self.now.scale, self.now.rotate * n, local)
    }

    /// Velocity over the step of the collider's material point now at `p`,
    /// `local` at rest.
    #[inline]
    fn velocity_at(&self, p: Vec3, local: Vec3) -> Vec3 {
        (p - self.track.place(&self.prev, local)) * self.inv_dt
    }
}

impl fmt::Debug for ColliderShape {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Plane { point, normal } => write!(f, "Plane({point}, {normal})"),
            Self::Sphere { center, radius } => write!(f, "Sphere({center}, {radius})"),
            Self::Box { min, max } => write!(f, "Box({min}, {max})"),
            Self::Solid(_) => write!(f, "Solid"),
            Self::Posed(p) => write!(f, "Posed({:?})", p.rest),
        }
    }
}

/// A collider with its contact response.
#[derive(Debug, Clone)]
pub struct Collider {
    /// Geometry.
    pub shape: ColliderShape,
    /// Restitution of the normal velocity, 0 (no bounce) to 1 (elastic). Default 0.2.
    pub bounce: f32,
    /// Fraction of tangential velocity lost on contact, 0 to 1. Default 0.3.
    pub friction: f32,
    /// How the collider moves (`shape` is then its rest pose); `None`: it
    /// stands still.
    pub motion: Option<Arc<PoseTrack>>,
}

/// A plane collider's unit normal (a zero normal is taken as +Y).
#[inline(always)]
pub(crate) fn plane_normal(normal: Vec3) -> Vec3 {
    normal.normalize_or(Vec3::Y)
}

/// Signed distance of `p` from the plane through `point` with unit normal
/// `n`: what [`ColliderShape::distance_and_normal`] gives a plane, and what
/// the step kernel tests whole blocks with before resolving contacts.
#[inline(always)]
pub(crate) fn plane_distance(p: Vec3, point: Vec3, n: Vec3) -> f32 {
    (p - point).dot(n)
}

impl ColliderShape {
    /// Signed distance (negative inside) and outward normal at `p`.
    #[inline]
    pub fn distance_and_normal(&self, p: Vec3) -> (f32, Vec3) {
        match self {
            Self::Plane { point, normal } => {
                let n = plane_normal(*normal);
                (plane_distance(p, *point, n), n)
            }
            Self::Sphere { center, radius } => {
                let r = p - *center;
                let d = r.length();
                let n = if d > 0.0 { r / d } else { Vec3::Y };
                (d - radius, n)
            }
            Self::Box { min, max } => box_distance(p, *min, *max),
            Self::Solid(s) => s.distance_and_normal(p),
            Self::Posed(s) => {
                let (d, n, _) = s.distance_normal_rest(p);
                (d, n)
            }
        }
    }
}

fn box_distance(p: Vec3, min: Vec3, max: Vec3) -> (f32, Vec3) {
    let c = (min + max) * 0.5;
    let h = (max - min) * 0.5;
    let q = (p - c).abs() - h;
    let sign = (p - c).signum();
    if q.max_element() > 0.0 {
        // Outside: distance to the nearest point of the box.
        let outside = q.max(Vec3::ZERO);
        let d = outside.length();
        (d, (outside * sign) / d)
    } else {
        // Inside: leave through the nearest face.
        let axis = if q.x >= q.y && q.x >= q.z {
            0
        } else if q.y >= q.z {
            1
        } else {
            2
        };
        let mut n = Vec3::ZERO;
        n[axis] = if sign[axis] == 0.0 { 1.0 } else { sign[axis] };
        (q[axis], n)
    }
}

impl Collider {
    /// True when `p` is inside the solid.
    #[inline]
    pub fn contains(&self, p: Vec3) -> bool {
        self.shape.distance_and_normal(p).0 < 0.0
    }

    /// Push a penetrating particle back to the surface and reflect its
    /// velocity: the normal part scaled by `-bounce`, the tangential part by
    /// `1 - friction`. Returns true when a contact happened.
    #[inline]
    pub fn resolve(&self, p: &mut Vec3, v: &mut Vec3) -> bool {
        let (d, n, rest) = match &self.shape {
            ColliderShape::Posed(s) => s.distance_normal_rest(*p),
            shape => {
                let (d, n) = shape.distance_and_normal(*p);
                (d, n, Vec3::ZERO)
            }
        };
        if d >= 0.0 || !d.is_finite() {
            return false;
        }
        // A moving collider's response is to the velocity relative to its
        // surface: a sweeping ball carries what it hits along.
        let surface = match &self.shape {
            ColliderShape::Posed(s) => s.velocity_at(*p, rest),
            _ => Vec3::ZERO,
        };
        *p -= d * n;
        let rel = *v - surface;
        let vn = rel.dot(n);
        if vn < 0.0 {
            let tangential = rel - vn * n;
            *v = surface + tangential * (1.0 - self.friction) - self.bounce * vn * n;
        }
        true
    }

    /// This collider placed for the step from `t - dt` to `t` (itself when it
    /// does not move).
    pub fn posed(&self, t: f32, dt: f32) -> Collider {
        let Some(track) = &self.motion else {
            return self.clone();
        };
        Collider {
            shape: ColliderShape::Posed(Arc::new(Posed {
                rest: self.shape.clone(),
                track: track.clone(),
                now: track.at(t),
                prev: track.at(t - dt),
                inv_dt: 1.0 / dt,
            })),
            ..self.clone()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plane_bounces_and_frictions() {
        let c = Collider {
            shape: ColliderShape::Plane {
                point: Vec3::ZERO,
                normal: Vec3::Y,
            },
            bounce: 0.5,
            friction: 0.25,
            motion: None,
        };
        let mut p = Vec3::new(0.0, -0.1, 0.0);
        let mut v = Vec3::new(1.0, -2.0, 0.0);
        assert!(c.resolve(&mut p, &mut v));
        assert!(p.y.abs() < 1e-7);
        assert!((v - Vec3::new(0.75, 1.0, 0.0)).length() < 1e-6, "{v}");
    }

    #[test]
    fn box_pushes_out_through_nearest_face() {
        let s = ColliderShape::Box {
            min: Vec3::splat(-1.0),
            max: Vec3::splat(1.0),
        };
        let (d, n) = s.distance_and_normal(Vec3::new(0.9, 0.0, 0.2));
        assert!((d + 0.1).abs() < 1e-6);
        assert_eq!(n, Vec3::X);
        let (d, _) = s.distance_and_normal(Vec3::new(2.0, 0.0, 0.0));
        assert!((d - 1.0).abs() < 1e-6);
    }
}
