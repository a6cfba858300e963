//! The guarantee of density keyframes: at `end` every target region holds
//! exactly its count, for every refine mode, whatever the seed, the layout of
//! the regions and the forces — including strong turbulence, where the
//! centre-of-mass path alone misses and the kd-tree refinement still lands.

use crate::common::{self, cloud, scaling, Capture};
use proptest::prelude::*;
use wisp_core::*;

const FPS: f32 = 24.0;
const MARGIN: f32 = 2.5;

/// `n` particles emitted at rest in the `source` ball, targets spaced 3 m
/// apart along x so that they never overlap. The keyframe's source region is
/// the ball grown by [`MARGIN`], so that forces before `start` cannot carry
/// particles out of it.
#[derive(Debug, Clone)]
struct Layout {
    n: usize,
    source: Ball,
    targets: Vec<(RegionRef, u32)>,
}

#[allow(clippy::too_many_arguments)]
fn spec(
    seed: u64,
    layout: &Layout,
    refine: Refine,
    forces: Vec<Force>,
    start_frame: u32,
    end_frame: u32,
    scaling: Scaling,
    randomness: f32,
) -> SimSpec {
    SimSpec {
        forces,
        density_keyframes: vec![DensityKeyframe {
            label: "keyframes[0].density".into(),
            candidates: (0..layout.n as u32).collect(),
            source: RegionRef::new(Ball {
                radius: layout.source.radius + MARGIN,
                ..layout.source
            }),
            targets: layout
                .targets
                .iter()
                .map(|(r, c)| DensityTarget {
                    region: r.clone(),
                    count: *c,
                })
                .collect(),
            refine,
            window: Window {
                start: start_frame as f32 / FPS,
                end: end_frame as f32 / FPS,
                hold: 0.0,
            },
            hold_mode: Hold::Pin,
            scaling,
            randomness,
            plausibility: None,
            priority: 1,
            // Half the cases land their leaves softly.
            arrival_velocity: (seed % 2 == 0).then_some(Vec3::ZERO),
        }],
        ..common::spec(
            seed,
            common::timing(FPS, 2, end_frame + 3),
            cloud(layout.source, layout.n, seed),
        )
    }
}

/// Run and return (positions at the end frame, the keyframe's density stats).
fn run(spec: SimSpec, end_frame: u32) -> (Vec<Vec3>, DensityStats) {
    let mut sim = Simulation::new(spec).expect("valid spec");
    let mut cap = Capture::at(end_frame + 1);
    sim.run(&mut cap, &mut |_, _| {}).expect("runs");
    let stats = sim.stats()[0].density.clone().expect("density stats");
    (cap.positions, stats)
}

fn count_inside(positions: &[Vec3], region: &RegionRef) -> u32 {
    positions.iter().filter(|p| region.contains(**p)).count() as u32
}

fn refine_strategy() -> impl Strategy<Value = Refine> {
    prop_oneof![
        Just(Refine::None),
        Just(Refine::Random),
        (1u32..5).prop_map(|leaf| Refine::Tree {
            schedule: RefineSchedule::Linear,
            leaf
        }),
        (1u32..5).prop_map(|leaf| Refine::Tree {
            schedule: RefineSchedule::Late,
            leaf
        }),
    ]
}

fn region_strategy(slot: usize) -> impl Strategy<Value = RegionRef> {
    let x = 3.0 * slot as f32 + 3.0;
    prop_oneof![
        (0.1f32..1.0, -1.0f32..1.0).prop_map(move |(radius, y)| RegionRef::new(Ball {
            center: Vec3::new(x, y, 0.0),
            radius
        })),
        (prop::array::uniform3(0.05f32..1.0), -1.0f32..1.0).prop_map(move |(h, y)| {
            let h = Vec3::from_array(h);
            let c = Vec3::new(x, y, 0.0);
            RegionRef::new(Aabb {
                min: c - h,
                max: c + h,
            })
        }),
    ]
}

