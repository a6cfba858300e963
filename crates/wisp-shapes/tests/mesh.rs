//! Integration tests: mesh shapes.
#![allow(clippy::unwrap_used)] // tests: a panic is the failure report
use glam::Vec3;
use std::f32::consts::TAU;
use wisp_shapes::{Fill, MeshShape, Sampling, Shape, ShapeError, TriMesh};

mod common;

/// A unit cube centred at the origin, as OBJ quads. Two faces wind the wrong
/// way: closedness and inside tests must not care.
const CUBE_OBJ: &str = "mtllib cube.mtl
v -0.5 -0.5 -0.5
v 0.5 -0.5 -0.5
v 0.5 0.5 -0.5
v -0.5 0.5 -0.5
v -0.5 -0.5 0.5
v 0.5 -0.5 0.5
v 0.5 0.5 0.5
v -0.5 0.5 0.5
f 1 4 3 2
f 5 6 7 8
f 1 2 6 5
f 4 8 7 3
f 1 5 8 4
f 3 7 6 2
";

fn no_files(_: &str) -> Option<Vec<u8>> {
    None
}

fn torus_obj(big: f32, small: f32, nu: usize, nv: usize) -> String {
    let mut s = String::from("o torus\n");
    for i in 0..nu {
        for j in 0..nv {
            let (u, v) = (TAU * i as f32 / nu as f32, TAU * j as f32 / nv as f32);
            let rr = big + small * v.cos();
            s += &format!("v {} {} {}\n", rr * u.cos(), small * v.sin(), rr * u.sin());
        }
    }
    let id = |i: usize, j: usize| (i % nu) * nv + (j % nv) + 1;
    for i in 0..nu {
        for j in 0..nv {
            s += &format!(
                "f {} {} {} {}\n",
                id(i, j),
                id(i + 1, j),
                id(i + 1, j + 1),
                id(i, j + 1)
            );
        }
    }
    s
}

fn torus_sdf(p: Vec3, big: f32, small: f32) -> f32 {
    let q = glam::Vec2::new(glam::Vec2::new(p.x, p.z).length() - big, p.y);
    q.length() - small
}

#[test]
fn cube_inside_distance_volume_and_samples() {
    let mesh = TriMesh::from_obj(CUBE_OBJ.as_bytes(), no_files).unwrap();
    assert_eq!(mesh.triangles.len(), 12);
    assert_eq!(mesh.open_edge_count(), 0);
    let cube = MeshShape::new(&mesh, Fill::Volume).unwrap();
    assert!(
        (cube.volume() - 1.0).abs() < 1e-9,
        "volume {}",
        cube.volume()
    );
    assert!((cube.area() - 6.0).abs() < 1e-9);
    assert_eq!(cube.dimension(), 3);
    assert!(cube.contains(Vec3::ZERO));
    assert!(cube.contains(Vec3::new(0.49, -0.49, 0.49)));
    assert!(!cube.contains(Vec3::new(0.51, 0.0, 0.0)));
    // Points on the axes hit edges and vertices with axis rays; the skewed rays do not care.
    for p in [
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(0.25, 0.25, 0.25),
        Vec3::new(-0.3, 0.0, 0.0),
    ] {
        assert!(cube.contains(p), "{p}");
    }
    let sd = |p: Vec3| cube.signed_distance(p);
    assert!((sd(Vec3::ZERO) + 0.5).abs() < 1e-6);
    assert!((sd(Vec3::new(0.3, 0.1, 0.0)) + 0.2).abs() < 1e-6);
    assert!((sd(Vec3::new(1.5, 0.0, 0.0)) - 1.0).abs() < 1e-6);
    assert!((sd(Vec3::new(1.5, 1.5, 0.0)) - 2f32.sqrt()).abs() < 1e-6);
    assert!((sd(Vec3::new(1.5, 1.5, 1.5)) - 3f32.sqrt()).abs() < 1e-6);
    let pts = cube.sample(20_000, 4, Sampling::Uniform);
    assert!(
        pts.iter().all(|p| p.abs().max_element() <= 0.5),
        "independent inside test"
    );
    let mean = pts.iter().copied().sum::<Vec3>() / pts.len() as f32;
    assert!(mean.length() < 0.01, "uniform: mean {mean}");
    let octant = pts
        .iter()
        .filter(|p| p.x > 0.0 && p.y > 0.0 && p.z > 0.0)
        .count() as f32
        / pts.len() as f32;
    assert!((octant - 0.125).abs() < 0.01, "{octant}");
    let blue = cube.sample(5_000, 4, Sampling::BlueNoise);
    assert!(blue.iter().all(|p| p.abs().max_element() <= 0.5));
}

