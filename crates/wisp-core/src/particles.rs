//! Particles as a structure of arrays: one `Vec` per attribute, so that the
//! solver streams only what it touches and exporters borrow what they need.

use glam::{Quat, Vec3, Vec4};

/// The particle state. Every array has the same length.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Particles {
    /// Position, metres.
    pub position: Vec<Vec3>,
    /// Velocity, metres per second.
    pub velocity: Vec<Vec3>,
    /// Linear RGBA colour.
    pub color: Vec<Vec4>,
    /// Radius, metres.
    pub radius: Vec<f32>,
    /// Stable id; equal to the index at emission.
    pub id: Vec<u32>,
    /// Seconds since emission.
    pub age: Vec<f32>,
    /// Index of the particle's group in [`crate::SimSpec::groups`].
    pub group: Vec<u16>,
    /// Where the particle was emitted (target of `"initial"` keyframes).
    pub initial_position: Vec<Vec3>,
    /// Orientation, a unit quaternion (x, y, z, w), world frame; empty in
    /// scenes that do not use orientation ([`crate::rotation`]), else one
    /// per particle like every array above.
    #[serde(default)]
    pub orientation: Vec<Quat>,
    /// Angular velocity, rad/s, world frame (empty with `orientation`).
    #[serde(default)]
    pub spin: Vec<Vec3>,
    /// Orientation at emission (target of `"initial"` orientation keyframes;
    /// empty with `orientation`).
    #[serde(default)]
    pub initial_orientation: Vec<Quat>,
}

impl Particles {
    /// Bytes of one particle's state in the solver (every array above), for
    /// memory estimates.
    pub const STATE_BYTES: usize =
        Self::FRAME_BYTES + std::mem::size_of::<u16>() + std::mem::size_of::<Vec3>();

    /// Bytes of one particle in a frame as the solver hands it to a sink
    /// (position, velocity, colour, radius, id, age): the writer's frame copy
    /// and the lossless `state` format hold exactly these.
    pub const FRAME_BYTES: usize = 2 * std::mem::size_of::<Vec3>()
        + std::mem::size_of::<Vec4>()
        + 3 * std::mem::size_of::<f32>();

    /// An empty set with room for `n` particles.
    pub fn with_capacity(n: usize) -> Self {
        Self {
            position: Vec::with_capacity(n),
            velocity: Vec::with_capacity(n),
            color: Vec::with_capacity(n),
            radius: Vec::with_capacity(n),
            id: Vec::with_capacity(n),
            age: Vec::with_capacity(n),
            group: Vec::with_capacity(n),
            initial_position: Vec::with_capacity(n),
            orientation: Vec::new(),
            spin: Vec::new(),
            initial_orientation: Vec::new(),
        }
    }

    /// Give every particle an orientation and angular velocity (scenes that
    /// use orientation): `f(i)` for particle `i`.
    pub fn set_orientations(&mut self, f: impl Fn(usize) -> (Quat, Vec3)) {
        let (q, w): (Vec<Quat>, Vec<Vec3>) = (0..self.len()).map(f).unzip();
        self.orientation = q.iter().map(|q| q.normalize()).collect();
        self.initial_orientation.clone_from(&self.orientation);
        self.spin = w;
    }

    /// True when particles carry orientations.
    pub fn has_orientation(&self) -> bool {
        !self.orientation.is_empty()
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.position.len()
    }

    /// True when there are no particles.
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }

    /// Append one particle; its id is its index.
    pub fn push(&mut self, position: Vec3, velocity: Vec3, color: Vec4, radius: f32, group: u16) {
        let id = self.position.len() as u32;
        self.position.push(position);
        self.velocity.push(velocity);
        self.color.push(color);
        self.radius.push(radius);
        self.id.push(id);
        self.age.push(0.0);
        self.group.push(group);
        self.initial_position.push(position);
    }
}

#[cfg(test)]
mod tests {
    use super::Particles;

    /// The sizes every memory estimate and the `state` format rely on: the
    /// format's documented 52 bytes a particle (docs/cache-format.md).
    #[test]
    fn per_particle_sizes() {
        assert_eq!(Particles::FRAME_BYTES, 12 + 12 + 16 + 4 + 4 + 4);
        assert_eq!(Particles::STATE_BYTES, Particles::FRAME_BYTES + 2 + 12);
    }
}
