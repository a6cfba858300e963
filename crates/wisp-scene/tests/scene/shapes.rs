//! Shapes in scenes: emitters of every kind, one particle per pixel, image
//! colours, boundary keyframes, image targets, mesh colliders, saved targets,
//! and shape errors located at the field that names the file.

use crate::support;
use glam::{Vec3, Vec4};
use std::path::Path;
use wisp_core::{Assignment, AttributeTarget, ColliderShape, Targets};
use wisp_scene::target::{Target, TargetFill};
use wisp_scene::types::Shape;
use wisp_scene::{ErrorKind, LoadedScene};
use wisp_shapes::{Fill, Font, PlanarShape, Shape as _, TextOptions};

/// A 4 × 3 test image: row 0 red, green, blue, white; row 1 black; row 2
/// grey (mid), transparent white, white, yellow.
const PIXELS: [[u8; 4]; 12] = [
    [255, 0, 0, 255],
    [0, 255, 0, 255],
    [0, 0, 255, 255],
    [255, 255, 255, 255],
    [0, 0, 0, 255],
    [0, 0, 0, 255],
    [0, 0, 0, 255],
    [0, 0, 0, 255],
    [128, 128, 128, 255],
    [255, 255, 255, 0],
    [255, 255, 255, 255],
    [255, 255, 0, 255],
];

fn srgb(c: u8) -> f32 {
    let c = c as f32 / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn linear(p: [u8; 4]) -> Vec4 {
    Vec4::new(srgb(p[0]), srgb(p[1]), srgb(p[2]), p[3] as f32 / 255.0)
}

const CUBE_OBJ: &str =
    "v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\n\
f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n";

/// A folder with `img.png` (the pixels above), `cube.obj`, `open.obj` (the
/// cube less a face) and `sheet.obj` (a flat square: no volume).
fn assets() -> tempfile::TempDir {
    let dir = tempfile::tempdir().expect("tempdir");
    let raw: Vec<u8> = PIXELS.iter().flatten().copied().collect();
    image::RgbaImage::from_raw(4, 3, raw)
        .expect("image")
        .save(dir.path().join("img.png"))
        .expect("png");
    std::fs::write(dir.path().join("cube.obj"), CUBE_OBJ).expect("obj");
    std::fs::write(
        dir.path().join("open.obj"),
        CUBE_OBJ.replace("f 4 1 5 8\n", ""),
    )
    .expect("obj");
    std::fs::write(
        dir.path().join("sheet.obj"),
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n",
    )
    .expect("obj");
    dir
}

fn scene(dir: &Path, text: &str) -> LoadedScene {
    let file = dir.join("scene.json");
    std::fs::write(&file, text).expect("write scene");
    match wisp_scene::load(&file) {
        Ok(l) => l,
        Err(e) => panic!("{e}"),
    }
}

fn build(dir: &Path, text: &str) -> wisp_core::SimSpec {
    support::build(&scene(dir, text))
}

fn build_err(dir: &Path, text: &str) -> wisp_scene::SceneError {
    wisp_scene::build(&scene(dir, text)).expect_err("the build should fail")
}

fn one_group(emit: &str, rest: &str) -> String {
    format!(
        r#"{{ "wisp": 1, "seed": 4, "frames": 48,
  "groups": [ {{ "name": "g", "count": 500, "emit": {emit} }} ]{rest} }}"#
    )
}

const IMG: &str = r#"{ "path": "img.png", "width": 4, "center": [0, 1, 0], "threshold": 0.4 }"#;

#[test]
fn an_image_without_count_emits_one_particle_per_pixel_with_its_colour() {
    let dir = assets();
    let text = format!(
        r#"{{ "wisp": 1, "frames": 2, "groups": [ {{ "name": "g",
             "emit": {{ "image": {IMG} }}, "color": {{ "image": {IMG} }} }} ] }}"#
    );
    let spec = build(dir.path(), &text);
    // Over 0.4: red (luma 0.21) no; green (0.72), blue (0.07) no; white yes;
    // grey 128 (0.5) yes; transparent white no; white; yellow (0.93).
    let lit = [(1, 0), (3, 0), (0, 2), (2, 2), (3, 2)];
    assert_eq!(spec.particles.len(), lit.len());
    for (k, (x, y)) in lit.iter().enumerate() {
        // 1 m pixels, image 4 × 3 m centred on (0, 1): pixel (x, y) centre.
        let want = Vec3::new(-1.5 + *x as f32, 1.0 + 1.0 - *y as f32, 0.0);
        assert_eq!(spec.particles.position[k], want, "pixel {x},{y}");
        let c = linear(PIXELS[y * 4 + x]);
        assert!((spec.particles.color[k] - c).abs().max_element() < 1e-6);
    }
}

