//! Arrivals that read well (issue 21): a text boundary keyframe under
//! turbulence (`samples/howdy.json` with half its particles), landing softly by default, forms progressively — the median
//! particle has at most 0.45 of its distance left at 3/4 of the window — and
//! slows down into its letter: its speed over the last frame is at most a
//! quarter of its peak. `"free"` keeps the v0.1 plan (fastest at the end).
//! Paths to a word behind a ball go around it (`avoid_colliders`), exactly.

use crate::support::{build, load_at};
use std::path::Path;
use wisp_core::sink::{Frame, FrameSink, SinkError};
use wisp_core::{Simulation, Vec3};

#[derive(Default)]
struct Frames(Vec<Vec<Vec3>>);

impl FrameSink for Frames {
    fn write_frame(&mut self, f: &Frame<'_>) -> Result<(), SinkError> {
        self.0.push(f.position.to_vec());
        Ok(())
    }
}

fn median(mut v: Vec<f32>) -> f32 {
    v.sort_by(f32::total_cmp);
    v[v.len() / 2]
}

/// (distance left at 3/4 over distance at the start, last frame's speed over
/// the peak), medians over the particles, for `arrival` ("" = the default).
fn forming(arrival: &str) -> (f32, f32) {
    let scene = format!(
        r#"{{ "wisp": 1, "seed": 42, "fps": 24, "substeps": 4, "frames": 60,
        "groups": [ {{ "name": "smoke", "count": 3000,
            "emit": {{ "sphere": {{ "center": [0, 1.2, 0], "radius": 0.35 }} }}, "velocity_jitter": 0.15 }} ],
        "forces": [ {{ "buoyancy": {{ "acceleration": [0, 0.4, 0] }} }}, {{ "drag": {{ "linear": 0.6 }} }},
                    {{ "turbulence": {{ "amplitude": 2.0, "frequency": 1.5, "evolution": 0.5 }} }} ],
        "keyframes": [ {{ "boundary": {{ "group": "smoke", "start": 0.5, "end": 2.0, "hold": 0.2,
            "shape": {{ "text": {{ "text": "Howdy", "size": 0.5, "center": [0, 1.2, 0] }} }},
            "sampling": "blue_noise", "assignment": "nearest", "scaling": "smooth",
            "randomness": 0.4 {arrival} }} }} ] }}"#
    );
    let loaded = load_at(&scene, Path::new("forming.json"));
    let mut sim = Simulation::new(build(&loaded)).expect("valid");
    let mut frames = Frames::default();
    sim.run(&mut frames, &mut |_, _| {}).expect("runs");
    // Frame f (0-based) is time f/24: start 12, 3/4 at 39, end 48.
    let f = &frames.0;
    let dest = &f[48];
    let dist = |k: usize| median(f[k].iter().zip(dest).map(|(p, d)| p.distance(*d)).collect());
    let speed = |k: usize| {
        median(
            f[k].iter()
                .zip(&f[k + 1])
                .map(|(a, b)| a.distance(*b) * 24.0)
                .collect(),
        )
    };
    let peak = (12..48).map(speed).fold(0.0, f32::max);
    (dist(39) / dist(12), speed(47) / peak)
}

