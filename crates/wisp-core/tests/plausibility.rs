//! Plausibility testing (paper §6): candidate paths with fresh `r_i` draws,
//! rated `g(d)·g(p)·g(v)`, steer particles around colliders and keep morphs
//! near their intermediate shape, without giving up exact arrival or
//! determinism.

use wisp_core::sink::{Frame, FrameSink, NullSink, SinkError};
use wisp_core::*;

const FPS: f32 = 24.0;

struct Capture {
    at_frame: u32,
    positions: Vec<Vec3>,
}

impl FrameSink for Capture {
    fn write_frame(&mut self, frame: &Frame<'_>) -> Result<(), SinkError> {
        if frame.number == self.at_frame {
            self.positions = frame.position.to_vec();
        }
        Ok(())
    }
}

fn cloud(center: Vec3, radius: f32, n: usize, seed: u64) -> Particles {
    let mut p = Particles::with_capacity(n);
    for q in (Ball { center, radius }).sample(n, seed) {
        p.push(q, Vec3::ZERO, Vec4::ONE, 0.01, 0);
    }
    p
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
        seed: 4,
        timing: Timing {
            fps: FPS,
            substeps: 2,
            frames: 50,
        },
        particles: cloud(Vec3::new(-1.6, 0.0, 0.0), 0.3, n, 1),
        groups: vec!["smoke".into()],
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
        }],
        position_keyframes: vec![PositionKeyframe {
            label: "obstacle".into(),
            members: (0..n as u32).collect(),
            targets: Targets::Points {
                points: targets,
                colors: None,
                assignment: Assignment::InOrder,
            },
            window: Window::span(0.0, 40.0 / FPS),
            scaling: Scaling::Linear,
            randomness: 1.0,
            plausibility,
            ..PositionKeyframe::default()
        }],
        density_keyframes: vec![],
        attribute_keyframes: vec![],
    }
}

/// Run with path statistics on (also without plausibility, to compare).
fn run_stats(spec: SimSpec) -> (KeyframeStats, Vec<Vec3>) {
    let mut sim = Simulation::new(spec).expect("valid");
    sim.measure_paths(true);
    let mut cap = Capture {
        at_frame: 41,
        positions: vec![],
    };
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

/// A ball morphing into a box under turbulence.
fn morph(plausibility: Option<Plausibility>) -> SimSpec {
    let n = 400;
    let targets = Aabb {
        min: TO.0 - TO.1,
        max: TO.0 + TO.1,
    }
    .sample(n, 5);
    SimSpec {
        seed: 8,
        timing: Timing {
            fps: FPS,
            substeps: 2,
            frames: 50,
        },
        particles: cloud(FROM.0, FROM.1, n, 6),
        groups: vec!["g".into()],
        forces: vec![Force::Turbulence {
            amplitude: 12.0,
            frequency: 2.0,
            evolution: 1.0,
            seed: 1,
        }],
        colliders: vec![],
        position_keyframes: vec![PositionKeyframe {
            label: "morph".into(),
            members: (0..n as u32).collect(),
            targets: Targets::Points {
                points: targets,
                colors: None,
                assignment: Assignment::Nearest,
            },
            window: Window::span(0.0, 40.0 / FPS),
            scaling: Scaling::Smooth,
            randomness: 1.0,
            plausibility,
            morph: Some(Morph::new(morph_field)),
            ..PositionKeyframe::default()
        }],
        density_keyframes: vec![],
        attribute_keyframes: vec![],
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

#[test]
fn plausibility_keeps_a_morph_closer_to_its_intermediate_shape() {
    let (off, _) = run_stats(morph(None));
    let on = |lookahead| {
        run_stats(morph(Some(Plausibility {
            k: 20.0,
            ..params(lookahead)
        })))
        .0
    };
    let (short, whole) = (on(4), on(1000));
    let d = |s: &KeyframeStats| {
        s.path
            .as_ref()
            .and_then(|p| p.morph_mean_sqdist)
            .expect("morph stats")
    };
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
    spec.particles = cloud(Vec3::new(-1.6, 0.0, 0.0), 0.3, n, 1);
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
        window: Window {
            start: 0.0,
            end: 40.0 / FPS,
            hold: 0.0,
        },
        hold_mode: Hold::Pin,
        scaling: Scaling::Linear,
        randomness: 1.0,
        plausibility: Some(params(8)),
        priority: 1,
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