#[test]
fn every_shape_kind_emits_inside_itself_deterministically() {
    let dir = assets();
    let target = Target::from_text(
        "Hi",
        &Font::embedded(),
        &TextOptions {
            size: 0.4,
            ..TextOptions::default()
        },
    )
    .expect("target");
    target.write(&dir.path().join("hi.glb")).expect("write");
    let emitters = [
        r#"{ "polygon": { "points": [[0, 0], [2, 0], [2, 1], [0, 1]], "holes": [[[0.5, 0.25], [1.5, 0.25], [1.5, 0.75], [0.5, 0.75]]], "center": [1, 0, 3] } }"#.to_string(),
        r#"{ "text": { "text": "wisp", "size": 0.3, "center": [0, 2, 0], "depth": 0.1 } }"#.to_string(),
        format!(r#"{{ "image": {IMG} }}"#),
        r#"{ "mesh": { "path": "cube.obj", "scale": 0.5, "translate": [0, 3, 0] } }"#.to_string(),
        r#"{ "mesh": { "path": "open.obj", "fill": "surface" } }"#.to_string(),
        r#"{ "file": "hi.glb" }"#.to_string(),
    ];
    for emit in &emitters {
        let text = one_group(emit, "");
        let loaded = scene(dir.path(), &text);
        let spec = wisp_scene::build(&loaded).expect("build");
        let shape =
            wisp_scene::build_shape(&loaded, "groups[0].emit", &loaded.scene.groups[0].emit)
                .expect("shape")
                .shape;
        assert_eq!(spec.particles.len(), 500, "{emit}");
        assert!(
            spec.particles.position.iter().all(|p| shape.contains(*p)),
            "{emit}"
        );
        // Spread over the shape, not piled up.
        let (lo, hi) = shape.bounds();
        let mean = spec.particles.position.iter().copied().sum::<Vec3>() / 500.0;
        assert!(
            (mean - (lo + hi) * 0.5).abs().max_element() < 0.2 * (hi - lo).max_element(),
            "{emit}: mean {mean} in {lo}..{hi}"
        );
        assert_eq!(
            build(dir.path(), &text).particles.position,
            spec.particles.position
        );
    }
    // The polygon's hole stays empty.
    let spec = build(dir.path(), &one_group(&emitters[0], ""));
    assert!(spec.particles.position.iter().all(|p| {
        let q = *p - Vec3::new(1.0, 0.0, 3.0);
        p.z == 3.0 && !(q.x > 0.5 && q.x < 1.5 && q.y > 0.25 && q.y < 0.75)
    }));
    // Surface fill: every particle on a face of the open cube (|coordinate| = 1 on some axis).
    let spec = build(dir.path(), &one_group(&emitters[4], ""));
    assert!(spec
        .particles
        .position
        .iter()
        .all(|p| p.abs().max_element() > 1.0 - 1e-5 && p.abs().max_element() < 1.0 + 1e-5));
}

fn boundary(shape: &str, extra: &str) -> String {
    one_group(
        r#"{ "sphere": { "center": [0, 1, 0], "radius": 0.5 } }"#,
        &format!(
            r#", "keyframes": [ {{ "boundary": {{ "group": "g", "start": 0.5, "end": 1.5,
                 "shape": {shape}{extra} }} }} ]"#
        ),
    )
}

