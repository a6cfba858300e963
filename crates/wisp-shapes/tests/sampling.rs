//! Integration tests: sampling shapes.
#![allow(clippy::unwrap_used)] // tests: a panic is the failure report
use glam::{Vec2, Vec3};
use wisp_shapes::{
    ideal_spacing, min_pairwise_distance, Cuboid, Font, PlanarShape, Sampling, Shape, Sphere,
    TextOptions,
};

fn spacing_report(name: &str, shape: &dyn Shape, n: usize) {
    let d = ideal_spacing(shape.dimension(), shape.measure(), n);
    let blue = shape.sample(n, 5, Sampling::BlueNoise);
    let uni = shape.sample(n, 5, Sampling::Uniform);
    assert_eq!(blue.len(), n);
    assert!(
        blue.iter().all(|p| shape.contains(*p)),
        "{name}: blue-noise sample outside"
    );
    let (mb, mu) = (min_pairwise_distance(&blue), min_pairwise_distance(&uni));
    println!(
        "{name}: n = {n}, ideal spacing {d:.5}, min distance blue noise {mb:.5} ({:.3} d), uniform {mu:.5} ({:.3} d)",
        mb / d,
        mu / d
    );
    assert!(
        mb >= 0.6 * d,
        "{name}: blue noise min distance {mb} < 0.6 × {d}"
    );
    assert!(
        mu < 0.2 * d,
        "{name}: uniform min distance {mu} should be far below the ideal {d}"
    );
}

#[test]
fn blue_noise_keeps_spacing_uniform_does_not() {
    let square = PlanarShape::polygon(
        &[
            Vec2::new(0.0, 0.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(1.0, 1.0),
            Vec2::new(0.0, 1.0),
        ],
        &[],
        Vec3::ZERO,
        0.0,
    )
    .unwrap();
    spacing_report("square", &square, 20_000);
    let text = PlanarShape::text("Howdy", &Font::embedded(), &TextOptions::default()).unwrap();
    spacing_report("text Howdy", &text, 20_000);
    spacing_report("text Howdy, few points", &text, 300);
    let ball = Sphere::new(Vec3::new(0.0, 0.6, 0.0), 0.4).unwrap();
    spacing_report("sphere", &ball, 20_000);
    let slab = PlanarShape::text(
        "Hi",
        &Font::embedded(),
        &TextOptions {
            depth: 0.2,
            ..TextOptions::default()
        },
    )
    .unwrap();
    spacing_report("extruded text", &slab, 20_000);
}

#[test]
fn uniform_sampling_is_uniform_in_volume() {
    let ball = Sphere::new(Vec3::ZERO, 1.0).unwrap();
    let pts = ball.sample(100_000, 9, Sampling::Uniform);
    assert!(pts.iter().all(|p| ball.contains(*p)));
    // Fraction within radius 0.5 is 1/8 for a volume-uniform ball.
    let inner = pts.iter().filter(|p| p.length() < 0.5).count() as f64 / pts.len() as f64;
    assert!((inner - 0.125).abs() < 0.005, "{inner}");
    let b = Cuboid::new(Vec3::ZERO, Vec3::new(2.0, 1.0, 1.0)).unwrap();
    let pts = b.sample(100_000, 9, Sampling::Uniform);
    assert!(pts.iter().all(|p| b.contains(*p)));
    let left = pts.iter().filter(|p| p.x < 0.5).count() as f64 / pts.len() as f64;
    assert!((left - 0.25).abs() < 0.005, "{left}");
}

#[test]
fn sampling_is_deterministic_across_thread_counts() {
    let text = PlanarShape::text("Howdy", &Font::embedded(), &TextOptions::default()).unwrap();
    let run = |threads: usize, sampling: Sampling| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| text.sample(30_000, 77, sampling))
    };
    for sampling in [Sampling::Uniform, Sampling::BlueNoise] {
        let one = run(1, sampling);
        let three = run(3, sampling);
        assert_eq!(one, three, "{sampling:?}");
        assert_ne!(one, text.sample(30_000, 78, sampling), "the seed matters");
    }
}

#[test]
fn primitives_have_exact_distances() {
    let s = Sphere::new(Vec3::new(1.0, 0.0, 0.0), 2.0).unwrap();
    assert_eq!(s.signed_distance(Vec3::new(1.0, 0.0, 0.0)), -2.0);
    assert_eq!(s.signed_distance(Vec3::new(1.0, 5.0, 0.0)), 3.0);
    assert!(Sphere::new(Vec3::ZERO, 0.0).is_err());
    assert!(Sphere::new(Vec3::ZERO, f32::NAN).is_err());
    let b = Cuboid::new(Vec3::splat(-1.0), Vec3::splat(1.0)).unwrap();
    assert_eq!(b.signed_distance(Vec3::ZERO), -1.0);
    assert_eq!(b.signed_distance(Vec3::new(3.0, 0.0, 0.0)), 2.0);
    assert!((b.signed_distance(Vec3::new(2.0, 2.0, 0.0)) - 2f32.sqrt()).abs() < 1e-6);
    assert!(Cuboid::new(Vec3::ONE, Vec3::ZERO).is_err());
    assert_eq!(b.measure(), 8.0);
}
