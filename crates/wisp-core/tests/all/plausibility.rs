//! Plausibility testing (paper §6): candidate paths with fresh `r_i` draws,
//! rated `g(d)·g(p)·g(v)`, steer particles around colliders and keep morphs
//! near their intermediate shape, without giving up exact arrival or
//! determinism.

use crate::common::{self, cloud, Capture};
use wisp_core::sink::NullSink;
use wisp_core::*;

const FPS: f32 = 24.0;

/// Where the smoke starts.
const SMOKE: Ball = Ball {
    center: Vec3::new(-1.6, 0.0, 0.0),
    radius: 0.3,
};

/// A keyframe that takes every particle to one of `points` (as many) over
/// frames 0 to 40, with `r_i` drawn from all of (0, 1].
fn everyone_to(
    label: &str,
    points: Vec<Vec3>,
    assignment: Assignment,
    plausibility: Option<Plausibility>,
) -> PositionKeyframe {
    PositionKeyframe {
        label: label.into(),
        members: (0..points.len() as u32).collect(),
        targets: Targets::Points {
            points,
            colors: None,
            assignment,
        },
        window: Window::span(0.0, 40.0 / FPS),
        randomness: 1.0,
        plausibility,
        ..PositionKeyframe::default()
    }
}

/// Smoke left of a sphere collider must reach a ball behind it; a lift and
/// turbulence make some `r_i` draws pass over the sphere and others into it.
fn obstacle(plausibility: Option<Plausibility>) -> SimSpec {
    obstacle_in(plausibility, 3)
}

/// [`obstacle`] in turbulence field `turbulence_seed`.
fn obstacle_in(plausibility: Option<Plausibility>, turbulence_seed: u32) -> SimSpec {
    let n = 400;
    let targets = Ball {
        center: Vec3::new(1.6, 0.0, 0.0),
        radius: 0.3,
    }
    .sample(n, 2);
    SimSpec {
        forces: vec![
            Force::Buoyancy {
                acceleration: Vec3::new(0.0, 3.0, 0.0),
            },
            Force::Turbulence {
                amplitude: 4.0,
                frequency: 1.5,
                evolution: 0.5,
                seed: turbulence_seed,
            },
        ],
        colliders: vec![Collider {
            shape: ColliderShape::Sphere {
                center: Vec3::ZERO,
                radius: 0.5,
            },
            bounce: 0.2,
            friction: 0.3,
            motion: None,
        }],
        position_keyframes: vec![PositionKeyframe {
            scaling: Scaling::Linear,
            ..everyone_to("obstacle", targets, Assignment::InOrder, plausibility)
        }],
        ..SimSpec::new(
            4,
            common::timing(FPS, 2, 50),
            cloud(SMOKE, n, 1),
            vec!["smoke".into()],
        )
    }
}

/// Run with path statistics on (also without plausibility, to compare).
fn run_stats(spec: SimSpec) -> (KeyframeStats, Vec<Vec3>) {
    let mut sim = Simulation::new(spec).expect("valid");
    sim.measure_paths(true);
    let mut cap = Capture::at(41);
    sim.run(&mut cap, &mut |_, _| {}).expect("runs");
    (sim.stats().remove(0), cap.positions)
}

fn params(lookahead: u32) -> Plausibility {
    Plausibility {
        attempts: 6,
        lookahead,
        accept: 0.5,
        sigma_d: 0.3,
        k: 10.0,
        c: 1.0,
        target: None,
    }
}

#[test]
fn plausibility_steers_paths_around_a_collider() {
    let (off, _) = run_stats(obstacle(None));
    let (short, _) = run_stats(obstacle(Some(params(4))));
    // Without plausibility, paths are only measured on request.
    let mut sim = Simulation::new(obstacle(None)).expect("valid");
    sim.run(&mut NullSink, &mut |_, _| {}).expect("runs");
    assert_eq!(sim.stats()[0].path, None);
    assert!(sim.stats()[0].finished);
    let (whole, _) = run_stats(obstacle(Some(params(1000))));
    let path = |s: &KeyframeStats| s.path.clone().expect("measured");
    for s in [&off, &short, &whole] {
        eprintln!("{:?} {:?}", path(s), s.plausibility);
    }
    assert!(path(&off).collider_entry_fraction > 0.2, "{off:?}");
    assert!(
        path(&whole).collider_entry_fraction < path(&off).collider_entry_fraction,
        "{whole:?} vs {off:?}"
    );
    assert!(off.plausibility.is_none());
    let p = whole.plausibility.as_ref().expect("stats");
    // Whole-path lookahead: one choice per member, at the start.
    assert_eq!(p.choices, 400);
    assert_eq!(p.candidates, 400 * 6);
    assert!(p.collider_rejections > 0);
    assert!((0.0..=1.0).contains(&p.acceptance_rate));
    // A window every 4 steps over 80 steps: 20 choices per member.
    assert_eq!(
        short.plausibility.as_ref().map(|p| p.choices),
        Some(400 * 20)
    );
}

