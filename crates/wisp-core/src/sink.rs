//! The frame sink interface: the solver hands every finished frame to a sink;
//! every cache format implements it. Adding a format never touches the solver.

use glam::{Quat, Vec3, Vec4};

/// Error returned by a sink; the solver passes it through untouched.
pub type SinkError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// One finished frame, borrowing the solver's particle arrays.
///
/// All slices have the same length (the particle count). Frame 1 is the
/// state at t = 0.
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    /// Frame number, 1-based.
    pub number: u32,
    /// Simulation time of this frame in seconds (`(number - 1) / fps`).
    pub time: f32,
    /// Positions in metres, +Y up.
    pub position: &'a [Vec3],
    /// Velocities in metres per second.
    pub velocity: &'a [Vec3],
    /// Linear RGBA colour, alpha in `w`.
    pub color: &'a [Vec4],
    /// Particle radius in metres.
    pub radius: &'a [f32],
    /// Stable particle id (index at emission), unique in the cache.
    pub id: &'a [u32],
    /// Seconds since the particle was emitted.
    pub age: &'a [f32],
    /// Orientation (unit quaternion x, y, z, w): empty in scenes without
    /// orientations, else one per particle.
    pub orientation: &'a [Quat],
}

impl Frame<'_> {
    /// Number of particles in this frame.
    pub fn len(&self) -> usize {
        self.position.len()
    }

    /// True when the frame holds no particles.
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }
}

/// Receives frames in order, then `finish` once.
pub trait FrameSink {
    /// Write one frame. Frames arrive in increasing `number`, starting at 1.
    fn write_frame(&mut self, frame: &Frame<'_>) -> Result<(), SinkError>;

    /// Called once after the last frame: flush and make the output complete.
    fn finish(&mut self) -> Result<(), SinkError> {
        Ok(())
    }
}

/// A sink that discards frames (benchmarks, validation dry runs).
#[derive(Debug, Default)]
pub struct NullSink;

impl FrameSink for NullSink {
    fn write_frame(&mut self, _frame: &Frame<'_>) -> Result<(), SinkError> {
        Ok(())
    }
}

/// Fans each frame out to several sinks (one per output format).
#[derive(Default)]
pub struct MultiSink {
    sinks: Vec<Box<dyn FrameSink + Send>>,
}

impl MultiSink {
    /// An empty fan-out.
    pub fn new() -> Self {
        Self::default()
    }

    /// Add a sink; frames reach sinks in the order they were added.
    pub fn push(&mut self, sink: Box<dyn FrameSink + Send>) {
        self.sinks.push(sink);
    }
}

impl FrameSink for MultiSink {
    fn write_frame(&mut self, frame: &Frame<'_>) -> Result<(), SinkError> {
        self.sinks.iter_mut().try_for_each(|s| s.write_frame(frame))
    }

    fn finish(&mut self) -> Result<(), SinkError> {
        self.sinks.iter_mut().try_for_each(|s| s.finish())
    }
}
