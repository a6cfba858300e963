//! The central guarantee of position keyframes: whatever the forces, fps,
//! substeps, window, scaling, randomness, soft landing, morph confinement,
//! stagger and routes around colliders, every member is on its target
//! at the keyframe's end (to float rounding).

use crate::common::{scaling, spec, timing, v3, Capture};
use proptest::prelude::*;
use wisp_core::sink::{Frame, FrameSink, SinkError};
use wisp_core::*;

fn vec3s(range: f32) -> impl Strategy<Value = [f32; 3]> {
    prop::array::uniform3(-range..range)
}

fn force() -> impl Strategy<Value = Force> {
    prop_oneof![
        vec3s(20.0).prop_map(|a| Force::Gravity {
            acceleration: v3(a)
        }),
        vec3s(20.0).prop_map(|a| Force::Buoyancy {
            acceleration: v3(a)
        }),
        (0.0f32..5.0, 0.0f32..2.0)
            .prop_map(|(linear, quadratic)| Force::Drag { linear, quadratic }),
        (vec3s(5.0), 0.0f32..5.0).prop_map(|(v, strength)| Force::Wind {
            velocity: v3(v),
            strength
        }),
        (0.0f32..10.0, 0.1f32..5.0, 0.0f32..3.0, any::<u32>()).prop_map(
            |(amplitude, frequency, evolution, seed)| {
                Force::Turbulence {
                    amplitude,
                    frequency,
                    evolution,
                    seed,
                }
            }
        ),
        (vec3s(2.0), vec3s(1.0), -10.0f32..10.0, 0.0f32..3.0).prop_map(
            |(c, a, strength, falloff)| {
                Force::Vortex {
                    center: v3(c),
                    axis: v3(a) + Vec3::Y * 0.01,
                    strength,
                    falloff,
                }
            }
        ),
        (vec3s(2.0), -10.0f32..10.0, 0.0f32..3.0).prop_map(|(c, strength, falloff)| {
            Force::Attractor {
                center: v3(c),
                strength,
                falloff,
            }
        }),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]
    #[test]
    fn members_arrive_exactly_at_end(
        seed in any::<u64>(),
        fps in prop_oneof![Just(12.0f32), Just(24.0), Just(25.0), Just(30.0), Just(60.0)],
        substeps in 1u32..9,
        start_frame in 0u32..20,
        length_frames in 1u32..40,
        forces in prop::collection::vec(force(), 0..5),
        scaling in scaling(),
        randomness in 0.0f32..=1.0,
        soft in any::<bool>(),
        floor in any::<bool>(),
        ball in prop::option::of((vecs_target(), 0.1f32..1.0, 0.0f32..=1.0)),
        morph in prop::option::of(0.0f32..=1.0),
        stagger in prop::option::of((0usize..4, 0.0f32..0.9, any::<bool>())),
        targets in prop::collection::vec(vecs_target(), 1..40),
    ) {
        let mut particles = Particles::with_capacity(targets.len());
        for (i, _) in targets.iter().enumerate() {
            let p = Vec3::new(i as f32 * 0.05 - 1.0, 1.0, 0.3);
            particles.push(p, Vec3::new(0.5, 2.0, -1.0), Vec4::ONE, 0.01, 0);
        }
        let n = targets.len() as u32;
        let end_frame = start_frame + length_frames;
        let spec = SimSpec {
            forces,
            // A floor, and a ball that may stand in the paths' way: members
            // routed around it (as tightly as drawn) still land exactly.
            colliders: floor.then(|| Collider { shape: ColliderShape::Plane { point: Vec3::new(0.0, -0.5, 0.0), normal: Vec3::Y }, bounce: 0.5, friction: 0.2, motion: None })
                .into_iter()
                .chain(ball.map(|(c, radius, _)| Collider { shape: ColliderShape::Sphere { center: v3(c), radius }, bounce: 0.3, friction: 0.2, motion: None }))
                .collect(),

            position_keyframes: vec![PositionKeyframe {
                label: "keyframes[0]".into(),
                members: (0..n).collect(),
                targets: Targets::Points { colors: None, points: targets.iter().map(|t| v3(*t)).collect(), assignment: Assignment::InOrder },
                window: Window { start: start_frame as f32 / fps, end: end_frame as f32 / fps, hold: 0.0 },
                scaling,
                randomness,
                arrival_velocity: soft.then_some(Vec3::new(0.0, -0.3, 0.0)),
                // A morph from a ball around the particles to a ball around the
                // targets, confined as drawn: its tracking must hand over to
                // the exact plan.
                // Staggered (by an axis or at random) over a fraction of the
                // window: each lands at its own time and holds until the end.
                stagger: stagger.map(|(by, frac, reverse)| wisp_core::keyframe::Stagger {
                    by: if by < 3 { wisp_core::keyframe::StaggerBy::Axis(by) } else { wisp_core::keyframe::StaggerBy::Random },
                    spread: frac * length_frames as f32 / fps,
                    reverse,
                }),
                morph: morph.filter(|_| stagger.is_none()).map(|_| Morph::new(|p: Vec3, w: f32| {
                    (1.0 - w) * ((p - Vec3::new(0.0, 1.0, 0.3)).length() - 1.5) + w * (p.length() - 5.5)
                })),
                confine: morph.unwrap_or(1.0),
                avoid: ball.map(|(_, _, follow)| Avoid { clearance: 0.05, follow }),
                ..PositionKeyframe::default()
            }],
            ..spec(seed, Timing { fps, substeps, frames: end_frame + 3 }, particles)
        };
        let mut sim = Simulation::new(spec).expect("valid spec");
        // Frame numbers are 1-based: frame f + 1 is the state at frame time f.
        let mut cap = Capture::at(end_frame + 1);
        sim.run(&mut cap, &mut |_, _| {}).expect("runs");
        for (p, t) in cap.positions.iter().zip(&targets) {
            let err = (*p - v3(*t)).length();
            prop_assert!(err < 1e-4, "missed target {t:?} by {err} m (at {p})");
        }
        // A soft landing meets the velocity too, given two steps or more
        // (one step can only meet the position) and no collider (a contact
        // on the second-to-last step changes the velocity; only the last
        // step skips contacts).
        if soft && !floor && ball.is_none() && stagger.is_none() && length_frames * substeps >= 2 {
            for (v, p) in cap.velocities.iter().zip(&cap.positions) {
                let err = (*v - Vec3::new(0.0, -0.3, 0.0)).length();
                prop_assert!(err < 1e-3 * (1.0 + p.length()), "arrived at {v} m/s, not (0, -0.3, 0)");
            }
        }
    }
}

