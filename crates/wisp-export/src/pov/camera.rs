//! One camera for a whole render: where it stands, where it looks, how wide
//! it sees, and how it frames a box so the box fills [`FILL`] of the picture.
//!
//! Wisp space (right-handed, +Y up). The field of view is horizontal, as
//! POV-Ray's `angle` and Blender's horizontal sensor fit; the vertical one
//! follows the picture's aspect, so any `--size` keeps circles round.

use glam::Vec3;

/// Fraction of the picture's width or height (whichever binds) a framed box spans.
pub const FILL: f32 = 0.7;
/// Horizontal field of view of a framing camera, degrees.
pub const DEFAULT_FOV: f64 = 40.0;
/// From a framed box toward its camera: in front (+Z) and a little above.
const VIEW_FROM: Vec3 = Vec3::new(0.0, 0.25, 1.0);

/// A perspective camera (wisp space).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Where the camera is, m.
    pub eye: Vec3,
    /// The point at the picture's centre, m.
    pub look_at: Vec3,
    /// Horizontal field of view, degrees, in (0, 180).
    pub fov_degrees: f64,
}

impl Camera {
    /// The camera looking at `lo..hi` from the front and a little above,
    /// at the distance where the box's projection spans [`FILL`] of the
    /// picture's width or height, whichever it reaches first, on a
    /// `aspect` = width / height picture.
    pub fn framing(lo: Vec3, hi: Vec3, fov_degrees: f64, aspect: f64) -> Camera {
        let c = (lo + hi) * 0.5;
        // A point or a flat box still gets a finite distance.
        let half = ((hi - lo) * 0.5).max(Vec3::splat(1e-3));
        let toward_eye = VIEW_FROM.normalize();
        let probe = Camera {
            eye: c + toward_eye,
            look_at: c,
            fov_degrees,
        };
        let (right, up, forward) = probe.basis();
        let tan_h = (fov_degrees.to_radians() * 0.5).tan() as f32 * FILL;
        let tan_v = tan_h / aspect.max(1e-6) as f32;
        let mut dist = half.length() * 1.05;
        for corner in 0..8 {
            let s = Vec3::new(
                if corner & 1 == 0 { -1.0 } else { 1.0 },
                if corner & 2 == 0 { -1.0 } else { 1.0 },
                if corner & 4 == 0 { -1.0 } else { 1.0 },
            );
            let rel = s * half;
            // Depth of the corner from the eye is dist + rel·forward.
            let z = rel.dot(forward);
            dist = dist
                .max(rel.dot(right).abs() / tan_h - z)
                .max(rel.dot(up).abs() / tan_v - z);
        }
        Camera {
            eye: c + toward_eye * dist,
            look_at: c,
            fov_degrees,
        }
    }

    /// `Err` naming what is wrong: a non-finite point, the eye on the
    /// point it looks at, or a field of view outside (0°, 180°).
    pub fn check(&self) -> Result<(), String> {
        if !(self.eye.is_finite() && self.look_at.is_finite()) {
            return Err("the eye and the point looked at must be finite".into());
        }
        if (self.look_at - self.eye).length() < 1e-6 {
            return Err("the eye must not be the point it looks at".into());
        }
        if !(self.fov_degrees > 0.0 && self.fov_degrees < 180.0) {
            return Err(format!(
                "field of view {}° must be between 0 and 180",
                self.fov_degrees
            ));
        }
        Ok(())
    }

    /// Right, up and forward unit vectors; up is as close to +Y as the
    /// view allows (+Z when looking straight down or up).
    pub fn basis(&self) -> (Vec3, Vec3, Vec3) {
        let forward = (self.look_at - self.eye).normalize_or_zero();
        let mut right = forward.cross(Vec3::Y);
        if right.length() < 1e-6 {
            right = forward.cross(Vec3::Z);
        }
        let right = right.normalize_or_zero();
        (right, right.cross(forward), forward)
    }

    /// The pixel (x right, y down; `(0, 0)` the top-left corner) where `p`
    /// appears on a `w`×`h` picture; `None` behind the camera.
    pub fn project(&self, p: Vec3, w: u32, h: u32) -> Option<(f32, f32)> {
        let (right, up, forward) = self.basis();
        let d = p - self.eye;
        let depth = d.dot(forward);
        if depth <= 0.0 {
            return None;
        }
        let tan_h = (self.fov_degrees.to_radians() * 0.5).tan() as f32;
        let tan_v = tan_h * h as f32 / w as f32;
        let x = d.dot(right) / depth / tan_h;
        let y = d.dot(up) / depth / tan_v;
        Some(((x + 1.0) * 0.5 * w as f32, (1.0 - y) * 0.5 * h as f32))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn framing_fills_seventy_percent_of_the_binding_side() {
        for (lo, hi, w, h) in [
            (
                Vec3::new(-1.0, 0.0, 0.0),
                Vec3::new(1.0, 0.5, 0.0),
                960,
                540,
            ),
            (
                Vec3::new(-0.2, -1.0, -0.2),
                Vec3::new(0.2, 1.0, 0.2),
                960,
                540,
            ),
            (Vec3::splat(-0.5), Vec3::splat(0.5), 300, 400),
        ] {
            let cam = Camera::framing(lo, hi, 40.0, f64::from(w) / f64::from(h));
            let (mut x0, mut x1, mut y0, mut y1) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
            for i in 0..8 {
                let p = Vec3::new(
                    if i & 1 == 0 { lo.x } else { hi.x },
                    if i & 2 == 0 { lo.y } else { hi.y },
                    if i & 4 == 0 { lo.z } else { hi.z },
                );
                let (x, y) = cam.project(p, w, h).unwrap();
                (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
            }
            assert!(x0 >= -0.01 && x1 <= w as f32 + 0.01, "{x0}..{x1}");
            assert!(y0 >= -0.01 && y1 <= h as f32 + 0.01, "{y0}..{y1}");
            let fill = ((x1 - x0) / w as f32).max((y1 - y0) / h as f32);
            // Corners nearer than the centre project a little wider than
            // the box's half extents: at most FILL on the far side of the
            // centre, the span in between.
            assert!((0.6..=0.85).contains(&fill), "{lo}..{hi}: fill {fill}");
            let c = cam.project((lo + hi) * 0.5, w, h).unwrap();
            assert!((c.0 - w as f32 / 2.0).abs() < 0.5 && (c.1 - h as f32 / 2.0).abs() < 0.5);
        }
    }

    #[test]
    fn check_names_bad_cameras() {
        let ok = Camera {
            eye: Vec3::Z,
            look_at: Vec3::ZERO,
            fov_degrees: 40.0,
        };
        assert!(ok.check().is_ok());
        let same = Camera {
            eye: Vec3::ZERO,
            ..ok
        };
        assert!(same.check().unwrap_err().contains("eye"));
        let wide = Camera {
            fov_degrees: 180.0,
            ..ok
        };
        assert!(wide.check().unwrap_err().contains("field of view"));
    }
}
