//! [`FrameData`]: one frame read back from a cache file, owned.

use glam::{Quat, Vec3, Vec4};
use wisp_core::Frame;

use crate::encoder::Attributes;

/// One frame read back from a glb or ply file: owned structure of arrays.
///
/// `positions` and `colors` are always present; the optional attributes are
/// `Some` exactly when the file carries them. Every present array has
/// `positions.len()` elements.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FrameData {
    /// Frame number, when the file records it (glb node extras, ply comment).
    pub number: Option<u32>,
    /// Simulation time in seconds, when the file records it.
    pub time: Option<f32>,
    /// Positions, metres, +Y up.
    pub positions: Vec<Vec3>,
    /// Linear RGBA colours (from ply: decoded from 8-bit sRGB).
    pub colors: Vec<Vec4>,
    /// Velocities, m/s.
    pub velocities: Option<Vec<Vec3>>,
    /// Particle ids.
    pub ids: Option<Vec<u32>>,
    /// Radii, metres.
    pub radii: Option<Vec<f32>>,
    /// Ages, seconds.
    pub ages: Option<Vec<f32>>,
    /// Orientations, unit quaternions (x, y, z, w).
    pub orientations: Option<Vec<Quat>>,
}

impl FrameData {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// True when the frame holds no particles.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Copies the attributes of `frame` selected by `attributes` (position and
    /// colour always): what a cache written with `attributes` should read back as.
    pub fn from_frame(frame: &Frame<'_>, attributes: Attributes) -> Self {
        Self {
            number: Some(frame.number),
            time: Some(frame.time),
            positions: frame.position.to_vec(),
            colors: frame.color.to_vec(),
            velocities: attributes.velocity.then(|| frame.velocity.to_vec()),
            ids: attributes.id.then(|| frame.id.to_vec()),
            radii: attributes.radius.then(|| frame.radius.to_vec()),
            ages: attributes.age.then(|| frame.age.to_vec()),
            orientations: attributes.orientation.then(|| {
                let q = crate::encoder::orientation_floats(frame);
                q.chunks_exact(4).map(Quat::from_slice).collect()
            }),
        }
    }
}
