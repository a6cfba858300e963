//! Births and deaths: frames hold exactly the living (ids ascending, unique,
//! never back once gone), and a keyframe never loses a member to death
//! before its end + hold, while its members still land exactly.

use crate::common;
use proptest::prelude::*;
use wisp_core::sink::{Frame, FrameSink, SinkError};
use wisp_core::*;

/// Every frame's ids, and positions by id.
#[derive(Default)]
struct Ids {
    frames: Vec<Vec<u32>>,
    positions: Vec<Vec<(u32, Vec3)>>,
    ages: Vec<Vec<f32>>,
}

impl FrameSink for Ids {
    fn write_frame(&mut self, frame: &Frame<'_>) -> Result<(), SinkError> {
        self.frames.push(frame.id.to_vec());
        let by_id = frame.id.iter().copied().zip(frame.position.iter().copied());
        self.positions.push(by_id.collect());
        self.ages.push(frame.age.to_vec());
        Ok(())
    }
}

const FPS: f32 = 24.0;

fn lifespans() -> impl Strategy<Value = Vec<(f32, Option<f32>)>> {
    prop::collection::vec((0.0f32..1.5, prop::option::of(0.02f32..1.0)), 4..60)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn members_outlive_their_keyframe_and_frames_hold_the_living(
        seed in any::<u64>(),
        substeps in 1u32..5,
        life in lifespans(),
        keys in prop::collection::vec((0u32..30, 1u32..12, 0u32..8, any::<u64>()), 1..4),
    ) {
        let n = life.len();
        let frames = 60;
        let timing = common::timing(FPS, substeps, frames);
        let spans = Lifespans {
            birth: life.iter().map(|l| l.0).collect(),
            death: life.iter().map(|l| l.1.map_or(f32::INFINITY, |d| l.0 + d)).collect(),
        };
        let steps = spans.steps(timing);
        let particles = common::cloud(Ball { center: Vec3::ZERO, radius: 0.5 }, n, seed);
        let mut position_keyframes = Vec::new();
        // Each key: the particles alive at its start (by their own lifespans)
        // that a seeded coin keeps.
        let mut windows = Vec::new();
        for (k, &(start, len, hold, pick)) in keys.iter().enumerate() {
            let s = u64::from(start * substeps);
            let members: Vec<u32> = (0..n as u32)
                .filter(|&i| steps.alive(i as usize, s) && (pick >> (i % 64)) & 1 == 1)
                .collect();
            if members.is_empty() {
                continue;
            }
            let targets: Vec<Vec3> = members.iter().map(|&i| Vec3::new(i as f32 * 0.1, 1.0 + k as f32, 0.0)).collect();
            let window = Window {
                start: start as f32 / FPS,
                end: (start + len) as f32 / FPS,
                hold: hold as f32 / FPS,
            };
            windows.push((members.clone(), targets.clone(), start, start + len, start + len + hold, k));
            position_keyframes.push(PositionKeyframe {
                label: format!("keyframes[{k}]"),
                members,
                targets: Targets::Points { points: targets, colors: None, assignment: Assignment::InOrder },
                window,
                priority: k as i32,
                ..PositionKeyframe::default()
            });
        }
        let spec = SimSpec {
            forces: vec![Force::Gravity { acceleration: Vec3::new(0.0, -9.81, 0.0) }],
            position_keyframes,
            lifespans: Some(spans),
            ..common::spec(seed, timing, particles)
        };
        let mut sim = Simulation::new(spec).unwrap();
        let mut ids = Ids::default();
        sim.run(&mut ids, &mut |_, _| {}).unwrap();
        let mut gone = std::collections::BTreeSet::<u32>::new();
        for (f, frame) in ids.frames.iter().enumerate() {
            prop_assert!(frame.windows(2).all(|w| w[0] < w[1]), "frame {} ids not ascending", f + 1);
            let s = f as u64 * u64::from(substeps);
            for &i in frame {
                prop_assert!(!gone.contains(&i), "particle {} came back in frame {}", i, f + 1);
                prop_assert!(steps.birth[i as usize] <= s, "particle {} before its birth", i);
            }
            let here: std::collections::BTreeSet<u32> = frame.iter().copied().collect();
            if f > 0 {
                gone.extend(ids.frames[f - 1].iter().filter(|i| !here.contains(i)));
            }
            // Whoever no keyframe holds is here exactly while alive.
            for i in 0..n as u32 {
                let held = windows.iter().any(|(m, ..)| m.contains(&i));
                if !held {
                    prop_assert_eq!(here.contains(&i), steps.alive(i as usize, s), "particle {} frame {}", i, f + 1);
                }
            }
        }
        for (members, targets, start, end, hold_end, k) in &windows {
            for frame in *start..=(*hold_end).min(frames - 1) {
                let here = &ids.frames[frame as usize];
                for &i in members {
                    prop_assert!(here.binary_search(&i).is_ok(), "member {} missing in frame {} (key {}..{}+{})", i, frame + 1, start, end, hold_end);
                }
            }
            if *end < frames {
                let at_end = &ids.positions[*end as usize];
                for (&i, t) in members.iter().zip(targets) {
                    // Only if no key of higher priority took it over.
                    let stolen = windows.iter().any(|(m, _, s2, _, h2, k2)| {
                        k2 > k && s2 <= end && h2 >= start && m.contains(&i)
                    });
                    if stolen {
                        continue;
                    }
                    let p = at_end.iter().find(|(id, _)| *id == i).unwrap().1;
                    prop_assert!((p - *t).length() < 1e-3, "member {} at {:?}, target {:?}", i, p, t);
                }
            }
        }
    }
}

