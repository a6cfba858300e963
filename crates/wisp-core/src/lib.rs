//! wisp-core — the keyframed particle solver.
//!
//! Implements the method of *Keyframing Particles of Physically Based Systems*:
//! free physics (forces and colliders) everywhere, and keyframes that steer
//! particles so that they arrive exactly where and when the artist asked.
//!
//! This crate does no file IO. A simulation is described by a [`SimSpec`]
//! (built by `wisp-scene` from a scene file), run by [`Simulation`], and every
//! finished frame is handed to a [`FrameSink`] (implemented by `wisp-export`).
//!
//! Invariants the tests hold this crate to:
//! - **exact arrival**: a particle under a position keyframe is at its target at
//!   the keyframe's end, to float rounding, whatever the forces;
//! - **determinism**: every random draw comes from [`rng`], a counter-based hash
//!   of (seed, particle id, step, purpose), and every reduction has a fixed
//!   order, so results are bit-identical on any thread count.

pub mod assign;
pub mod colliders;
pub mod forces;
pub mod keyframe;
pub mod noise;
pub mod particles;
pub mod rng;
pub mod sink;
pub mod solver;

pub use colliders::{Collider, ColliderShape};
pub use forces::Force;
pub use keyframe::{
    Assignment, AttributeKeyframe, AttributeTarget, Hold, PositionKeyframe, Scaling, Targets,
};
pub use particles::Particles;
pub use sink::{Frame, FrameSink, SinkError};
pub use solver::{SimError, SimSpec, Simulation, Timing};

pub use glam::{Vec3, Vec4};
