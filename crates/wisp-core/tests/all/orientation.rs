//! Orientation: particles tumble freely (their orientations differ from
//! one another and change from frame to frame), stay unit length, and an
//! orientation keyframe lands each on its target exactly, at rest, for
//! random spins, forces, windows and scalings; `Normal` alignment on a
//! sphere turns +Z radial.

use crate::common::{scaling, spec, timing, v3};
use glam::Quat;
use proptest::prelude::*;
use std::sync::Arc;
use wisp_core::keyframe::{Stagger, StaggerBy};
use wisp_core::rotation::{OrientationKeyframe, OrientationTarget, Spin, Torque};
use wisp_core::sink::{Frame, FrameSink, SinkError};
use wisp_core::*;

/// Every frame's orientations, and the spins of one frame.
#[derive(Default)]
struct Turns {
    frames: Vec<Vec<Quat>>,
    positions: Vec<Vec<Vec3>>,
}

impl FrameSink for Turns {
    fn write_frame(&mut self, f: &Frame<'_>) -> Result<(), SinkError> {
        self.frames.push(f.orientation.to_vec());
        self.positions.push(f.position.to_vec());
        Ok(())
    }
}

/// The angle between two orientations, rad (from the relative rotation's
/// vector part: `acos` of a dot product near 1 loses f32 precision).
fn angle(a: Quat, b: Quat) -> f32 {
    let r = a * b.conjugate();
    2.0 * r.xyz().length().atan2(r.w.abs())
}

/// `n` particles in a row, spinning about random axes at `speed` ± half.
fn spinning(n: usize, speed: f32, seed: u64) -> Particles {
    let mut p = Particles::with_capacity(n);
    for i in 0..n {
        p.push(
            Vec3::new(i as f32 * 0.05, 1.0, 0.0),
            Vec3::new(0.3, 0.5, 0.0),
            Vec4::ONE,
            0.01,
            0,
        );
    }
    p.set_orientations(|i| {
        let h = |k: u64| ((seed.wrapping_mul(31) + i as u64 * 7 + k) as f32 * 0.618_034).fract();
        let axis = Vec3::new(h(1) - 0.5, h(2) - 0.5, h(3) - 0.5).normalize_or(Vec3::X);
        let q = Quat::from_scaled_axis(Vec3::new(h(4), h(5), h(6)) * 6.0);
        (q, axis * speed * (0.5 + h(7)))
    });
    p
}

