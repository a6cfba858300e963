//! Orientation (paper §7: rotation is a state the keyframing carries over
//! to): each particle's unit quaternion and angular velocity, tumbling
//! under angular drag, turbulence torque and collider contacts, and
//! orientation keyframes that land exactly on their target orientation
//! with zero spin.
//!
//! The state exists only in scenes that use it ([`Particles::orientation`]
//! empty otherwise). The integrator is semi-implicit like the linear one:
//! `ω += α·dt`, then `q ← exp(ω·dt) ⊗ q`, renormalised (|q| − 1 stays below
//! 1e-6). An orientation keyframe with `k` steps left steers the remaining
//! rotation `Θ = log(q_to ⊗ q⁻¹)` (a world-frame rotation vector, shortest
//! way) to zero at rest with the soft-landing plan of positions,
//! `α = 6 (Θ − k·dt·ω) / (dt² k (k+1)) + 2 ω / (k·dt)`, physics faded by the
//! keyframe's scaling; rotations do not commute, so the plan is re-made
//! every step (receding horizon) and the last step puts `q` on `q_to`
//! with `ω = 0`.
//!
//! [`Particles::orientation`]: crate::Particles::orientation

use crate::colliders::Collider;
use crate::keyframe::Scaling;
use crate::noise::animated_curl;
use crate::time::Window;
use glam::{Mat3, Quat, Vec3};
use std::fmt;
use std::sync::Arc;

/// What spins particles besides keyframes.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Spin {
    /// Angular drag, 1/s: `α −= k·ω`.
    pub angular_drag: f32,
    /// Turbulence fields whose vorticity spins particles: `α += factor · ½ ∇×a`
    /// of the field `a = amplitude·curl(N(frequency·p, evolution·t))`.
    pub torques: Vec<Torque>,
}

impl Spin {
    /// True when nothing but keyframes acts on orientations.
    pub fn is_free(&self) -> bool {
        self.angular_drag == 0.0 && self.torques.is_empty()
    }
}

/// A turbulence field's torque on particles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Torque {
    /// m/s², 1/m, 1/s and seed of the turbulence (as [`crate::Force::Turbulence`]).
    pub amplitude: f32,
    /// See `amplitude`.
    pub frequency: f32,
    /// See `amplitude`.
    pub evolution: f32,
    /// See `amplitude`.
    pub seed: u32,
    /// Dimensionless: 1 spins a particle at the flow's local rotation rate.
    pub factor: f32,
}

impl Torque {
    /// The angular acceleration at `p` and time `t`, rad/s²: `factor · ½ ∇×a`,
    /// by central differences of the field over a tenth of its feature size.
    pub fn angular_acceleration(&self, p: Vec3, t: f32) -> Vec3 {
        let h = 0.1 / self.frequency.max(1e-6);
        let tau = t * self.evolution;
        let a = |q: Vec3| animated_curl(q * self.frequency, tau, self.seed) * self.amplitude;
        let d = |e: Vec3| (a(p + e) - a(p - e)) / (2.0 * h);
        let (dx, dy, dz) = (d(Vec3::X * h), d(Vec3::Y * h), d(Vec3::Z * h));
        let curl = Vec3::new(dy.z - dz.y, dz.x - dx.z, dx.y - dy.x);
        curl * (0.5 * self.factor)
    }
}

/// The +Z axis of each particle turned toward a direction field.
pub type DirectionField = Arc<dyn Fn(Vec3) -> Vec3 + Send + Sync>;

/// Where an orientation keyframe turns its members.
#[derive(Clone)]
pub enum OrientationTarget {
    /// One orientation for all.
    Fixed(Quat),
    /// Each particle's orientation at emission.
    Initial,
    /// +Z along `normal(p)` at the particle's position (the surface normal
    /// of the shape it lands in), +Y toward `up`.
    Normal {
        /// Unit normals (normalised again here).
        normal: DirectionField,
        /// The up direction for the twist about +Z.
        up: Vec3,
    },
    /// +Z along the particle's velocity, +Y toward `up` (held when it stops).
    Velocity {
        /// The up direction for the twist about +Z.
        up: Vec3,
    },
}

impl fmt::Debug for OrientationTarget {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Fixed(q) => write!(f, "Fixed({q})"),
            Self::Initial => write!(f, "Initial"),
            Self::Normal { up, .. } => write!(f, "Normal(up {up})"),
            Self::Velocity { up } => write!(f, "Velocity(up {up})"),
        }
    }
}