#[test]
fn a_boundary_keyframe_is_a_position_keyframe_toward_samples_of_its_shape() {
    let dir = assets();
    let text_shape = r#"{ "text": { "text": "S", "size": 1, "center": [0, 1, 0] } }"#;
    let loaded = scene(dir.path(), &boundary(text_shape, ""));
    let spec = wisp_scene::build(&loaded).expect("build");
    let k = &spec.position_keyframes[0];
    assert_eq!(k.label, "keyframes[0].boundary");
    assert_eq!((k.priority, k.window.start, k.window.end), (2, 0.5, 1.5));
    assert_eq!(k.members, (0..500).collect::<Vec<u32>>());
    let shape = wisp_scene::build_shape(
        &loaded,
        "x",
        &Shape::Text(match &loaded.scene.keyframes[0] {
            wisp_scene::types::Keyframe::Boundary(b) => match &b.shape.shape {
                Shape::Text(t) => t.clone(),
                _ => unreachable!(),
            },
            _ => unreachable!(),
        }),
    )
    .expect("shape")
    .shape;
    let Targets::Points {
        points,
        colors,
        assignment,
    } = &k.targets
    else {
        panic!("points expected")
    };
    assert_eq!(points.len(), 500);
    assert!(points.iter().all(|p| shape.contains(*p)));
    assert!(colors.is_none());
    assert_eq!(*assignment, Assignment::Random);

    // Blue noise spaces the destinations; the scene's priority, selection
    // and assignment are kept.
    let spec2 = build(
        dir.path(),
        &boundary(
            text_shape,
            r#", "sampling": "blue_noise", "assignment": "nearest", "priority": 7, "select": { "count": 300 }"#,
        ),
    );
    let k2 = &spec2.position_keyframes[0];
    assert_eq!((k2.priority, k2.members.len()), (7, 300));
    let Targets::Points {
        points: blue,
        assignment,
        ..
    } = &k2.targets
    else {
        panic!()
    };
    assert_eq!((blue.len(), *assignment), (300, Assignment::Nearest));
    let d = wisp_shapes::ideal_spacing(2, shape.measure(), 300);
    assert!(wisp_shapes::min_pairwise_distance(blue) >= 0.6 * d);
    assert!(wisp_shapes::min_pairwise_distance(&points[..300]) < 0.3 * d);

    // Another seed, other destinations; the same scene, the same ones.
    let again = build(dir.path(), &boundary(text_shape, ""));
    assert_eq!(again.position_keyframes[0].targets, k.targets);
    let other = build(
        dir.path(),
        &boundary(text_shape, "").replace("\"seed\": 4", "\"seed\": 5"),
    );
    assert_ne!(other.position_keyframes[0].targets, k.targets);
}

