//! Shapes end to end: every shape sample validates and runs, every particle a
//! boundary keyframe steers is inside its shape when the keyframe ends (by
//! inside tests written here, independent of the sampler), image colours
//! arrive, and `wisp boundary` / `wisp text` targets pass the Khronos
//! glTF-Validator and come back through `{ "file": ... }` with the same
//! area or volume.
#![allow(clippy::unwrap_used)]

use crate::common;

use common::{files, root, run_args, sample, wisp};
use glam::{DVec3, Vec2, Vec3, Vec4};
use std::path::Path;
use std::process::Command;
use wisp_scene::types::{Keyframe, MeshFill, MeshShape, Shape};

const SAMPLES: [&str; 4] = ["howdy", "letter_s", "image_morph", "mesh_fill"];

fn ok(o: &std::process::Output) -> String {
    assert!(
        o.status.success(),
        "wisp failed ({:?}): {}",
        o.status.code(),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Run a scene into `out` and return the positions and colours of frame `f`.
fn frame(out: &Path, f: u32) -> (Vec<Vec3>, Vec<Vec4>) {
    let d = wisp_export::read_glb_frame(&out.join(format!("frame_{f:04}.glb"))).expect("frame");
    (d.positions, d.colors)
}

fn run(scene: &Path, out: &Path) {
    ok(&wisp(&run_args(scene, out, &["--quiet"])));
}

// ---- inside tests, independent of wisp-shapes' samplers and inside tests ----

fn seg_dist(p: Vec2, a: Vec2, b: Vec2) -> f32 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared().max(f32::MIN_POSITIVE)).clamp(0.0, 1.0);
    (a + ab * t).distance(p)
}

/// Even-odd point in polygon over rings, points within `tol` of an edge count.
fn in_rings(p: Vec2, rings: &[Vec<Vec2>], tol: f32) -> bool {
    let mut inside = false;
    for r in rings {
        for i in 0..r.len() {
            let (a, b) = (r[i], r[(i + 1) % r.len()]);
            if seg_dist(p, a, b) <= tol {
                return true;
            }
            if (a.y > p.y) != (b.y > p.y) {
                let x = a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y);
                if x > p.x {
                    inside = !inside;
                }
            }
        }
    }
    inside
}

/// Möller–Trumbore, ray from `o` along `d`: hit at t > 0.
fn ray_hits(o: DVec3, d: DVec3, t: &[DVec3; 3]) -> bool {
    let (e1, e2) = (t[1] - t[0], t[2] - t[0]);
    let h = d.cross(e2);
    let a = e1.dot(h);
    if a.abs() < 1e-14 {
        return false;
    }
    let s = o - t[0];
    let u = s.dot(h) / a;
    let q = s.cross(e1);
    let v = d.dot(q) / a;
    u >= 0.0 && v >= 0.0 && u + v <= 1.0 && e2.dot(q) / a > 0.0
}

fn tri_dist(p: DVec3, t: &[DVec3; 3]) -> f64 {
    // Closest point on a triangle (Ericson, Real-Time Collision Detection 5.1.5).
    let (a, b, c) = (t[0], t[1], t[2]);
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return p.distance(a);
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return p.distance(b);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return p.distance(a + ab * (d1 / (d1 - d3)));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return p.distance(c);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return p.distance(a + ac * (d2 / (d2 - d6)));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return p.distance(b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6))));
    }
    let denom = 1.0 / (va + vb + vc);
    p.distance(a + ab * (vb * denom) + ac * (vc * denom))
}

/// Inside a closed triangle mesh: the majority of three rays' parities
/// (directions unlike wisp-shapes' own), or within `tol` of the surface.
fn in_mesh_volume(p: Vec3, tris: &[[DVec3; 3]], tol: f64) -> bool {
    let q = p.as_dvec3();
    if tris.iter().any(|t| tri_dist(q, t) <= tol) {
        return true;
    }
    let dirs = [
        DVec3::new(0.577, 0.5771, 0.5772).normalize(),
        DVec3::new(-0.31, 0.27, 0.91).normalize(),
        DVec3::new(0.83, -0.49, -0.26).normalize(),
    ];
    let votes = dirs
        .iter()
        .filter(|d| tris.iter().filter(|t| ray_hits(q, **d, t)).count() % 2 == 1)
        .count();
    votes >= 2
}

