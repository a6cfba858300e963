//! Keyframes: position keyframes (paper §3) and attribute keyframes (§7).

use crate::plausibility::Plausibility;
use crate::region::Morph;
pub use crate::route::Avoid;
use crate::time::Window;
use glam::{Vec3, Vec4};

/// The scaling function `s_i` that fades the physical forces out over a
/// keyframe. With progress `x ∈ [0, 1]` through the keyframe, `s = 1 - E(x)`
/// where `E` is the easing below; `s` is evaluated at the end of each step so
/// it is exactly 0 on the last one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Scaling {
    /// `E(x) = x`: the paper's `s_i = Δt_i / (t_n - t_0)`.
    #[default]
    Linear,
    /// `E(x) = x²`: physics keeps most of its say early, the keyframe eases in.
    EaseIn,
    /// `E(x) = 1 - (1 - x)²`: the keyframe takes over quickly, then settles.
    EaseOut,
    /// `E(x) = x²(3 - 2x)`: smoothstep.
    Smooth,
}

impl Scaling {
    /// The easing `E(x)` for progress `x`, clamped to [0, 1].
    #[inline]
    pub fn ease(self, x: f32) -> f32 {
        let x = x.clamp(0.0, 1.0);
        match self {
            Scaling::Linear => x,
            Scaling::EaseIn => x * x,
            Scaling::EaseOut => x * (2.0 - x),
            Scaling::Smooth => x * x * (3.0 - 2.0 * x),
        }
    }

    /// The paper's `s_i` at progress `x`: the weight left on physical forces.
    #[inline]
    pub fn physics_weight(self, x: f32) -> f32 {
        1.0 - self.ease(x)
    }
}

/// What a particle does between a keyframe's end and the end of its hold.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Hold {
    /// Pinned on target, at rest.
    #[default]
    Pin,
    /// A damped spring to the target under the scene's forces.
    Spring {
        /// 1/s².
        stiffness: f32,
        /// 1/s.
        damping: f32,
    },
}

/// How destinations are matched to particles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Assignment {
    /// A random permutation (the paper).
    #[default]
    Random,
    /// Near-optimal matching of current positions to destinations, computed
    /// when the keyframe starts: short, rarely crossing paths.
    Nearest,
    /// Destination `j` goes to member `j`.
    InOrder,
}

/// What orders a staggered arrival.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StaggerBy {
    /// The destination's coordinate on an axis (0 = x, 1 = y, 2 = z).
    Axis(usize),
    /// The distance from the destination when the keyframe starts.
    Distance,
    /// A seeded draw per particle.
    Random,
}

/// Staggered arrival: member `i` arrives at `t_i = end - spread·(1 - q_i)`,
/// `q_i ∈ [0, 1]` its rank by `by` among the members (reversed by
/// `reverse`), then holds until `end + hold`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stagger {
    /// The ordering.
    pub by: StaggerBy,
    /// Seconds between the first and the last arrival, `0 ≤ spread < end - start`.
    pub spread: f32,
    /// Reverse the order (the largest coordinate first).
    pub reverse: bool,
}

/// Where a position keyframe sends its members.
#[derive(Debug, Clone, PartialEq)]
pub enum Targets {
    /// Each particle back to where it was emitted.
    Initial,
    /// Destinations to be matched to the members when the keyframe starts.
    /// With fewer destinations than members, destinations are reused in a
    /// random order; with more, a random subset is taken.
    Points {
        /// Destinations, m.
        points: Vec<Vec3>,
        /// Optional colour per destination (for example an image's pixels):
        /// members blend to their destination's colour over the keyframe,
        /// with its scaling.
        colors: Option<Vec<Vec4>>,
        /// Matching strategy.
        assignment: Assignment,
    },
}

