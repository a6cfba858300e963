//! Timings and spacing of sampling: `cargo run --release -p wisp-shapes --example bench [N]`.

use std::time::Instant;
use wisp_shapes::{
    ideal_spacing, min_pairwise_distance, Font, PlanarShape, Sampling, Shape, Sphere, TextOptions,
    Vec3,
};

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1_000_000);
    let t = Instant::now();
    let howdy = PlanarShape::text("Howdy", &Font::embedded(), &TextOptions::default())
        .expect("embedded font");
    println!(
        "build \"Howdy\": {:.1} ms, {} triangles",
        t.elapsed().as_secs_f64() * 1e3,
        howdy.triangles().count()
    );
    let ball = Sphere::new(Vec3::ZERO, 1.0).expect("valid sphere");
    let shapes: [(&str, &dyn Shape); 2] = [("Howdy", &howdy), ("sphere", &ball)];
    for (name, shape) in shapes {
        for sampling in [Sampling::Uniform, Sampling::BlueNoise] {
            let t = Instant::now();
            let pts = shape.sample(n, 1, sampling);
            let secs = t.elapsed().as_secs_f64();
            let d = ideal_spacing(shape.dimension(), shape.measure(), n);
            let m = min_pairwise_distance(&pts);
            println!(
                "{name} {sampling:?} n={n}: {secs:.3} s, min distance {:.3} × ideal",
                m / d
            );
        }
    }
}