#[test]
fn an_image_boundary_shape_colours_its_destinations() {
    let dir = assets();
    let spec = build(
        dir.path(),
        &boundary(&format!(r#"{{ "image": {IMG} }}"#), ""),
    );
    let Targets::Points { points, colors, .. } = &spec.position_keyframes[0].targets else {
        panic!()
    };
    let colors = colors.as_ref().expect("image colours");
    for (p, c) in points.iter().zip(colors) {
        let (x, y) = ((p.x + 2.0).floor() as usize, (2.5 - p.y).floor() as usize);
        assert!(
            (*c - linear(PIXELS[y * 4 + x])).abs().max_element() < 1e-6,
            "{p}"
        );
    }
}

#[test]
fn image_targets_and_image_colour_keyframes() {
    let dir = assets();
    let text = one_group(
        r#"{ "box": { "min": [-2, 0, 0], "max": [2, 3, 0] } }"#,
        &format!(
            r#", "keyframes": [
              {{ "position": {{ "group": "g", "start": 0, "end": 1, "target": {{ "image": {IMG} }}, "assignment": "nearest" }} }},
              {{ "color": {{ "group": "g", "start": 1, "end": 2, "to": {{ "image": {IMG} }}, "select": {{ "fraction": 0.5 }} }} }} ]"#
        ),
    );
    let spec = build(dir.path(), &text);
    let Targets::Points {
        points,
        colors,
        assignment,
    } = &spec.position_keyframes[0].targets
    else {
        panic!()
    };
    assert_eq!(*assignment, Assignment::Nearest);
    assert_eq!(points.len(), 5);
    assert_eq!(points[0], Vec3::new(-0.5, 2.0, 0.0));
    assert_eq!(colors.as_ref().map(|c| c[0]), Some(linear(PIXELS[1])));

    let a = &spec.attribute_keyframes[0];
    assert_eq!(a.members.len(), 250);
    let AttributeTarget::RgbaPerMember(c) = &a.target else {
        panic!("per-member colours")
    };
    for (m, c) in a.members.iter().zip(c) {
        // By emission position; the box covers the image (x -2..2, y -0.5..2.5, clamped).
        let p = spec.particles.initial_position[*m as usize];
        let x = ((p.x + 2.0).floor() as usize).min(3);
        let y = ((2.5 - p.y).max(0.0).floor() as usize).min(2);
        assert_eq!(*c, linear(PIXELS[y * 4 + x]), "{p}");
    }
}

#[test]
fn mesh_colliders_are_solid_signed_distances() {
    let dir = assets();
    let spec = build(
        dir.path(),
        &one_group(
            r#"{ "sphere": { "radius": 0.1, "center": [0, 3, 0] } }"#,
            r#", "colliders": [ { "mesh": { "path": "cube.obj", "scale": 0.5, "translate": [0, 1, 0] }, "bounce": 0.5 } ]"#,
        ),
    );
    let c = &spec.colliders[0];
    assert!(matches!(c.shape, ColliderShape::Solid(_)));
    assert_eq!(c.bounce, 0.5);
    let (d, n) = c.shape.distance_and_normal(Vec3::new(0.0, 1.4, 0.0));
    assert!(
        (d + 0.1).abs() < 1e-5 && (n - Vec3::Y).length() < 1e-5,
        "{d} {n}"
    );
    let (d, _) = c.shape.distance_and_normal(Vec3::new(2.0, 1.0, 0.0));
    assert!((d - 1.5).abs() < 1e-5, "{d}");
    // The cube less its -x face is a solid too, by its winding number:
    // inside below its top, the same outward normal.
    let spec = build(
        dir.path(),
        &one_group(
            r#"{ "sphere": { "radius": 0.1, "center": [0, 3, 0] } }"#,
            r#", "colliders": [ { "mesh": { "path": "open.obj", "scale": 0.5, "translate": [0, 1, 0] } } ]"#,
        ),
    );
    let c = &spec.colliders[0];
    let (d, n) = c.shape.distance_and_normal(Vec3::new(0.2, 1.4, 0.0));
    assert!(
        (d + 0.1).abs() < 1e-5 && (n - Vec3::Y).length() < 1e-5,
        "{d} {n}"
    );
    let (d, _) = c.shape.distance_and_normal(Vec3::new(2.0, 1.0, 0.0));
    assert!((d - 1.5).abs() < 1e-5, "{d}");
}

#[test]
fn morph_and_density_shapes_are_checked_and_mapped() {
    let dir = assets();
    let sphere = r#"{ "sphere": { "radius": 1 } }"#;
    let e = build_err(
        dir.path(),
        &boundary(
            sphere,
            r#", "morph_from": { "mesh": { "path": "sheet.obj" } }"#,
        ),
    );
    assert_eq!(
        e.path(),
        Some("keyframes[0].boundary.morph_from.mesh.path"),
        "{e}"
    );
    assert!(e.message().contains("encloses no volume"), "{e}");
    // A valid morph and plausibility map onto the solver's keyframe.
    let spec = build(
        dir.path(),
        &boundary(
            sphere,
            r#", "morph_from": { "box": { "min": [0, 0, 0], "max": [1, 1, 1] } }, "plausibility": {}"#,
        ),
    );
    let kf = &spec.position_keyframes[0];
    assert!(kf.morph.is_some());
    assert_eq!(
        kf.plausibility.map(|p| (p.attempts, p.lookahead)),
        Some((4, 8))
    );
    let density = one_group(
        sphere,
        r#", "keyframes": [ { "density": { "group": "g", "start": 0, "end": 1, "source": { "sphere": { "radius": 1 } },
             "targets": [ { "region": { "image": { "path": "missing.png", "width": 1 } }, "count": 5 } ] } } ]"#,
    );
    let e = build_err(dir.path(), &density);
    assert_eq!(e.kind(), Some(ErrorKind::Reference));
    assert_eq!(
        e.path(),
        Some("keyframes[0].density.targets[0].region.image.path")
    );
    assert!(e.to_string().contains("missing.png"), "{e}");
    assert!(e.line_col().is_some(), "{e}");
}

