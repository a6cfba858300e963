//! Cameras: orthographic views along the axes, a perspective look-at, and
//! automatic framing of a bounding box.

use glam::Vec3;
use std::fmt;
use std::str::FromStr;

use crate::PreviewError;

/// An axis-aligned box, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// Smallest corner.
    pub min: Vec3,
    /// Largest corner.
    pub max: Vec3,
}

impl Bounds {
    /// The box of one point.
    pub fn point(p: Vec3) -> Self {
        Self { min: p, max: p }
    }

    /// The box around the finite points of `points`; `None` when there are none.
    pub fn of(points: &[Vec3]) -> Option<Self> {
        let mut it = points.iter().copied().filter(|p| p.is_finite());
        let first = it.next()?;
        Some(it.fold(Self::point(first), |b, p| Self {
            min: b.min.min(p),
            max: b.max.max(p),
        }))
    }

    /// The box around both boxes.
    pub fn union(self, other: Self) -> Self {
        Self {
            min: self.min.min(other.min),
            max: self.max.max(other.max),
        }
    }

    /// The box grown by `by` metres on every side.
    pub fn expanded(self, by: f32) -> Self {
        Self {
            min: self.min - Vec3::splat(by),
            max: self.max + Vec3::splat(by),
        }
    }

    /// Centre of the box.
    pub fn center(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }

    /// Edge lengths.
    pub fn size(&self) -> Vec3 {
        self.max - self.min
    }

    /// True when `p` lies inside or on the box.
    pub fn contains(&self, p: Vec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }

    fn corners(&self) -> [Vec3; 8] {
        let (a, b) = (self.min, self.max);
        [
            Vec3::new(a.x, a.y, a.z),
            Vec3::new(b.x, a.y, a.z),
            Vec3::new(a.x, b.y, a.z),
            Vec3::new(b.x, b.y, a.z),
            Vec3::new(a.x, a.y, b.z),
            Vec3::new(b.x, a.y, b.z),
            Vec3::new(a.x, b.y, b.z),
            Vec3::new(b.x, b.y, b.z),
        ]
    }
}

/// Where the camera looks from. +Y is up in every view but `Top`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum View {
    /// Orthographic, from +Z looking along −Z: +X right, +Y up.
    #[default]
    Front,
    /// Orthographic, from +X looking along −X: −Z right, +Y up.
    Side,
    /// Orthographic, from +Y looking down: +X right, −Z up (the front at the bottom).
    Top,
    /// Perspective three-quarter view from the front right, slightly above.
    Perspective,
}

impl View {
    /// Every view, in the order `--view` lists them.
    pub const ALL: [View; 4] = [View::Front, View::Side, View::Top, View::Perspective];

    /// The name `--view` takes.
    pub fn name(self) -> &'static str {
        match self {
            View::Front => "front",
            View::Side => "side",
            View::Top => "top",
            View::Perspective => "persp",
        }
    }

    /// (forward, up) of the view.
    fn axes(self) -> (Vec3, Vec3) {
        match self {
            View::Front => (Vec3::NEG_Z, Vec3::Y),
            View::Side => (Vec3::NEG_X, Vec3::Y),
            View::Top => (Vec3::NEG_Y, Vec3::NEG_Z),
            // From (0.55, 0.45, 1) × distance, looking back at the target.
            View::Perspective => (-Vec3::new(0.55, 0.45, 1.0).normalize(), Vec3::Y),
        }
    }
}

impl fmt::Display for View {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for View {
    type Err = PreviewError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "front" => Ok(View::Front),
            "side" => Ok(View::Side),
            "top" => Ok(View::Top),
            "persp" | "perspective" => Ok(View::Perspective),
            other => Err(PreviewError::InvalidOption(format!(
                "unknown view \"{other}\" (known: front, side, top, persp)"
            ))),
        }
    }
}

