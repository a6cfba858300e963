//! `wisp preview` end to end on the sample: contact sheets and GIFs decoded
//! back, the particles where the camera puts them and the background exact
//! elsewhere, the same picture from a scene and from its cache, and user
//! errors that leave nothing behind.
#![allow(clippy::unwrap_used)]

use crate::common;

use common::{ok, root, s, wisp};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use wisp_preview::image::{self, AnimationDecoder, RgbaImage};
use wisp_preview::{evenly_spaced, Bounds, Camera, View, DEFAULT_MARGIN};

const BG: [u8; 3] = [14, 16, 22];

fn sample() -> PathBuf {
    common::sample("drift_and_return")
}

/// The sample's glb cache, simulated once for every test of this file.
fn cache() -> &'static Path {
    static CACHE: OnceLock<PathBuf> = OnceLock::new();
    CACHE.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("preview-drift-cache");
        ok(&[
            "run",
            s(&sample()),
            "--out",
            s(&dir),
            "--format",
            "glb",
            "--quiet",
        ]);
        dir
    })
}

/// The union of the manifest's bounds over `frames`: what preview frames.
fn bounds_of(frames: &[u32]) -> Bounds {
    let m = wisp_export::read_manifest(cache()).expect("manifest");
    m.frames
        .iter()
        .filter(|f| frames.contains(&f.frame))
        .filter_map(|f| f.bounds)
        .map(|b| Bounds {
            min: b.min.into(),
            max: b.max.into(),
        })
        .reduce(Bounds::union)
        .expect("non-empty frames")
}

fn positions(frame: u32) -> Vec<wisp_core::Vec3> {
    let path = cache().join(format!("frame_{frame:04}.glb"));
    wisp_export::read_glb_frame(&path).expect("frame").positions
}

fn rgb(img: &RgbaImage, x: u32, y: u32) -> [u8; 3] {
    let p = img.get_pixel(x, y).0;
    [p[0], p[1], p[2]]
}

/// Checks one picture of `frame` at `origin` in `img`: lit at the projected
/// centre of the particles, exactly the background wherever no particle lands
/// within `clear` pixels (outside the label's corner).
fn check_cell(img: &RgbaImage, origin: (u32, u32), size: (u32, u32), camera: &Camera, frame: u32) {
    let (w, h) = size;
    let projected: Vec<(f32, f32)> = positions(frame)
        .iter()
        .filter_map(|&p| camera.project(p, w, h))
        .map(|p| (p.x, p.y))
        .collect();
    assert!(!projected.is_empty());
    let n = projected.len() as f32;
    let cx = projected.iter().map(|p| p.0).sum::<f32>() / n;
    let cy = projected.iter().map(|p| p.1).sum::<f32>() / n;
    let centre = rgb(img, origin.0 + cx as u32, origin.1 + cy as u32);
    assert_ne!(
        centre, BG,
        "frame {frame}: nothing drawn at the particles' centre"
    );
    // Particles are at most a few pixels across here; 8 px is clear of any splat.
    let clear = 8.0f32;
    let mut checked = 0;
    for y in (0..h).step_by(3) {
        for x in (0..w).step_by(3) {
            let in_label = x < 60 && y + 30 > h;
            let (fx, fy) = (x as f32 + 0.5, y as f32 + 0.5);
            let near = projected
                .iter()
                .any(|&(px, py)| (px - fx).abs() < clear && (py - fy).abs() < clear);
            if !in_label && !near {
                assert_eq!(
                    rgb(img, origin.0 + x, origin.1 + y),
                    BG,
                    "frame {frame}: pixel {x},{y}"
                );
                checked += 1;
            }
        }
    }
    assert!(
        checked > (w * h / 9) as usize / 4,
        "only {checked} background pixels checked"
    );
}