#[test]
fn mesh_sampling_is_deterministic_across_thread_counts() {
    let mesh = TriMesh::from_obj(torus_obj(1.0, 0.3, 24, 12).as_bytes(), no_files).unwrap();
    let torus = MeshShape::new(&mesh, Fill::Volume).unwrap();
    for sampling in [Sampling::Uniform, Sampling::BlueNoise] {
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| torus.sample(5_000, 21, sampling))
        };
        let one = run(1);
        assert_eq!(one, run(2), "{sampling:?}");
        assert!(one.iter().all(|p| torus.contains(*p)));
    }
}

#[test]
fn shapes_are_send_and_sync() {
    fn check<T: Send + Sync>() {}
    check::<MeshShape>();
    check::<wisp_shapes::PlanarShape>();
    check::<wisp_shapes::ImageShape>();
    check::<wisp_shapes::Sphere>();
    check::<wisp_shapes::Cuboid>();
    check::<wisp_shapes::MorphShape>();
    check::<std::sync::Arc<dyn Shape>>();
}

#[test]
fn cube_is_a_collider() {
    let cube = MeshShape::new(
        &TriMesh::from_obj(CUBE_OBJ.as_bytes(), no_files).unwrap(),
        Fill::Volume,
    )
    .unwrap();
    let (d, n) = cube.distance_and_normal(Vec3::new(2.0, 0.1, 0.0));
    assert!(
        (d - 1.5).abs() < 1e-6 && (n - Vec3::X).length() < 1e-6,
        "{d} {n}"
    );
    let (d, n) = cube.distance_and_normal(Vec3::new(0.0, 0.4, 0.0));
    assert!(
        (d + 0.1).abs() < 1e-6 && (n - Vec3::Y).length() < 1e-6,
        "inside: {d} {n}"
    );
    // On the surface the (outward) face normal, even for the faces the file wound inward.
    let (d, n) = cube.distance_and_normal(Vec3::new(0.1, 0.2, -0.5));
    assert!(
        d.abs() < 1e-6 && (n - Vec3::NEG_Z).length() < 1e-6,
        "surface: {d} {n}"
    );
}

#[test]
fn torus_inside_distance_and_samples() {
    let (big, small) = (1.0, 0.3);
    let mesh = TriMesh::from_obj(torus_obj(big, small, 48, 24).as_bytes(), no_files).unwrap();
    let torus = MeshShape::new(&mesh, Fill::Volume).unwrap();
    let exact = 2.0 * std::f64::consts::PI.powi(2) * big as f64 * (small as f64).powi(2);
    assert!(
        (torus.volume() - exact).abs() / exact < 0.02,
        "{} vs {exact}",
        torus.volume()
    );
    assert!(!torus.contains(Vec3::ZERO), "the hole");
    assert!(torus.contains(Vec3::new(1.0, 0.0, 0.0)));
    assert!(torus.contains(Vec3::new(0.0, 0.1, -1.1)));
    assert!(!torus.contains(Vec3::new(0.0, 0.35, 1.0)));
    // Against the analytic torus, within the faceting error (< 0.3 (1 - cos(π/24)) ≈ 0.0026 plus the ring's).
    for p in [
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(2.0, 0.0, 0.0),
        Vec3::ZERO,
        Vec3::new(0.0, 1.0, -1.0),
        Vec3::new(0.7, 0.1, 0.7),
    ] {
        let (got, want) = (torus.signed_distance(p), torus_sdf(p, big, small));
        assert!((got - want).abs() < 0.01, "{p}: {got} vs {want}");
    }
    let pts = torus.sample(20_000, 8, Sampling::Uniform);
    let worst = pts
        .iter()
        .map(|p| torus_sdf(*p, big, small))
        .fold(f32::MIN, f32::max);
    assert!(
        worst < 0.005,
        "samples outside the analytic torus by {worst}"
    );
    let right = pts.iter().filter(|p| p.x > 0.0).count() as f32 / pts.len() as f32;
    assert!((right - 0.5).abs() < 0.02, "{right}");
    // Surface fill of the same mesh: samples lie on the surface.
    let surf = MeshShape::new(&mesh, Fill::Surface).unwrap();
    assert_eq!(surf.dimension(), 2);
    for p in surf.sample(2000, 1, Sampling::BlueNoise) {
        assert!(surf.contains(p), "{p}");
        // Faceting: ring sagitta 1.3 (1 - cos(π/48)) + tube sagitta 0.3 (1 - cos(π/24)) ≈ 0.0054.
        assert!(
            torus_sdf(p, big, small).abs() < 0.006,
            "{p}: {}",
            torus_sdf(p, big, small)
        );
    }
}

