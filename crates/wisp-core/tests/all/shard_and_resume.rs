//! Sharding and checkpoints are exact. Sharding: the shards of a run, concatenated in shard order,
//! give the whole run's frames bit for bit, and their merged statistics
//! equal the whole run's — for any seed and shard count, with the couplings
//! that make it hard: a density keyframe (members chosen among all
//! candidates, kd-tree leaves steering shared centres of mass), a later
//! `nearest` assignment made from positions after the density keyframe,
//! plausibility testing and turbulence, routes around a collider, a
//! staggered keyframe and a velocity keyframe. Checkpoints: a run restored from a
//! checkpoint at any frame (also of a shard) continues with exactly the
//! frames and statistics of the uninterrupted run.

use crate::common::{self, cloud};
use proptest::prelude::*;
use wisp_core::keyframe::{Stagger, StaggerBy, VelocityKeyframe};
use wisp_core::sink::{Frame, FrameSink, SinkError};
use wisp_core::*;

/// Every attribute of every frame, as bits.
#[derive(Default)]
struct Record {
    frames: Vec<Vec<u32>>,
}

impl FrameSink for Record {
    fn write_frame(&mut self, f: &Frame<'_>) -> Result<(), SinkError> {
        let mut bits = vec![f.number, f.time.to_bits()];
        for i in 0..f.len() {
            let p = f.position[i];
            let v = f.velocity[i];
            let c = f.color[i];
            bits.extend([p.x, p.y, p.z, v.x, v.y, v.z, c.x, c.y, c.z, c.w].map(f32::to_bits));
            bits.extend([f.radius[i].to_bits(), f.id[i], f.age[i].to_bits()]);
        }
        self.frames.push(bits);
        Ok(())
    }
}

const FPS: f32 = 24.0;

fn spec(seed: u64, n: usize, refine: Refine, plausibility: bool) -> SimSpec {
    let ball = Ball {
        center: Vec3::ZERO,
        radius: 1.0,
    };
    let region = |x: f32| {
        RegionRef::new(Ball {
            center: Vec3::new(x, 0.0, 0.0),
            radius: 0.5,
        })
    };
    let pl = plausibility.then(|| Plausibility {
        attempts: 3,
        lookahead: 4,
        ..Plausibility::default()
    });
    let points: Vec<Vec3> = (0..n)
        .map(|i| Vec3::new(i as f32 * 0.01, 2.0, (i % 7) as f32 * 0.1))
        .collect();
    SimSpec {
        forces: vec![
            Force::Gravity {
                acceleration: Vec3::new(0.0, -9.81, 0.0),
            },
            Force::Turbulence {
                amplitude: 8.0,
                frequency: 1.3,
                evolution: 0.5,
                seed: seed as u32,
            },
        ],
        // A ball in the way of the later keyframes: routes around it.
        colliders: vec![Collider {
            shape: ColliderShape::Sphere {
                center: Vec3::new(0.3, 1.2, 0.3),
                radius: 0.4,
            },
            bounce: 0.2,
            friction: 0.3,
            motion: None,
        }],
        position_keyframes: vec![
            PositionKeyframe {
                label: "later nearest".into(),
                // Every other particle: members of both keyframes and of one only.
                members: (0..n as u32).step_by(2).collect(),
                targets: Targets::Points {
                    points: points.clone(),
                    colors: None,
                    assignment: Assignment::Nearest,
                },
                window: Window::span(12.0 / FPS, 18.0 / FPS),
                plausibility: pl,
                arrival_velocity: Some(Vec3::ZERO),
                avoid: Some(Avoid::default()),
                ..PositionKeyframe::default()
            },
            PositionKeyframe {
                label: "later staggered".into(),
                members: (1..n as u32).step_by(2).collect(),
                targets: Targets::Points {
                    points,
                    colors: None,
                    assignment: Assignment::Random,
                },
                window: Window::span(12.0 / FPS, 18.0 / FPS),
                stagger: Some(Stagger {
                    by: StaggerBy::Distance,
                    spread: 3.0 / FPS,
                    reverse: false,
                }),
                ..PositionKeyframe::default()
            },
        ],
        velocity_keyframes: vec![VelocityKeyframe {
            label: "last push".into(),
            members: (1..n as u32).step_by(2).collect(),
            to: Vec3::new(1.0, 2.0, 0.0),
            window: Window::span(19.0 / FPS, 21.0 / FPS),
            scaling: Scaling::Linear,
            randomness: 0.2,
        }],
        density_keyframes: vec![DensityKeyframe {
            label: "split".into(),
            candidates: (0..n as u32).collect(),
            source: RegionRef::new(Ball {
                center: Vec3::ZERO,
                radius: 4.0,
            }),
            targets: vec![
                DensityTarget {
                    region: region(-2.0),
                    count: (n / 3) as u32,
                },
                DensityTarget {
                    region: region(2.0),
                    count: (n / 3) as u32,
                },
            ],
            refine,
            window: Window {
                start: 2.0 / FPS,
                end: 10.0 / FPS,
                hold: 1.0 / FPS,
            },
            hold_mode: Hold::Pin,
            scaling: Scaling::Linear,
            randomness: 0.3,
            plausibility: pl,
            priority: 1,
            arrival_velocity: None,
        }],
        ..common::spec(seed, common::timing(FPS, 2, 22), cloud(ball, n, seed))
    }
}

fn run(spec: SimSpec, shard: Option<(u32, u32)>) -> (Record, Vec<KeyframeStats>) {
    let mut sim = Simulation::new(spec).expect("valid spec");
    if let Some((i, n)) = shard {
        sim.shard(i, n).expect("a valid shard");
    }
    let mut rec = Record::default();
    sim.run(&mut rec, &mut |_, _| {}).expect("runs");
    (rec, sim.stats())
}