/// Over several turbulence fields (one realisation alone says little),
/// whole-path plausibility takes fewer paths into the collider in every
/// field, well under three quarters as many in all, and smoother ones.
#[test]
fn plausibility_avoids_the_collider_in_every_field() {
    let (mut entries_off, mut entries_whole) = (0.0, 0.0);
    let (mut change_off, mut change_whole) = (0.0, 0.0);
    for field in 1..=8 {
        let (off, _) = run_stats(obstacle_in(None, field));
        let (whole, _) = run_stats(obstacle_in(Some(params(1000)), field));
        let (off, whole) = (off.path.expect("measured"), whole.path.expect("measured"));
        eprintln!("field {field}: {off:?} vs {whole:?}");
        assert!(
            whole.collider_entry_fraction < off.collider_entry_fraction,
            "field {field}: {whole:?} vs {off:?}"
        );
        entries_off += off.collider_entry_fraction;
        entries_whole += whole.collider_entry_fraction;
        change_off += off.mean_velocity_change;
        change_whole += whole.mean_velocity_change;
    }
    assert!(
        entries_whole < 0.75 * entries_off,
        "{entries_whole} vs {entries_off}"
    );
    assert!(change_whole < change_off, "{change_whole} vs {change_off}");
}

fn sphere_sdf(p: Vec3, c: Vec3, r: f32) -> f32 {
    (p - c).length() - r
}

fn box_sdf(p: Vec3, c: Vec3, h: Vec3) -> f32 {
    let q = (p - c).abs() - h;
    q.max(Vec3::ZERO).length() + q.max_element().min(0.0)
}

const FROM: (Vec3, f32) = (Vec3::new(-1.2, 0.0, 0.0), 0.5);
const TO: (Vec3, Vec3) = (Vec3::new(1.2, 0.0, 0.0), Vec3::new(0.4, 0.4, 0.4));

fn morph_field(p: Vec3, w: f32) -> f32 {
    (1.0 - w) * sphere_sdf(p, FROM.0, FROM.1) + w * box_sdf(p, TO.0, TO.1)
}

/// A ball morphing into a box under turbulence, confined as given.
fn morph(plausibility: Option<Plausibility>, confine: f32) -> SimSpec {
    let n = 400;
    let targets = Aabb {
        min: TO.0 - TO.1,
        max: TO.0 + TO.1,
    }
    .sample(n, 5);
    SimSpec {
        forces: vec![Force::Turbulence {
            amplitude: 12.0,
            frequency: 2.0,
            evolution: 1.0,
            seed: 1,
        }],
        position_keyframes: vec![PositionKeyframe {
            scaling: Scaling::Smooth,
            morph: Some(Morph::new(morph_field)),
            confine,
            ..everyone_to("morph", targets, Assignment::Nearest, plausibility)
        }],
        ..common::spec(
            8,
            common::timing(FPS, 2, 50),
            cloud(
                Ball {
                    center: FROM.0,
                    radius: FROM.1,
                },
                n,
                6,
            ),
        )
    }
}

#[test]
fn the_morph_blend_is_the_source_at_zero_and_the_target_at_one() {
    let m = Morph::new(morph_field);
    for i in 0..200 {
        let mut s = rng::Stream::new(1, i, 0, 0);
        let p = Vec3::new(4.0 * s.uniform() - 2.0, 2.0 * s.uniform() - 1.0, 0.0);
        assert_eq!(
            m.distance_outside(p, 0.0),
            sphere_sdf(p, FROM.0, FROM.1).max(0.0)
        );
        assert_eq!(m.distance_outside(p, 1.0), box_sdf(p, TO.0, TO.1).max(0.0));
    }
}

fn morph_sqdist(s: &KeyframeStats) -> f64 {
    s.path
        .as_ref()
        .and_then(|p| p.morph_mean_sqdist)
        .expect("morph stats")
}

#[test]
fn plausibility_keeps_a_free_morph_closer_to_its_temporary_targets() {
    // confine 0: the v0.1 free swirl, where plausibility's h_s is the only pull.
    let (off, _) = run_stats(morph(None, 0.0));
    let on = |lookahead| {
        run_stats(morph(
            Some(Plausibility {
                k: 20.0,
                ..params(lookahead)
            }),
            0.0,
        ))
        .0
    };
    let (short, whole) = (on(4), on(1000));
    let d = morph_sqdist;
    eprintln!(
        "morph mean sqdist: off {:.5}, lookahead 4 {:.5}, whole {:.5}",
        d(&off),
        d(&short),
        d(&whole)
    );
    assert!(d(&off) > 0.0);
    assert!(d(&short) < d(&off), "{short:?} vs {off:?}");
    assert!(d(&whole) < d(&off), "{whole:?} vs {off:?}");
}

