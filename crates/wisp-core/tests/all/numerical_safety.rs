//! Extreme but valid scenes never produce NaN or infinite positions or
//! velocities: huge forces (gravity 1e6 m/s², strong vortices, attractors and
//! turbulence), tiny steps (fps 10 000 × 8 substeps), large steps (fps 1 × 1),
//! particles 1e6 m from the origin, and keyframes exactly one step long.
//! Every frame is checked, not only the last.
//!
//! "Valid" is what wisp-scene accepts: linear drag and wind strengths are
//! rejected there when `(Σ drag.linear + Σ wind.strength) · dt > 1` (the
//! explicit step would reverse the velocity), so the strategy stays inside it.

use crate::common::{self, scaling, v3};
use proptest::prelude::*;
use wisp_core::sink::{Frame, FrameSink, SinkError};
use wisp_core::*;

/// Records the first non-finite value of any frame.
#[derive(Default)]
struct Finite {
    frames: u32,
    first_bad: Option<String>,
}

impl FrameSink for Finite {
    fn write_frame(&mut self, f: &Frame<'_>) -> Result<(), SinkError> {
        self.frames += 1;
        if self.first_bad.is_none() {
            let bad = f
                .position
                .iter()
                .zip(f.velocity)
                .position(|(p, v)| !p.is_finite() || !v.is_finite());
            if let Some(i) = bad {
                self.first_bad = Some(format!(
                    "frame {}: particle {i} at {} with velocity {}",
                    f.number, f.position[i], f.velocity[i]
                ));
            }
        }
        Ok(())
    }
}

fn huge(range: f32) -> impl Strategy<Value = Vec3> {
    prop::array::uniform3(-range..range).prop_map(v3)
}

/// Forces up to 1e6 m/s²; velocity-proportional ones limited by `k_max`, the
/// largest linear rate (1/s) that the step allows.
fn force(k_max: f32) -> impl Strategy<Value = Force> {
    prop_oneof![
        huge(1e6).prop_map(|acceleration| Force::Gravity { acceleration }),
        huge(1e6).prop_map(|acceleration| Force::Buoyancy { acceleration }),
        (0.0..=k_max).prop_map(|linear| Force::Drag {
            linear,
            quadratic: 0.0
        }),
        (huge(1e4), 0.0..=k_max)
            .prop_map(|(velocity, strength)| Force::Wind { velocity, strength }),
        (0.0f32..1e6, 0.01f32..10.0, 0.0f32..10.0, any::<u32>()).prop_map(
            |(amplitude, frequency, evolution, seed)| Force::Turbulence {
                amplitude,
                frequency,
                evolution,
                seed
            }
        ),
        (huge(1e6), huge(1.0), -1e6f32..1e6, 0.0f32..3.0).prop_map(
            |(center, axis, strength, falloff)| Force::Vortex {
                center,
                axis: axis + Vec3::Y * 0.01,
                strength,
                falloff
            }
        ),
        (huge(1e6), -1e6f32..1e6, 0.0f32..3.0).prop_map(|(center, strength, falloff)| {
            Force::Attractor {
                center,
                strength,
                falloff,
            }
        }),
    ]
}

/// (fps, substeps, frames): tiny, ordinary and large steps, a few dozen steps each.
fn timing() -> impl Strategy<Value = Timing> {
    prop_oneof![
        (2u32..6).prop_map(|frames| common::timing(10_000.0, 8, frames)),
        (2u32..40).prop_map(|frames| common::timing(1.0, 1, frames)),
        (2u32..12).prop_map(|frames| common::timing(24.0, 4, frames)),
        (2u32..4).prop_map(|frames| common::timing(1.0, 1000, frames)),
    ]
}