fn mesh_triangles(scene_dir: &Path, m: &MeshShape) -> Vec<[DVec3; 3]> {
    let mesh = wisp_scene::target::load_mesh(&scene_dir.join(&m.path)).expect("mesh");
    mesh.triangles
        .iter()
        .map(|t| {
            t.map(|i| {
                (mesh.positions[i as usize] * m.scale + Vec3::from_array(m.translate)).as_dvec3()
            })
        })
        .collect()
}

/// Decoded image: width, height, sRGB-encoded RGBA in [0, 1].
fn decode(path: &Path) -> (u32, u32, Vec<[f32; 4]>) {
    let img = image::open(path).expect("image").to_rgba8();
    let (w, h) = img.dimensions();
    let px = img
        .pixels()
        .map(|p| p.0.map(|c| c as f32 / 255.0))
        .collect();
    (w, h, px)
}

/// The pixel (column, row) of an image placed `width` wide at `center` under `p`.
fn pixel_under(p: Vec3, w: u32, h: u32, width: f32, center: [f32; 3]) -> (u32, u32) {
    let px = width / w as f32;
    let fx = (p.x - (center[0] - width / 2.0)) / px;
    let fy = ((center[1] + px * h as f32 / 2.0) - p.y) / px;
    (
        (fx.max(0.0) as u32).min(w - 1),
        (fy.max(0.0) as u32).min(h - 1),
    )
}

fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// An inside test for a scene shape, written here.
fn inside_test(scene_dir: &Path, shape: &Shape) -> Box<dyn Fn(Vec3) -> bool> {
    match shape.clone() {
        Shape::Text(t) => {
            assert!(
                t.font.is_none() && t.depth == 0.0,
                "the samples use flat embedded text"
            );
            let opts = wisp_shapes::TextOptions {
                size: t.size,
                ..Default::default()
            };
            let outline = wisp_shapes::Font::embedded()
                .layout(&t.text, &opts)
                .expect("layout");
            let rings: Vec<Vec<Vec2>> = outline.glyphs.into_iter().flatten().collect();
            let c = Vec3::from_array(t.center);
            let tol = 1e-5 * (t.size + c.abs().max_element());
            Box::new(move |p| {
                (p.z - c.z).abs() <= tol && in_rings(p.truncate() - c.truncate(), &rings, tol)
            })
        }
        Shape::Mesh(m) => {
            let tris = mesh_triangles(scene_dir, &m);
            let tol = 1e-5;
            match m.fill {
                MeshFill::Volume => Box::new(move |p| in_mesh_volume(p, &tris, tol)),
                MeshFill::Surface => Box::new(move |p| {
                    let q = p.as_dvec3();
                    tris.iter().any(|t| tri_dist(q, t) <= tol)
                }),
            }
        }
        Shape::Image(img) => {
            let (w, h, px) = decode(&scene_dir.join(&img.path));
            Box::new(move |p| {
                let (x, y) = pixel_under(p, w, h, img.width, img.center);
                let [r, g, b, a] = px[(y * w + x) as usize];
                let l = 0.2126 * r + 0.7152 * g + 0.0722 * b;
                let v = a * if img.invert { 1.0 - l } else { l };
                (p.z - img.center[2]).abs() <= 1e-5 && v > img.threshold
            })
        }
        Shape::Sphere(s) => {
            Box::new(move |p| p.distance(Vec3::from_array(s.center)) <= s.radius * (1.0 + 1e-5))
        }
        Shape::Box(b) => {
            Box::new(move |p| (0..3).all(|k| p[k] >= b.min[k] - 1e-5 && p[k] <= b.max[k] + 1e-5))
        }
        other => panic!("no inside test for {} shapes in the samples", other.kind()),
    }
}

#[test]
fn every_shape_sample_validates() {
    for name in SAMPLES {
        let out = ok(&wisp(&["validate", sample(name).to_str().unwrap()]));
        assert!(out.contains(": ok ("), "{name}: {out}");
    }
}