#[test]
fn soft_landings_form_progressively_and_slow_down_into_the_shape() {
    let (left, slow) = forming("");
    eprintln!(
        "default: {left:.3} of the distance left at 3/4, last-frame speed {slow:.3} of the peak"
    );
    assert!(left <= 0.45, "{left}");
    assert!(slow <= 0.25, "{slow}");
    let (left, slow) = forming(r#", "arrival_velocity": "free""#);
    eprintln!("free: {left:.3}, {slow:.3}");
    assert!(
        left > 0.6 && slow > 0.9,
        "free should keep the late, fast arrival: {left} {slow}"
    );
}

/// A velocity keyframe under gravity, drag and turbulence: every member's
/// velocity within 1e-3 m/s of `to` at `end`; overlapping a boundary
/// keyframe on the same particles is refused, naming it.
#[test]
fn velocity_keyframes_arrive_at_their_velocity() {
    let scene = r#"{ "wisp": 1, "seed": 5, "fps": 24, "substeps": 3, "frames": 40,
        "groups": [ { "name": "a", "count": 2000, "emit": { "sphere": { "center": [0, 1, 0], "radius": 0.5 } } } ],
        "forces": [ { "gravity": { "acceleration": [0, -9.81, 0] } }, { "drag": { "linear": 0.5, "quadratic": 0.2 } },
                    { "turbulence": { "amplitude": 4.0, "frequency": 1.5, "evolution": 0.5 } } ],
        "keyframes": [ { "velocity": { "group": "a", "start": 0.25, "end": 1.0, "to": [1.5, 2.0, -0.5],
            "scaling": "smooth", "randomness": 0.5 } } ] }"#;
    let loaded = load_at(scene, Path::new("velocity.json"));
    let mut sim = Simulation::new(build(&loaded)).expect("valid");
    #[derive(Default)]
    struct At24(Vec<Vec3>);
    impl FrameSink for At24 {
        fn write_frame(&mut self, f: &Frame<'_>) -> Result<(), SinkError> {
            // Frame 25 (1-based) is t = 1.0 s, the keyframe's end.
            if f.number == 25 {
                self.0 = f.velocity.to_vec();
            }
            Ok(())
        }
    }
    let mut at = At24::default();
    sim.run(&mut at, &mut |_, _| {}).expect("runs");
    let worst =
        at.0.iter()
            .map(|v| v.distance(Vec3::new(1.5, 2.0, -0.5)))
            .fold(0.0, f32::max);
    assert!(worst < 1e-3, "{worst} m/s off");

    let overlapping = scene.replace(
        r#""scaling": "smooth", "randomness": 0.5 } } ] }"#,
        r#""scaling": "smooth", "randomness": 0.5 } },
           { "boundary": { "group": "a", "start": 0.5, "end": 1.5, "shape": { "sphere": { "center": [0, 1, 0], "radius": 0.2 } } } } ] }"#,
    );
    let loaded = load_at(&overlapping, Path::new("velocity.json"));
    let Err(e) = Simulation::new(build(&loaded)) else {
        panic!("an overlap was accepted")
    };
    let e = e.to_string();
    assert!(
        e.contains("keyframes[0].velocity") && e.contains("keyframes[1].boundary"),
        "{e}"
    );
}

/// The fraction of particles within 2 cm of the ball's surface in some
/// frame, and the largest distance from a destination at the end, for
/// `avoid` (`""` = the default) on a text keyframe whose straight paths
/// run through a ball.
fn around_ball(avoid: &str) -> (f64, f32) {
    let (center, radius) = (Vec3::new(-0.4, 1.2, 0.0), 0.35);
    let scene = format!(
        r#"{{ "wisp": 1, "seed": 7, "fps": 48, "substeps": 2, "frames": 120,
        "groups": [ {{ "name": "smoke", "count": 3000,
            "emit": {{ "sphere": {{ "center": [-2.2, 1.2, 0], "radius": 0.35 }} }}, "velocity_jitter": 0.15 }} ],
        "forces": [ {{ "drag": {{ "linear": 0.6 }} }},
                    {{ "turbulence": {{ "amplitude": 1.5, "frequency": 1.5, "evolution": 0.5 }} }} ],
        "colliders": [ {{ "sphere": {{ "center": [-0.4, 1.2, 0], "radius": 0.35 }} }} ],
        "keyframes": [ {{ "boundary": {{ "group": "smoke", "start": 0.25, "end": 2.0, "hold": 0.3,
            "shape": {{ "text": {{ "text": "Howdy", "size": 0.5, "center": [1.5, 1.2, 0] }} }},
            "sampling": "blue_noise", "assignment": "nearest", "scaling": "smooth",
            "randomness": 0.4 {avoid} }} }} ] }}"#
    );
    let loaded = load_at(&scene, Path::new("around.json"));
    let spec = build(&loaded);
    let dest = match &spec.position_keyframes[0].targets {
        wisp_core::Targets::Points { points, .. } => points.clone(),
        _ => unreachable!("a text boundary has points"),
    };
    let mut sim = Simulation::new(spec).expect("valid");
    let mut frames = Frames::default();
    sim.run(&mut frames, &mut |_, _| {}).expect("runs");
    let f = &frames.0;
    let n = f[0].len();
    let near = (0..n)
        .filter(|&i| f.iter().any(|fr| fr[i].distance(center) - radius < 0.02))
        .count();
    // Frame k is time k/48: the end (2.0 s) is frame 96. Every particle is
    // on some destination (nearest assignment matched one each).
    let miss = f[96]
        .iter()
        .map(|p| {
            dest.iter()
                .map(|d| p.distance(*d))
                .fold(f32::INFINITY, f32::min)
        })
        .fold(0.0, f32::max);
    (near as f64 / n as f64, miss)
}

#[test]
fn text_paths_go_around_a_ball_in_their_way_and_land_exactly() {
    let (straight, miss_straight) = around_ball(r#", "avoid_colliders": false"#);
    let (routed, miss) = around_ball("");
    eprintln!("within 2 cm of the ball: {straight:.3} straight, {routed:.3} routed");
    assert!(straight > 0.2, "the ball must be in the way: {straight}");
    assert!(routed < 0.5 * straight, "{routed} vs {straight}");
    assert!(
        miss < 1e-4 && miss_straight < 1e-4,
        "{miss} {miss_straight}"
    );
}
