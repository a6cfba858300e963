//! Inputs found by the fuzz targets of `fuzz/` (scripts/fuzz.sh), each named
//! after the crash it caused; the files live in `tests/fuzz_regressions/`.

use wisp_io::testing::fuzz_input as input;
use wisp_shapes::TriMesh;

/// A GLB header declaring a total length below 12 made the gltf crate
/// subtract with overflow (a panic with overflow checks on).
#[test]
fn fuzz_glb_header_length_underflow() {
    let e = TriMesh::from_gltf(&input("glb_header_length_underflow.bin"), |_| None)
        .expect_err("refused");
    assert!(
        e.to_string().contains("less than the 12-byte header"),
        "{e}"
    );
    // A length of exactly 12 is past the check and fails later, in the JSON chunk.
    let mut ok_header = b"glTF".to_vec();
    ok_header.extend(2u32.to_le_bytes());
    ok_header.extend(12u32.to_le_bytes());
    let e = TriMesh::from_gltf(&ok_header, |_| None).expect_err("no JSON chunk");
    assert!(!e.to_string().contains("12-byte header"), "{e}");
}

/// `gltf_mesh` fuzz target: a mesh with finite but huge vertices (mutated
/// bytes of samples/assets/ball.glb) had an infinite area in f32, so its
/// `measure()` was inf and sampling weights broke. Coordinates and sizes
/// beyond ±1e12 m are now an error for every shape.
#[test]
fn fuzz_gltf_mesh_huge_vertices_infinite_measure() {
    use wisp_shapes::{Cuboid, Fill, MeshShape, PlanarShape, Shape, ShapeError, Sphere, Vec3};
    let mesh = TriMesh::from_gltf(&input("gltf_mesh_infinite_measure.glb"), |_| None)
        .expect("the file parses");
    let mut too_large = 0;
    for fill in [Fill::Surface, Fill::Volume] {
        match MeshShape::new(&mesh, fill) {
            Ok(s) => assert!(s.measure().is_finite(), "{fill:?}: measure {}", s.measure()),
            Err(ShapeError::TooLarge { value, .. }) => {
                assert!(value > 1e12, "{value}");
                too_large += 1;
            }
            Err(_) => {}
        }
    }
    assert!(too_large > 0, "the huge mesh was not refused as too large");

    let big = 1e30f32;
    let e = Sphere::new(Vec3::ZERO, big).expect_err("huge radius refused");
    assert!(e.to_string().contains("sphere radius"), "{e}");
    assert!(Cuboid::new(Vec3::ZERO, Vec3::splat(big)).is_err());
    let tri = [[0.0, 0.0], [big, 0.0], [0.0, big]].map(glam::Vec2::from_array);
    assert!(PlanarShape::polygon(&tri, &[], Vec3::ZERO, 0.0).is_err());
    // At the limit everything is still finite.
    let s = Sphere::new(Vec3::ZERO, 1e12).expect("at the limit");
    assert!(s.measure().is_finite());
}

/// `obj` fuzz target: a torus with one vertex mutated 6e6 m away, which makes
/// 6e6 m × 0.07 m sliver triangles. A surface sample on one was "not inside":
/// the point–triangle distance (Ericson's form) was 285 km off on slivers.
#[test]
fn fuzz_obj_sliver_triangle_distance() {
    use wisp_shapes::{Fill, MeshShape, Sampling, Shape};
    let bytes = input("obj_sliver_triangle_distance.obj");
    let mesh = TriMesh::from_obj(&bytes, |_| None).expect("the file parses");
    for fill in [Fill::Surface, Fill::Volume] {
        let Ok(shape) = MeshShape::new(&mesh, fill) else {
            continue;
        };
        let points = shape.sample(16, 7, Sampling::Uniform);
        assert_eq!(points.len(), 16);
        for p in points {
            assert!(
                shape.contains(p),
                "{fill:?}: sample {p} outside, distance {}",
                shape.signed_distance(p)
            );
        }
    }
}

/// `polygon` fuzz target: an outline with a point at -4e28 m tripped an
/// assertion inside spade's constraint splitting (caught, but printed as a
/// panic). Points beyond ±1e12 m are now refused before triangulation.
#[test]
fn fuzz_polygon_huge_point_spade_assertion() {
    use wisp_shapes::{PlanarShape, ShapeError, Vec3};
    let s = 65536.0f32;
    let mut outline: Vec<glam::Vec2> = [
        (41, 104),
        (-1, -105),
        (-105, 6),
        (-105, -121),
        (47, 25),
        (-69, -75),
        (-1, 37),
        (-59, -69),
    ]
    .iter()
    .map(|&(x, y)| glam::Vec2::new(x as f32, y as f32) * s)
    .collect();
    outline.push(glam::Vec2::new(1.498847e-36, -3.992755e28));
    let hole: Vec<glam::Vec2> = [
        (-1, -1),
        (-75, -75),
        (10, -59),
        (0, 59),
        (43, -59),
        (10, 59),
    ]
    .iter()
    .map(|&(x, y)| glam::Vec2::new(x as f32, y as f32) * s)
    .collect();
    match PlanarShape::polygon(&outline, &[hole], Vec3::ZERO, 0.0) {
        Err(ShapeError::TooLarge { what, .. }) => assert!(what.contains("point 8"), "{what}"),
        Err(e) => panic!("expected TooLarge, got {e}"),
        Ok(_) => panic!("a point at -4e28 m was accepted"),
    }
}

/// `target_glb` fuzz target: a primitive whose POSITION names an accessor the
/// file does not have ("accessors" mutated to "acces3ors") made the gltf
/// crate's validation index out of bounds.
#[test]
fn fuzz_glb_dangling_position_accessor() {
    let e = TriMesh::from_gltf(&input("glb_dangling_position_accessor.glb"), |_| None)
        .expect_err("refused");
    assert!(
        e.to_string().contains("POSITION refers to accessor 0"),
        "{e}"
    );
}

/// `gltf_mesh` fuzz target: a POSITION accessor that is not Vec3 F32 tripped
/// a debug assertion in the gltf crate's reader (in release builds it would
/// have read the bytes with the wrong element size).
#[test]
fn fuzz_gltf_position_accessor_wrong_type() {
    let e = TriMesh::from_gltf(&input("gltf_position_accessor_wrong_type.glb"), |_| None)
        .expect_err("refused");
    assert!(e.to_string().contains("expected Vec3 F32"), "{e}");
}
