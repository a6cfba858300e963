//! Boundary morphs morph (issue 14): held against signed distances computed
//! here, not by wisp, every frame strictly inside the window has at least
//! 90 % of the particles within 3 cm of some shape of the blend family
//! `(1-w)·d_from + w·d_to`; the best-fitting weight (the shape of the family
//! whose cells best overlap the cells the particles occupy) moves from the
//! source to the target without going back by more than 0.15, and is a real
//! in-between shape (0.2 to 0.8) in the middle of the window.

use crate::support::{build, load_at};
use glam::{DVec2, DVec3};
use std::path::Path;
use wisp_core::sink::{Frame, FrameSink, SinkError};
use wisp_core::Simulation;

/// Every frame's positions.
#[derive(Default)]
struct Frames(Vec<(f32, Vec<DVec3>)>);

impl FrameSink for Frames {
    fn write_frame(&mut self, frame: &Frame<'_>) -> Result<(), SinkError> {
        let p = frame.position.iter().map(|p| p.as_dvec3()).collect();
        self.0.push((frame.time, p));
        Ok(())
    }
}

fn run(scene: &str) -> Vec<(f32, Vec<DVec3>)> {
    let loaded = load_at(scene, Path::new("morph.json"));
    let mut sim = Simulation::new(build(&loaded)).expect("a valid spec");
    let mut frames = Frames::default();
    sim.run(&mut frames, &mut |_, _| {}).expect("the run");
    frames.0
}

/// Signed distance to a simple polygon in the plane (negative inside), by
/// the edge distances and the crossing rule.
fn polygon_sdf(q: DVec2, poly: &[DVec2]) -> f64 {
    let mut d2 = f64::INFINITY;
    let mut inside = false;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        let e = b - a;
        let t = ((q - a).dot(e) / e.length_squared()).clamp(0.0, 1.0);
        d2 = d2.min((q - a - e * t).length_squared());
        if (a.y > q.y) != (b.y > q.y) && q.x < a.x + (q.y - a.y) / (b.y - a.y) * (b.x - a.x) {
            inside = !inside;
        }
    }
    if inside {
        -d2.sqrt()
    } else {
        d2.sqrt()
    }
}

/// A flat region in the plane z = 0 seen from 3D: the in-plane signed
/// distance on the plane, the distance to the region off it.
fn flat_sdf(p: DVec3, poly: &[DVec2]) -> f64 {
    let d = polygon_sdf(p.truncate(), poly);
    if p.z == 0.0 {
        d
    } else {
        DVec2::new(d.max(0.0), p.z).length()
    }
}

/// What the check found at one frame.
#[derive(Debug)]
struct Fit {
    time: f32,
    /// The largest fraction of particles within 3 cm of one shape of the family.
    inside: f64,
    /// The weight whose shape best overlaps the occupied cells.
    best: f64,
}

/// Grid cells over `[lo, hi]` of size `cell`, as centres (2D: z = 0).
fn cells(lo: DVec3, hi: DVec3, cell: f64, flat: bool) -> Vec<DVec3> {
    let n = ((hi - lo) / cell).ceil().as_uvec3();
    let mut out = Vec::new();
    for i in 0..n.x {
        for j in 0..n.y {
            for k in 0..(if flat { 1 } else { n.z }) {
                let c = lo + (DVec3::new(i as f64, j as f64, k as f64) + 0.5) * cell;
                out.push(if flat { DVec3::new(c.x, c.y, 0.0) } else { c });
            }
        }
    }
    out
}

/// The fit of every frame strictly inside `(start, end)`.
fn fits(
    frames: &[(f32, Vec<DVec3>)],
    (start, end): (f32, f32),
    blend: impl Fn(DVec3, f64) -> f64,
    (lo, hi): (DVec3, DVec3),
    cell: f64,
    flat: bool,
) -> Vec<Fit> {
    let weights: Vec<f64> = (0..=50).map(|i| i as f64 / 50.0).collect();
    let grid = cells(lo, hi, cell, flat);
    // Which cells each weight's shape holds (by the cell centre).
    let shape_cells: Vec<Vec<bool>> = weights
        .iter()
        .map(|&w| grid.iter().map(|&c| blend(c, w) <= 0.0).collect())
        .collect();
    let index = |p: DVec3| -> Option<usize> {
        let q = ((p - lo) / cell).floor();
        let n = ((hi - lo) / cell).ceil();
        let nz = if flat { 1.0 } else { n.z };
        let qz = if flat { 0.0 } else { q.z };
        (q.x >= 0.0 && q.y >= 0.0 && qz >= 0.0 && q.x < n.x && q.y < n.y && qz < nz)
            .then_some(((q.x * n.y + q.y) * nz + qz) as usize)
    };
    let mut out = Vec::new();
    for (time, points) in frames {
        if !(*time > start && *time < end) {
            continue;
        }
        let mut occupied = vec![false; grid.len()];
        for &p in points {
            if let Some(i) = index(p) {
                occupied[i] = true;
            }
        }
        let mut inside: f64 = 0.0;
        let (mut best, mut best_iou) = (0.0, -1.0);
        for (wi, &w) in weights.iter().enumerate() {
            let near = points.iter().filter(|&&p| blend(p, w) <= 0.03).count();
            inside = inside.max(near as f64 / points.len() as f64);
            let s = &shape_cells[wi];
            let both = (0..grid.len()).filter(|&i| s[i] && occupied[i]).count();
            let either = (0..grid.len()).filter(|&i| s[i] || occupied[i]).count();
            let iou = both as f64 / either.max(1) as f64;
            if iou > best_iou {
                (best, best_iou) = (w, iou);
            }
        }
        out.push(Fit {
            time: *time,
            inside,
            best,
        });
    }
    out
}