fn vecs_target() -> impl Strategy<Value = [f32; 3]> {
    prop::array::uniform3(-3.0f32..3.0)
}

#[test]
fn free_physics_before_start_and_after_release() {
    let mut particles = Particles::with_capacity(1);
    particles.push(Vec3::ZERO, Vec3::ZERO, Vec4::ONE, 0.01, 0);
    let spec = SimSpec {
        forces: vec![Force::Gravity {
            acceleration: Vec3::new(0.0, -1.0, 0.0),
        }],
        position_keyframes: vec![PositionKeyframe {
            label: "k".into(),
            members: vec![0],
            targets: Targets::Initial,
            window: Window {
                start: 1.0,
                end: 2.0,
                hold: 1.0,
            },
            priority: 0,
            ..PositionKeyframe::default()
        }],
        ..spec(1, timing(10.0, 1, 40), particles)
    };
    struct All(Vec<Vec3>);
    impl FrameSink for All {
        fn write_frame(&mut self, f: &Frame<'_>) -> Result<(), SinkError> {
            self.0.push(f.position[0]);
            Ok(())
        }
    }
    let mut all = All(vec![]);
    Simulation::new(spec)
        .expect("valid spec")
        .run(&mut all, &mut |_, _| {})
        .expect("runs");
    let y = |frame: usize| all.0[frame - 1].y;
    // Free fall for 1 s (10 steps, semi-implicit): y = -dt² Σ j = -0.01 · 55.
    assert!((y(11) + 0.55).abs() < 1e-5, "{}", y(11));
    // Back home at t = 2 s, pinned until 3 s.
    assert!(y(21).abs() < 1e-6 && y(31).abs() < 1e-6);
    // Released: falls again from rest.
    assert!((y(32) + 0.01).abs() < 1e-6, "{}", y(32));
}