#[test]
fn contact_sheet_of_a_scene_equals_its_caches_and_shows_the_particles() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let from_scene = tmp.path().join("scene.png");
    let from_cache = tmp.path().join("cache.png");
    let common = [
        "--sheet",
        "4x3",
        "--size",
        "160x120",
        "--no-grid",
        "--quiet",
    ];
    let scene = sample();
    let mut args = vec!["preview", s(&scene), "--out", s(&from_scene)];
    args.extend(common);
    ok(&args);
    let mut args = vec!["preview", s(cache()), "--out", s(&from_cache)];
    args.extend(common);
    ok(&args);
    let bytes = std::fs::read(&from_scene).expect("png");
    assert!(
        bytes == std::fs::read(&from_cache).expect("png"),
        "simulating in memory and reading the cache must draw the same picture"
    );
    let img = image::load_from_memory(&bytes).expect("decode").to_rgba8();
    // 4 × (160 + 4 gap) + 4, 3 × (120 + 4) + 4.
    assert_eq!(img.dimensions(), (660, 376));
    let frames = evenly_spaced(1, 145, 12);
    let camera = Camera::fit(
        View::Front,
        bounds_of(&frames),
        160.0 / 120.0,
        DEFAULT_MARGIN,
    );
    // Frame 1 (the ball), frame 53 (spread by the wind) and frame 80 (back on target).
    for (cell, frame) in [(0u32, 1u32), (4, 53), (6, 80)] {
        assert_eq!(frames[cell as usize], frame);
        let origin = (4 + (cell % 4) * 164, 4 + (cell / 4) * 124);
        check_cell(&img, origin, (160, 120), &camera, frame);
    }
    // Frame numbers are drawn in each cell's bottom-left corner: light pixels there.
    let label_lit = (116 - 20..120)
        .flat_map(|y| (4..40).map(move |x| (x, y)))
        .filter(|&(x, y)| rgb(&img, 4 + x, 4 + y)[1] > 150)
        .count();
    assert!(label_lit >= 6, "{label_lit} label pixels");
    // Nothing else was left in the folder.
    let names: Vec<String> = std::fs::read_dir(tmp.path())
        .expect("ls")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
}

#[test]
fn gif_of_a_frame_range_has_every_frame_at_the_scene_rate() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("drift.gif");
    ok(&[
        "preview",
        s(&sample()),
        "--out",
        s(&out),
        "--frames",
        "1..20",
        "--size",
        "240x180",
        "--no-grid",
        "--quiet",
    ]);
    let file = std::fs::File::open(&out).expect("gif");
    let decoder =
        image::codecs::gif::GifDecoder::new(std::io::BufReader::new(file)).expect("decoder");
    let frames = decoder.into_frames().collect_frames().expect("frames");
    assert_eq!(frames.len(), 20);
    let total_ms: u32 = frames
        .iter()
        .map(|f| {
            let (n, d) = f.delay().numer_denom_ms();
            n / d
        })
        .sum();
    // 20 frames at 24 fps in whole hundredths: round(2000 / 24) = 83.
    assert_eq!(total_ms, 830);
    let range: Vec<u32> = (1..=20).collect();
    let camera = Camera::fit(
        View::Front,
        bounds_of(&range),
        240.0 / 180.0,
        DEFAULT_MARGIN,
    );
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(f.buffer().dimensions(), (240, 180));
        // The top-right corner is always clear of the smoke: exactly the background.
        assert_eq!(rgb(f.buffer(), 239, 0), BG, "frame {}", i + 1);
    }
    for frame in [1u32, 10, 20] {
        check_cell(
            frames[frame as usize - 1].buffer(),
            (0, 0),
            (240, 180),
            &camera,
            frame,
        );
    }
}