/// An orientation keyframe: members' orientation lands exactly on the
/// target at `end` with zero angular velocity, then holds until `end + hold`.
#[derive(Debug, Clone)]
pub struct OrientationKeyframe {
    /// Name for messages, e.g. `keyframes[3].orientation`.
    pub label: String,
    /// Indices of the particles turned.
    pub members: Vec<u32>,
    /// The target.
    pub to: OrientationTarget,
    /// From `start` to `end`, then `hold` seconds at the target.
    pub window: Window,
    /// How spin physics fades out.
    pub scaling: Scaling,
    /// 0: every particle's physics weight is 1; 1: uniform in (0, 1].
    pub randomness: f32,
}

/// The orientation with +Z along `z` and +Y as close to `up` as it can be
/// (another axis when `up` is parallel to `z`).
pub fn look_along(z: Vec3, up: Vec3) -> Quat {
    let z = z.normalize_or(Vec3::Z);
    let mut x = up.cross(z);
    if x.length_squared() < 1e-8 {
        x = Vec3::X.cross(z);
        if x.length_squared() < 1e-8 {
            x = Vec3::Y.cross(z);
        }
    }
    let x = x.normalize();
    let y = z.cross(x);
    Quat::from_mat3(&Mat3::from_cols(x, y, z)).normalize()
}

/// The rotation vector (axis × angle, world frame) that turns `from` into
/// `to` the short way.
#[inline]
pub fn remaining(from: Quat, to: Quat) -> Vec3 {
    let r = to * from.conjugate();
    let r = if r.w < 0.0 { -r } else { r };
    r.to_scaled_axis()
}

/// One semi-implicit step of an orientation: `ω += α·dt`, `q ← exp(ω·dt) q`.
#[inline]
pub fn step(q: &mut Quat, w: &mut Vec3, alpha: Vec3, dt: f32) {
    *w += alpha * dt;
    *q = (Quat::from_scaled_axis(*w * dt) * *q).normalize();
}

/// The angular acceleration of free spin physics at `p`, time `t`, spin `w`.
#[inline]
pub fn physics(spin: &Spin, p: Vec3, w: Vec3, t: f32) -> Vec3 {
    let mut a = -spin.angular_drag * w;
    for torque in &spin.torques {
        a += torque.angular_acceleration(p, t);
    }
    a
}

/// The largest `friction` of the colliders `p` touches (within a micrometre
/// of the surface, or inside), 0 when it touches none: a contact takes that
/// fraction of the spin.
#[inline]
pub fn contact_friction(colliders: &[Collider], p: Vec3) -> f32 {
    colliders
        .iter()
        .filter(|c| c.shape.distance_and_normal(p).0 < 1e-6)
        .fold(0.0, |f, c| f.max(c.friction.clamp(0.0, 1.0)))
}

/// The plan's angular acceleration with `k` steps left toward a remaining
/// rotation `theta` at rest (module documentation).
#[inline]
pub fn plan(theta: Vec3, w: Vec3, k: f32, dt: f32) -> Vec3 {
    (theta - k * dt * w) * (6.0 / (dt * dt * k * (k + 1.0))) + w * (2.0 / (k * dt))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn look_along_puts_z_on_the_direction_and_y_up() {
        for z in [Vec3::X, Vec3::new(0.3, -0.5, 0.8), Vec3::Y, -Vec3::Y] {
            let q = look_along(z, Vec3::Y);
            assert!((q * Vec3::Z - z.normalize()).length() < 1e-5, "{z}");
            assert!((q.length() - 1.0).abs() < 1e-6);
            if z.normalize().dot(Vec3::Y).abs() < 0.9 {
                assert!((q * Vec3::Y).dot(Vec3::Y) > 0.0);
            }
        }
    }

    #[test]
    fn remaining_rotations_turn_from_into_to() {
        let a = Quat::from_scaled_axis(Vec3::new(0.4, -1.2, 2.0));
        let b = Quat::from_scaled_axis(Vec3::new(-2.5, 0.3, 0.1));
        let r = remaining(a, b);
        assert!(r.length() <= std::f32::consts::PI + 1e-5);
        let got = Quat::from_scaled_axis(r) * a;
        assert!(got.dot(b).abs() > 1.0 - 1e-6);
    }

    #[test]
    fn a_free_spin_keeps_unit_length() {
        let (mut q, mut w) = (Quat::IDENTITY, Vec3::new(30.0, -12.0, 7.0));
        for _ in 0..100_000 {
            step(&mut q, &mut w, Vec3::ZERO, 1.0 / 240.0);
        }
        assert!((q.length() - 1.0).abs() < 1e-5);
    }
}