#[test]
fn at_the_end_of_every_boundary_keyframe_every_member_is_inside_its_shape() {
    let tmp = tempfile::tempdir().unwrap();
    let mut checked = 0;
    for name in SAMPLES {
        let path = sample(name);
        let loaded = wisp_scene::load(&path).expect("load");
        let spec = wisp_scene::build(&loaded).expect("build");
        let out = tmp.path().join(name);
        run(&path, &out);
        for (i, kf) in loaded.scene.keyframes.iter().enumerate() {
            let Keyframe::Boundary(b) = kf else { continue };
            let label = format!("keyframes[{i}].boundary");
            let k = spec
                .position_keyframes
                .iter()
                .find(|k| k.label == label)
                .expect("boundary keyframe in the spec");
            assert_eq!(k.priority, 2, "{name} {label}: boundary priority");
            // Frame f is t = (f - 1) / fps.
            let f = (b.end * loaded.scene.fps).round() as u32 + 1;
            assert!(
                ((f - 1) as f32 / loaded.scene.fps - b.end).abs() < 1e-6,
                "{name} {label}: end is not on a frame"
            );
            let (pos, _) = frame(&out, f);
            let inside = inside_test(&loaded.folder, &b.shape);
            let outside: Vec<(u32, Vec3)> = k
                .members
                .iter()
                .map(|&m| (m, pos[m as usize]))
                .filter(|(_, p)| !inside(*p))
                .collect();
            assert!(
                outside.is_empty(),
                "{name} {label}: {} of {} members outside at frame {f}, e.g. {:?}",
                outside.len(),
                k.members.len(),
                &outside[..outside.len().min(5)]
            );
            // And they are not all in one spot: the shape is filled.
            let (lo, hi) = k.members.iter().fold(
                (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)),
                |(lo, hi), &m| (lo.min(pos[m as usize]), hi.max(pos[m as usize])),
            );
            assert!((hi - lo).max_element() > 0.5, "{name} {label}: {lo}..{hi}");
            checked += k.members.len();
        }
    }
    // howdy 6000, letter_s 6000, mesh_fill 2 × 5000.
    assert_eq!(checked, 22_000);
}

#[test]
fn the_image_dissolves_reforms_on_its_pixels_and_takes_the_second_images_colours() {
    let path = sample("image_morph");
    let loaded = wisp_scene::load(&path).expect("load");
    let Shape::Image(img) = &loaded.scene.groups[0].emit.shape else {
        panic!("image emitter")
    };
    let (w, h, sun) = decode(&loaded.folder.join(&img.path));
    let (w2, h2, ocean) = decode(&loaded.folder.join("assets/ocean.png"));
    // One particle per qualifying pixel.
    let lit = sun
        .iter()
        .filter(|[r, g, b, a]| a * (0.2126 * r + 0.7152 * g + 0.0722 * b) > img.threshold)
        .count();
    let tmp = tempfile::tempdir().unwrap();
    run(&path, tmp.path());
    let (start, start_colors) = frame(tmp.path(), 1);
    assert_eq!(start.len(), lit);
    for (p, c) in start.iter().zip(&start_colors) {
        let (x, y) = pixel_under(*p, w, h, img.width, img.center);
        let s = sun[(y * w + x) as usize];
        let want = Vec4::new(
            srgb_to_linear(s[0]),
            srgb_to_linear(s[1]),
            srgb_to_linear(s[2]),
            s[3],
        );
        assert!((*c - want).abs().max_element() < 2e-3, "{p}: {c} vs {want}");
    }
    // Dissolved: at t = 1.5 s the particles are far from their pixels.
    let (mid, _) = frame(tmp.path(), 37);
    let moved = start
        .iter()
        .zip(&mid)
        .filter(|(a, b)| a.distance(**b) > 0.2)
        .count();
    assert!(moved > lit * 9 / 10, "{moved} of {lit} moved");
    // Re-formed exactly at t = 3 s (frame 73).
    let (back, _) = frame(tmp.path(), 73);
    let worst = start
        .iter()
        .zip(&back)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0f32, f32::max);
    assert!(worst < 1e-5, "re-formed to within {worst} m");
    // Colours of the second image by emission position once the colour keyframe ends (t = 4 s).
    let (_, end_colors) = frame(tmp.path(), 97);
    for (p, c) in start.iter().zip(&end_colors) {
        let (x, y) = pixel_under(*p, w2, h2, 1.6, [0.0, 1.2, 0.0]);
        let o = ocean[(y * w2 + x) as usize];
        let want = Vec4::new(
            srgb_to_linear(o[0]),
            srgb_to_linear(o[1]),
            srgb_to_linear(o[2]),
            o[3],
        );
        assert!((*c - want).abs().max_element() < 2e-3, "{p}: {c} vs {want}");
    }
}