fn spec(
    seed: u64,
    timing: Timing,
    forces: Vec<Force>,
    origin: Vec3,
    starts: &[Vec3],
    keyframe: Option<(u64, u64, Vec<Vec3>, Scaling, f32)>,
    floor: bool,
) -> SimSpec {
    let mut particles = Particles::with_capacity(starts.len());
    for p in starts {
        particles.push(origin + *p, *p * 10.0, Vec4::ONE, 0.01, 0);
    }
    let steps_per_second = timing.fps as f64 * timing.substeps as f64;
    let at = |step: u64| (step as f64 / steps_per_second) as f32;
    let n = starts.len() as u32;
    SimSpec {
        forces,
        colliders: if floor {
            vec![Collider {
                shape: ColliderShape::Plane {
                    point: origin,
                    normal: Vec3::Y,
                },
                bounce: 0.9,
                friction: 0.1,
                motion: None,
            }]
        } else {
            vec![]
        },
        position_keyframes: keyframe
            .map(
                |(start, steps, targets, scaling, randomness)| PositionKeyframe {
                    label: "keyframes[0].position".into(),
                    members: (0..n).collect(),
                    targets: Targets::Points {
                        colors: None,
                        points: targets.iter().map(|t| origin + *t).collect(),
                        assignment: Assignment::InOrder,
                    },
                    window: Window {
                        start: at(start),
                        end: at(start + steps),
                        hold: 0.0,
                    },
                    scaling,
                    randomness,
                    ..PositionKeyframe::default()
                },
            )
            .into_iter()
            .collect(),
        ..common::spec(seed, timing, particles)
    }
}

fn run(spec: SimSpec) -> Result<Finite, String> {
    let frames = spec.timing.frames;
    let mut sim = Simulation::new(spec).map_err(|e| format!("rejected: {e}"))?;
    let mut sink = Finite::default();
    sim.run(&mut sink, &mut |_, _| {})
        .map_err(|e| format!("run failed: {e}"))?;
    assert_eq!(sink.frames, frames);
    Ok(sink)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]
    #[test]
    fn extreme_valid_scenes_stay_finite(
        seed in any::<u64>(),
        timing in timing(),
        far in prop_oneof![Just(0.0f32), Just(1e6f32)],
        direction in huge(1.0),
        forces in prop::collection::vec(force(1.0), 0..5),
        starts in prop::collection::vec(huge(10.0), 1..12),
        targets in prop::collection::vec(huge(1e3), 1..12),
        keyframe in any::<bool>(),
        one_step in any::<bool>(),
        start_frac in 0.0f64..1.0,
        scaling in scaling(),
        randomness in 0.0f32..=1.0,
        floor in any::<bool>(),
    ) {
        let dt = 1.0 / (timing.fps * timing.substeps as f32);
        // The linear rates the strategy drew are per unit of 1/dt: scale them
        // so that their sum times dt stays within 1, as wisp-scene requires.
        let k_sum: f32 = forces.iter().map(|f| match f {
            Force::Drag { linear, .. } => *linear,
            Force::Wind { strength, .. } => *strength,
            _ => 0.0,
        }).sum();
        let scale = if k_sum > 0.0 { 1.0 / (dt * k_sum.max(1.0)) } else { 1.0 };
        let forces: Vec<Force> = forces.into_iter().map(|f| match f {
            Force::Drag { linear, quadratic } => Force::Drag { linear: linear * scale, quadratic },
            Force::Wind { velocity, strength } => Force::Wind { velocity, strength: strength * scale },
            other => other,
        }).collect();
        let origin = direction.normalize_or(Vec3::X) * far;
        let total = timing.total_steps();
        let kf = keyframe.then(|| {
            let steps = if one_step { 1 } else { 1 + (total - 1) / 2 };
            let start = ((total - steps) as f64 * start_frac) as u64;
            (start, steps.max(1), targets, scaling, randomness)
        });
        let spec = spec(seed, timing, forces.clone(), origin, &starts, kf, floor);
        let result = run(spec);
        prop_assert!(result.is_ok(), "{:?}", result.as_ref().err());
        let sink = result.expect("checked");
        prop_assert!(
            sink.first_bad.is_none(),
            "{} (timing {timing:?}, origin {origin}, forces {forces:?})",
            sink.first_bad.unwrap_or_default()
        );
    }
}

