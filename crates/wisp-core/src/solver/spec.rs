//! What a simulation is made from ([`SimSpec`]) and why it cannot run or
//! stopped ([`SimError`]).

use crate::colliders::Collider;
use crate::density::DensityKeyframe;
use crate::forces::Force;
use crate::keyframe::{AttributeKeyframe, PositionKeyframe, VelocityKeyframe};
use crate::life::Lifespans;
use crate::particles::Particles;
use crate::rotation::{OrientationKeyframe, Spin};
use crate::sink::SinkError;
use crate::time::Timing;

/// Everything a simulation needs, already validated at the scene level.
#[derive(Debug, Clone)]
pub struct SimSpec {
    /// Seed of every random draw.
    pub seed: u64,
    /// Time discretisation.
    pub timing: Timing,
    /// Initial particle state.
    pub particles: Particles,
    /// Group names, indexed by `Particles::group`.
    pub groups: Vec<String>,
    /// Forces, all acting on every particle.
    pub forces: Vec<Force>,
    /// Colliders, resolved in order after every step.
    pub colliders: Vec<Collider>,
    /// Position (and boundary) keyframes.
    pub position_keyframes: Vec<PositionKeyframe>,
    /// Density keyframes.
    pub density_keyframes: Vec<DensityKeyframe>,
    /// Velocity keyframes (paper §7).
    pub velocity_keyframes: Vec<VelocityKeyframe>,
    /// Colour, alpha and radius keyframes.
    pub attribute_keyframes: Vec<AttributeKeyframe>,
    /// What spins particles that carry orientations ([`crate::rotation`]).
    pub spin: Spin,
    /// Orientation keyframes (particles must carry orientations).
    pub orientation_keyframes: Vec<OrientationKeyframe>,
    /// When each particle is born and dies; `None`: all exist from the
    /// first frame to the last ([`crate::life`]).
    pub lifespans: Option<Lifespans>,
}

impl SimSpec {
    /// Free physics of `particles` (their groups named by `groups`) under
    /// `timing`, with no forces, colliders or keyframes yet: set the fields
    /// you need, e.g. `SimSpec { forces, ..SimSpec::new(seed, timing,
    /// particles, groups) }`.
    pub fn new(seed: u64, timing: Timing, particles: Particles, groups: Vec<String>) -> SimSpec {
        SimSpec {
            seed,
            timing,
            particles,
            groups,
            forces: Vec::new(),
            colliders: Vec::new(),
            position_keyframes: Vec::new(),
            density_keyframes: Vec::new(),
            velocity_keyframes: Vec::new(),
            attribute_keyframes: Vec::new(),
            spin: Spin::default(),
            orientation_keyframes: Vec::new(),
            lifespans: None,
        }
    }
}

/// Why a simulation cannot run or stopped.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// fps, substeps or frames out of range.
    #[error("invalid timing: {0}")]
    Timing(String),
    /// A keyframe that cannot be honoured.
    #[error("{label}: {message}")]
    Keyframe {
        /// Which keyframe (its label).
        label: String,
        /// What is wrong.
        message: String,
    },
    /// A checkpoint that cannot be restored into this simulation.
    #[error("checkpoint: {0}")]
    Checkpoint(String),
    /// A shard that does not exist, or sharding too late.
    #[error("{0}")]
    Shard(String),
    /// The flag of `Simulation::stop_when` was set during a frame.
    #[error("stopped")]
    Stopped,
    /// A frame sink failed.
    #[error("writing frame {frame}: {source}")]
    Sink {
        /// Frame number being written.
        frame: u32,
        /// The sink's error.
        source: SinkError,
    },
}

impl SimError {
    /// A [`SimError::Keyframe`] about the keyframe labelled `label`.
    pub(crate) fn keyframe(label: &str, message: impl Into<String>) -> SimError {
        SimError::Keyframe {
            label: label.to_string(),
            message: message.into(),
        }
    }
}