/// The issue's three conditions on the fits of a morph.
fn assert_morphs(fits: &[Fit], (start, end): (f32, f32)) {
    assert!(fits.len() > 10, "{} frames in the window", fits.len());
    let mut furthest: f64 = 0.0;
    for f in fits {
        assert!(f.inside >= 0.9, "{f:?}: fewer than 90 % near a blend shape");
        assert!(
            f.best >= furthest - 0.15,
            "{f:?}: the best weight went back from {furthest}"
        );
        furthest = furthest.max(f.best);
    }
    let middle = 0.5 * (start + end);
    let mid = fits
        .iter()
        .min_by(|a, b| (a.time - middle).abs().total_cmp(&(b.time - middle).abs()))
        .expect("frames");
    assert!(
        (0.2..=0.8).contains(&mid.best),
        "{mid:?}: no in-between shape in the middle of the window"
    );
}

const SQUARE: [[f64; 2]; 4] = [[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]];
/// A U: concave, with a notch from the top that the square does not have.
const U: [[f64; 2]; 8] = [
    [-0.6, -0.5],
    [0.6, -0.5],
    [0.6, 0.55],
    [0.22, 0.55],
    [0.22, -0.1],
    [-0.22, -0.1],
    [-0.22, 0.55],
    [-0.6, 0.55],
];

fn points_json(p: &[[f64; 2]]) -> String {
    serde_json::to_string(p).unwrap()
}

#[test]
fn a_square_morphs_into_a_u_through_in_between_shapes() {
    let scene = format!(
        r#"{{ "wisp": 1, "seed": 11, "fps": 24, "substeps": 4, "frames": 80,
        "groups": [ {{ "name": "sand", "count": 4000,
            "emit": {{ "polygon": {{ "points": {square} }} }} }} ],
        "forces": [ {{ "gravity": {{ "acceleration": [0, -1.0, 0] }} }},
                    {{ "drag": {{ "linear": 1.0 }} }},
                    {{ "turbulence": {{ "amplitude": 1.5, "frequency": 2.0, "evolution": 0.5 }} }} ],
        "keyframes": [ {{ "boundary": {{ "group": "sand", "start": 0.25, "end": 2.75, "hold": 0.5,
            "morph_from": {{ "polygon": {{ "points": {square} }} }},
            "shape": {{ "polygon": {{ "points": {u} }} }},
            "scaling": "smooth", "randomness": 0.8 }} }} ] }}"#,
        square = points_json(&SQUARE),
        u = points_json(&U),
    );
    let frames = run(&scene);
    let square: Vec<DVec2> = SQUARE.iter().map(|&[x, y]| DVec2::new(x, y)).collect();
    let u: Vec<DVec2> = U.iter().map(|&[x, y]| DVec2::new(x, y)).collect();
    let blend = |p: DVec3, w: f64| (1.0 - w) * flat_sdf(p, &square) + w * flat_sdf(p, &u);
    let window = (0.25, 2.75);
    let bounds = (DVec3::new(-0.8, -0.8, 0.0), DVec3::new(0.8, 0.8, 0.0));
    let f = fits(&frames, window, blend, bounds, 0.04, true);
    for x in f.iter().step_by(6) {
        eprintln!("{x:?}");
    }
    assert_morphs(&f, window);
    // The end is the U itself, every particle inside (within rounding).
    let (_, last) = frames
        .iter()
        .find(|(t, _)| *t >= 2.75)
        .expect("frames past the end");
    assert!(last.iter().all(|&p| flat_sdf(p, &u) <= 1e-4));
}

#[test]
fn a_ball_morphs_into_a_box_in_3d_with_plausibility() {
    let scene = r#"{ "wisp": 1, "seed": 4, "fps": 24, "substeps": 3, "frames": 60,
        "groups": [ { "name": "cloud", "count": 6000,
            "emit": { "sphere": { "center": [0, 0, 0], "radius": 0.5 } } } ],
        "forces": [ { "drag": { "linear": 0.5 } },
                    { "turbulence": { "amplitude": 2.0, "frequency": 1.5, "evolution": 0.5 } } ],
        "keyframes": [ { "boundary": { "group": "cloud", "start": 0.2, "end": 2.2,
            "morph_from": { "sphere": { "center": [0, 0, 0], "radius": 0.5 } },
            "shape": { "box": { "min": [-0.2, -0.6, -0.25], "max": [0.6, 0.2, 0.25] } },
            "scaling": "linear", "randomness": 0.6,
            "plausibility": { "attempts": 3, "lookahead": 12 } } } ] }"#;
    let frames = run(scene);
    let ball = |p: DVec3| p.length() - 0.5;
    let cube = |p: DVec3| {
        let (lo, hi) = (DVec3::new(-0.2, -0.6, -0.25), DVec3::new(0.6, 0.2, 0.25));
        let q = (p - (lo + hi) * 0.5).abs() - (hi - lo) * 0.5;
        q.max(DVec3::ZERO).length() + q.max_element().min(0.0)
    };
    let blend = |p: DVec3, w: f64| (1.0 - w) * ball(p) + w * cube(p);
    let window = (0.2, 2.2);
    let bounds = (DVec3::splat(-0.8), DVec3::splat(0.8));
    let f = fits(&frames, window, blend, bounds, 0.1, false);
    for x in f.iter().step_by(6) {
        eprintln!("{x:?}");
    }
    assert_morphs(&f, window);
}