/// How camera space maps to the picture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Projection {
    /// Parallel projection; `half_height` metres from the centre to the top edge.
    Orthographic {
        /// Half the visible height, metres (> 0).
        half_height: f32,
    },
    /// Pinhole projection.
    Perspective {
        /// Vertical field of view, radians, in (0, π).
        fov_y: f32,
        /// Points nearer than this (metres along the view direction) are not drawn.
        near: f32,
    },
}

/// A point seen by the camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projected {
    /// Horizontal pixel coordinate; pixel `i` spans `[i, i + 1)`, so its centre is `i + 0.5`.
    pub x: f32,
    /// Vertical pixel coordinate, downwards from the top edge.
    pub y: f32,
    /// Distance along the view direction from the eye, metres.
    pub depth: f32,
    /// Pixels per metre at this depth (for sizing splats).
    pub pixels_per_metre: f32,
}

/// A camera: an eye, an orthonormal frame and a projection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    eye: Vec3,
    right: Vec3,
    up: Vec3,
    forward: Vec3,
    projection: Projection,
}

/// The margin `wisp preview` frames with: 4 % of the framed size free on
/// each side.
pub const DEFAULT_MARGIN: f32 = 0.04;

/// Vertical field of view of [`View::Perspective`] framing: 35°, a normal lens.
pub const DEFAULT_FOV_Y: f32 = 35.0 * std::f32::consts::PI / 180.0;

/// What [`Camera::fit`] frames: the view's axes and the box's centre and corners.
struct Frame {
    right: Vec3,
    up: Vec3,
    forward: Vec3,
    center: Vec3,
    corners: [Vec3; 8],
}

impl Frame {
    /// The perspective eye and projection showing every corner within the
    /// field of view narrowed by `margin`, the box's picture centred.
    fn fit_perspective(&self, aspect: f32, margin: f32) -> (Vec3, Projection) {
        let (right, up, forward) = (self.right, self.up, self.forward);
        let (center, corners) = (self.center, self.corners);
        let tan_y = (DEFAULT_FOV_Y * 0.5).tan() / (1.0 + 2.0 * margin);
        let tan_x = tan_y * aspect;
        // Eye at target − d·forward; corner q is inside when |x| ≤ tan·(d + z).
        let distance = |target: Vec3| {
            corners.iter().fold(0.0f32, |d, &q| {
                let rel = q - target;
                let (x, y, z) = (rel.dot(right), rel.dot(up), rel.dot(forward));
                d.max(x.abs() / tan_x - z).max(y.abs() / tan_y - z)
            })
        };
        let mut target = center;
        let mut d = distance(target);
        if d.is_nan() || d <= 1e-6 {
            d = 1.0 / tan_y;
        } else {
            // Perspective draws the near side of the box larger: pan so the
            // box's picture is centred, then back off until it fits again.
            for _ in 0..3 {
                target += self.off_centre(target - forward * d);
                d = distance(target);
            }
        }
        let eye = target - forward * d;
        let nearest = corners
            .iter()
            .map(|&q| (q - eye).dot(forward))
            .fold(f32::MAX, f32::min);
        let projection = Projection::Perspective {
            fov_y: DEFAULT_FOV_Y,
            near: (nearest * 0.5).max(d * 1e-3),
        };
        (eye, projection)
    }

    /// How far, at the box centre's depth, the middle of the box's
    /// perspective picture from `eye` lies off the view axis.
    fn off_centre(&self, eye: Vec3) -> Vec3 {
        let (right, up, forward) = (self.right, self.up, self.forward);
        let (mut lo, mut hi) = (glam::Vec2::MAX, glam::Vec2::MIN);
        for q in self.corners {
            let rel = q - eye;
            let t = glam::Vec2::new(rel.dot(right), rel.dot(up)) / rel.dot(forward);
            lo = lo.min(t);
            hi = hi.max(t);
        }
        let mid = (lo + hi) * 0.5;
        let depth = (self.center - eye).dot(forward);
        (right * mid.x + up * mid.y) * depth
    }