#[test]
fn one_frame_in_each_view_and_a_point_file() {
    let tmp = tempfile::tempdir().expect("tempdir");
    for view in ["front", "side", "top", "persp"] {
        let out = tmp.path().join(format!("{view}.png"));
        ok(&[
            "preview",
            s(cache()),
            "--out",
            s(&out),
            "--frame",
            "73",
            "--view",
            view,
            "--size",
            "200x150",
            "--no-grid",
            "-q",
        ]);
        let img = image::open(&out).expect("png").to_rgba8();
        assert_eq!(img.dimensions(), (200, 150));
        let lit = img.pixels().filter(|p| [p[0], p[1], p[2]] != BG).count();
        assert!(lit > 300, "{view}: {lit} pixels differ from the background");
    }
    // A point file: four points in a row along x, drawn white-blue on black.
    let ply = tmp.path().join("row.ply");
    std::fs::write(
        &ply,
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n1 0 0\n2 0 0\n3 0 0\n",
    )
    .expect("write ply");
    let out = tmp.path().join("row.png");
    ok(&[
        "preview",
        s(&ply),
        "--out",
        s(&out),
        "--background",
        "0,0,0",
        "--no-grid",
        "-q",
    ]);
    let img = image::open(&out).expect("png").to_rgba8();
    assert_eq!(img.dimensions(), (800, 600));
    let b = Bounds {
        min: wisp_core::Vec3::ZERO,
        max: wisp_core::Vec3::new(3.0, 0.0, 0.0),
    };
    let camera = Camera::fit(View::Front, b, 800.0 / 600.0, DEFAULT_MARGIN);
    for x in 0..4 {
        let p = camera
            .project(wisp_core::Vec3::new(x as f32, 0.0, 0.0), 800, 600)
            .expect("visible");
        assert_ne!(rgb(&img, p.x as u32, p.y as u32), [0, 0, 0], "point {x}");
    }
    assert_eq!(rgb(&img, 400, 100), [0, 0, 0]);
}

#[test]
fn targets_and_meshes_are_sampled_as_they_fill() {
    let tmp = tempfile::tempdir().expect("tempdir");
    // A flat "I" from `wisp text`: an area target, solid in its middle.
    let target = tmp.path().join("i.glb");
    ok(&["text", "I", "--size", "1", "--out", s(&target)]);
    let out = tmp.path().join("i.png");
    ok(&[
        "preview",
        s(&target),
        "--out",
        s(&out),
        "--size",
        "200x200",
        "--no-grid",
        "-q",
    ]);
    let img = image::open(&out).expect("png").to_rgba8();
    assert_ne!(rgb(&img, 100, 100), BG, "the middle of the I");
    assert_eq!(rgb(&img, 2, 100), BG, "left of the I");
    let lit = img.pixels().filter(|p| [p[0], p[1], p[2]] != BG).count();
    // A tall thin bar: lit, but far from filling a square picture.
    assert!(lit > 2000 && lit < 200 * 200 / 2, "{lit}");
    // A plain mesh: its surface, from the sample assets.
    let out = tmp.path().join("torus.png");
    let torus = root().join("samples/assets/torus.obj");
    ok(&[
        "preview",
        s(&torus),
        "--out",
        s(&out),
        "--view",
        "persp",
        "--size",
        "160x120",
        "-q",
    ]);
    assert_eq!(
        image::open(&out).expect("png").to_rgba8().dimensions(),
        (160, 120)
    );
}

/// Exit 2, and stderr mentions every fragment; returns stderr.
fn rejected(args: &[&str], fragments: &[&str]) -> String {
    let o = wisp(args);
    assert_eq!(
        o.status.code(),
        Some(2),
        "wisp {args:?} should be a user error"
    );
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    for f in fragments {
        assert!(err.contains(f), "{err:?} should mention {f:?}");
    }
    err
}

/// A user error found by preview itself: exit 2 and one line.
fn fails(args: &[&str], fragments: &[&str]) {
    let err = rejected(args, fragments);
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(err.starts_with("wisp: "), "{err}");
}