fn validate_gltf(files: &[&Path]) {
    let validator = root().join("tools/validate-gltf.js");
    assert!(
        root().join("tools/node_modules/gltf-validator").exists(),
        "the glTF-Validator is not installed: run scripts/install-test-tools.sh (scripts/test.sh does)"
    );
    let o = Command::new("node")
        .arg(&validator)
        .args(files)
        .output()
        .expect("run node");
    let report = String::from_utf8_lossy(&o.stdout);
    assert_eq!(report.lines().count(), files.len(), "{report}");
    for line in report.lines() {
        let v: serde_json::Value = serde_json::from_str(line).expect("validator JSON line");
        assert_eq!(v["errors"], 0, "{line}");
        assert_eq!(v["warnings"], 0, "{line}");
    }
}

/// The measure of a shape given as scene JSON, built as a scene in `dir` would.
fn measure(dir: &Path, shape_json: &str) -> (f32, u8) {
    let text = format!(
        r#"{{ "wisp": 1, "frames": 2, "groups": [ {{ "name": "g", "count": 10,
             "emit": {{ "sphere": {{ "radius": 1 }} }} }} ],
             "keyframes": [ {{ "boundary": {{ "group": "g", "start": 0, "end": 0.04,
             "shape": {shape_json} }} }} ] }}"#
    );
    let scene = dir.join("measure.json");
    std::fs::write(&scene, &text).unwrap();
    let loaded = wisp_scene::load(&scene).expect("scene");
    let Keyframe::Boundary(b) = &loaded.scene.keyframes[0] else {
        panic!()
    };
    // The scene builds (the boundary keyframe samples the shape).
    wisp_scene::build(&loaded).expect("build");
    let s = wisp_scene::build_shape(&loaded, "keyframes[0].boundary.shape", &b.shape)
        .expect("shape")
        .shape;
    (s.measure(), s.dimension())
}

fn close(a: f32, b: f32) -> bool {
    (a - b).abs() <= 0.01 * b.abs()
}

/// Saves four targets into `d` with `wisp text` and `wisp boundary` (from
/// the meshes `torus` and `ball`): each prints one summary line.
fn save_targets(d: &Path, torus: &Path, ball: &Path) -> Vec<std::path::PathBuf> {
    let files = [
        ("howdy.glb", vec!["text", "Howdy", "--size", "0.5", "--out"]),
        (
            "hi3d.glb",
            vec![
                "text", "Hi", "--size", "0.4", "--depth", "0.1", "--center", "0,1,-0.5", "--out",
            ],
        ),
        (
            "torus.glb",
            vec!["boundary", torus.to_str().unwrap(), "--scale", "2", "--out"],
        ),
        (
            "ball_coat.glb",
            vec![
                "boundary",
                ball.to_str().unwrap(),
                "--fill",
                "surface",
                "--translate",
                "0,-1,0",
                "--out",
            ],
        ),
    ];
    let mut written = Vec::new();
    for (file, args) in &files {
        let out = d.join(file);
        let mut a = args.clone();
        a.push(out.to_str().unwrap());
        let stdout = ok(&wisp(&a));
        let line = stdout.trim();
        assert_eq!(stdout.lines().count(), 1, "{stdout}");
        assert!(
            line.contains("triangles") && line.contains("bounds"),
            "{line}"
        );
        written.push(out);
    }
    written
}

/// Each saved target, used as a scene's `file` shape, has the dimension and
/// (within 1 %) the measure of the shape it was saved from.
fn assert_saved_measures_match_direct(d: &Path) {
    let pairs = [
        (
            r#"{ "file": "howdy.glb" }"#,
            r#"{ "text": { "text": "Howdy", "size": 0.5 } }"#,
            2,
        ),
        (
            r#"{ "file": "hi3d.glb" }"#,
            r#"{ "text": { "text": "Hi", "size": 0.4, "depth": 0.1, "center": [0, 1, -0.5] } }"#,
            3,
        ),
        (
            r#"{ "file": "torus.glb" }"#,
            r#"{ "mesh": { "path": "torus.obj", "scale": 2 } }"#,
            3,
        ),
        (
            r#"{ "file": "ball_coat.glb" }"#,
            r#"{ "mesh": { "path": "ball.glb", "fill": "surface", "translate": [0, -1, 0] } }"#,
            2,
        ),
    ];
    for (file, direct, dim) in pairs {
        let (a, da) = measure(d, file);
        let (b, db) = measure(d, direct);
        assert_eq!((da, db), (dim, dim), "{file}");
        assert!(close(a, b), "{file}: {a} vs {direct}: {b}");
    }
}