#[test]
fn confinement_keeps_a_morph_on_its_temporary_targets() {
    let d = |confine| morph_sqdist(&run_stats(morph(None, confine)).0);
    let (free, half, full) = (d(0.0), d(0.5), d(1.0));
    eprintln!("morph mean sqdist: confine 0 {free:.5}, 0.5 {half:.5}, 1 {full:.5}");
    assert!(half < free && full < half, "{free} {half} {full}");
    assert!(full < 0.1 * free, "{free} vs {full}");
}

#[test]
fn a_target_level_ends_the_search_early() {
    let run = |target| {
        run_stats(morph(
            Some(Plausibility {
                target,
                ..params(8)
            }),
            1.0,
        ))
        .0
    };
    let all = run(None);
    let p = all.plausibility.as_ref().unwrap();
    assert_eq!(p.candidates, p.choices * 6);
    // A level almost every first candidate reaches: about one candidate per choice.
    let first = run(Some(1e-30));
    let q = first.plausibility.as_ref().unwrap();
    assert_eq!(q.choices, p.choices);
    assert!(q.candidates < p.choices + p.choices / 5, "{q:?}");
    // A level between: fewer candidates than all, more than the first.
    let some = run(Some(0.5));
    let r = some.plausibility.as_ref().unwrap();
    eprintln!(
        "candidates: {} all, {} at 0.5, {} at 1e-30; rating {} vs {}",
        p.candidates, r.candidates, q.candidates, r.mean_rating, q.mean_rating
    );
    assert!(
        r.candidates > q.candidates && r.candidates < p.candidates,
        "{r:?}"
    );
    assert!(r.mean_rating > q.mean_rating);
}

#[test]
fn members_still_arrive_exactly_with_plausibility() {
    for lookahead in [1, 4, 1000] {
        let spec = obstacle(Some(params(lookahead)));
        let targets = match &spec.position_keyframes[0].targets {
            Targets::Points { points, .. } => points.clone(),
            Targets::Initial => unreachable!(),
        };
        let (_, at_end) = run_stats(spec);
        for (p, t) in at_end.iter().zip(&targets) {
            assert!(
                (*p - *t).length() < 1e-4,
                "missed {t} by {}",
                (*p - *t).length()
            );
        }
    }
}

#[test]
fn plausibility_is_deterministic_for_any_thread_count() {
    let go = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("a thread pool");
        pool.install(|| run_stats(obstacle(Some(params(4)))))
    };
    let (s1, p1) = go(1);
    let (s4, p4) = go(4);
    assert_eq!(s1, s4);
    assert!(p1
        .iter()
        .zip(&p4)
        .all(|(a, b)| a.to_array() == b.to_array()));
}

/// Density keyframes rate their members' leaf centre of mass and keep their
/// count guarantee under plausibility testing.
#[test]
fn density_keyframes_take_plausibility_and_keep_their_counts() {
    let n = 300;
    let regions = [
        RegionRef::new(Ball {
            center: Vec3::new(2.0, 0.0, 0.0),
            radius: 0.3,
        }),
        RegionRef::new(Ball {
            center: Vec3::new(2.0, 1.5, 0.0),
            radius: 0.3,
        }),
    ];
    let mut spec = obstacle(None);
    spec.position_keyframes.clear();
    spec.particles = cloud(SMOKE, n, 1);
    spec.density_keyframes.push(DensityKeyframe {
        label: "split".into(),
        candidates: (0..n as u32).collect(),
        source: RegionRef::new(Ball {
            center: Vec3::new(-1.6, 0.0, 0.0),
            radius: 0.5,
        }),
        targets: regions
            .iter()
            .map(|r| DensityTarget {
                region: r.clone(),
                count: 150,
            })
            .collect(),
        refine: Refine::default(),
        window: Window::span(0.0, 40.0 / FPS),
        hold_mode: Hold::Pin,
        scaling: Scaling::Linear,
        randomness: 1.0,
        plausibility: Some(params(8)),
        priority: 1,
        arrival_velocity: None,
    });
    let mut sim = Simulation::new(spec).expect("valid");
    sim.run(&mut NullSink, &mut |_, _| {}).expect("runs");
    let s = &sim.stats()[0];
    let d = s.density.as_ref().expect("density");
    assert_eq!(d.region_counts, vec![150, 150]);
    assert_eq!(d.corrections, 0);
    let p = s.plausibility.as_ref().expect("plausibility");
    assert_eq!(p.choices, 300 * 10);
    assert!(p.mean_rating > 0.0);
}