/// Errors in the options, found by preview (one line) or by clap (with its
/// hint line); `out` and `gif` are outputs in the test's folder `dir`.
fn option_errors(dir: &Path, out: &Path, gif: &Path) {
    let c = s(cache());
    fails(
        &["preview", "/nowhere/cache", "--out", s(out)],
        &["/nowhere/cache", "no such file"],
    );
    fails(
        &["preview", c, "--out", s(&dir.join("x.jpg"))],
        &["x.jpg", ".png or .gif"],
    );
    fails(
        &["preview", c, "--out", s(out), "--frame", "999"],
        &["--frame 999", "1..145"],
    );
    fails(
        &["preview", c, "--out", s(out), "--frames", "100..200"],
        &["100..200", "1..145"],
    );
    fails(
        &["preview", c, "--out", s(gif), "--sheet", "4"],
        &["--sheet", ".png"],
    );
    // Argument errors come from clap (with its hint line), still exit 2.
    rejected(
        &["preview", c, "--out", s(out), "--size", "10x10"],
        &["--size", "WxH"],
    );
    rejected(
        &["preview", c, "--out", s(out), "--view", "iso"],
        &["iso", "persp"],
    );
    rejected(
        &["preview", c, "--out", s(out), "--background", "1,2"],
        &["R,G,B"],
    );
    rejected(
        &[
            "preview",
            c,
            "--out",
            s(out),
            "--frame",
            "3",
            "--frames",
            "1..4",
        ],
        &["--frame"],
    );
}

/// Inputs preview cannot use: an output folder that does not exist, a
/// folder or file that is not a cache, a point file without a camera
/// frame, and a scene with an error.
fn input_errors(dir: &Path, out: &Path) {
    let c = s(cache());
    fails(
        &["preview", c, "--out", s(&dir.join("no/such/dir/x.png"))],
        &["no/such/dir/x.png"],
    );
    let folder = dir.join("plain");
    std::fs::create_dir(&folder).expect("mkdir");
    fails(
        &["preview", s(&folder), "--out", s(out)],
        &["plain", "not a wisp cache"],
    );
    let txt = dir.join("notes.txt");
    std::fs::write(&txt, "hello").expect("write");
    fails(
        &["preview", s(&txt), "--out", s(out)],
        &["notes.txt", "expected a cache directory"],
    );
    let ply = dir.join("p.ply");
    std::fs::write(&ply, "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n").expect("write");
    fails(
        &["preview", s(&ply), "--out", s(out), "--frame", "1"],
        &["point file"],
    );
    fails(
        &[
            "preview",
            s(&root().join("tests/bad_scenes/misspelled_fps.json")),
            "--out",
            s(out),
        ],
        &["misspelled_fps.json", "fsp"],
    );
}

/// A damaged cache fails part-way through a GIF (written to `gif`).
fn damaged_cache_fails_mid_gif(dir: &Path, gif: &Path) {
    let damaged = dir.join("damaged");
    std::fs::create_dir(&damaged).expect("mkdir");
    for e in std::fs::read_dir(cache()).expect("ls") {
        let e = e.expect("entry");
        std::fs::copy(e.path(), damaged.join(e.file_name())).expect("copy");
    }
    std::fs::write(damaged.join("frame_0010.glb"), b"glTF truncated").expect("damage");
    fails(
        &["preview", s(&damaged), "--out", s(gif), "--frames", "1..12"],
        &["frame_0010.glb"],
    );
}

/// No picture or temporary picture file is left in `dir`.
fn assert_no_pictures_left(dir: &Path) {
    let left: Vec<String> = std::fs::read_dir(dir)
        .expect("ls")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".png") || n.contains(".gif"))
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn user_errors_exit_2_with_one_line_and_leave_nothing() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("x.png");
    let gif = tmp.path().join("x.gif");
    option_errors(tmp.path(), &out, &gif);
    input_errors(tmp.path(), &out);
    // A damaged cache fails part-way through a GIF: no output, no temp file.
    damaged_cache_fails_mid_gif(tmp.path(), &gif);
    assert_no_pictures_left(tmp.path());
}