    /// The orthographic eye and projection framing the box's extent across
    /// the view plus `margin`, the eye behind everything (`diag` is the
    /// box's diagonal).
    fn fit_orthographic(&self, diag: f32, aspect: f32, margin: f32) -> (Vec3, Projection) {
        let (right, up, forward) = (self.right, self.up, self.forward);
        let (mut lo_r, mut hi_r, mut lo_u, mut hi_u) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
        for q in self.corners {
            let (r, u) = (q.dot(right), q.dot(up));
            lo_r = lo_r.min(r);
            hi_r = hi_r.max(r);
            lo_u = lo_u.min(u);
            hi_u = hi_u.max(u);
        }
        let mut half =
            ((hi_u - lo_u) * 0.5).max((hi_r - lo_r) * 0.5 / aspect) * (1.0 + 2.0 * margin);
        if half.is_nan() || half <= 1e-6 {
            half = 1.0;
        }
        let projection = Projection::Orthographic { half_height: half };
        let along = self.center.dot(forward);
        let framed = right * ((lo_r + hi_r) * 0.5) + up * ((lo_u + hi_u) * 0.5) + forward * along;
        // Behind everything, so every point has a positive depth.
        let eye = framed - forward * (diag * 0.5 + 1.0);
        (eye, projection)
    }
}

impl Camera {
    /// A camera at `eye` looking at `target`, with `up` hinting which way is up.
    ///
    /// # Errors
    /// [`PreviewError::InvalidCamera`] when a value is not finite, `eye` equals
    /// `target`, `up` is parallel to the view direction, or the projection's
    /// parameters are out of range.
    pub fn look_at(
        eye: Vec3,
        target: Vec3,
        up: Vec3,
        projection: Projection,
    ) -> Result<Self, PreviewError> {
        if !(eye.is_finite() && target.is_finite() && up.is_finite()) {
            return Err(PreviewError::InvalidCamera(
                "non-finite eye, target or up".into(),
            ));
        }
        let forward = (target - eye).normalize_or_zero();
        let right = forward.cross(up).normalize_or_zero();
        if forward == Vec3::ZERO || right == Vec3::ZERO {
            return Err(PreviewError::InvalidCamera(
                "the eye must differ from the target and up must not be parallel to the view"
                    .into(),
            ));
        }
        match projection {
            Projection::Orthographic { half_height }
                if !(half_height > 0.0 && half_height.is_finite()) =>
            {
                return Err(PreviewError::InvalidCamera(format!(
                    "orthographic half height must be positive, got {half_height}"
                )))
            }
            Projection::Perspective { fov_y, near }
                if !(fov_y > 0.0
                    && fov_y < std::f32::consts::PI
                    && near > 0.0
                    && near.is_finite()) =>
            {
                return Err(PreviewError::InvalidCamera(format!(
                    "perspective needs 0 < fov_y < π and near > 0, got fov_y {fov_y}, near {near}"
                )))
            }
            _ => {}
        }
        Ok(Self {
            eye,
            right,
            up: right.cross(forward),
            forward,
            projection,
        })
    }

    /// A camera for `view` that shows all of `bounds` in a picture of
    /// `aspect` = width / height, leaving `margin` (a fraction of the framed
    /// size, e.g. 0.08) free around it. Orthographic views centre the box;
    /// the perspective view looks at its centre from the distance at which
    /// every corner is inside the field of view. A box of zero size gets a
    /// one-metre view around it.
    pub fn fit(view: View, bounds: Bounds, aspect: f32, margin: f32) -> Self {
        let aspect = if aspect > 0.0 && aspect.is_finite() {
            aspect
        } else {
            1.0
        };
        let margin = if margin >= 0.0 && margin.is_finite() {
            margin
        } else {
            0.0
        };
        let (forward, up_hint) = view.axes();
        let right = forward.cross(up_hint).normalize();
        let up = right.cross(forward);
        let frame = Frame {
            right,
            up,
            forward,
            center: bounds.center(),
            corners: bounds.corners(),
        };
        let (eye, projection) = if view == View::Perspective {
            frame.fit_perspective(aspect, margin)
        } else {
            frame.fit_orthographic(bounds.size().length(), aspect, margin)
        };
        Self {
            eye,
            right,
            up,
            forward,
            projection,
        }
    }