fn layout_strategy() -> impl Strategy<Value = Layout> {
    (
        20usize..300,
        prop::array::uniform3(-1.0f32..1.0),
        0.2f32..1.0,
        prop::collection::vec(0.05f64..1.0, 1..4),
        region_strategy(0),
        region_strategy(1),
        region_strategy(2),
    )
        .prop_map(|(n, c, radius, shares, r0, r1, r2)| {
            // Counts in proportion to the shares; their sum is all or most of the group.
            let total: f64 = shares.iter().sum::<f64>() * 1.1;
            let regions = [r0, r1, r2];
            let targets = shares
                .iter()
                .zip(regions)
                .map(|(s, r)| (r, ((s / total * n as f64) as u32).max(1)))
                .collect();
            Layout {
                n,
                source: Ball {
                    center: Vec3::from_array(c),
                    radius,
                },
                targets,
            }
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn every_region_holds_its_count_at_end(
        seed in any::<u64>(),
        layout in layout_strategy(),
        refine in refine_strategy(),
        start_frame in 0u32..6,
        length in 2u32..30,
        turbulence in 0.0f32..30.0,
        gravity in -10.0f32..10.0,
        scaling in scaling(),
        randomness in 0.0f32..=1.0,
    ) {
        let forces = vec![
            Force::Gravity { acceleration: Vec3::new(0.0, gravity, 0.0) },
            Force::Turbulence { amplitude: turbulence, frequency: 2.0, evolution: 1.0, seed: seed as u32 },
        ];
        let end_frame = start_frame + length;
        let s = spec(seed, &layout, refine, forces, start_frame, end_frame, scaling, randomness);
        let (positions, stats) = run(s, end_frame);
        let wanted: Vec<u64> = layout.targets.iter().map(|t| t.1 as u64).collect();
        prop_assert_eq!(&stats.region_counts, &wanted);
        // Independently of the solver's own count: the regions are disjoint,
        // so each holds its members plus whatever unselected particles drifted in.
        let assigned: u32 = layout.targets.iter().map(|t| t.1).sum();
        let free = layout.n as u32 - assigned;
        for (region, count) in &layout.targets {
            let inside = count_inside(&positions, region);
            prop_assert!(inside >= *count && inside <= count + free,
                "{inside} inside a region asking for {count} ({free} free particles)");
        }
        if matches!(refine, Refine::Random | Refine::Tree { leaf: 1, .. }) {
            prop_assert_eq!(stats.corrections, 0, "single-particle leaves land on their own");
        }
    }
}

/// A layout where every particle is a member: two targets of half each.
fn halves(n: usize) -> Layout {
    Layout {
        n,
        source: Ball {
            center: Vec3::ZERO,
            radius: 0.5,
        },
        targets: vec![
            (
                RegionRef::new(Ball {
                    center: Vec3::new(3.0, 0.0, 0.0),
                    radius: 0.3,
                }),
                (n / 2) as u32,
            ),
            (
                RegionRef::new(Ball {
                    center: Vec3::new(-3.0, 1.0, 0.0),
                    radius: 0.3,
                }),
                (n - n / 2) as u32,
            ),
        ],
    }
}

fn strong_turbulence() -> Vec<Force> {
    vec![Force::Turbulence {
        amplitude: 60.0,
        frequency: 3.0,
        evolution: 2.0,
        seed: 7,
    }]
}

/// Under strong turbulence the centre-of-mass path scatters the members:
/// many end outside their region and the final correction has to place them.
/// The kd-tree refinement lands every member with no correction.
#[test]
fn refinement_lands_where_the_centre_of_mass_path_misses() {
    let layout = halves(400);
    let run_mode = |refine| {
        let s = spec(
            3,
            &layout,
            refine,
            strong_turbulence(),
            2,
            26,
            Scaling::Linear,
            0.5,
        );
        run(s, 26)
    };
    let (_, none) = run_mode(Refine::None);
    assert!(
        none.corrections > 40,
        "the centre-of-mass path alone should miss under strong turbulence: {none:?}"
    );
    for refine in [
        Refine::Tree {
            schedule: RefineSchedule::Linear,
            leaf: 1,
        },
        Refine::Tree {
            schedule: RefineSchedule::Late,
            leaf: 1,
        },
    ] {
        let (positions, tree) = run_mode(refine);
        assert_eq!(tree.corrections, 0, "{refine:?}");
        assert_eq!(tree.region_counts, vec![200, 200]);
        for (region, count) in &layout.targets {
            assert_eq!(count_inside(&positions, region), *count);
        }
    }
    // Leaves of several particles miss less than one leaf per target, but
    // at this turbulence members of a leaf drift apart: only leaf 1 is exact
    // without corrections.
    let (_, by8) = run_mode(Refine::Tree {
        schedule: RefineSchedule::Linear,
        leaf: 8,
    });
    assert!(by8.corrections < none.corrections, "{by8:?} vs {none:?}");
    assert_eq!(by8.region_counts, vec![200, 200]);
}

/// With no forces at all the single centre-of-mass path moves the group
/// rigidly: its centre of mass ends on the mean of its destinations.
#[test]
fn none_moves_the_centre_of_mass_onto_the_destinations_mean() {
    let layout = Layout {
        n: 300,
        source: Ball {
            center: Vec3::ZERO,
            radius: 0.2,
        },
        targets: vec![(
            RegionRef::new(Ball {
                center: Vec3::new(2.0, 1.0, 0.0),
                radius: 0.5,
            }),
            300,
        )],
    };
    let s = spec(
        5,
        &layout,
        Refine::None,
        vec![],
        0,
        24,
        Scaling::Linear,
        0.0,
    );
    // The destinations' mean is within sampling error of the ball's centre.
    let dest_mean = Vec3::new(2.0, 1.0, 0.0);
    let (positions, stats) = run(s, 24);
    let com = positions.iter().copied().sum::<Vec3>() / positions.len() as f32;
    assert!((com - dest_mean).length() < 0.06, "{com}");
    assert_eq!(
        stats.corrections, 0,
        "a rigid move of a small ball stays inside"
    );
    assert_eq!(stats.region_counts, vec![300]);
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let layout = halves(5000);
    let go = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("a thread pool");
        pool.install(|| {
            let s = spec(
                11,
                &layout,
                Refine::Tree {
                    schedule: RefineSchedule::Late,
                    leaf: 2,
                },
                strong_turbulence(),
                1,
                20,
                Scaling::Smooth,
                0.7,
            );
            run(s, 20)
        })
    };
    let (p1, s1) = go(1);
    let (p3, s3) = go(3);
    assert_eq!(s1, s3);
    assert!(p1
        .iter()
        .zip(&p3)
        .all(|(a, b)| a.to_array() == b.to_array()));
}

#[test]
fn a_source_too_small_for_its_targets_is_an_error_naming_the_keyframe() {
    let layout = halves(100);
    let mut s = spec(
        1,
        &layout,
        Refine::None,
        vec![],
        0,
        10,
        Scaling::Linear,
        0.0,
    );
    // Only the particles inside a smaller source take part: about 1/8 of them.
    s.density_keyframes[0].source = RegionRef::new(Ball {
        center: Vec3::ZERO,
        radius: 0.25,
    });
    let e = Simulation::new(s.clone())
        .err()
        .expect("too few in the source");
    let text = e.to_string();
    assert!(
        text.starts_with("keyframes[0].density: the source holds"),
        "{text}"
    );
    assert!(text.contains("ask for 100"), "{text}");
    // Starting later, the error comes from the run.
    s.density_keyframes[0].window.start = 2.0 / FPS;
    let mut sim = Simulation::new(s).expect("membership is decided at start");
    let e = sim
        .run(&mut wisp_core::sink::NullSink, &mut |_, _| {})
        .expect_err("fails at start");
    assert!(matches!(e, SimError::Keyframe { .. }), "{e}");
    // Asking for more than the group holds fails before running.
    let mut big = halves(10);
    big.targets[0].1 = 11;
    let s = spec(1, &big, Refine::None, vec![], 0, 10, Scaling::Linear, 0.0);
    let e = Simulation::new(s).err().expect("more than the group");
    assert!(e.to_string().contains("only 10"), "{e}");
}

/// Position keyframes outrank density ones unless priorities say otherwise:
/// particles a position keyframe holds at the density keyframe's start are
/// not taken.
#[test]
fn position_keyframes_win_over_density_unless_priority_says_otherwise() {
    let layout = halves(200);
    for (density_priority, taken) in [(1, false), (5, true)] {
        let mut s = spec(
            9,
            &layout,
            Refine::Random,
            vec![],
            4,
            20,
            Scaling::Linear,
            0.0,
        );
        s.density_keyframes[0].priority = density_priority;
        // 50 particles are held by a position keyframe that spans the density one.
        s.position_keyframes.push(PositionKeyframe {
            label: "keyframes[1].position".into(),
            members: (0..50).collect(),
            targets: Targets::Points {
                points: vec![Vec3::new(0.0, -4.0, 0.0)],
                colors: None,
                assignment: Assignment::Random,
            },
            window: Window::span(0.0, 30.0 / FPS),
            priority: 3,
            ..PositionKeyframe::default()
        });
        // Ask for no more than the free particles, so both settings are valid.
        s.density_keyframes[0].targets[0].count = 75;
        s.density_keyframes[0].targets[1].count = 75;
        let mut sim = Simulation::new(s).expect("valid");
        // At the density keyframe's end.
        let mut cap = Capture::at(21);
        sim.run(&mut cap, &mut |_, _| {}).expect("runs");
        let stats = sim.stats();
        let d = stats[1].density.as_ref().expect("density stats");
        assert_eq!(d.in_source, if taken { 200 } else { 150 });
        assert_eq!(d.region_counts, vec![75, 75]);
        let held_in_targets = cap.positions[..50]
            .iter()
            .filter(|p| layout.targets.iter().any(|(r, _)| r.contains(**p)))
            .count();
        if taken {
            assert!(
                held_in_targets > 10,
                "density took the position keyframe's particles"
            );
        } else {
            assert_eq!(held_in_targets, 0);
        }
    }
}