/// A position keyframe: members arrive exactly at their targets at `end`.
#[derive(Debug, Clone, PartialEq)]
pub struct PositionKeyframe {
    /// Human-readable name for messages and statistics, e.g. `keyframes[2]`.
    pub label: String,
    /// Indices of the particles this keyframe steers.
    pub members: Vec<u32>,
    /// Destinations.
    pub targets: Targets,
    /// From `t0` to `tn` (at least one step later), then `hold` seconds on
    /// target (0 = release at once).
    pub window: Window,
    /// Behaviour during the hold.
    pub hold_mode: Hold,
    /// The scaling function `s_i`.
    pub scaling: Scaling,
    /// 0: every `r_i` is 1; 1: `r_i` uniform in (0, 1].
    pub randomness: f32,
    /// Velocity to arrive with (soft landing), m/s; `None` leaves it free.
    pub arrival_velocity: Option<Vec3>,
    /// Higher wins when keyframes overlap on a particle (scene defaults:
    /// position 3, boundary 2, density 1).
    pub priority: i32,
    /// Plausibility testing of the members' paths; off when `None`.
    pub plausibility: Option<Plausibility>,
    /// A boundary morph: the members follow temporary targets inside the
    /// in-between shape `S(w)`, `w = scaling.ease(progress)` ([`crate::morph`]);
    /// plausibility's `h_s` and [`crate::PathStats::morph_mean_sqdist`]
    /// measure the distance from them.
    pub morph: Option<Morph>,
    /// Staggered arrival times; `None`: every member arrives at `end`.
    pub stagger: Option<Stagger>,
    /// How tightly a morph's members follow their temporary targets, 0 to 1:
    /// 0 aims at the destination only (free swirl), 1 at the temporary
    /// target [`crate::morph::TRACK_HORIZON`] ahead. Default 1.
    pub confine: f32,
    /// Route members whose straight path runs into a collider around it
    /// ([`crate::route`]); `None`: straight paths (colliders only bounce).
    pub avoid: Option<Avoid>,
    /// The motion of the shape the targets lie on: during the hold they ride
    /// with it (carried from their place at `end`); `None`: they stand still.
    /// The targets themselves are where the shape is at `end`.
    pub motion: Option<std::sync::Arc<crate::motion::PoseTrack>>,
}

impl Default for PositionKeyframe {
    /// No members, back to `initial`, over no time: fill in what you need.
    fn default() -> Self {
        PositionKeyframe {
            label: String::new(),
            members: Vec::new(),
            targets: Targets::Initial,
            window: Window::default(),
            hold_mode: Hold::Pin,
            scaling: Scaling::Linear,
            randomness: 0.0,
            arrival_velocity: None,
            priority: 3,
            plausibility: None,
            morph: None,
            stagger: None,
            confine: 1.0,
            avoid: None,
            motion: None,
        }
    }
}

/// A velocity keyframe (paper §7): its members' velocity arrives exactly at
/// `to` at the window's end under the scene's forces, which fade by
/// `scaling`; positions stay free. It may not overlap, on the same
/// particles, a position, boundary or density keyframe.
#[derive(Debug, Clone, PartialEq)]
pub struct VelocityKeyframe {
    /// Name for messages and statistics, e.g. `keyframes[4].velocity`.
    pub label: String,
    /// Indices of the particles steered.
    pub members: Vec<u32>,
    /// The velocity to arrive at, m/s.
    pub to: Vec3,
    /// From `start` to `end` (no hold: the particles go on freely).
    pub window: Window,
    /// How physics fades out.
    pub scaling: Scaling,
    /// 0: every `r_i` is 1; 1: `r_i` uniform in (0, 1].
    pub randomness: f32,
}

/// The value an attribute keyframe moves toward.
#[derive(Debug, Clone, PartialEq)]
pub enum AttributeTarget {
    /// RGB; alpha is left alone.
    Rgb(Vec3),
    /// RGBA.
    Rgba(Vec4),
    /// Alpha only.
    Alpha(f32),
    /// Radius, m.
    Radius(f32),
    /// One RGBA per member (for example sampled from an image).
    RgbaPerMember(Vec<Vec4>),
}