/// The named corners, deterministically: each must stay finite.
#[test]
fn named_extremes_stay_finite() {
    let starts = [
        Vec3::ZERO,
        Vec3::new(1.0, 2.0, 3.0),
        Vec3::new(-5.0, 0.5, 1e-3),
    ];
    let gravity = Force::Gravity {
        acceleration: Vec3::new(0.0, -1e6, 0.0),
    };
    let cases: Vec<(&str, Timing, Vec<Force>, Vec3)> = vec![
        (
            "gravity 1e6, large dt",
            common::timing(1.0, 1, 60),
            vec![gravity.clone()],
            Vec3::ZERO,
        ),
        (
            "gravity 1e6, tiny dt",
            common::timing(10_000.0, 8, 6),
            vec![gravity.clone()],
            Vec3::ZERO,
        ),
        (
            "1e6 m from the origin, vortex and attractor 1e6",
            common::timing(1.0, 1, 40),
            vec![
                Force::Vortex {
                    center: Vec3::splat(1e6),
                    axis: Vec3::Y,
                    strength: 1e6,
                    falloff: 0.0,
                },
                Force::Attractor {
                    center: Vec3::splat(1e6),
                    strength: 1e6,
                    falloff: 0.0,
                },
            ],
            Vec3::splat(1e6),
        ),
        (
            "drag at the stability limit (linear · dt = 1)",
            common::timing(1.0, 1, 40),
            vec![
                gravity,
                Force::Drag {
                    linear: 1.0,
                    quadratic: 0.0,
                },
            ],
            Vec3::ZERO,
        ),
    ];
    for (name, timing, forces, origin) in cases {
        let total = timing.total_steps();
        for kf in [None, Some((total / 2, 1)), Some((0, total))] {
            let keyframe = kf.map(|(start, steps)| {
                (
                    start,
                    steps,
                    starts.iter().map(|p| *p * -3.0).collect(),
                    Scaling::Linear,
                    0.5,
                )
            });
            let s = spec(7, timing, forces.clone(), origin, &starts, keyframe, false);
            let sink = run(s).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(
                sink.first_bad.is_none(),
                "{name} {kf:?}: {:?}",
                sink.first_bad
            );
        }
    }
}

/// Quadratic drag at the limit wisp-scene's validation allows (terminal speed
/// under gravity 1e6 m/s², `quadratic · speed · dt = 1`) stays finite in free
/// fall; the validation cannot see speeds that steering creates.
#[test]
fn quadratic_drag_within_validation_stays_finite_in_free_fall() {
    let starts = [Vec3::ZERO, Vec3::new(1.0, 2.0, 3.0)];
    let s = spec(
        7,
        QUADRATIC_TIMING,
        quadratic_forces(),
        Vec3::ZERO,
        &starts,
        None,
        false,
    );
    let sink = run(s).expect("runs");
    assert!(sink.first_bad.is_none(), "{:?}", sink.first_bad);
}

const QUADRATIC_TIMING: Timing = Timing {
    fps: 1.0,
    substeps: 1,
    frames: 40,
};

fn quadratic_forces() -> Vec<Force> {
    vec![
        Force::Gravity {
            acceleration: Vec3::new(0.0, -1e6, 0.0),
        },
        Force::Drag {
            linear: 0.0,
            quadratic: 1e-6,
        },
    ]
}

/// A one-step keyframe that brings a particle back 1.9e7 m leaves it at
/// 1.9e7 m/s, where `quadratic · speed · dt = 19`: explicit drag would flip
/// and multiply the velocity every step, to inf by frame 26. The force field
/// caps drag at `1/dt` (`ForceField::limit_drag_to_step`), which stops the
/// particle instead.
#[test]
fn quadratic_drag_after_a_fast_one_step_arrival_stays_finite() {
    let starts = [Vec3::ZERO, Vec3::new(1.0, 2.0, 3.0)];
    let keyframe = Some((19, 1, starts.to_vec(), Scaling::Linear, 0.0));
    let s = spec(
        7,
        QUADRATIC_TIMING,
        quadratic_forces(),
        Vec3::ZERO,
        &starts,
        keyframe,
        false,
    );
    let sink = run(s).expect("runs");
    assert!(sink.first_bad.is_none(), "{:?}", sink.first_bad);
}