/// Ages step by exactly a frame between consecutive frames, from 0 in the
/// frame a particle is born in.
#[test]
fn ages_step_by_a_frame_from_birth() {
    let timing = common::timing(FPS, 3, 30);
    let n = 20;
    let spans = Lifespans {
        birth: (0..n).map(|i| i as f32 * 0.05).collect(),
        death: vec![f32::INFINITY; n],
    };
    let steps = spans.steps(timing);
    let spec = SimSpec {
        lifespans: Some(spans),
        ..common::spec(
            1,
            timing,
            common::cloud(
                Ball {
                    center: Vec3::ZERO,
                    radius: 1.0,
                },
                n,
                1,
            ),
        )
    };
    let mut sim = Simulation::new(spec).unwrap();
    let mut ids = Ids::default();
    sim.run(&mut ids, &mut |_, _| {}).unwrap();
    for (f, (frame, ages)) in ids.frames.iter().zip(&ids.ages).enumerate() {
        let s = f as u64 * 3;
        for (&i, &age) in frame.iter().zip(ages) {
            let want = (s - steps.birth[i as usize]) as f32 / (3.0 * FPS);
            assert!(
                (age - want).abs() < 1e-5,
                "particle {i} frame {}: age {age}, want {want}",
                f + 1
            );
        }
    }
}

/// A member that is not alive when its keyframe starts is refused up front.
#[test]
fn a_member_born_after_the_start_is_refused() {
    let timing = common::timing(FPS, 2, 30);
    let spec = SimSpec {
        position_keyframes: vec![PositionKeyframe {
            label: "keyframes[0]".into(),
            members: vec![0, 1],
            window: Window {
                start: 0.1,
                end: 0.5,
                hold: 0.0,
            },
            ..PositionKeyframe::default()
        }],
        lifespans: Some(Lifespans {
            birth: vec![0.0, 0.5],
            death: vec![f32::INFINITY; 2],
        }),
        ..common::spec(
            1,
            timing,
            common::cloud(
                Ball {
                    center: Vec3::ZERO,
                    radius: 1.0,
                },
                2,
                1,
            ),
        )
    };
    let Err(e) = Simulation::new(spec) else {
        panic!("a member born after the start was accepted");
    };
    assert!(e.to_string().contains("not alive"), "{e}");
}

/// A density keyframe on a stream: its candidates include particles already
/// dead and some born at its very start step; it takes the living (those
/// born at the start too) and fills its region with exactly its count.
#[test]
fn a_density_keyframe_takes_the_living_of_a_stream() {
    let timing = common::timing(FPS, 2, 40);
    let n = 400;
    // Born over [0, 1) s, living 0.5 s: at the start (0.75 s) 200 alive.
    let birth: Vec<f32> = (0..n).map(|i| i as f32 / n as f32).collect();
    let death = birth.iter().map(|b| b + 0.5).collect();
    let steps = Lifespans {
        birth: birth.clone(),
        death: birth.iter().map(|b| b + 0.5).collect(),
    }
    .steps(timing);
    let start = timing.step_at(0.75);
    let alive = (0..n).filter(|&i| steps.alive(i, start)).count() as u64;
    assert!(alive > 150, "{alive}");
    let region = Ball {
        center: Vec3::new(1.0, 1.0, 0.0),
        radius: 0.2,
    };
    let spec = SimSpec {
        density_keyframes: vec![DensityKeyframe {
            label: "keyframes[0]".into(),
            candidates: (0..n as u32).collect(),
            source: RegionRef::new(Ball {
                center: Vec3::ZERO,
                radius: 5.0,
            }),
            targets: vec![DensityTarget {
                region: RegionRef::new(region),
                count: (alive / 2) as u32,
            }],
            refine: Refine::Tree {
                schedule: RefineSchedule::Linear,
                leaf: 1,
            },
            window: Window {
                start: 0.75,
                end: 1.25,
                hold: 0.0,
            },
            hold_mode: Hold::Pin,
            scaling: Scaling::Linear,
            randomness: 0.0,
            plausibility: None,
            priority: 1,
            arrival_velocity: None,
        }],
        lifespans: Some(Lifespans { birth, death }),
        ..common::spec(
            3,
            timing,
            common::cloud(
                Ball {
                    center: Vec3::ZERO,
                    radius: 0.5,
                },
                n,
                3,
            ),
        )
    };
    let mut sim = Simulation::new(spec).unwrap();
    let mut ids = Ids::default();
    sim.run(&mut ids, &mut |_, _| {}).unwrap();
    let end = &ids.positions[30]; // t = 1.25
    let inside = end
        .iter()
        .filter(|(_, p)| (*p - region.center).length() <= region.radius + 1e-4)
        .count();
    assert_eq!(inside as u64, alive / 2);
}
