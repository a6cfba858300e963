//! Paths around colliders: a ball standing on the straight line from a
//! cloud to its destinations. With collider avoidance the members whose
//! straight path runs into it follow routes around it, so far fewer come
//! near it, and every member still lands exactly (shards and resumed runs
//! of routed keys: `shard_and_resume`).

use crate::common::{self, cloud};
use wisp_core::sink::{Frame, FrameSink, SinkError};
use wisp_core::*;

const FPS: f32 = 48.0;
const N: usize = 1500;
const BALL: Vec3 = Vec3::new(0.0, 1.0, 0.0);
const RADIUS: f32 = 0.4;

/// Every frame's positions.
#[derive(Default)]
struct Frames(Vec<Vec<Vec3>>);

impl FrameSink for Frames {
    fn write_frame(&mut self, f: &Frame<'_>) -> Result<(), SinkError> {
        self.0.push(f.position.to_vec());
        Ok(())
    }
}

/// A flat 1.6 × 0.5 m card of destinations 2 m right of the ball.
fn destinations() -> Vec<Vec3> {
    (0..N)
        .map(|i| {
            let (u, v) = (
                (i as f32 * 0.618_034).fract(),
                (i as f32 * 0.414_214).fract(),
            );
            Vec3::new(2.0, 0.75 + 0.5 * v, 1.6 * u - 0.8)
        })
        .collect()
}

/// A cloud 2 m left of the ball sent through it to the card under
/// turbulence and drag, from 0.2 s to 2.2 s (soft landing), with `avoid`.
fn spec(avoid: Option<Avoid>, plausibility: bool) -> SimSpec {
    SimSpec {
        forces: vec![
            Force::Turbulence {
                amplitude: 1.5,
                frequency: 1.2,
                evolution: 0.5,
                seed: 3,
            },
            Force::Drag {
                linear: 0.3,
                quadratic: 0.0,
            },
        ],
        colliders: vec![Collider {
            shape: ColliderShape::Sphere {
                center: BALL,
                radius: RADIUS,
            },
            bounce: 0.2,
            friction: 0.3,
            motion: None,
        }],
        position_keyframes: vec![PositionKeyframe {
            label: "keyframes[0]".into(),
            members: (0..N as u32).collect(),
            targets: Targets::Points {
                points: destinations(),
                colors: None,
                assignment: Assignment::Nearest,
            },
            window: Window {
                start: 0.2,
                end: 2.2,
                hold: 0.3,
            },
            randomness: if plausibility { 0.6 } else { 0.3 },
            arrival_velocity: Some(Vec3::ZERO),
            plausibility: plausibility.then(|| Plausibility {
                attempts: 4,
                lookahead: 12,
                ..Plausibility::default()
            }),
            avoid,
            ..PositionKeyframe::default()
        }],
        ..common::spec(
            5,
            common::timing(FPS, 2, 120),
            cloud(
                Ball {
                    center: Vec3::new(-2.0, 1.0, 0.0),
                    radius: 0.45,
                },
                N,
                7,
            ),
        )
    }
}

fn run(spec: SimSpec) -> (Vec<Vec<Vec3>>, Vec<KeyframeStats>) {
    let mut sim = Simulation::new(spec).expect("valid");
    let mut frames = Frames::default();
    sim.run(&mut frames, &mut |_, _| {}).expect("runs");
    (frames.0, sim.stats())
}

/// The fraction of particles that come within `d` of the ball's surface in
/// some frame.
fn near_fraction(frames: &[Vec<Vec3>], d: f32) -> f64 {
    let near = (0..N)
        .filter(|&i| frames.iter().any(|f| f[i].distance(BALL) - RADIUS < d))
        .count();
    near as f64 / N as f64
}

/// The frame of the keyframe's end (t = 2.2 s).
fn end_frame(frames: &[Vec<Vec3>]) -> &[Vec3] {
    &frames[(2.2 * FPS).round() as usize - 1]
}

fn lands_exactly(frames: &[Vec<Vec3>]) {
    let end = end_frame(frames);
    let mut targets = destinations();
    let mut got = end.to_vec();
    let key = |a: &Vec3, b: &Vec3| {
        a.x.total_cmp(&b.x)
            .then(a.y.total_cmp(&b.y))
            .then(a.z.total_cmp(&b.z))
    };
    targets.sort_by(key);
    got.sort_by(key);
    for (g, t) in got.iter().zip(&targets) {
        assert!(g.distance(*t) < 1e-4, "{g} is not on {t}");
    }
}

#[test]
fn routes_keep_particles_off_a_ball_in_their_way_and_land_exactly() {
    for plausibility in [false, true] {
        let (straight, none) = run(spec(None, plausibility));
        let (routed, stats) = run(spec(Some(Avoid::default()), plausibility));
        assert_eq!(none[0].routed, 0);
        // Routes are for the members the ball is in the way of, not all.
        let share = stats[0].routed as f64 / N as f64;
        assert!(
            (0.2..0.95).contains(&share),
            "{share} of the members routed"
        );
        let (before, after) = (near_fraction(&straight, 0.02), near_fraction(&routed, 0.02));
        eprintln!(
            "plausibility {plausibility}: within 2 cm {before:.3} straight, {after:.3} routed"
        );
        assert!(before > 0.3, "the ball must stand in the way: {before}");
        assert!(
            after < 0.5 * before,
            "{after} is not under half of {before}"
        );
        lands_exactly(&straight);
        lands_exactly(&routed);
    }
}
