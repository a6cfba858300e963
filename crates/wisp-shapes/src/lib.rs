//! wisp-shapes — the target shapes of boundary keyframes.
//!
//! A boundary keyframe (paper §5) sends every selected particle to a point
//! sampled inside a target shape. This crate builds those shapes from
//! parameters and from bytes (it does no file IO: loaders take the file's
//! bytes and, where a format references other files, a resolver closure), and
//! answers the questions the solver asks of them through one trait, [`Shape`]:
//! inside test, signed distance, bounds, measure, and deterministic sampling.
//!
//! | shape | built by | dimension | signed distance |
//! |---|---|---|---|
//! | ball | [`Sphere`] | 3 | exact |
//! | axis-aligned box | [`Cuboid`] | 3 | exact |
//! | polygon with holes | [`PlanarShape::polygon`] | 2, or 3 with `depth` | exact |
//! | text | [`PlanarShape::text`] with a [`Font`] | 2, or 3 with `depth` | exact; a lower bound where glyphs overlap |
//! | image | [`ImageShape::from_bytes`] | 2, or 3 with `depth` | exact (to the union of pixel squares) |
//! | triangle mesh (OBJ, glTF, STL, PLY), volume | [`MeshShape::new`] with [`Fill::Volume`] | 3 | exact distance; sign by parity (closed) or winding number (open) |
//! | triangle mesh, surface | [`MeshShape::new`] with [`Fill::Surface`] | 2 | unsigned, exact |
//!
//! Guarantees:
//! - **Conventions**: glam [`Vec3`], metres, +Y up. Flat (2D) shapes lie in the
//!   plane `z = center.z`, facing +Z, placed at their `center`; with a `depth`
//!   they are extruded symmetrically about that plane and become solids.
//! - **Every sample lies inside** its shape (tests check it against independent
//!   inside tests).
//! - **Determinism**: sample `i` of a run is a pure function of (seed, i), so
//!   results never depend on the thread count. [`Sampling::BlueNoise`] keeps
//!   every pair at least `0.6 ×` [`ideal_spacing`] apart.
//! - **Bad input is an error, never a panic**: NaN or infinite coordinates,
//!   fewer than three points, zero area, missing glyphs, corrupt fonts, images
//!   or meshes, and volume fill of a mesh that encloses nothing are
//!   [`ShapeError`]s. Open meshes fill their volume by the generalized
//!   winding number (closed ones by exact ray parity).
//!   Self-intersecting polygons are repaired: edges are split where they cross
//!   and the region is filled by the even-odd rule.
//! - **Fast queries**: inside tests and distances go through bounding-volume
//!   hierarchies, O(log n) in the number of edges or triangles; uniform
//!   sampling picks triangles from alias tables (O(1)) and runs in parallel.
//! - **Colours**: [`ImageShape`] samples carry their pixel's linear RGBA
//!   ([`Shape::sample_with_colors`]); [`ImageShape::pixel_points`] gives one
//!   point per qualifying pixel for "one particle per pixel".
//! - **Colliders**: a volume [`MeshShape`] (closed or open) gives its exact signed distance and
//!   normal ([`MeshShape::distance_and_normal`]), which `wisp-scene` adapts to
//!   wisp-core's `SolidSdf` collider trait.
//!
//! Morphing between shapes uses the blended signed distance
//! `(1-w)·d0 + w·d1` ([`blend`], [`MorphShape`]).
//!
//! ```
//! use wisp_shapes::{Font, PlanarShape, Sampling, Shape, TextOptions};
//! let font = Font::embedded();
//! let opts = TextOptions { size: 0.5, ..TextOptions::default() };
//! let howdy = PlanarShape::text("Howdy", &font, &opts).unwrap();
//! let points = howdy.sample(1000, 42, Sampling::BlueNoise);
//! assert_eq!(points.len(), 1000);
//! assert!(points.iter().all(|p| howdy.contains(*p)));
//! ```

#![cfg_attr(test, allow(clippy::unwrap_used))]

mod bvh;
mod contain;
mod error;
mod image_shape;
mod mesh;
mod morph;
mod planar;
mod primitives;
mod rng;
pub mod sampling;
mod text;

pub use contain::panic_is_contained;
pub use error::ShapeError;
pub use image_shape::{ImageOptions, ImageShape, PixelPoint, MAX_PIXELS};
pub use mesh::{Fill, MeshShape, TriMesh};
pub use morph::{blend, MorphShape};
pub use planar::PlanarShape;
pub use primitives::{Cuboid, Sphere};
pub use sampling::{ideal_spacing, min_pairwise_distance, Sampling};
pub use text::{Font, TextOptions, TextOutline};

pub use glam::{Vec3, Vec4};

use std::sync::Arc;

/// Points sampled from a shape, with per-point colours when the shape has them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Samples {
    /// Positions, m.
    pub points: Vec<Vec3>,
    /// Linear RGBA colour of each point ([`ImageShape`]); `None` for uncoloured shapes.
    pub colors: Option<Vec<Vec4>>,
}

/// A region of space that particles can be sent to.
///
/// Implementations are immutable after construction and `Send + Sync`, so one
/// shape can be shared (`Arc<dyn Shape>`) by the solver's threads.
pub trait Shape: Send + Sync {
    /// Whether `p` is inside. Points within a tolerance of the boundary count
    /// as inside (about 1e-6 of the shape's size and position, so that f32
    /// rounding of a sample never puts it outside). For flat shapes: on the
    /// plane and inside the 2D region; for surface meshes: on the surface.
    fn contains(&self, p: Vec3) -> bool;

