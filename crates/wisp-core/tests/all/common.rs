//! Fixtures the tests share: a spec of free physics, particle clouds, a
//! sink that keeps one frame, and strategies.

use proptest::prelude::*;
use wisp_core::sink::{Frame, FrameSink, SinkError};
use wisp_core::*;

/// Free physics of `particles`, all in one group `g`, under `timing`: set
/// the fields a test needs with `SimSpec { .., ..spec(..) }`.
pub fn spec(seed: u64, timing: Timing, particles: Particles) -> SimSpec {
    SimSpec::new(seed, timing, particles, vec!["g".into()])
}

/// A timing the test knows to be valid.
pub fn timing(fps: f32, substeps: u32, frames: u32) -> Timing {
    Timing::new(fps, substeps, frames).unwrap()
}

/// `n` particles at rest, uniform in `ball` (draws keyed by `seed`), radius
/// 0.01, white, in group 0.
pub fn cloud(ball: Ball, n: usize, seed: u64) -> Particles {
    let mut p = Particles::with_capacity(n);
    for q in ball.sample(n, seed) {
        p.push(q, Vec3::ZERO, Vec4::ONE, 0.01, 0);
    }
    p
}

/// Positions at one frame.
pub struct Capture {
    /// The frame (1-based) whose positions are kept.
    pub at_frame: u32,
    /// Its positions, once written.
    pub positions: Vec<Vec3>,
    /// Its velocities, once written.
    pub velocities: Vec<Vec3>,
}

impl Capture {
    /// Keeps the positions of frame `at_frame`.
    pub fn at(at_frame: u32) -> Capture {
        Capture {
            at_frame,
            positions: vec![],
            velocities: vec![],
        }
    }
}

impl FrameSink for Capture {
    fn write_frame(&mut self, frame: &Frame<'_>) -> Result<(), SinkError> {
        if frame.number == self.at_frame {
            self.positions = frame.position.to_vec();
            self.velocities = frame.velocity.to_vec();
        }
        Ok(())
    }
}

/// An array as a vector.
pub fn v3(a: [f32; 3]) -> Vec3 {
    Vec3::from_array(a)
}

/// Any of the four scalings.
pub fn scaling() -> impl Strategy<Value = Scaling> {
    prop_oneof![
        Just(Scaling::Linear),
        Just(Scaling::EaseIn),
        Just(Scaling::EaseOut),
        Just(Scaling::Smooth)
    ]
}