#[test]
fn open_box_fills_by_winding_number_with_a_warning_and_fills_its_surface() {
    // The cube without its top face (+Y): inside, the five faces left cover
    // more than half the sphere of directions (w > ½), so the whole cube
    // fills; its top half has w near ½, so the fill warns.
    let open = CUBE_OBJ.replace("f 4 8 7 3\n", "");
    let mesh = TriMesh::from_obj(open.as_bytes(), no_files).unwrap();
    assert_eq!(mesh.open_edge_count(), 4);
    let solid = MeshShape::new(&mesh, Fill::Volume).unwrap();
    assert_eq!(solid.open_edges(), 4);
    assert!(solid.contains(Vec3::ZERO) && solid.contains(Vec3::new(0.0, -0.4, 0.0)));
    assert!(!solid.contains(Vec3::new(0.0, 0.6, 0.0)));
    let v = solid.measure();
    assert!((v - 1.0).abs() < 0.02, "volume {v}");
    let warning = solid.ambiguity_warning().expect("an open box is ambiguous");
    assert!(warning.contains("4 open edge(s)"), "{warning}");
    for p in solid.sample(500, 3, Sampling::Uniform) {
        assert!(
            p.abs().max_element() <= 0.5 + 1e-6 && solid.contains(p),
            "{p}"
        );
    }
    let surf = MeshShape::new(&mesh, Fill::Surface).unwrap();
    assert!((surf.measure() - 5.0).abs() < 1e-6);
    assert!(surf
        .sample(1000, 2, Sampling::Uniform)
        .iter()
        .all(|p| p.y < 0.5 - 1e-7 || p.y.abs() <= 0.5));
    assert!(
        (surf.signed_distance(Vec3::ZERO) - 0.5).abs() < 1e-6,
        "surface distance is unsigned"
    );
}

#[test]
fn bad_meshes_are_errors() {
    let nan = "v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n";
    assert!(matches!(
        TriMesh::from_obj(nan.as_bytes(), no_files),
        Err(ShapeError::NotFinite { .. })
    ));
    assert_eq!(
        TriMesh::from_obj(b"# nothing\n", no_files).unwrap_err(),
        ShapeError::EmptyMesh
    );
    let only_points = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
    assert_eq!(
        TriMesh::from_obj(only_points.as_bytes(), no_files).unwrap_err(),
        ShapeError::EmptyMesh
    );
    let collapsed = TriMesh::new(vec![Vec3::ZERO, Vec3::ZERO, Vec3::X], vec![[0, 1, 2]]).unwrap();
    assert_eq!(
        MeshShape::new(&collapsed, Fill::Surface).unwrap_err(),
        ShapeError::EmptyMesh
    );
    let flat = TriMesh::new(vec![Vec3::ZERO, Vec3::X, Vec3::X * 2.0], vec![[0, 1, 2]]).unwrap();
    assert!(matches!(
        MeshShape::new(&flat, Fill::Surface),
        Err(ShapeError::ZeroArea { .. })
    ));
    assert!(TriMesh::new(vec![Vec3::ZERO], vec![[0, 1, 2]]).is_err());
    assert!(TriMesh::from_gltf(b"{ not json", no_files).is_err());
    assert!(TriMesh::from_gltf(b"glTF\x02\0\0\0garbage", no_files).is_err());
    // A missing .mtl is fine; a resolvable one is read.
    assert!(TriMesh::from_obj(CUBE_OBJ.as_bytes(), no_files).is_ok());
    let mtl = |name: &str| (name == "cube.mtl").then(|| b"newmtl grey\nKd 0.5 0.5 0.5\n".to_vec());
    assert!(TriMesh::from_obj(CUBE_OBJ.as_bytes(), mtl).is_ok());
}