/// Moves an attribute of its members from its value at `start` to a target
/// value by `end`, eased by `scaling`; `randomness` delays each particle's
/// start by up to that fraction of the window.
#[derive(Debug, Clone, PartialEq)]
pub struct AttributeKeyframe {
    /// Name for messages, e.g. `keyframes[3]`.
    pub label: String,
    /// Indices of the particles affected.
    pub members: Vec<u32>,
    /// Target value.
    pub target: AttributeTarget,
    /// Seconds.
    pub start: f32,
    /// Seconds; after `start`.
    pub end: f32,
    /// Easing of the transition.
    pub scaling: Scaling,
    /// 0 to 1: per-particle delay as a fraction of the window.
    pub randomness: f32,
}

/// The constant acceleration that takes a particle at `p` with velocity `v`
/// exactly to `target` in `k ≥ 1` steps of the semi-implicit Euler
/// integrator (`v += a dt; p += v dt`), disregarding other forces:
/// `f = 2 (p_n - p - k v dt) / (dt² k (k + 1))`.
#[inline]
pub fn arrival_acceleration(p: Vec3, v: Vec3, target: Vec3, k: u64, dt: f32) -> Vec3 {
    let k = k as f32;
    2.0 * (target - p - k * dt * v) / (dt * dt * k * (k + 1.0))
}

/// Acceleration for this step of a plan whose acceleration varies linearly
/// over the remaining `k` steps (`a_j = α + β j`) so that the particle
/// arrives at `target` with velocity `arrival`. Returns `α`. With one step
/// left only the position can be met, and [`arrival_acceleration`] is used.
#[inline]
pub fn soft_landing_acceleration(
    p: Vec3,
    v: Vec3,
    target: Vec3,
    arrival: Vec3,
    k: u64,
    dt: f32,
) -> Vec3 {
    if k < 2 {
        return arrival_acceleration(p, v, target, k, dt);
    }
    let kf = k as f32;
    let d = (target - p - kf * dt * v) / (dt * dt);
    let e = (arrival - v) / dt;
    let beta = (6.0 * (kf + 1.0) * e - 12.0 * d) / (kf * (kf + 1.0) * (kf - 1.0));
    e / kf - beta * (kf - 1.0) * 0.5
}

#[cfg(test)]
mod tests {
    use super::*;

    fn integrate(
        mut p: Vec3,
        mut v: Vec3,
        k: u64,
        dt: f32,
        plan: impl Fn(Vec3, Vec3, u64) -> Vec3,
    ) -> (Vec3, Vec3) {
        for left in (1..=k).rev() {
            let a = plan(p, v, left);
            v += a * dt;
            p += v * dt;
        }
        (p, v)
    }

    #[test]
    fn constant_plan_arrives_exactly() {
        let target = Vec3::new(1.0, 2.0, -0.5);
        let (p, _) = integrate(Vec3::ZERO, Vec3::new(3.0, 0.0, 1.0), 37, 0.01, |p, v, k| {
            arrival_acceleration(p, v, target, k, 0.01)
        });
        assert!((p - target).length() < 1e-5);
    }

    #[test]
    fn soft_landing_meets_position_and_velocity() {
        let target = Vec3::new(1.0, 2.0, -0.5);
        let arrive = Vec3::new(0.0, -0.2, 0.0);
        let (p, v) = integrate(Vec3::ZERO, Vec3::new(3.0, 0.0, 1.0), 48, 0.01, |p, v, k| {
            soft_landing_acceleration(p, v, target, arrive, k, 0.01)
        });
        assert!((p - target).length() < 1e-5, "{p}");
        assert!((v - arrive).length() < 1e-2, "{v}");
    }

    #[test]
    fn scaling_ends_at_zero_and_starts_at_one() {
        for s in [
            Scaling::Linear,
            Scaling::EaseIn,
            Scaling::EaseOut,
            Scaling::Smooth,
        ] {
            assert_eq!(s.physics_weight(1.0), 0.0);
            assert_eq!(s.physics_weight(0.0), 1.0);
            assert!(s.physics_weight(0.5) > 0.0 && s.physics_weight(0.5) < 1.0);
        }
    }
}