/// The saved torus against independent numbers, and the text summary line
/// against the measure a scene gets; the same command writes the same bytes.
fn assert_torus_volume_and_text_summary(d: &Path) {
    // Independent numbers: the torus volume is 2π²Rr² (scaled by 2: R 1, r 0.4),
    // less the polygonal approximation's few per cent.
    let (v, _) = measure(d, r#"{ "file": "torus.glb" }"#);
    let exact = 2.0 * std::f32::consts::PI.powi(2) * 1.0 * 0.4 * 0.4;
    assert!(v < exact && v > 0.95 * exact, "{v} vs {exact}");
    // The text summary's area is the text's (the line reports what a scene gets).
    let stdout = ok(&wisp(&[
        "text",
        "Howdy",
        "--out",
        d.join("again.glb").to_str().unwrap(),
    ]));
    let (area, _) = measure(d, r#"{ "text": { "text": "Howdy", "size": 0.5 } }"#);
    assert!(
        stdout.contains(&format!("area {area:.6}")),
        "{stdout} vs {area}"
    );
    // Same command, same bytes.
    assert_eq!(
        std::fs::read(d.join("again.glb")).unwrap(),
        std::fs::read(d.join("howdy.glb")).unwrap()
    );
}

#[test]
fn saved_targets_pass_the_gltf_validator_and_come_back_with_the_same_measure() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let torus = root().join("samples/assets/torus.obj");
    let ball = root().join("samples/assets/ball.glb");
    let written = save_targets(d, &torus, &ball);
    validate_gltf(&written.iter().map(|p| p.as_path()).collect::<Vec<_>>());
    std::fs::copy(&torus, d.join("torus.obj")).unwrap();
    std::fs::copy(&ball, d.join("ball.glb")).unwrap();
    assert_saved_measures_match_direct(d);
    assert_torus_volume_and_text_summary(d);
}

#[test]
fn bad_target_arguments_exit_2_with_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    let open = tmp.path().join("open.obj");
    std::fs::write(&open, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let out = tmp.path().join("x.glb");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec![
                "boundary",
                open.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
            "encloses no volume",
        ),
        (
            vec!["boundary", "/nonexistent/rock.obj"],
            "/nonexistent/rock.obj",
        ),
        (vec!["text", "   ", "--out", out.to_str().unwrap()], "empty"),
        (
            vec!["text", "Hi\u{10FFFF}", "--out", out.to_str().unwrap()],
            "no glyph",
        ),
        (
            vec!["text", "Hi", "--size", "0", "--out", out.to_str().unwrap()],
            "--size",
        ),
        (
            vec![
                "text",
                "Hi",
                "--font",
                open.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
            "open.obj",
        ),
    ];
    for (args, fragment) in cases {
        let o = wisp(&args);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{args:?}: {stderr}");
        assert!(stderr.contains(fragment), "{args:?}: {stderr}");
        assert!(!out.exists(), "{args:?} wrote {}", out.display());
    }
}

#[test]
fn shape_samples_are_byte_identical_for_any_thread_count() {
    let tmp = tempfile::tempdir().unwrap();
    for name in ["howdy", "mesh_fill"] {
        let mut caches = Vec::new();
        for threads in ["1", "3"] {
            let out = tmp.path().join(format!("{name}-{threads}"));
            let scene = sample(name);
            ok(&wisp(&run_args(
                &scene,
                &out,
                &["--threads", threads, "--quiet"],
            )));
            let files = files(&out);
            caches.push(files);
        }
        assert_eq!(caches[0].len(), caches[1].len());
        for (a, b) in caches[0].iter().zip(&caches[1]) {
            assert!(a == b, "{name}: {} differs between 1 and 3 threads", a.0);
        }
    }
}
