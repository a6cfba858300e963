//! Births and deaths: particles that exist for part of a run only.
//!
//! A scene that emits over time or gives particles a lifetime hands the
//! solver every particle's birth and death time up front ([`Lifespans`]):
//! both are pure functions of the seed, the group and the particle's index,
//! so a shard owning a range of indices knows its births without the others.
//! On the step grid ([`LifeSteps`]) a particle is *alive at step `s`* when
//! `birth ≤ s < death`: it is stepped from its birth step on, appears in
//! every frame taken at a step where it is alive (with `age` 0 in the frame
//! of its birth step), and is gone from the frame at its death step on.
//! Not-yet-born and dead particles are not stepped at all.

use crate::time::Timing;

/// Birth and death times of every particle, seconds (`f32::INFINITY`: never
/// dies). Indexed like [`crate::Particles`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Lifespans {
    /// Birth time, seconds, ≥ 0.
    pub birth: Vec<f32>,
    /// Death time, seconds, after `birth` (or infinite).
    pub death: Vec<f32>,
}

impl Lifespans {
    /// Everyone born at 0 and immortal, for `n` particles.
    pub fn immortal(n: usize) -> Lifespans {
        Lifespans {
            birth: vec![0.0; n],
            death: vec![f32::INFINITY; n],
        }
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.birth.len()
    }

    /// True when there are no particles.
    pub fn is_empty(&self) -> bool {
        self.birth.is_empty()
    }

    /// The lifespans on `timing`'s step grid (each time rounded to the
    /// nearest step, as keyframe windows are).
    pub fn steps(&self, timing: Timing) -> LifeSteps {
        let step = |t: f32| {
            if t.is_finite() {
                timing.step_at(t)
            } else {
                u64::MAX
            }
        };
        LifeSteps {
            birth: self.birth.iter().map(|&t| step(t)).collect(),
            death: self.death.iter().map(|&t| step(t)).collect(),
        }
    }
}

/// Birth and death steps of every particle (`u64::MAX`: never dies).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LifeSteps {
    /// First step at which the particle exists.
    pub birth: Vec<u64>,
    /// First step at which it no longer exists.
    pub death: Vec<u64>,
}

impl LifeSteps {
    /// Whether particle `i` exists at step `s`.
    #[inline]
    pub fn alive(&self, i: usize, s: u64) -> bool {
        self.birth[i] <= s && s < self.death[i]
    }

    /// Keep particle `i` alive through step `s` at least (a keyframe's last
    /// step): returns whether its death moved.
    pub fn keep_until(&mut self, i: usize, s: u64) -> bool {
        let d = &mut self.death[i];
        if *d <= s {
            *d = s + 1;
            true
        } else {
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lifespans_round_to_the_step_grid_and_infinity_never_dies() {
        let t = Timing::new(24.0, 2, 10).unwrap();
        let l = Lifespans {
            birth: vec![0.0, 0.5, 0.01],
            death: vec![f32::INFINITY, 1.0, 0.02],
        };
        let s = l.steps(t);
        assert_eq!(s.birth, vec![0, 24, 0]);
        assert_eq!(s.death, vec![u64::MAX, 48, 1]);
        assert!(s.alive(0, 1_000_000) && !s.alive(1, 23) && s.alive(1, 24) && !s.alive(1, 48));
        let mut s = s;
        assert!(s.keep_until(2, 10) && s.alive(2, 10) && !s.alive(2, 11));
        assert!(!s.keep_until(0, 10));
    }
}
