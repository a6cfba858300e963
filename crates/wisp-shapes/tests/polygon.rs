//! Integration tests: polygon shapes.
#![allow(clippy::unwrap_used)] // tests: a panic is the failure report
mod common;

use common::{edge_distance, even_odd};
use glam::{Vec2, Vec3};
use proptest::prelude::*;
use wisp_shapes::{PlanarShape, Sampling, Shape, ShapeError};

fn v(x: f32, y: f32) -> Vec2 {
    Vec2::new(x, y)
}

fn square(h: f32) -> Vec<Vec2> {
    vec![v(-h, -h), v(h, -h), v(h, h), v(-h, h)]
}

#[test]
fn square_with_hole_area_inside_and_distance() {
    let center = Vec3::new(1.0, 2.0, 3.0);
    // The hole winds the same way as the outline: even-odd must still cut it.
    let shape = PlanarShape::polygon(&square(1.0), &[square(0.5)], center, 0.0).unwrap();
    assert!((shape.area() - 3.0).abs() < 1e-9, "area {}", shape.area());
    assert_eq!(shape.dimension(), 2);
    assert!((shape.measure() - 3.0).abs() < 1e-6);
    let (lo, hi) = shape.bounds();
    assert_eq!(
        (lo, hi),
        (Vec3::new(0.0, 1.0, 3.0), Vec3::new(2.0, 3.0, 3.0))
    );
    assert!(shape.contains(center + Vec3::new(0.75, 0.0, 0.0)));
    assert!(!shape.contains(center), "hole centre must be outside");
    assert!(
        !shape.contains(center + Vec3::new(0.75, 0.0, 0.01)),
        "off the plane"
    );
    // Exact distances in the plane and off it.
    let sd = |x: f32, y: f32, z: f32| shape.signed_distance(center + Vec3::new(x, y, z));
    assert!((sd(0.75, 0.0, 0.0) + 0.25).abs() < 1e-6);
    assert!((sd(0.0, 0.0, 0.0) - 0.5).abs() < 1e-6);
    assert!((sd(2.0, 0.0, 0.0) - 1.0).abs() < 1e-6);
    assert!((sd(0.75, 0.0, 0.3) - 0.3).abs() < 1e-6);
    assert!((sd(2.0, 0.0, 1.0) - 2f32.sqrt()).abs() < 1e-6);
}

#[test]
fn every_sample_is_inside_by_an_independent_test() {
    // A concave "E"-like outline with a triangular hole.
    let outline = vec![
        v(0.0, 0.0),
        v(3.0, 0.0),
        v(3.0, 1.0),
        v(1.0, 1.0),
        v(1.0, 2.0),
        v(3.0, 2.0),
        v(3.0, 3.0),
        v(0.0, 3.0),
    ];
    let hole = vec![v(0.2, 0.2), v(0.8, 0.2), v(0.5, 2.8)];
    let rings = vec![outline.clone(), hole.clone()];
    let shape = PlanarShape::polygon(&outline, &[hole], Vec3::ZERO, 0.0).unwrap();
    for sampling in [Sampling::Uniform, Sampling::BlueNoise] {
        let pts = shape.sample(20_000, 7, sampling);
        assert_eq!(pts.len(), 20_000);
        let mut bad = 0;
        for p in &pts {
            assert_eq!(p.z, 0.0);
            let q = p.truncate();
            if !even_odd(&rings, q) && edge_distance(&rings, q) > 1e-5 {
                bad += 1;
            }
            assert!(shape.contains(*p));
        }
        assert_eq!(
            bad, 0,
            "{sampling:?}: samples outside the reference outline"
        );
    }
    // Uniformity: the fraction of samples in the bottom bar matches its area share.
    let pts = shape.sample(50_000, 3, Sampling::Uniform);
    let bar = pts.iter().filter(|p| p.y < 1.0).count() as f64 / pts.len() as f64;
    // Bar 3×1 minus the hole's slice below y = 1: ∫ 0.6 (2.8 - y) / 2.6 dy over [0.2, 1].
    let hole_slice = 0.6 / 2.6 * ((2.8 - 0.5) - (0.56 - 0.02));
    let total = 7.0 - 0.5 * 0.6 * 2.6;
    assert!((shape.area() - total).abs() < 1e-6, "area {}", shape.area());
    let expected = (3.0 - hole_slice) / total;
    assert!(
        (bar - expected).abs() < 0.01,
        "bar fraction {bar} vs {expected}"
    );
}

