//! Time: the step grid of a run ([`Timing`]) and the window a keyframe acts
//! in ([`Window`]), each with the one check it must pass.
//!
//! `dt = 1 / (fps · substeps)`; frame 1 is t = 0 and frame `f` is
//! t = (f - 1) / fps. Keyframe times are rounded to the nearest step
//! ([`Timing::step_at`]) and a steering keyframe must span at least one step.
//! [`Simulation::new`](crate::Simulation::new) runs these checks on every
//! spec; scene validation can call the same functions and word the typed
//! errors its own way.

/// Time discretisation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    /// Frames per second (> 0).
    pub fps: f32,
    /// Integration steps per frame (≥ 1).
    pub substeps: u32,
    /// Number of frames written; frame 1 is t = 0.
    pub frames: u32,
}

/// Why a [`Timing`] cannot run.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum TimingError {
    /// fps is not finite or not positive.
    #[error("fps must be positive, got {0}")]
    Fps(f32),
    /// substeps is 0.
    #[error("substeps and frames must be at least 1")]
    Substeps,
    /// frames is 0.
    #[error("substeps and frames must be at least 1")]
    Frames,
}

impl Timing {
    /// A checked timing: fps finite and positive, at least one substep and
    /// one frame (see [`Timing::check`]).
    pub fn new(fps: f32, substeps: u32, frames: u32) -> Result<Timing, TimingError> {
        let t = Timing {
            fps,
            substeps,
            frames,
        };
        t.check().map(|()| t)
    }

    /// The timing check: fps finite and positive first, then substeps and
    /// frames at least 1.
    pub fn check(&self) -> Result<(), TimingError> {
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(TimingError::Fps(self.fps));
        }
        if self.substeps == 0 {
            return Err(TimingError::Substeps);
        }
        if self.frames == 0 {
            return Err(TimingError::Frames);
        }
        Ok(())
    }

    /// The integration step `dt = 1 / (fps · substeps)`, seconds.
    pub fn dt(&self) -> f32 {
        1.0 / (self.fps * self.substeps as f32)
    }

    /// The step nearest to time `t`.
    pub fn step_at(&self, t: f32) -> u64 {
        (t as f64 * self.fps as f64 * self.substeps as f64)
            .round()
            .max(0.0) as u64
    }

    /// Total steps from the first frame to the last.
    pub fn total_steps(&self) -> u64 {
        self.frames.saturating_sub(1) as u64 * self.substeps as u64
    }
}

/// When a keyframe acts, in seconds: it steers from `start` to `end` and
/// keeps its members for `hold` seconds after `end`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Window {
    /// `t0`, seconds (≥ 0).
    pub start: f32,
    /// `tn`, seconds; a steering keyframe's must be at least one step after
    /// `start`.
    pub end: f32,
    /// Seconds to stay on target after `end` (0 = release at once).
    pub hold: f32,
}

/// A [`Window`] rounded to steps by [`Window::steps`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WindowSteps {
    /// The step the keyframe starts at.
    pub start: u64,
    /// The step its members arrive at (> `start`).
    pub end: u64,
    /// The step its hold ends at (≥ `end`).
    pub hold_end: u64,
}

/// Why a [`Window`] cannot be honoured.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum WindowError {
    /// `start` is not finite or negative.
    #[error("start, end and hold must be finite and not negative")]
    Start(f32),
    /// `end` is not finite.
    #[error("start, end and hold must be finite and not negative")]
    End(f32),
    /// `hold` is not finite or negative.
    #[error("start, end and hold must be finite and not negative")]
    Hold(f32),
    /// `end` rounds to the same step as `start` or an earlier one.
    #[error("end ({end} s) must be at least one step ({step:.4} s) after start ({start} s)")]
    TooShort {
        /// `start`, s.
        start: f32,
        /// `end`, s.
        end: f32,
        /// The integration step, s.
        step: f32,
    },
    /// `end` is not after `start` (or either is not finite, or `start` is
    /// negative): the check of [`Window::check_span`].
    #[error("end ({end} s) must be after start ({start} s)")]
    Span {
        /// `start`, s.
        start: f32,
        /// `end`, s.
        end: f32,
    },
}

impl Window {
    /// The window from `start` to `end` with no hold.
    pub const fn span(start: f32, end: f32) -> Window {
        Window {
            start,
            end,
            hold: 0.0,
        }
    }

    /// The check of a steering (position, boundary or density) keyframe's
    /// window, and its steps: `start`, `end` and `hold` finite, `start` and
    /// `hold` not negative (checked in that order), then `end` at least one
    /// step of `timing` after `start`.
    pub fn steps(&self, timing: Timing) -> Result<WindowSteps, WindowError> {
        let Window { start, end, hold } = *self;
        if !start.is_finite() || start < 0.0 {
            return Err(WindowError::Start(start));
        }
        if !end.is_finite() {
            return Err(WindowError::End(end));
        }
        if !hold.is_finite() || hold < 0.0 {
            return Err(WindowError::Hold(hold));
        }
        let start_step = timing.step_at(start);
        let end_step = timing.step_at(end);
        if end_step <= start_step {
            return Err(WindowError::TooShort {
                start,
                end,
                step: timing.dt(),
            });
        }
        Ok(WindowSteps {
            start: start_step,
            end: end_step,
            hold_end: end_step + timing.step_at(hold),
        })
    }

    /// The check of an attribute keyframe's window (evaluated at frame
    /// times, so not rounded to steps; `hold` is not looked at): `start`
    /// finite and not negative, `end` finite and after `start`.
    pub fn check_span(&self) -> Result<(), WindowError> {
        let Window { start, end, .. } = *self;
        if !(start.is_finite() && end.is_finite()) || start < 0.0 || end <= start {
            return Err(WindowError::Span { start, end });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: Timing = Timing {
        fps: 24.0,
        substeps: 4,
        frames: 10,
    };

    #[test]
    fn timing_checks_fps_then_substeps_and_frames() {
        assert_eq!(Timing::new(0.0, 0, 0), Err(TimingError::Fps(0.0)));
        assert_eq!(Timing::new(24.0, 0, 1), Err(TimingError::Substeps));
        assert_eq!(Timing::new(24.0, 1, 0), Err(TimingError::Frames));
        assert_eq!(Timing::new(24.0, 4, 10), Ok(T));
        assert_eq!(
            TimingError::Fps(f32::NAN).to_string(),
            "fps must be positive, got NaN"
        );
    }

    #[test]
    fn window_steps_round_to_the_step_grid() {
        let w = Window {
            start: 0.5,
            end: 1.0,
            hold: 0.25,
        };
        assert_eq!(
            w.steps(T),
            Ok(WindowSteps {
                start: 48,
                end: 96,
                hold_end: 120
            })
        );
        let short = Window::span(1.0, 1.001);
        assert_eq!(
            short.steps(T).map_err(|e| e.to_string()),
            Err("end (1.001 s) must be at least one step (0.0104 s) after start (1 s)".into())
        );
        assert!(matches!(
            Window::span(-1.0, 1.0).steps(T),
            Err(WindowError::Start(_))
        ));
        assert!(matches!(
            Window {
                hold: f32::NAN,
                ..w
            }
            .steps(T),
            Err(WindowError::Hold(_))
        ));
    }

    #[test]
    fn span_wants_end_after_start() {
        assert_eq!(Window::span(0.0, 0.001).check_span(), Ok(()));
        assert_eq!(
            Window::span(1.0, 1.0)
                .check_span()
                .map_err(|e| e.to_string()),
            Err("end (1 s) must be after start (1 s)".into())
        );
    }
}
