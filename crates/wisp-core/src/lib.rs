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
//!   order, so results are bit-identical on any thread count;
//! - **density counts**: at a density keyframe's end every target region
//!   holds its members ([`density`]).
//!
//! Keyframes: position and boundary keyframes ([`PositionKeyframe`], with an
//! optional [`Morph`] for boundary morphs, whose members stay inside the
//! in-between shape along temporary targets: [`morph`]), density keyframes
//! ([`DensityKeyframe`] over [`Region`]s, refined by an adaptive kd-tree),
//! attribute keyframes, and plausibility testing of paths ([`Plausibility`]);
//! [`Simulation::stats`] reports what each steering keyframe did.
//!
//! Time: a run's step grid ([`Timing`]) and every keyframe's [`Window`], with
//! the checks scene validation shares ([`time`]). The solver is a module
//! tree under [`solver`]: the loop in `solver/mod.rs`, one child per stage.

#![cfg_attr(test, allow(clippy::unwrap_used))]

pub mod assign;
pub mod colliders;
pub mod density;
pub mod forces;
pub mod keyframe;
pub mod life;
pub mod morph;
pub mod motion;
pub mod noise;
pub mod particles;
pub mod plausibility;
pub mod region;
pub mod rng;
pub mod rotation;
pub mod route;
pub mod sink;
pub mod solver;
pub mod time;

pub use colliders::{Collider, ColliderShape};
pub use density::{DensityKeyframe, DensityStats, DensityTarget, Refine, RefineSchedule};
pub use forces::Force;
pub use keyframe::{
    Assignment, AttributeKeyframe, AttributeTarget, Avoid, Hold, PositionKeyframe, Scaling, Targets,
};
pub use life::{LifeSteps, Lifespans};
pub use particles::Particles;
pub use plausibility::{KeyframeStats, KeyframeSums, PathStats, Plausibility, PlausibilityStats};
pub use region::{Aabb, Ball, Morph, MorphField, Region, RegionRef};
pub use sink::{Frame, FrameSink, SinkError};
pub use solver::{SimError, SimSpec, Simulation};
pub use time::{Timing, TimingError, Window, WindowError, WindowSteps};

pub use glam::{Vec3, Vec4};
