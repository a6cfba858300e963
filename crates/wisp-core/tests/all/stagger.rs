//! Staggered arrival: each member lands exactly on its destination at its
//! own time `end - spread·(1 - q)`, ordered by what the stagger names, and
//! stays there; the arrival times span the spread.

use crate::common::{self, cloud};
use wisp_core::keyframe::{Stagger, StaggerBy};
use wisp_core::sink::{Frame, FrameSink, SinkError};
use wisp_core::*;

const FPS: f32 = 24.0;

/// Every frame's positions.
#[derive(Default)]
struct Frames(Vec<Vec<Vec3>>);

impl FrameSink for Frames {
    fn write_frame(&mut self, f: &Frame<'_>) -> Result<(), SinkError> {
        self.0.push(f.position.to_vec());
        Ok(())
    }
}

/// 600 particles in a ball sent to a row along x under turbulence, from
/// 0.25 s to 2.75 s, staggered by `by` over `spread` seconds; returns each
/// member's first frame time on its destination (from which it stays) and
/// the destinations.
fn arrivals(by: StaggerBy, spread: f32, reverse: bool, soft: bool) -> (Vec<f32>, Vec<Vec3>) {
    let n = 600;
    let targets: Vec<Vec3> = (0..n)
        .map(|i| {
            let x = (i as f32 * 0.618_034).fract();
            Vec3::new(3.0 * x - 1.5, 1.0 + 0.3 * (i as f32 * 0.37).sin(), 0.0)
        })
        .collect();
    let spec = SimSpec {
        forces: vec![Force::Turbulence {
            amplitude: 3.0,
            frequency: 1.5,
            evolution: 0.5,
            seed: 4,
        }],
        position_keyframes: vec![PositionKeyframe {
            label: "keyframes[0]".into(),
            members: (0..n as u32).collect(),
            targets: Targets::Points {
                points: targets.clone(),
                colors: None,
                assignment: Assignment::InOrder,
            },
            window: Window {
                start: 0.25,
                end: 2.75,
                hold: 0.5,
            },
            scaling: Scaling::Smooth,
            randomness: 0.5,
            arrival_velocity: soft.then_some(Vec3::ZERO),
            stagger: Some(Stagger {
                by,
                spread,
                reverse,
            }),
            ..PositionKeyframe::default()
        }],
        ..common::spec(
            9,
            common::timing(FPS, 4, 80),
            cloud(
                Ball {
                    center: Vec3::new(0.0, 1.0, 0.0),
                    radius: 0.5,
                },
                n,
                2,
            ),
        )
    };
    let mut sim = Simulation::new(spec).expect("valid");
    let mut frames = Frames::default();
    sim.run(&mut frames, &mut |_, _| {}).expect("runs");
    // Frame f (0-based) is the state at time f / FPS; the keyframe ends at frame 66.
    let landed = |i: usize| -> f32 {
        let mut first = None;
        for (f, p) in frames.0.iter().enumerate().take(67) {
            let on = (p[i] - targets[i]).length() < 1e-4;
            match (on, first) {
                (true, None) => first = Some(f),
                (false, Some(_)) => first = None,
                _ => {}
            }
        }
        first.expect("on its destination at the end") as f32 / FPS
    };
    ((0..n).map(landed).collect(), targets)
}

/// Spearman's rank correlation.
fn rank_correlation(a: &[f32], b: &[f32]) -> f64 {
    let ranks = |x: &[f32]| -> Vec<f64> {
        let mut idx: Vec<usize> = (0..x.len()).collect();
        idx.sort_by(|&i, &j| x[i].total_cmp(&x[j]));
        let mut r = vec![0.0; x.len()];
        let mut k = 0;
        while k < idx.len() {
            let mut e = k;
            while e + 1 < idx.len() && x[idx[e + 1]] == x[idx[k]] {
                e += 1;
            }
            for &i in &idx[k..=e] {
                r[i] = (k + e) as f64 / 2.0;
            }
            k = e + 1;
        }
        r
    };
    let (ra, rb) = (ranks(a), ranks(b));
    let mean = (a.len() - 1) as f64 / 2.0;
    let (mut num, mut da, mut db) = (0.0, 0.0, 0.0);
    for (x, y) in ra.iter().zip(&rb) {
        num += (x - mean) * (y - mean);
        da += (x - mean) * (x - mean);
        db += (y - mean) * (y - mean);
    }
    num / (da * db).sqrt()
}

fn percentile(v: &[f32], q: f64) -> f32 {
    let mut s = v.to_vec();
    s.sort_by(f32::total_cmp);
    s[((s.len() - 1) as f64 * q).round() as usize]
}

#[test]
fn a_stagger_by_x_lands_left_to_right_over_its_spread() {
    for soft in [false, true] {
        let spread = 1.5;
        let (times, targets) = arrivals(StaggerBy::Axis(0), spread, false, soft);
        let x: Vec<f32> = targets.iter().map(|t| t.x).collect();
        let rho = rank_correlation(&times, &x);
        let span = percentile(&times, 0.98) - percentile(&times, 0.02);
        eprintln!("soft {soft}: rank correlation {rho:.3}, 2-98 % spread {span:.3} s of {spread}");
        assert!(rho >= 0.9, "{rho}");
        assert!((span - 0.96 * spread).abs() <= 0.1 * spread, "{span}");
        // The last lands at the end, the first `spread` before it.
        let last = times.iter().copied().fold(0.0, f32::max);
        assert!((last - 2.75).abs() < 0.5 / FPS, "{last}");
    }
}

#[test]
fn reverse_and_other_orders_follow_what_they_name() {
    let (times, targets) = arrivals(StaggerBy::Axis(0), 1.0, true, true);
    let x: Vec<f32> = targets.iter().map(|t| t.x).collect();
    assert!(rank_correlation(&times, &x) <= -0.9);
    let (times, targets) = arrivals(StaggerBy::Axis(1), 1.0, false, true);
    let y: Vec<f32> = targets.iter().map(|t| t.y).collect();
    assert!(rank_correlation(&times, &y) >= 0.9);
    let (random, _) = arrivals(StaggerBy::Random, 1.0, false, true);
    let span = percentile(&random, 0.98) - percentile(&random, 0.02);
    assert!((span - 0.96).abs() <= 0.1, "{span}");
    assert!(rank_correlation(&random, &x).abs() < 0.2);
}

#[test]
fn a_spread_that_does_not_fit_is_refused() {
    let mut spec = SimSpec::new(
        1,
        common::timing(FPS, 2, 30),
        cloud(
            Ball {
                center: Vec3::ZERO,
                radius: 1.0,
            },
            10,
            1,
        ),
        vec!["g".into()],
    );
    spec.position_keyframes.push(PositionKeyframe {
        label: "keyframes[0]".into(),
        members: (0..10).collect(),
        window: Window {
            start: 0.0,
            end: 0.5,
            hold: 0.0,
        },
        stagger: Some(Stagger {
            by: StaggerBy::Random,
            spread: 0.5,
            reverse: false,
        }),
        ..PositionKeyframe::default()
    });
    let Err(e) = Simulation::new(spec) else {
        panic!("a spread as long as the window was accepted")
    };
    let e = e.to_string();
    assert!(e.contains("keyframes[0]") && e.contains("spread"), "{e}");
}