fn refine_strategy() -> impl Strategy<Value = Refine> {
    prop_oneof![
        Just(Refine::None),
        Just(Refine::Random),
        (1u32..4).prop_map(|leaf| Refine::Tree {
            schedule: RefineSchedule::Linear,
            leaf,
        }),
        Just(Refine::Tree {
            schedule: RefineSchedule::Late,
            leaf: 1,
        }),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]

    #[test]
    fn shards_concatenate_to_the_whole_run(
        seed in any::<u64>(),
        count in prop::sample::select(vec![1u32, 2, 3, 7]),
        n in 40usize..160,
        refine in refine_strategy(),
        plausibility in any::<bool>(),
    ) {
        let (whole, whole_stats) = run(spec(seed, n, refine, plausibility), None);
        let mut frames = vec![Vec::<u32>::new(); whole.frames.len()];
        let mut parts: Vec<Vec<KeyframeStats>> = Vec::new();
        for i in 0..count {
            let (rec, stats) = run(spec(seed, n, refine, plausibility), Some((i, count)));
            prop_assert_eq!(rec.frames.len(), whole.frames.len());
            for (f, bits) in rec.frames.into_iter().enumerate() {
                if frames[f].is_empty() {
                    frames[f] = bits;
                } else {
                    prop_assert_eq!(&frames[f][..2], &bits[..2]);
                    frames[f].extend_from_slice(&bits[2..]);
                }
            }
            parts.push(stats);
        }
        for (f, (got, want)) in frames.iter().zip(&whole.frames).enumerate() {
            prop_assert!(got == want, "frame {} differs", f + 1);
        }
        for (k, want) in whole_stats.iter().enumerate() {
            let of_k: Vec<KeyframeStats> = parts.iter().map(|p| p[k].clone()).collect();
            let merged = KeyframeStats::merge(&of_k).expect("same keyframe");
            prop_assert_eq!(&merged, want);
        }
        // The statistics are real: some paths went around the ball, and the
        // density keyframe landed its counts.
        prop_assert!(whole_stats[0].routed > 0);
        let d = whole_stats[2].density.as_ref().expect("density stats");
        prop_assert_eq!(d.region_counts.clone(), vec![(n / 3) as u64; 2]);
    }
}

#[test]
fn a_shard_that_does_not_exist_is_refused() {
    let mut sim = Simulation::new(spec(1, 10, Refine::None, false)).unwrap();
    assert!(sim.shard(3, 3).is_err());
    assert!(sim.shard(0, 0).is_err());
    assert!(sim.shard(2, 3).is_ok());
    assert_eq!(sim.owned(), 6..10);
}

/// Run `spec` (as shard `shard`), checkpoint after `at` frames, restore into
/// a fresh simulation and finish there: the frames after `at` and the stats.
fn run_resumed(
    spec: impl Fn() -> SimSpec,
    shard: Option<(u32, u32)>,
    at: u32,
) -> (Record, Vec<KeyframeStats>) {
    let mut first = Simulation::new(spec()).expect("valid spec");
    let mut second = Simulation::new(spec()).expect("valid spec");
    if let Some((i, n)) = shard {
        first.shard(i, n).expect("a valid shard");
        second.shard(i, n).expect("a valid shard");
    }
    let mut before = Record::default();
    for _ in 0..at {
        first.write_next_frame(&mut before).expect("runs");
    }
    let bytes = first.checkpoint().expect("checkpoint");
    drop(first);
    second.restore(&bytes).expect("restores");
    assert_eq!(second.frames_done(), at);
    let mut rec = before;
    second.run(&mut rec, &mut |_, _| {}).expect("runs");
    (rec, second.stats())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]

    #[test]
    fn a_restored_checkpoint_continues_exactly(
        seed in any::<u64>(),
        at in 1u32..22,
        shard in prop::option::of((0u32..3).prop_map(|i| (i, 3u32))),
        refine in refine_strategy(),
        plausibility in any::<bool>(),
    ) {
        let n = 90;
        let (whole, whole_stats) = run(spec(seed, n, refine, plausibility), shard);
        let (resumed, stats) = run_resumed(|| spec(seed, n, refine, plausibility), shard, at);
        prop_assert_eq!(resumed.frames.len(), whole.frames.len());
        for (f, (got, want)) in resumed.frames.iter().zip(&whole.frames).enumerate() {
            prop_assert!(got == want, "frame {} differs after a checkpoint at {}", f + 1, at);
        }
        prop_assert_eq!(stats, whole_stats);
    }
}

#[test]
fn checkpoints_of_other_runs_are_refused() {
    let mut a = Simulation::new(spec(1, 30, Refine::None, false)).unwrap();
    a.write_next_frame(&mut Record::default()).unwrap();
    let bytes = a.checkpoint().unwrap();
    // Other particle count, other seed, garbage, truncation: refused, and
    // the simulation still runs from the start.
    for (other, data) in [
        (spec(1, 31, Refine::None, false), bytes.clone()),
        (spec(2, 30, Refine::None, false), bytes.clone()),
        (
            spec(1, 30, Refine::None, false),
            b"not a checkpoint".to_vec(),
        ),
        (
            spec(1, 30, Refine::None, false),
            bytes[..bytes.len() / 2].to_vec(),
        ),
    ] {
        let mut b = Simulation::new(other).unwrap();
        let e = b.restore(&data).unwrap_err();
        assert!(e.to_string().starts_with("checkpoint:"), "{e}");
        assert_eq!(b.frames_done(), 0);
        b.run(&mut Record::default(), &mut |_, _| {}).unwrap();
    }
}