    /// The eye position.
    pub fn eye(&self) -> Vec3 {
        self.eye
    }

    /// Unit view direction.
    pub fn forward(&self) -> Vec3 {
        self.forward
    }

    /// Unit up direction of the picture.
    pub fn up(&self) -> Vec3 {
        self.up
    }

    /// Unit right direction of the picture.
    pub fn right(&self) -> Vec3 {
        self.right
    }

    /// The projection.
    pub fn projection(&self) -> Projection {
        self.projection
    }

    /// `p` in camera space: (right, up, depth).
    pub fn to_camera(&self, p: Vec3) -> Vec3 {
        let rel = p - self.eye;
        Vec3::new(rel.dot(self.right), rel.dot(self.up), rel.dot(self.forward))
    }

    /// Where `p` lands in a `width` × `height` picture; `None` when it is not
    /// finite or (perspective) nearer than the near plane. Points outside the
    /// picture are still returned.
    pub fn project(&self, p: Vec3, width: u32, height: u32) -> Option<Projected> {
        self.project_camera(self.to_camera(p), width as f32, height as f32)
    }

    /// [`Camera::project`] of a camera-space point.
    pub(crate) fn project_camera(&self, c: Vec3, width: f32, height: f32) -> Option<Projected> {
        if !c.is_finite() {
            return None;
        }
        let scale = match self.projection {
            Projection::Orthographic { half_height } => height * 0.5 / half_height,
            Projection::Perspective { fov_y, near } => {
                if c.z < near {
                    return None;
                }
                height * 0.5 / ((fov_y * 0.5).tan() * c.z)
            }
        };
        Some(Projected {
            x: width * 0.5 + c.x * scale,
            y: height * 0.5 - c.y * scale,
            depth: c.z,
            pixels_per_metre: scale,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bounds() -> Bounds {
        Bounds {
            min: Vec3::new(-1.0, 0.0, -0.5),
            max: Vec3::new(3.0, 2.0, 0.5),
        }
    }

    #[test]
    fn views_parse_and_print() {
        for v in View::ALL {
            assert_eq!(v.name().parse::<View>().ok(), Some(v));
        }
        assert!("diagonal".parse::<View>().is_err());
    }

    #[test]
    fn fitted_views_contain_every_corner_inside_the_margin() {
        let (w, h) = (800u32, 600u32);
        for view in View::ALL {
            let cam = Camera::fit(view, bounds(), w as f32 / h as f32, 0.05);
            for q in bounds().corners() {
                let p = cam.project(q, w, h).expect("in front of the camera");
                assert!(p.x >= 0.0 && p.x <= w as f32, "{view}: x {}", p.x);
                assert!(p.y >= 0.0 && p.y <= h as f32, "{view}: y {}", p.y);
                assert!(p.depth > 0.0, "{view}: depth {}", p.depth);
            }
        }
    }

    #[test]
    fn front_view_maps_axes_to_the_picture() {
        let cam = Camera::fit(View::Front, bounds(), 4.0 / 3.0, 0.0);
        let c = cam.project(bounds().center(), 800, 600).expect("visible");
        assert!((c.x - 400.0).abs() < 1e-3 && (c.y - 300.0).abs() < 1e-3);
        let right = cam
            .project(bounds().center() + Vec3::X, 800, 600)
            .expect("visible");
        let up = cam
            .project(bounds().center() + Vec3::Y, 800, 600)
            .expect("visible");
        assert!(right.x > c.x && (right.y - c.y).abs() < 1e-3);
        assert!(up.y < c.y && (up.x - c.x).abs() < 1e-3);
        // The box is 4 m wide, 2 m high: width limits, 4 m over 800 px.
        assert!((c.pixels_per_metre - 200.0).abs() < 1e-3);
    }

    #[test]
    fn side_and_top_views_orient_as_documented() {
        let b = bounds();
        let side = Camera::fit(View::Side, b, 1.0, 0.1);
        let c = side.project(b.center(), 100, 100).expect("visible");
        let z = side
            .project(b.center() + Vec3::NEG_Z * 0.1, 100, 100)
            .expect("visible");
        assert!(z.x > c.x, "side view: -Z is to the right");
        let top = Camera::fit(View::Top, b, 1.0, 0.1);
        let c = top.project(b.center(), 100, 100).expect("visible");
        let z = top
            .project(b.center() + Vec3::Z * 0.1, 100, 100)
            .expect("visible");
        let x = top
            .project(b.center() + Vec3::X * 0.1, 100, 100)
            .expect("visible");
        assert!(z.y > c.y, "top view: +Z (the front) is down");
        assert!(x.x > c.x, "top view: +X is to the right");
    }

    #[test]
    fn perspective_framing_centres_the_box() {
        for aspect in [0.5, 4.0 / 3.0, 3.0] {
            let (w, h) = ((400.0 * aspect) as u32, 400u32);
            let cam = Camera::fit(View::Perspective, bounds(), aspect, 0.05);
            let (mut lo, mut hi) = (glam::Vec2::MAX, glam::Vec2::MIN);
            for q in bounds().corners() {
                let p = cam.project(q, w, h).expect("visible");
                lo = lo.min(glam::Vec2::new(p.x, p.y));
                hi = hi.max(glam::Vec2::new(p.x, p.y));
            }
            let mid = (lo + hi) * 0.5;
            assert!(
                (mid.x - w as f32 / 2.0).abs() < 0.02 * w as f32,
                "{aspect}: {mid}"
            );
            assert!(
                (mid.y - h as f32 / 2.0).abs() < 0.02 * h as f32,
                "{aspect}: {mid}"
            );
            // And it is tight: one side of the box touches the margin.
            let fill = ((hi.x - lo.x) / w as f32).max((hi.y - lo.y) / h as f32);
            assert!(fill > 0.8, "{aspect}: fills {fill}");
        }
    }

    #[test]
    fn perspective_hides_points_behind_the_eye() {
        let cam = Camera::fit(View::Perspective, bounds(), 1.0, 0.0);
        let behind = cam.eye() - cam.forward();
        assert!(cam.project(behind, 100, 100).is_none());
        let far = cam.project(bounds().center(), 100, 100).expect("visible");
        let near = cam
            .project(bounds().center() - cam.forward() * 0.5, 100, 100)
            .expect("visible");
        assert!(near.pixels_per_metre > far.pixels_per_metre);
    }

    #[test]
    fn degenerate_boxes_get_a_one_metre_view() {
        let cam = Camera::fit(
            View::Front,
            Bounds::point(Vec3::new(2.0, 1.0, 0.0)),
            1.0,
            0.1,
        );
        assert_eq!(
            cam.projection(),
            Projection::Orthographic { half_height: 1.0 }
        );
        let p = cam
            .project(Vec3::new(2.0, 1.0, 0.0), 64, 64)
            .expect("visible");
        assert_eq!((p.x, p.y), (32.0, 32.0));
    }

    #[test]
    fn look_at_refuses_degenerate_cameras() {
        let ortho = Projection::Orthographic { half_height: 1.0 };
        assert!(Camera::look_at(Vec3::ZERO, Vec3::ZERO, Vec3::Y, ortho).is_err());
        assert!(Camera::look_at(Vec3::Y, Vec3::ZERO, Vec3::Y, ortho).is_err());
        assert!(Camera::look_at(
            Vec3::Z,
            Vec3::ZERO,
            Vec3::Y,
            Projection::Orthographic { half_height: 0.0 }
        )
        .is_err());
        let persp = Projection::Perspective {
            fov_y: 0.7,
            near: 0.01,
        };
        let cam = Camera::look_at(Vec3::Z * 5.0, Vec3::ZERO, Vec3::Y, persp).expect("valid");
        let p = cam.project(Vec3::ZERO, 200, 100).expect("visible");
        assert_eq!((p.x, p.y), (100.0, 50.0));
        assert!((p.depth - 5.0).abs() < 1e-6);
    }
}