    /// Signed distance to the boundary, metres, negative inside. Each shape
    /// documents whether it is exact or a bound that never exceeds the true
    /// magnitude. Flat shapes have no interior in 3D: off the plane this is the
    /// exact (positive) distance to the region; on the plane it is the
    /// in-plane signed distance.
    fn signed_distance(&self, p: Vec3) -> f32;

    /// Distance from `p` to the shape, 0 inside: the `sqrdist` of plausibility's h_s is its square.
    fn distance_to_surface_outside(&self, p: Vec3) -> f32 {
        self.signed_distance(p).max(0.0)
    }

    /// Axis-aligned bounds `(min, max)`, metres.
    fn bounds(&self) -> (Vec3, Vec3);

    /// Area (m², flat shapes and surfaces) or volume (m³, solids).
    fn measure(&self) -> f32;

    /// 2 for flat shapes and surfaces (measure is an area), 3 for solids.
    fn dimension(&self) -> u8;

    /// Uniform sample number `index` of the run `seed`: a pure function of its
    /// arguments, uniform in area or volume, always inside.
    fn uniform_point(&self, seed: u64, index: u64) -> Vec3;

    /// A cheap draw for rejection sampling: a point uniform (with constant
    /// density) over a region that contains the shape, and whether it still
    /// has to pass [`Shape::accepts_proposal`]. Blue-noise sampling checks
    /// spacing first and runs the (possibly costly) test only on the few
    /// candidates that survive it; the two filters commute, so the result is
    /// the same as testing first. Default: [`Shape::uniform_point`], no test.
    fn proposal(&self, seed: u64, index: u64) -> (Vec3, bool) {
        (self.uniform_point(seed, index), false)
    }

    /// The inside test a proposal marked as needing one must pass. Default: [`Shape::contains`].
    fn accepts_proposal(&self, p: Vec3) -> bool {
        self.contains(p)
    }

    /// Colour (linear RGBA) of the shape at `p`, for shapes that carry colour (images).
    fn color_at(&self, _p: Vec3) -> Option<Vec4> {
        None
    }

    /// `n` points inside the shape, deterministic for `seed` (see [`sampling`]).
    fn sample(&self, n: usize, seed: u64, sampling: Sampling) -> Vec<Vec3> {
        sampling::sample(self, n, seed, sampling)
    }

    /// [`Shape::sample`] plus the colour at each point when the shape has colours.
    fn sample_with_colors(&self, n: usize, seed: u64, sampling: Sampling) -> Samples {
        let points = self.sample(n, seed, sampling);
        let colors = if points.first().and_then(|p| self.color_at(*p)).is_some() {
            Some(
                points
                    .iter()
                    .map(|p| self.color_at(*p).unwrap_or(Vec4::ONE))
                    .collect(),
            )
        } else {
            None
        };
        Samples { points, colors }
    }
}

impl<T: Shape + ?Sized> Shape for Arc<T> {
    fn contains(&self, p: Vec3) -> bool {
        (**self).contains(p)
    }
    fn signed_distance(&self, p: Vec3) -> f32 {
        (**self).signed_distance(p)
    }
    fn distance_to_surface_outside(&self, p: Vec3) -> f32 {
        (**self).distance_to_surface_outside(p)
    }
    fn bounds(&self) -> (Vec3, Vec3) {
        (**self).bounds()
    }
    fn measure(&self) -> f32 {
        (**self).measure()
    }
    fn dimension(&self) -> u8 {
        (**self).dimension()
    }
    fn uniform_point(&self, seed: u64, index: u64) -> Vec3 {
        (**self).uniform_point(seed, index)
    }
    fn proposal(&self, seed: u64, index: u64) -> (Vec3, bool) {
        (**self).proposal(seed, index)
    }
    fn accepts_proposal(&self, p: Vec3) -> bool {
        (**self).accepts_proposal(p)
    }
    fn color_at(&self, p: Vec3) -> Option<Vec4> {
        (**self).color_at(p)
    }
}

/// Check that a parameter is finite, naming it in the error.
pub(crate) fn finite(what: &str, v: f32) -> Result<f32, ShapeError> {
    if !v.is_finite() {
        Err(ShapeError::NotFinite {
            what: what.to_string(),
        })
    } else if v.abs() > MAX_COORDINATE {
        Err(ShapeError::TooLarge {
            what: what.to_string(),
            value: v as f64,
        })
    } else {
        Ok(v)
    }
}

/// Largest magnitude of a coordinate or size, m. Beyond it areas and volumes
/// (and squared distances) overflow f32, so shapes would report infinite
/// measures and sampling would produce NaN; 1e12 m is ~7 times the Earth–Sun
/// distance.
pub const MAX_COORDINATE: f32 = 1e12;

/// Errors unless every coordinate of the box `lo..hi` is within [`MAX_COORDINATE`].
pub(crate) fn within_range(what: &str, lo: glam::DVec3, hi: glam::DVec3) -> Result<(), ShapeError> {
    let m = lo.abs().max(hi.abs()).max_element();
    if m > MAX_COORDINATE as f64 {
        return Err(ShapeError::TooLarge {
            what: what.to_string(),
            value: m,
        });
    }
    Ok(())
}

/// Check that a vector is finite, naming it in the error.
pub(crate) fn finite3(what: &str, v: Vec3) -> Result<Vec3, ShapeError> {
    for x in v.to_array() {
        finite(what, x)?;
    }
    Ok(v)
}
