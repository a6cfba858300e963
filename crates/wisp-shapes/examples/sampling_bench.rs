//! Timings and spacing of sampling: `cargo run --release -p wisp-shapes --example sampling_bench [N]`.

use std::time::Instant;
use wisp_shapes::{
    ideal_spacing, min_pairwise_distance, Fill, Font, MeshShape, PlanarShape, Sampling, Shape,
    Sphere, TextOptions, TriMesh, Vec3,
};

/// A torus of ring radius 1 and tube radius 0.3 around +Y, `nu × nv` quads.
fn torus(nu: u32, nv: u32) -> TriMesh {
    let mut positions = Vec::new();
    for i in 0..nu {
        for j in 0..nv {
            let tau = std::f32::consts::TAU;
            let (u, v) = (tau * i as f32 / nu as f32, tau * j as f32 / nv as f32);
            let r = 1.0 + 0.3 * v.cos();
            positions.push(Vec3::new(r * u.cos(), 0.3 * v.sin(), r * u.sin()));
        }
    }
    let id = |i: u32, j: u32| (i % nu) * nv + (j % nv);
    let triangles = (0..nu)
        .flat_map(|i| (0..nv).map(move |j| (i, j)))
        .flat_map(|(i, j)| {
            [
                [id(i, j), id(i + 1, j), id(i + 1, j + 1)],
                [id(i, j), id(i + 1, j + 1), id(i, j + 1)],
            ]
        })
        .collect();
    TriMesh {
        positions,
        triangles,
    }
}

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
    let t = Instant::now();
    let mesh = torus(512, 256);
    let solid = MeshShape::new(&mesh, Fill::Volume).expect("closed torus");
    println!(
        "build torus volume ({} triangles): {:.1} ms",
        solid.triangle_count(),
        t.elapsed().as_secs_f64() * 1e3
    );
    let surface = MeshShape::new(&mesh, Fill::Surface).expect("torus surface");
    let shapes: [(&str, &dyn Shape); 4] = [
        ("Howdy", &howdy),
        ("sphere", &ball),
        ("torus volume", &solid),
        ("torus surface", &surface),
    ];
    let only = std::env::args().nth(2);
    for (name, shape) in shapes {
        if only.as_deref().is_some_and(|o| !name.contains(o)) {
            continue;
        }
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