/// The 8 corners and 12 triangles of the unit cube centred at the origin.
fn cube_buffers() -> (Vec<u8>, usize) {
    let mut bin = Vec::new();
    for i in 0..8u32 {
        for axis in 0..3 {
            let v: f32 = if i >> axis & 1 == 1 { 0.5 } else { -0.5 };
            bin.extend_from_slice(&v.to_le_bytes());
        }
    }
    // Quads as vertex bit patterns: x faces, y faces, z faces.
    let quads: [[u16; 4]; 6] = [
        [0, 2, 6, 4],
        [1, 5, 7, 3],
        [0, 4, 5, 1],
        [2, 3, 7, 6],
        [0, 1, 3, 2],
        [4, 6, 7, 5],
    ];
    for q in quads {
        for i in [q[0], q[1], q[2], q[0], q[2], q[3]] {
            bin.extend_from_slice(&i.to_le_bytes());
        }
    }
    (bin, 96)
}

fn gltf_json(uri: Option<&str>, len: usize) -> serde_json::Value {
    let mut buffer = serde_json::json!({ "byteLength": len });
    if let Some(u) = uri {
        buffer["uri"] = serde_json::Value::String(u.to_string());
    }
    serde_json::json!({
        "asset": { "version": "2.0" },
        "scene": 0,
        "scenes": [ { "nodes": [0] } ],
        "nodes": [
            { "translation": [5.0, 0.0, 0.0], "children": [1] },
            { "scale": [2.0, 2.0, 2.0], "mesh": 0 }
        ],
        "meshes": [ { "primitives": [ { "attributes": { "POSITION": 0 }, "indices": 1 } ] } ],
        "buffers": [ buffer ],
        "bufferViews": [
            { "buffer": 0, "byteOffset": 0, "byteLength": 96 },
            { "buffer": 0, "byteOffset": 96, "byteLength": 72 }
        ],
        "accessors": [
            { "bufferView": 0, "componentType": 5126, "count": 8, "type": "VEC3",
              "min": [-0.5, -0.5, -0.5], "max": [0.5, 0.5, 0.5] },
            { "bufferView": 1, "componentType": 5123, "count": 36, "type": "SCALAR" }
        ]
    })
}

/// A GLB file of `json` and `bin`, framed by the writer wisp's files use.
fn glb(json: &serde_json::Value, bin: &[u8]) -> Vec<u8> {
    wisp_io::glb::glb_bytes(&serde_json::to_vec(json).unwrap(), Some(bin)).unwrap()
}

fn check_transformed_cube(mesh: &TriMesh) {
    let shape = MeshShape::new(mesh, Fill::Volume).unwrap();
    let (lo, hi) = shape.bounds();
    assert_eq!(
        (lo, hi),
        (Vec3::new(4.0, -1.0, -1.0), Vec3::new(6.0, 1.0, 1.0)),
        "node transforms applied"
    );
    assert!((shape.volume() - 8.0).abs() < 1e-6);
    assert!(shape.contains(Vec3::new(5.0, 0.0, 0.0)) && !shape.contains(Vec3::ZERO));
}

