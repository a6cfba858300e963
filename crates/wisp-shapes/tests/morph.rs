//! Integration tests: morph shapes.
#![allow(clippy::unwrap_used)] // tests: a panic is the failure report
use glam::{Vec2, Vec3};
use std::sync::Arc;
use wisp_shapes::{blend, Font, MorphShape, PlanarShape, Shape, TextOptions};

#[test]
fn square_to_triangle_morph_blends_distances() {
    let sq = PlanarShape::polygon(
        &[
            Vec2::new(-1.0, -1.0),
            Vec2::new(1.0, -1.0),
            Vec2::new(1.0, 1.0),
            Vec2::new(-1.0, 1.0),
        ],
        &[],
        Vec3::ZERO,
        0.0,
    )
    .unwrap();
    let tri = PlanarShape::polygon(
        &[
            Vec2::new(-1.0, -1.0),
            Vec2::new(1.0, -1.0),
            Vec2::new(0.0, 1.0),
        ],
        &[],
        Vec3::ZERO,
        0.0,
    )
    .unwrap();
    let m = MorphShape::new(Arc::new(sq.clone()), Arc::new(tri.clone()), 0.5);
    let corner = Vec3::new(0.9, 0.9, 0.0);
    assert!(sq.contains(corner) && !tri.contains(corner));
    for w in [0.0f32, 0.25, 0.5, 0.75, 1.0] {
        let mw = m.at(w);
        let p = Vec3::new(0.5, 0.5, 0.0);
        let expected = blend(sq.signed_distance(p), tri.signed_distance(p), w);
        assert!((mw.signed_distance(p) - expected).abs() < 1e-6);
        assert_eq!(mw.distance_to_surface_outside(p), expected.max(0.0));
    }
    assert!(m.at(0.0).contains(corner));
    assert!(!m.at(1.0).contains(corner));
    assert_eq!(
        m.at(1.0).distance_to_surface_outside(corner),
        tri.signed_distance(corner)
    );
    // The corner leaves the intermediate shape somewhere between the ends, once.
    let inside: Vec<bool> = (0..=20)
        .map(|i| m.at(i as f32 / 20.0).contains(corner))
        .collect();
    let flips = inside.windows(2).filter(|w| w[0] != w[1]).count();
    assert_eq!(flips, 1, "{inside:?}");
    // Shared interior stays inside throughout.
    assert!((0..=10).all(|i| m.at(i as f32 / 10.0).contains(Vec3::new(0.0, -0.5, 0.0))));
    // Off the plane every morph is outside by at least the plane distance.
    assert!(m.distance_to_surface_outside(Vec3::new(0.0, -0.5, 0.3)) >= 0.3 - 1e-6);
}

#[test]
fn letters_of_different_topology_morph() {
    let font = Font::embedded();
    let a: Arc<dyn Shape> =
        Arc::new(PlanarShape::text("A", &font, &TextOptions::default()).unwrap());
    let b: Arc<dyn Shape> =
        Arc::new(PlanarShape::text("B", &font, &TextOptions::default()).unwrap());
    let m = MorphShape::new(a.clone(), b.clone(), 0.0);
    let (lo, hi) = m.bounds();
    let grid: Vec<Vec3> = (0..60)
        .flat_map(|i| (0..60).map(move |j| (i, j)))
        .map(|(i, j)| {
            Vec3::new(
                lo.x + (hi.x - lo.x) * i as f32 / 59.0,
                lo.y + (hi.y - lo.y) * j as f32 / 59.0,
                0.0,
            )
        })
        .collect();
    let count = |w: f32| grid.iter().filter(|p| m.at(w).contains(**p)).count();
    assert_eq!(
        count(0.0),
        grid.iter()
            .filter(|p| a.signed_distance(**p) <= 0.0)
            .count()
    );
    assert_eq!(
        count(1.0),
        grid.iter()
            .filter(|p| b.signed_distance(**p) <= 0.0)
            .count()
    );
    assert!(
        count(0.0).abs_diff(grid.iter().filter(|p| a.contains(**p)).count()) <= 4,
        "boundary points only"
    );
    assert!(count(0.5) > 0);
}