#[test]
fn bowtie_is_split_at_the_crossing_and_filled_even_odd() {
    // Self-intersecting at (0.5, 0.5): two triangles of area 1/4 each.
    let bowtie = vec![v(0.0, 0.0), v(1.0, 1.0), v(1.0, 0.0), v(0.0, 1.0)];
    let shape = PlanarShape::polygon(&bowtie, &[], Vec3::ZERO, 0.0).unwrap();
    assert!((shape.area() - 0.5).abs() < 1e-9, "area {}", shape.area());
    // Filled: the left and right triangles; empty: top and bottom.
    assert!(shape.contains(Vec3::new(0.2, 0.5, 0.0)));
    assert!(shape.contains(Vec3::new(0.8, 0.5, 0.0)));
    assert!(!shape.contains(Vec3::new(0.5, 0.2, 0.0)));
    assert!(!shape.contains(Vec3::new(0.5, 0.8, 0.0)));
    // A pentagram: even-odd leaves the central pentagon empty.
    let star: Vec<Vec2> = (0..5)
        .map(|i| {
            let a = std::f32::consts::FRAC_PI_2 + i as f32 * 4.0 * std::f32::consts::PI / 5.0;
            v(a.cos(), a.sin())
        })
        .collect();
    let shape = PlanarShape::polygon(&star, &[], Vec3::ZERO, 0.0).unwrap();
    assert!(!shape.contains(Vec3::ZERO));
    assert!(shape.contains(Vec3::new(0.0, 0.7, 0.0)));
    for p in shape.sample(5000, 1, Sampling::Uniform) {
        assert!(
            even_odd(std::slice::from_ref(&star), p.truncate())
                || edge_distance(std::slice::from_ref(&star), p.truncate()) < 1e-5
        );
    }
}

#[test]
fn bad_polygons_are_errors() {
    let nan = vec![v(0.0, 0.0), v(f32::NAN, 0.0), v(1.0, 1.0)];
    match PlanarShape::polygon(&nan, &[], Vec3::ZERO, 0.0) {
        Err(ShapeError::NotFinite { what }) => assert_eq!(what, "polygon ring 0, point 1"),
        other => panic!("expected NotFinite, got {other:?}"),
    }
    let two = vec![v(0.0, 0.0), v(1.0, 0.0), v(1.0, 0.0), v(0.0, 0.0)];
    assert_eq!(
        PlanarShape::polygon(&two, &[], Vec3::ZERO, 0.0).unwrap_err(),
        ShapeError::TooFewPoints { ring: 0, points: 2 }
    );
    let line = vec![v(0.0, 0.0), v(1.0, 1.0), v(2.0, 2.0)];
    assert!(matches!(
        PlanarShape::polygon(&line, &[], Vec3::ZERO, 0.0),
        Err(ShapeError::ZeroArea { .. })
    ));
    // A hole identical to the outline cancels it.
    assert!(matches!(
        PlanarShape::polygon(&square(1.0), &[square(1.0)], Vec3::ZERO, 0.0),
        Err(ShapeError::ZeroArea { .. })
    ));
    let inf = vec![v(0.0, 0.0), v(1.0, 0.0), v(0.0, 1.0)];
    assert!(matches!(
        PlanarShape::polygon(
            &inf,
            &[vec![v(0.1, 0.1), v(f32::INFINITY, 0.1), v(0.1, 0.2)]],
            Vec3::ZERO,
            0.0
        ),
        Err(ShapeError::NotFinite { .. })
    ));
    assert!(matches!(
        PlanarShape::polygon(&inf, &[], Vec3::new(f32::NAN, 0.0, 0.0), 0.0),
        Err(ShapeError::NotFinite { .. })
    ));
    assert!(matches!(
        PlanarShape::polygon(&inf, &[], Vec3::ZERO, -1.0),
        Err(ShapeError::InvalidParameter { .. })
    ));
}