fn torque(seed: u32) -> Spin {
    Spin {
        angular_drag: 0.3,
        torques: vec![Torque {
            amplitude: 3.0,
            frequency: 1.5,
            evolution: 0.5,
            seed,
            factor: 2.0,
        }],
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn orientations_land_exactly_and_stay_unit(
        seed in any::<u64>(),
        fps in prop_oneof![Just(12.0f32), Just(24.0), Just(30.0), Just(60.0)],
        substeps in 1u32..6,
        start_frame in 0u32..10,
        length_frames in 1u32..30,
        speed in 0.0f32..40.0,
        drag in 0.0f32..5.0,
        factor in 0.0f32..5.0,
        scaling in scaling(),
        randomness in 0.0f32..=1.0,
        to in prop::array::uniform3(-3.0f32..3.0),
        hold in 0u32..4,
    ) {
        let n = 24;
        let end_frame = start_frame + length_frames;
        let to = Quat::from_scaled_axis(v3(to));
        let spec = SimSpec {
            forces: vec![Force::Gravity { acceleration: Vec3::new(0.0, -9.8, 0.0) }],
            spin: Spin { angular_drag: drag, torques: vec![Torque { amplitude: 4.0, frequency: 1.0, evolution: 0.7, seed: seed as u32, factor }] },
            orientation_keyframes: vec![OrientationKeyframe {
                label: "keyframes[0].orientation".into(),
                members: (0..n as u32).collect(),
                to: OrientationTarget::Fixed(to),
                window: Window { start: start_frame as f32 / fps, end: end_frame as f32 / fps, hold: hold as f32 / fps },
                scaling,
                randomness,
            }],
            ..spec(seed, Timing { fps, substeps, frames: end_frame + hold + 3 }, spinning(n, speed, seed))
        };
        let mut sim = Simulation::new(spec).expect("valid");
        let mut turns = Turns::default();
        sim.run(&mut turns, &mut |_, _| {}).expect("runs");
        for (f, qs) in turns.frames.iter().enumerate() {
            for q in qs {
                prop_assert!((q.length() - 1.0).abs() < 1e-5, "frame {}: |q| = {}", f + 1, q.length());
            }
        }
        // Frame f + 1 is time f / fps: on target from end through end + hold.
        for f in end_frame..=end_frame + hold {
            for q in &turns.frames[f as usize] {
                let a = angle(*q, to);
                prop_assert!(a < 1e-4, "frame {}: {a} rad from the target", f + 1);
            }
        }
        prop_assert!(sim.particles().spin.iter().all(|w| w.is_finite()));
    }
}

#[test]
fn free_particles_tumble_and_a_keyframe_stops_them_on_target() {
    let n = 200;
    let to = Quat::from_rotation_y(0.7);
    let spec = SimSpec {
        spin: torque(3),
        orientation_keyframes: vec![OrientationKeyframe {
            label: "k".into(),
            members: (0..n as u32).collect(),
            to: OrientationTarget::Fixed(to),
            window: Window {
                start: 1.0,
                end: 2.0,
                hold: 0.5,
            },
            scaling: Scaling::Smooth,
            randomness: 0.5,
        }],
        ..spec(1, timing(24.0, 4, 72), spinning(n, 8.0, 1))
    };
    let mut sim = Simulation::new(spec).unwrap();
    let mut turns = Turns::default();
    sim.run(&mut turns, &mut |_, _| {}).unwrap();
    let f = &turns.frames;
    // Before the keyframe: different from particle to particle, and moving.
    let spread = f[10]
        .iter()
        .map(|q| angle(*q, f[10][0]))
        .fold(0.0, f32::max);
    assert!(spread > 1.0, "orientations barely differ: {spread}");
    let moved = f[10]
        .iter()
        .zip(&f[11])
        .filter(|(a, b)| angle(**a, **b) > 0.05)
        .count();
    assert!(
        moved > n * 9 / 10,
        "only {moved} of {n} turned between two frames"
    );
    // At the end (frame 49, t = 2 s) and through the hold: on target.
    for frame in &f[48..=60] {
        assert!(frame.iter().all(|q| angle(*q, to) < 1e-4));
    }
    // Released: they tumble again under the torque.
    let after = f[71].iter().filter(|q| angle(**q, to) > 1e-3).count();
    assert!(after > n / 2, "{after}");
}

#[test]
fn normal_alignment_on_a_sphere_turns_z_radial() {
    let n = 300;
    let center = Vec3::new(0.0, 1.0, 0.0);
    let mut particles = spinning(n, 5.0, 9);
    // Destinations on a sphere around `center`.
    let dest: Vec<Vec3> = (0..n)
        .map(|i| {
            let (u, v) = (
                (i as f32 * 0.618_034).fract(),
                (i as f32 * 0.414_214).fract(),
            );
            let (th, z) = (u * std::f32::consts::TAU, 2.0 * v - 1.0);
            let r = (1.0 - z * z).sqrt();
            center + Vec3::new(r * th.cos(), r * th.sin(), z) * 0.8
        })
        .collect();
    particles
        .position
        .iter_mut()
        .for_each(|p| *p += Vec3::new(-1.0, 0.0, 0.3));
    let spec = SimSpec {
        spin: torque(5),
        forces: vec![Force::Turbulence {
            amplitude: 2.0,
            frequency: 1.0,
            evolution: 0.5,
            seed: 2,
        }],
        position_keyframes: vec![PositionKeyframe {
            label: "to the sphere".into(),
            members: (0..n as u32).collect(),
            targets: Targets::Points {
                points: dest.clone(),
                colors: None,
                assignment: Assignment::InOrder,
            },
            window: Window {
                start: 0.5,
                end: 2.0,
                hold: 0.5,
            },
            arrival_velocity: Some(Vec3::ZERO),
            ..PositionKeyframe::default()
        }],
        orientation_keyframes: vec![OrientationKeyframe {
            label: "normals".into(),
            members: (0..n as u32).collect(),
            to: OrientationTarget::Normal {
                normal: Arc::new(move |p: Vec3| (p - center).normalize_or(Vec3::Y)),
                up: Vec3::Y,
            },
            window: Window {
                start: 0.5,
                end: 2.0,
                hold: 0.5,
            },
            scaling: Scaling::Linear,
            randomness: 0.3,
        }],
        ..spec(2, timing(24.0, 4, 60), particles)
    };
    let mut sim = Simulation::new(spec).unwrap();
    let mut turns = Turns::default();
    sim.run(&mut turns, &mut |_, _| {}).unwrap();
    let (qs, ps) = (&turns.frames[48], &turns.positions[48]);
    for (i, (q, p)) in qs.iter().zip(ps).enumerate() {
        assert!(p.distance(dest[i]) < 1e-4);
        let radial = (*p - center).normalize();
        let a = (*q * Vec3::Z).angle_between(radial);
        assert!(a < 1e-3, "particle {i}: +Z {a} rad off radial");
    }
}

#[test]
fn orientation_keyframes_without_orientations_are_refused() {
    let mut p = Particles::with_capacity(1);
    p.push(Vec3::ZERO, Vec3::ZERO, Vec4::ONE, 0.01, 0);
    let spec = SimSpec {
        orientation_keyframes: vec![OrientationKeyframe {
            label: "keyframes[2].orientation".into(),
            members: vec![0],
            to: OrientationTarget::Initial,
            window: Window::span(0.0, 1.0),
            scaling: Scaling::Linear,
            randomness: 0.0,
        }],
        ..spec(1, timing(24.0, 1, 30), p)
    };
    let e = Simulation::new(spec).err().expect("refused");
    assert!(
        e.to_string().starts_with("keyframes[2].orientation:"),
        "{e}"
    );
}

#[test]
fn orientations_resume_from_a_checkpoint_and_shard_exactly() {
    let make = || SimSpec {
        spin: torque(7),
        orientation_keyframes: vec![OrientationKeyframe {
            label: "k".into(),
            members: (0..150).collect(),
            to: OrientationTarget::Velocity { up: Vec3::Y },
            window: Window {
                start: 0.5,
                end: 1.5,
                hold: 0.25,
            },
            scaling: Scaling::EaseIn,
            randomness: 0.7,
        }],
        ..spec(4, timing(24.0, 3, 48), spinning(300, 6.0, 4))
    };
    let mut whole = Turns::default();
    Simulation::new(make())
        .unwrap()
        .run(&mut whole, &mut |_, _| {})
        .unwrap();
    let mut first = Simulation::new(make()).unwrap();
    let mut resumed = Turns::default();
    for _ in 0..20 {
        first.write_next_frame(&mut resumed).unwrap();
    }
    let bytes = first.checkpoint().unwrap();
    let mut second = Simulation::new(make()).unwrap();
    second.restore(&bytes).unwrap();
    second.run(&mut resumed, &mut |_, _| {}).unwrap();
    assert!(
        whole.frames == resumed.frames,
        "resumed orientations differ"
    );
    // Shards: each computes its own particles' orientations, the same bits.
    let mut joined: Vec<Vec<Quat>> = vec![Vec::new(); 48];
    for i in 0..3 {
        let mut sim = Simulation::new(make()).unwrap();
        sim.shard(i, 3).unwrap();
        let mut part = Turns::default();
        sim.run(&mut part, &mut |_, _| {}).unwrap();
        for (f, qs) in part.frames.into_iter().enumerate() {
            joined[f].extend(qs);
        }
    }
    assert!(whole.frames == joined, "sharded orientations differ");
}

/// Beside a staggered position keyframe (same members, same end), each
/// particle's orientation lands on the frame its position lands, at rest,
/// and holds: confetti lie flat as each one arrives, not all at the end.
#[test]
fn orientation_lands_with_a_staggered_arrival() {
    let n = 120;
    let to = Quat::from_rotation_x(1.1);
    let targets: Vec<Vec3> = (0..n)
        .map(|i| Vec3::new(i as f32 * 0.03 - 1.8, 1.2, 0.0))
        .collect();
    let window = Window {
        start: 0.25,
        end: 2.0,
        hold: 0.5,
    };
    let members: Vec<u32> = (0..n as u32).collect();
    let spec = SimSpec {
        spin: torque(5),
        position_keyframes: vec![PositionKeyframe {
            label: "keyframes[0]".into(),
            members: members.clone(),
            targets: Targets::Points {
                points: targets.clone(),
                colors: None,
                assignment: Assignment::InOrder,
            },
            window,
            scaling: Scaling::Smooth,
            randomness: 0.5,
            arrival_velocity: Some(Vec3::ZERO),
            stagger: Some(Stagger {
                by: StaggerBy::Axis(0),
                spread: 1.0,
                reverse: false,
            }),
            ..PositionKeyframe::default()
        }],
        orientation_keyframes: vec![OrientationKeyframe {
            label: "keyframes[1]".into(),
            members,
            to: OrientationTarget::Fixed(to),
            window,
            scaling: Scaling::Smooth,
            randomness: 0.5,
        }],
        ..spec(2, timing(24.0, 1, 64), spinning(n, 8.0, 4))
    };
    let mut sim = Simulation::new(spec).unwrap();
    let mut turns = Turns::default();
    sim.run(&mut turns, &mut |_, _| {}).unwrap();
    // The first frame from which a value stays on its target up to the key's end (frame 48).
    let settled = |on: &dyn Fn(usize) -> bool| (0..=48).rev().take_while(|&f| on(f)).last();
    let mut spread = (usize::MAX, 0);
    for (i, &target) in targets.iter().enumerate() {
        let p = settled(&|f| turns.positions[f][i].distance(target) < 1e-4).expect("lands");
        let q = settled(&|f| angle(turns.frames[f][i], to) < 1e-4).expect("turns");
        assert_eq!(
            p, q,
            "particle {i}: position lands on frame {p}, orientation on {q}"
        );
        spread = (spread.0.min(p), spread.1.max(p));
        for f in p..=60 {
            assert!(
                angle(turns.frames[f][i], to) < 1e-4,
                "particle {i} frame {f}"
            );
        }
    }
    // Left to right over the spread (1 s = 24 frames).
    assert!(spread.1 - spread.0 >= 22, "arrivals span frames {spread:?}");
}