#[test]
fn glb_with_node_transforms() {
    let (bin, _) = cube_buffers();
    let bytes = glb(&gltf_json(None, bin.len()), &bin);
    let mesh = TriMesh::from_gltf(&bytes, no_files).unwrap();
    assert_eq!(mesh.triangles.len(), 12);
    check_transformed_cube(&mesh);
    // Scale and translate on top of the file's transforms.
    let moved = MeshShape::new(
        &mesh.transformed(Vec3::splat(0.5), Vec3::new(0.0, 3.0, 0.0)),
        Fill::Volume,
    )
    .unwrap();
    assert_eq!(
        moved.bounds(),
        (Vec3::new(2.0, 2.5, -0.5), Vec3::new(3.0, 3.5, 0.5))
    );
}

/// 34 levels of nodes that each list the next one twice as children (a
/// 1.4 KB file, 2^34 paths; it used to take 6 GB): refused at once, in one line.
#[test]
fn a_node_hierarchy_that_doubles_is_refused_quickly() {
    let started = std::time::Instant::now();
    let bytes = wisp_io::testing::doubling_nodes_gltf(34);
    let e = TriMesh::from_gltf(&bytes, no_files).unwrap_err();
    assert_eq!(
        e.to_string(),
        "invalid mesh: glTF: the node hierarchy is not a tree (a cycle, or a node with several parents)"
    );
    assert!(started.elapsed().as_secs() < 5);
}

#[test]
fn gltf_with_external_and_embedded_buffers() {
    let (bin, _) = cube_buffers();
    let json = serde_json::to_vec(&gltf_json(Some("cube.bin"), bin.len())).unwrap();
    let resolve = |uri: &str| (uri == "cube.bin").then(|| bin.clone());
    check_transformed_cube(&TriMesh::from_gltf(&json, resolve).unwrap());
    let err = TriMesh::from_gltf(&json, no_files).unwrap_err();
    assert!(err.to_string().contains("cube.bin"), "{err}");
    // A buffer shorter than declared is an error, not a panic.
    let short = |_: &str| Some(bin[..50].to_vec());
    assert!(TriMesh::from_gltf(&json, short).is_err());
    // Base64 data URI.
    let b64 = base64(&bin);
    let json = serde_json::to_vec(&gltf_json(
        Some(&format!("data:application/octet-stream;base64,{b64}")),
        bin.len(),
    ))
    .unwrap();
    check_transformed_cube(&TriMesh::from_gltf(&json, no_files).unwrap());
}