#[test]
fn extruded_polygon_is_a_solid_slab() {
    let shape = PlanarShape::polygon(&square(1.0), &[], Vec3::new(0.0, 0.0, 5.0), 0.4).unwrap();
    assert_eq!(shape.dimension(), 3);
    assert!((shape.measure() - 1.6).abs() < 1e-6);
    assert!(shape.contains(Vec3::new(0.5, 0.5, 5.19)));
    assert!(!shape.contains(Vec3::new(0.5, 0.5, 5.21)));
    assert!((shape.signed_distance(Vec3::new(0.0, 0.0, 5.0)) + 0.2).abs() < 1e-6);
    assert!((shape.signed_distance(Vec3::new(0.0, 0.0, 6.0)) - 0.8).abs() < 1e-6);
    let pts = shape.sample(10_000, 2, Sampling::BlueNoise);
    assert!(pts
        .iter()
        .all(|p| p.x.abs() <= 1.0 && p.y.abs() <= 1.0 && (p.z - 5.0).abs() <= 0.2));
    let zs: f32 = pts.iter().map(|p| p.z - 5.0).sum::<f32>() / pts.len() as f32;
    assert!(zs.abs() < 0.01, "z spread is centred: mean {zs}");
    let spread = pts.iter().filter(|p| (p.z - 5.0).abs() > 0.1).count() as f32 / pts.len() as f32;
    assert!(
        (spread - 0.5).abs() < 0.05,
        "uniform across the depth: {spread}"
    );
}

fn ring_strategy() -> impl Strategy<Value = Vec<(f32, f32)>> {
    prop_oneof![
        prop::collection::vec((-10.0f32..10.0, -10.0f32..10.0), 0..24),
        // A tiny integer lattice: collinear overlaps, T-junctions and repeated points everywhere.
        prop::collection::vec(
            (0u8..4, 0u8..4).prop_map(|(x, y)| (x as f32, y as f32)),
            0..16
        ),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1500))]
    /// Random rings, crossing and degenerate ones included (repeated points,
    /// snapped coordinates make collinear and coincident edges likely):
    /// building never panics, never fails inside the triangulator, and when
    /// it succeeds every sample is inside by the independent even-odd test.
    #[test]
    fn random_polygons_never_panic(outline in ring_strategy(), holes in prop::collection::vec(ring_strategy(), 0..3), snap in any::<bool>()) {
        let fix = |r: &Vec<(f32, f32)>| -> Vec<Vec2> {
            r.iter().map(|&(x, y)| if snap { v(x.round(), y.round()) } else { v(x, y) }).collect()
        };
        let outline = fix(&outline);
        let holes: Vec<Vec<Vec2>> = holes.iter().map(fix).collect();
        match PlanarShape::polygon(&outline, &holes, Vec3::ZERO, 0.0) {
            Ok(shape) => {
                let mut rings = vec![outline.clone()];
                rings.extend(holes.iter().cloned());
                prop_assert!(shape.area() > 0.0);
                for p in shape.sample(200, 5, Sampling::Uniform) {
                    let q = p.truncate();
                    prop_assert!(even_odd(&rings, q) || edge_distance(&rings, q) < 1e-4, "sample {q} outside");
                }
            }
            Err(ShapeError::Triangulation(msg)) => prop_assert!(false, "triangulator failure: {msg}"),
            Err(ShapeError::TooFewPoints { .. }) | Err(ShapeError::ZeroArea { .. }) => {}
            Err(e) => prop_assert!(false, "unexpected error {e}"),
        }
    }
}
