//! Shapes that move: a [`PoseTrack`] of rigid poses with uniform scale,
//! keyed in time, interpolated linearly or smoothly (rotations by slerp) and
//! held before the first key and after the last.
//!
//! A pose maps a point of the shape at rest to where it is: scale, then
//! rotate about the track's pivot, then translate.

use glam::{Quat, Vec3};

/// Where a shape is at one moment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Offset, m.
    pub translate: Vec3,
    /// Rotation (unit quaternion).
    pub rotate: Quat,
    /// Uniform scale, > 0.
    pub scale: f32,
}

impl Default for Pose {
    fn default() -> Self {
        Pose {
            translate: Vec3::ZERO,
            rotate: Quat::IDENTITY,
            scale: 1.0,
        }
    }
}

/// Poses keyed in time.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseTrack {
    /// `(t, pose)` in increasing `t`; at least one.
    pub keys: Vec<(f32, Pose)>,
    /// Smoothstep between keys (at rest at every key) instead of constant speed.
    pub smooth: bool,
    /// The point rotation and scale turn about, m.
    pub pivot: Vec3,
}

impl PoseTrack {
    /// The pose at time `t`.
    pub fn at(&self, t: f32) -> Pose {
        let Some(&(t0, first)) = self.keys.first() else {
            return Pose::default();
        };
        if t <= t0 {
            return first;
        }
        let i = self.keys.partition_point(|&(k, _)| k <= t);
        let Some(&(t1, b)) = self.keys.get(i) else {
            return self.keys[i - 1].1;
        };
        let (ta, a) = self.keys[i - 1];
        let mut u = if t1 > ta { (t - ta) / (t1 - ta) } else { 1.0 };
        if self.smooth {
            u = u * u * (3.0 - 2.0 * u);
        }
        Pose {
            translate: a.translate.lerp(b.translate, u),
            rotate: a.rotate.slerp(b.rotate, u).normalize(),
            scale: a.scale + (b.scale - a.scale) * u,
        }
    }

    /// Where the rest point `p` is at time `t`.
    #[inline]
    pub fn apply(&self, t: f32, p: Vec3) -> Vec3 {
        self.place(&self.at(t), p)
    }

    /// `p` (at rest) placed by `pose`.
    #[inline]
    pub fn place(&self, pose: &Pose, p: Vec3) -> Vec3 {
        self.pivot + pose.rotate * (pose.scale * (p - self.pivot)) + pose.translate
    }

    /// The rest point that `pose` places at `q`.
    #[inline]
    pub fn unplace(&self, pose: &Pose, q: Vec3) -> Vec3 {
        self.pivot + pose.rotate.inverse() * (q - pose.translate - self.pivot) / pose.scale
    }

    /// Where the point that is at `q` at time `from` is at time `to`.
    pub fn carry(&self, from: f32, to: f32, q: Vec3) -> Vec3 {
        self.apply(to, self.unplace(&self.at(from), q))
    }

    /// Whether the track ever moves the shape away from its rest pose.
    pub fn is_still(&self) -> bool {
        self.keys.iter().all(|&(_, p)| p == Pose::default())
    }
}

/// A rotation given in degrees about X, then Y, then Z (world axes: what
/// Blender calls XYZ Euler).
pub fn rotation_xyz_degrees(r: [f32; 3]) -> Quat {
    let [x, y, z] = r.map(f32::to_radians);
    (Quat::from_rotation_z(z) * Quat::from_rotation_y(y) * Quat::from_rotation_x(x)).normalize()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn track(smooth: bool) -> PoseTrack {
        PoseTrack {
            keys: vec![
                (1.0, Pose::default()),
                (
                    3.0,
                    Pose {
                        translate: Vec3::new(2.0, 0.0, 0.0),
                        rotate: rotation_xyz_degrees([0.0, 0.0, 90.0]),
                        scale: 2.0,
                    },
                ),
            ],
            smooth,
            pivot: Vec3::new(0.0, 1.0, 0.0),
        }
    }

    #[test]
    fn poses_hold_outside_the_keys_and_interpolate_between() {
        let t = track(false);
        let p = Vec3::new(1.0, 1.0, 0.0);
        assert_eq!(t.apply(0.0, p), p);
        assert_eq!(t.apply(1.0, p), p);
        // At the last key: 2× about the pivot, turned 90° about Z, moved +2 x.
        let end = t.apply(5.0, p);
        assert!((end - Vec3::new(2.0, 3.0, 0.0)).length() < 1e-5, "{end}");
        let mid = t.at(2.0);
        assert!((mid.translate.x - 1.0).abs() < 1e-6 && (mid.scale - 1.5).abs() < 1e-6);
        assert!(
            (mid.rotate.angle_between(Quat::IDENTITY) - std::f32::consts::FRAC_PI_4).abs() < 1e-5
        );
        // Smooth: slower near the keys, the same halfway.
        let s = track(true);
        assert!(s.at(1.5).translate.x < mid.translate.x / 2.0);
        assert!((s.at(2.0).translate.x - 1.0).abs() < 1e-6);
    }

    #[test]
    fn unplace_inverts_place_and_carry_composes() {
        let t = track(true);
        let q = Vec3::new(0.3, -0.7, 2.0);
        let pose = t.at(2.2);
        assert!((t.unplace(&pose, t.place(&pose, q)) - q).length() < 1e-5);
        let a = t.carry(1.5, 2.5, q);
        assert!((t.carry(2.5, 1.5, a) - q).length() < 1e-5);
    }

    #[test]
    fn euler_degrees_turn_x_first() {
        let q = rotation_xyz_degrees([90.0, 0.0, 90.0]);
        // Y → (about X) Z → (about Z) Z.
        assert!((q * Vec3::Y - Vec3::Z).length() < 1e-6);
        // X → (about X) X → (about Z) Y.
        assert!((q * Vec3::X - Vec3::Y).length() < 1e-6);
    }
}