#[test]
fn an_open_mesh_fills_by_winding_number_and_warns_where_it_is_ambiguous() {
    let dir = assets();
    // The cube less its -x face: the winding number fills all of it, but is
    // near ½ over its -x half, so the build warns, naming field and file.
    let loaded = scene(
        dir.path(),
        &boundary(
            r#"{ "sphere": { "radius": 0.5 } }"#,
            r#", "morph_from": { "mesh": { "path": "open.obj" } }"#,
        ),
    );
    let spec = support::build(&loaded);
    assert!(spec.position_keyframes[0].morph.is_some());
    let w = wisp_scene::build_warnings(&loaded);
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(
        w[0].contains("scene.json: keyframes[0].boundary.morph_from.mesh.path: ")
            && w[0].contains("open.obj: the mesh is not closed (4 open edge(s))")
            && w[0].contains("ambiguous"),
        "{}",
        w[0]
    );
    // The closed cube draws no warning.
    let loaded = scene(
        dir.path(),
        &boundary(r#"{ "mesh": { "path": "cube.obj" } }"#, ""),
    );
    support::build(&loaded);
    assert!(wisp_scene::build_warnings(&loaded).is_empty());
}

#[test]
fn shape_errors_name_the_field_and_the_file() {
    let dir = assets();
    std::fs::write(dir.path().join("bad.ttf"), b"not a font").expect("write");
    std::fs::write(dir.path().join("bad.glb"), b"glTF\x02\x00\x00\x00").expect("write");
    let cases = [
        (
            r#"{ "mesh": { "path": "sheet.obj" } }"#,
            "keyframes[0].boundary.shape.mesh.path",
            "sheet.obj",
        ),
        (
            r#"{ "mesh": { "path": "bad.glb" } }"#,
            "keyframes[0].boundary.shape.mesh.path",
            "bad.glb",
        ),
        (
            r#"{ "mesh": { "path": "img.png" } }"#,
            "keyframes[0].boundary.shape.mesh.path",
            "unknown mesh format",
        ),
        (
            r#"{ "text": { "text": "a\u4e00", "size": 1 } }"#,
            "keyframes[0].boundary.shape.text.text",
            "U+4E00",
        ),
        (
            r#"{ "text": { "text": "a", "size": 1, "font": "bad.ttf" } }"#,
            "keyframes[0].boundary.shape.text.font",
            "bad.ttf",
        ),
        (
            r#"{ "text": { "text": "a", "size": 1, "font": "none.ttf" } }"#,
            "keyframes[0].boundary.shape.text.font",
            "none.ttf",
        ),
        (
            r#"{ "image": { "path": "img.png", "width": 1, "threshold": 1 } }"#,
            "keyframes[0].boundary.shape.image.path",
            "img.png",
        ),
        (
            r#"{ "polygon": { "points": [[0, 0], [1, 0], [2, 0]] } }"#,
            "keyframes[0].boundary.shape.polygon.points",
            "no area",
        ),
        (
            r#"{ "polygon": { "points": [[0, 0], [1, 0], [0, 1]], "holes": [[[0, 0], [0, 0], [0, 0]]] } }"#,
            "keyframes[0].boundary.shape.polygon.holes[0]",
            "ring 1",
        ),
        (
            r#"{ "box": { "min": [0, 0, 0], "max": [1, 0, 1] } }"#,
            "keyframes[0].boundary.shape.box.max",
            "box",
        ),
        (
            r#"{ "file": "cube.obj" }"#,
            "keyframes[0].boundary.shape.file",
            "cube.obj",
        ),
        (
            r#"{ "file": "none.glb" }"#,
            "keyframes[0].boundary.shape.file",
            "none.glb",
        ),
    ];
    for (shape, path, fragment) in cases {
        let e = build_err(dir.path(), &boundary(shape, ""));
        assert_eq!(e.path(), Some(path), "{shape}: {e}");
        assert!(e.to_string().contains(fragment), "{shape}: {e}");
        assert!(e.line_col().is_some(), "{shape}: {e}");
        assert!(
            e.to_string()
                .starts_with(&dir.path().join("scene.json").display().to_string()),
            "{e}"
        );
    }
}

#[test]
fn a_glb_mesh_that_is_no_target_is_refused_as_a_file_and_read_as_a_mesh() {
    let dir = assets();
    let cube = wisp_shapes::TriMesh::from_obj(CUBE_OBJ.as_bytes(), |_| None).expect("cube");
    let mut glb = Target::from_mesh(&cube, Fill::Volume)
        .expect("target")
        .to_glb()
        .expect("glb");
    let json_len = u32::from_le_bytes([glb[12], glb[13], glb[14], glb[15]]) as usize;
    let json = String::from_utf8(glb[20..20 + json_len].to_vec()).expect("utf8");
    let stripped = json.replace("wisp_target", "other_thing");
    glb.splice(20..20 + json_len, stripped.into_bytes());
    std::fs::write(dir.path().join("plain.glb"), &glb).expect("write");
    let e = build_err(dir.path(), &boundary(r#"{ "file": "plain.glb" }"#, ""));
    assert!(e.message().contains("not a wisp target"), "{e}");
    // ... which a mesh shape reads.
    build(
        dir.path(),
        &boundary(r#"{ "mesh": { "path": "plain.glb" } }"#, ""),
    );
}

#[test]
fn targets_round_trip_through_glb() {
    let font = Font::embedded();
    let flat = TextOptions {
        size: 0.5,
        center: Vec3::new(0.3, 1.0, -0.2),
        ..TextOptions::default()
    };
    let text = PlanarShape::text("Howdy", &font, &flat).expect("text");
    let t = Target::from_planar(&text);
    assert_eq!(t.fill, TargetFill::Area);
    let back =
        Target::from_glb(&t.to_glb().expect("glb"), Path::new("t.glb"), |_| None).expect("read");
    assert_eq!(back, t);
    let s = back.shape().expect("shape");
    assert_eq!(s.dimension(), 2);
    assert!(
        (s.measure() as f64 - text.area()).abs() < 1e-6 * text.area(),
        "{} vs {}",
        s.measure(),
        text.area()
    );
    // The same inside test on a grid over the text.
    let (lo, hi) = text.bounds();
    for i in 0..60 {
        for j in 0..20 {
            let p = Vec3::new(
                lo.x + (hi.x - lo.x) * (i as f32 + 0.37) / 60.0,
                lo.y + (hi.y - lo.y) * (j as f32 + 0.61) / 20.0,
                -0.2,
            );
            assert_eq!(s.contains(p), text.contains(p), "{p}");
        }
    }

    // Extruded: a closed mesh whose volume is area × depth.
    let deep = TextOptions { depth: 0.1, ..flat };
    let t = Target::from_text("Howdy", &font, &deep).expect("target");
    assert_eq!(t.fill, TargetFill::Volume);
    assert_eq!(t.mesh.open_edge_count(), 0);
    let v = t.shape().expect("shape").measure() as f64;
    assert!((v - text.area() * 0.1).abs() < 1e-5 * v, "{v}");

    // Meshes keep their fill; bytes are reproducible.
    let cube = wisp_shapes::TriMesh::from_obj(CUBE_OBJ.as_bytes(), |_| None).expect("cube");
    for (fill, measure) in [(Fill::Volume, 8.0), (Fill::Surface, 24.0)] {
        let t = Target::from_mesh(&cube, fill).expect("target");
        assert_eq!(t.to_glb().expect("glb"), t.to_glb().expect("glb"));
        let s = Target::from_glb(&t.to_glb().expect("glb"), Path::new("t.glb"), |_| None)
            .expect("read")
            .shape()
            .expect("shape");
        assert!(
            (s.measure() - measure).abs() < 1e-5,
            "{fill:?}: {}",
            s.measure()
        );
    }
}