fn base64(data: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for c in data.chunks(3) {
        let n = (c[0] as u32) << 16
            | (*c.get(1).unwrap_or(&0) as u32) << 8
            | *c.get(2).unwrap_or(&0) as u32;
        for k in 0..4 {
            if k <= c.len() {
                s.push(A[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// The torus (closed, 48 × 24 quads) with `holes` faces removed, as triangles.
fn holed_torus(holes: usize) -> (TriMesh, Vec<[Vec3; 3]>) {
    let mesh = TriMesh::from_obj(torus_obj(1.0, 0.3, 48, 24).as_bytes(), no_files).unwrap();
    // Drop whole quads (two triangles each), spread around the ring.
    let quads = mesh.triangles.len() / 2;
    let step = quads / holes.max(1);
    let triangles: Vec<[u32; 3]> = mesh
        .triangles
        .chunks(2)
        .enumerate()
        .filter(|(q, _)| holes == 0 || q % step != 0)
        .flat_map(|(_, t)| t.to_vec())
        .collect();
    let tris = triangles
        .iter()
        .map(|t| t.map(|i| mesh.positions[i as usize]))
        .collect();
    (TriMesh::new(mesh.positions, triangles).unwrap(), tris)
}

#[test]
fn a_torus_with_holes_fills_by_winding_number_like_the_closed_torus() {
    let (closed, _) = holed_torus(0);
    let closed = MeshShape::new(&closed, Fill::Volume).unwrap();
    assert_eq!(closed.open_edges(), 0);
    assert_eq!(closed.ambiguity(), 0.0);
    let (mesh, tris) = holed_torus(12);
    let shape = MeshShape::new(&mesh, Fill::Volume).unwrap();
    assert_eq!(shape.open_edges(), 48);
    // The holes are small: the Monte Carlo volume is the closed volume.
    let (v, vc) = (shape.measure(), closed.measure());
    assert!((v / vc - 1.0).abs() < 0.03, "volume {v} vs closed {vc}");
    assert!(shape.ambiguity() < 0.05, "ambiguity {}", shape.ambiguity());
    assert_eq!(shape.ambiguity_warning(), None);
    // Every sample is inside by an independent, brute-force winding number
    // (of either sign: the shape orients the file's triangles itself).
    let pts = shape.sample(3_000, 9, Sampling::Uniform);
    let inside = pts
        .iter()
        .filter(|p| common::winding_number(&tris, **p).abs() >= 0.5)
        .count();
    assert_eq!(inside, pts.len());
    for p in [Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, 0.0, -1.05)] {
        assert!(shape.contains(p) && shape.signed_distance(p) < 0.0, "{p}");
    }
    for p in [Vec3::ZERO, Vec3::new(1.0, 0.5, 0.0)] {
        assert!(!shape.contains(p) && shape.signed_distance(p) > 0.0, "{p}");
    }
    // As a collider: the outward normal points away from the tube's core.
    let (d, n) = shape.distance_and_normal(Vec3::new(1.0, 0.2, 0.0));
    assert!(d < 0.0 && n.y > 0.9, "{d} {n}");
    // Triangles wound every which way are made consistent first: the same solid.
    let mut scrambled = mesh.clone();
    for t in scrambled.triangles.iter_mut().step_by(3) {
        t.swap(1, 2);
    }
    let again = MeshShape::new(&scrambled, Fill::Volume).unwrap();
    assert_eq!(again.measure(), v);
    // Built and sampled on 1 or 2 threads: the same bits.
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let s = MeshShape::new(&mesh, Fill::Volume).unwrap();
            (
                s.measure(),
                s.ambiguity(),
                s.sample(2_000, 5, Sampling::Uniform),
            )
        })
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn an_open_bowl_warns_and_a_flat_sheet_encloses_nothing() {
    // A hemisphere open at its equator: the winding number is near ½ over
    // much of what it fills.
    let n = 24;
    let p = |i: usize, j: usize| {
        let th = std::f32::consts::FRAC_PI_2 * i as f32 / n as f32;
        let ph = TAU * j as f32 / n as f32;
        Vec3::new(th.sin() * ph.cos(), -th.cos(), th.sin() * ph.sin())
    };
    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    for i in 0..n {
        for j in 0..n {
            let b = positions.len() as u32;
            positions.extend([p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1)]);
            triangles.extend([[b, b + 1, b + 2], [b, b + 2, b + 3]]);
        }
    }
    let bowl = MeshShape::new(&TriMesh::new(positions, triangles).unwrap(), Fill::Volume).unwrap();
    assert!(bowl.ambiguity() > 0.1, "ambiguity {}", bowl.ambiguity());
    assert!(bowl.ambiguity_warning().is_some());
    let sheet = TriMesh::new(
        vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::new(1.0, 1.0, 0.0)],
        vec![[0, 1, 2], [1, 3, 2]],
    )
    .unwrap();
    let e = MeshShape::new(&sheet, Fill::Volume).unwrap_err();
    assert!(e.to_string().contains("encloses no volume"), "{e}");
}

/// The triangles of a mesh as positions, for comparing loaders.
fn corners(m: &TriMesh) -> Vec<[Vec3; 3]> {
    m.triangles
        .iter()
        .map(|t| t.map(|i| m.positions[i as usize]))
        .collect()
}

/// `tris` as a binary STL, its 80-byte header starting with `head`.
fn binary_stl(tris: &[[Vec3; 3]], head: &[u8]) -> Vec<u8> {
    let mut b = vec![0u8; 80];
    b[..head.len()].copy_from_slice(head);
    b.extend_from_slice(&(tris.len() as u32).to_le_bytes());
    for t in tris {
        let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize_or_zero();
        for v in std::iter::once(n).chain(t.iter().copied()) {
            for x in v.to_array() {
                b.extend_from_slice(&x.to_le_bytes());
            }
        }
        b.extend_from_slice(&[0, 0]);
    }
    b
}

fn ascii_stl(tris: &[[Vec3; 3]], first_line: &str) -> String {
    let mut s = format!("{first_line}\n");
    for t in tris {
        s += "facet normal 0 0 0\n outer loop\n";
        for v in t {
            s += &format!("  vertex {} {} {}\n", v.x, v.y, v.z);
        }
        s += " endloop\nendfacet\n";
    }
    s + "endsolid cube\n"
}

#[test]
fn stl_binary_and_ascii_give_the_obj_triangles() {
    let obj = TriMesh::from_obj(CUBE_OBJ.as_bytes(), no_files).unwrap();
    let tris = corners(&obj);
    for bytes in [
        binary_stl(&tris, b"wisp test"),
        // CAD exporters that start binary headers with "solid".
        binary_stl(&tris, b"solid cube, binary"),
        ascii_stl(&tris, "solid cube").into_bytes(),
        ascii_stl(&tris, "solid").into_bytes(),
    ] {
        let stl = TriMesh::from_stl(&bytes).unwrap();
        assert_eq!(corners(&stl), tris);
        assert!((MeshShape::new(&stl, Fill::Volume).unwrap().measure() - 1.0).abs() < 1e-6);
    }
}

#[test]
fn bad_stl_and_ply_meshes_are_errors() {
    let obj = TriMesh::from_obj(CUBE_OBJ.as_bytes(), no_files).unwrap();
    let mut short = binary_stl(&corners(&obj), b"x");
    short.truncate(short.len() - 10);
    let e = TriMesh::from_stl(&short).unwrap_err().to_string();
    assert!(
        e.contains("declares 12 triangles (684 bytes) but the file has 674"),
        "{e}"
    );
    let bad = ascii_stl(&corners(&obj), "solid x").replace("endloop", "endlop");
    let e = TriMesh::from_stl(bad.as_bytes()).unwrap_err().to_string();
    assert!(e.contains("STL: facet 1:"), "{e}");
    assert!(TriMesh::from_stl(b"").is_err());
    let nan = binary_stl(&[[Vec3::NAN, Vec3::X, Vec3::Y]], b"x");
    assert!(matches!(
        TriMesh::from_stl(&nan),
        Err(ShapeError::NotFinite { .. })
    ));
    let e = TriMesh::from_ply(
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n",
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("PLY: vertex element has no `y` property"), "{e}");
}

/// One mesh of 65 536 vertices instanced by 600 nodes (a 1 MB file that
/// would expand to 39 M vertices): refused from the declared counts before
/// any instance is read.
#[test]
fn a_mesh_instanced_by_many_nodes_is_refused_before_it_is_read() {
    let (vertices, nodes) = (1usize << 16, 600);
    let bytes = vertices * 12;
    let doc = serde_json::json!({
        "asset": { "version": "2.0" }, "scene": 0,
        "scenes": [{ "nodes": (0..nodes).collect::<Vec<_>>() }],
        "nodes": vec![serde_json::json!({ "mesh": 0 }); nodes],
        "meshes": [{ "primitives": [{ "attributes": { "POSITION": 0 } }] }],
        "accessors": [{ "bufferView": 0, "componentType": 5126, "count": vertices,
                        "type": "VEC3", "min": [0, 0, 0], "max": [0, 0, 0] }],
        "bufferViews": [{ "buffer": 0, "byteLength": bytes }],
        "buffers": [{ "byteLength": bytes, "uri": format!(
            "data:application/octet-stream;base64,{}", "AAAA".repeat(bytes / 3)) }],
    });
    let json = serde_json::to_vec(&doc).unwrap();
    let started = std::time::Instant::now();
    let e = TriMesh::from_gltf(&json, no_files).unwrap_err().to_string();
    assert_eq!(
        e,
        "invalid mesh: glTF: its 600 mesh instances hold 39321600 vertices and 39321600 \
         indices, more than the 33554432 wisp reads (one mesh instanced by many nodes?)"
    );
    assert!(started.elapsed().as_secs() < 5);
    // The same mesh once is read.
    let mut once = doc.clone();
    once["scenes"][0]["nodes"] = serde_json::json!([0]);
    let once = TriMesh::from_gltf(&serde_json::to_vec(&once).unwrap(), no_files);
    assert!(!format!("{once:?}").contains("mesh instances"), "{once:?}");
}
