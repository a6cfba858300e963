//! `wisp render` with the real renderers: POV-Ray and Blender (Cycles, CPU).
//! Both are installed by the test command (scripts/test.sh). Pictures are
//! measured: where the particles are, how wide they appear against their
//! width in the world (one camera for the call), whether letters of smoke
//! stay apart.
#![allow(clippy::unwrap_used)]

use crate::common;

use common::{run_args, s, sample, wisp, wisp_command};
use std::path::{Path, PathBuf};

/// A cache of `samples/NAME.json` in the given formats.
fn sample_cache(tmp: &Path, name: &str, formats: &str) -> PathBuf {
    let out = tmp.join(name);
    let scene = sample(name);
    let o = wisp(&run_args(&scene, &out, &["--format", formats, "-q"]));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}

/// The frame where [`ball_to_word`] has formed its word.
const FORMED: u32 = 10;

/// A cache whose first frame is a 1 m ball of `count` particles and whose
/// keyframe forms "WORD" (about 2.6 m wide) at frame [`FORMED`], the last.
fn ball_to_word(tmp: &Path, count: u32) -> PathBuf {
    let scene = tmp.join(format!("ball_to_word_{count}.json"));
    let radius = 0.5 * (3000.0 / count as f32).sqrt() * 0.016;
    std::fs::write(
        &scene,
        format!(
            r#"{{ "wisp": 1, "seed": 7, "fps": 24, "substeps": 2, "frames": {FORMED},
  "groups": [ {{ "name": "p", "count": {count},
      "emit": {{ "sphere": {{ "center": [0, 1, 0], "radius": 0.5 }} }},
      "color": [0.9, 0.8, 0.5, 1.0], "radius": {radius} }} ],
  "keyframes": [ {{ "boundary": {{ "group": "p", "start": 0.0, "end": 0.375,
      "shape": {{ "text": {{ "text": "WORD", "size": 0.6, "center": [0, 1, 0] }} }} }} }} ],
  "output": {{ "formats": ["glb"] }} }}"#
        ),
    )
    .unwrap();
    let out = tmp.join(format!("ball_to_word_{count}"));
    let o = wisp(&run_args(&scene, &out, &["-q"]));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}

/// `wisp render DIR --engine ENGINE --frames FRAMES --size SIZE --out OUT EXTRA...`,
/// required to succeed.
fn render(dir: &Path, out: &Path, engine: &str, frames: &str, size: &str, extra: &[&str]) {
    let mut args = vec![
        "render",
        s(dir),
        "--engine",
        engine,
        "--frames",
        frames,
        "--size",
        size,
        "--out",
        s(out),
    ];
    args.extend_from_slice(extra);
    let o = wisp(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn picture(out: &Path, frame: u32) -> image::RgbImage {
    let png = out.join(format!("frame_{frame:04}.png"));
    image::open(&png)
        .unwrap_or_else(|e| panic!("{}: {e}", png.display()))
        .to_rgb8()
}

/// Render one frame and return the picture.
fn render_frame(
    dir: &Path,
    out: &Path,
    engine: &str,
    frame: u32,
    size: &str,
    extra: &[&str],
) -> image::RgbImage {
    render(dir, out, engine, &frame.to_string(), size, extra);
    picture(out, frame)
}

fn differs(p: &image::Rgb<u8>, bg: image::Rgb<u8>) -> bool {
    p.0.iter().zip(bg.0).any(|(a, b)| a.abs_diff(b) > 12)
}

/// (fraction of pixels that differ from the corner pixel, the same over the top and bottom rows).
fn coverage(img: &image::RgbImage) -> (f64, f64) {
    let bg = *img.get_pixel(0, 0);
    let all = img.pixels().filter(|p| differs(p, bg)).count() as f64
        / (img.width() * img.height()) as f64;
    let (w, h) = img.dimensions();
    let border = (0..w)
        .flat_map(|x| [(x, 0), (x, h - 1)])
        .filter(|&(x, y)| differs(img.get_pixel(x, y), bg))
        .count() as f64
        / (2 * w) as f64;
    (all, border)
}

/// The box (x0, x1, y0, y1) of the pixels that differ from the corner's.
fn drawn_box(img: &image::RgbImage) -> (u32, u32, u32, u32) {
    let bg = *img.get_pixel(0, 0);
    let mut b = (u32::MAX, 0, u32::MAX, 0);
    for (x, y, p) in img.enumerate_pixels() {
        if differs(p, bg) {
            b = (b.0.min(x), b.1.max(x), b.2.min(y), b.3.max(y));
        }
    }
    assert!(b.0 <= b.1, "nothing drawn");
    b
}

/// Width in metres of frame `frame`'s particles (manifest bounds) plus
/// their diameter.
fn world_width(dir: &Path, frame: u32, radius: f32) -> f32 {
    let m = wisp_export::read_manifest(dir).unwrap();
    let b = m.frames[frame as usize - 1].bounds.unwrap();
    b.max[0] - b.min[0] + 2.0 * radius
}

/// Mean colour of the pixels that differ from the background.
fn mean_particle_colour(img: &image::RgbImage) -> [f64; 3] {
    let bg = *img.get_pixel(0, 0);
    let mut sum = [0.0f64; 3];
    let mut n = 0.0;
    for p in img.pixels().filter(|p| differs(p, bg)) {
        for (s, c) in sum.iter_mut().zip(p.0) {
            *s += c as f64;
        }
        n += 1.0;
    }
    assert!(n > 0.0, "no particle pixels");
    sum.map(|s| s / n)
}

/// One camera per call: rendered with default options, the ball of frame 1
/// and the word of the formed frame have the same scale (pixels per metre)
/// within 15 %, the word spans at least half the picture, and the ball is
/// round (the camera follows --size). The frames come from different calls.
fn check_one_camera(engine: &str, extra: &[&str]) {
    let tmp = tempfile::tempdir().unwrap();
    let dir = ball_to_word(tmp.path(), 3000);
    let out = tmp.path().join("r");
    let r = 0.016 * 0.5;
    render(&dir, &out, engine, "1", "320x180", extra);
    render(
        &dir,
        &out,
        engine,
        &format!("{}..{FORMED}", FORMED - 1),
        "320x180",
        extra,
    );
    let ball = drawn_box(&picture(&out, 1));
    let word = drawn_box(&picture(&out, FORMED));
    let ball_px = (ball.1 - ball.0 + 1) as f32;
    let word_px = (word.1 - word.0 + 1) as f32;
    assert!(
        word_px >= 160.0,
        "{engine}: the word spans {word_px} of 320 px"
    );
    let scale_ball = ball_px / world_width(&dir, 1, r);
    let scale_word = word_px / world_width(&dir, FORMED, r);
    let ratio = scale_ball / scale_word;
    assert!(
        (0.85..=1.15).contains(&ratio),
        "{engine}: {scale_ball} px/m for the ball, {scale_word} for the word"
    );
    let round = ball_px / (ball.3 - ball.2 + 1) as f32;
    assert!(
        (0.93..=1.07).contains(&round),
        "{engine}: the ball is {ball:?}"
    );
}

#[test]
fn povray_sees_the_ball_and_the_word_through_one_camera() {
    check_one_camera("povray", &[]);
}

#[test]
fn blender_sees_the_ball_and_the_word_through_one_camera() {
    check_one_camera("blender", &["--samples", "4"]);
}

/// A frame rendered alone and inside a range is the same picture: identical
/// with POV-Ray, within Cycles' noise with Blender.
#[test]
fn a_frame_renders_the_same_alone_or_in_a_range() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = ball_to_word(tmp.path(), 3000);
    for (engine, extra, tolerance) in [
        ("povray", vec!["--look", "smoke"], 0.0),
        ("povray", vec!["--look", "sand"], 0.0),
        ("blender", vec!["--samples", "8"], 3.0),
    ] {
        let alone = tmp.path().join(format!("alone_{engine}"));
        let range = tmp.path().join(format!("range_{engine}"));
        render(&dir, &alone, engine, "8", "160x90", &extra);
        render(&dir, &range, engine, "1..8", "160x90", &extra);
        let (a, b) = (picture(&alone, 8), picture(&range, 8));
        let mean = a
            .as_raw()
            .iter()
            .zip(b.as_raw())
            .map(|(x, y)| f64::from(x.abs_diff(*y)))
            .sum::<f64>()
            / a.as_raw().len() as f64;
        assert!(
            mean <= tolerance,
            "{engine} {extra:?}: mean difference {mean}"
        );
        assert!(coverage(&a).0 > 0.02, "{engine}: nothing drawn");
    }
}

/// Columns of the word's band holding no smoke, as runs: the gaps between letters.
fn letter_gaps(img: &image::RgbImage) -> Vec<u32> {
    let bg = *img.get_pixel(0, 0);
    let (x0, x1, y0, y1) = drawn_box(img);
    let mut gaps = Vec::new();
    let mut run = 0;
    for x in x0..=x1 {
        let empty = (y0..=y1).all(|y| !differs(img.get_pixel(x, y), bg));
        if empty {
            run += 1;
        } else if run > 0 {
            gaps.push(run);
            run = 0;
        }
    }
    gaps
}

/// Smoke normalised by particle count: the four letters of "WORD" stay
/// apart (three gaps of clear columns) for 6 000 and for 200 000 particles,
/// in both engines.
#[test]
fn smoke_letters_stay_apart_for_any_particle_count() {
    let tmp = tempfile::tempdir().unwrap();
    for count in [6000, 200_000] {
        let dir = ball_to_word(tmp.path(), count);
        for (engine, extra) in [
            ("povray", vec!["--look", "smoke"]),
            ("blender", vec!["--look", "smoke", "--samples", "8"]),
        ] {
            let out = tmp.path().join(format!("{engine}_{count}"));
            let img = render_frame(&dir, &out, engine, FORMED, "480x270", &extra);
            let gaps = letter_gaps(&img);
            assert!(
                gaps.len() >= 3,
                "{engine}, {count} particles: gaps {gaps:?} between the letters"
            );
            let (all, border) = coverage(&img);
            assert!(all > 0.05, "{engine}, {count}: smoke covers {all}");
            assert!(border < 0.01, "{engine}, {count}: border {border}");
        }
    }
}

/// `--camera-from` a .blend made by Blender: the picture is seen from its
/// camera (every particle lit where that camera projects it).
#[test]
fn blender_renders_through_a_camera_from_a_blend_file() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = ball_to_word(tmp.path(), 3000);
    let blend = tmp.path().join("shot.blend");
    // Blender space is +Z up: wisp (x, y, z) is Blender (x, -z, y). The
    // camera stands right of and above the word and looks at its "D".
    let (eye, at) = (
        wisp_core::Vec3::new(2.5, 1.8, 3.0),
        wisp_core::Vec3::new(0.9, 1.0, 0.0),
    );
    let script = format!(
        "import bpy, math\n\
         from mathutils import Vector\n\
         bpy.ops.wm.read_factory_settings(use_empty=True)\n\
         for name, loc in (('Other', (0, -9, 0)), ('ShotCam', ({}, {}, {}))):\n\
         \x20   d = bpy.data.cameras.new(name); d.lens_unit = 'FOV'; d.sensor_fit = 'HORIZONTAL'\n\
         \x20   d.angle = math.radians(30.0)\n\
         \x20   o = bpy.data.objects.new(name, d); o.location = loc\n\
         \x20   o.rotation_euler = (Vector(({}, {}, {})) - o.location).to_track_quat('-Z', 'Y').to_euler()\n\
         \x20   bpy.context.scene.collection.objects.link(o)\n\
         bpy.ops.wm.save_as_mainfile(filepath={:?})\n",
        eye.x, -eye.z, eye.y, at.x, -at.z, at.y, s(&blend)
    );
    let made = std::process::Command::new("blender")
        .args([
            "-b",
            "--factory-startup",
            "--python-exit-code",
            "1",
            "--python-expr",
            &script,
        ])
        .output()
        .unwrap();
    assert!(
        made.status.success(),
        "{}",
        String::from_utf8_lossy(&made.stderr)
    );
    let out = tmp.path().join("cam");
    let from = format!("{}:ShotCam", s(&blend));
    let img = render_frame(
        &dir,
        &out,
        "blender",
        FORMED,
        "240x160",
        &["--samples", "4", "--camera-from", &from],
    );
    let camera = wisp_export::pov::Camera {
        eye,
        look_at: at,
        fov_degrees: 30.0,
    };
    let frame = wisp_export::read_glb_frame(
        &wisp_export::read_manifest(&dir)
            .unwrap()
            .frame_path(&dir, "glb", FORMED)
            .unwrap(),
    )
    .unwrap();
    let bg = *img.get_pixel(0, 0);
    let (mut seen, mut lit) = (0, 0);
    for &p in &frame.positions {
        let Some((x, y)) = camera.project(p, 240, 160) else {
            continue;
        };
        if (2.0..238.0).contains(&x) && (2.0..158.0).contains(&y) {
            seen += 1;
            lit += usize::from(differs(img.get_pixel(x as u32, y as u32), bg));
        }
    }
    assert!(seen > 300, "only {seen} particles in view");
    assert!(
        lit * 10 >= seen * 8,
        "{lit} of {seen} particles lit where the .blend camera sees them"
    );
    // Two cameras in the file: which one must be said.
    let o = wisp(&[
        "render",
        s(&dir),
        "--engine",
        "blender",
        "--frames",
        "1",
        "--camera-from",
        s(&blend),
    ]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("2 cameras"));
}

/// A venv's Python first on PATH (numpy-less, as most artists' machines
/// have one) does not leak into Blender's Python.
#[test]
fn blender_renders_with_a_foreign_python_first_on_path() {
    let tmp = tempfile::tempdir().unwrap();
    let venv = tmp.path().join("venv");
    let made = std::process::Command::new("python3")
        .args(["-m", "venv", "--without-pip", s(&venv)])
        .output()
        .unwrap();
    assert!(
        made.status.success(),
        "{}",
        String::from_utf8_lossy(&made.stderr)
    );
    let dir = ball_to_word(tmp.path(), 3000);
    let path = format!(
        "{}:{}",
        venv.join("bin").display(),
        std::env::var("PATH").unwrap()
    );
    let out = tmp.path().join("r");
    let o = wisp_command(&[
        "render",
        s(&dir),
        "--engine",
        "blender",
        "--frames",
        "1",
        "--size",
        "96x54",
        "--samples",
        "2",
        "--out",
        s(&out),
    ])
    .env("PATH", &path)
    .env("VIRTUAL_ENV", &venv)
    .env("PYTHONHOME", &venv)
    .output()
    .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(coverage(&picture(&out, 1)).0 > 0.01);
    // A failed render says Python's own error line, not only Blender's last.
    let python = venv.join("bin/python3");
    let o = wisp(&[
        "render",
        s(&dir),
        "--engine",
        "blender",
        "--frames",
        "1",
        "--blender",
        s(&python),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("ModuleNotFoundError: No module named 'bpy'"),
        "{err}"
    );
}

#[test]
fn povray_renders_a_glb_cache_a_pov_cache_and_a_floor() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = sample_cache(tmp.path(), "drift_and_return", "glb");
    let img = render_frame(&dir, &tmp.path().join("glb"), "povray", 73, "160x90", &[]);
    // The run has a floor: the ground fills the background, and the ball's
    // shadow on it is darker than the ground.
    let ground = *img.get_pixel(0, 0);
    let lighter = img
        .pixels()
        .filter(|p| p.0.iter().zip(ground.0).all(|(a, b)| *a > b + 12))
        .count();
    let shadow = img
        .pixels()
        .filter(|p| p.0.iter().zip(ground.0).all(|(a, b)| *a + 8 < b))
        .count();
    let n = (img.width() * img.height()) as usize;
    assert!(
        lighter * 20 > n && lighter * 2 < n,
        "particles cover {lighter} of {n} px"
    );
    assert!(shadow * 200 > n, "shadow {shadow} px");
    assert!(
        (0..160).all(|x| !differs(img.get_pixel(x, 0), ground)),
        "the top row is ground"
    );
    // A cache holding only POV-Ray frames renders from its own includes,
    // the same picture as from glb frames, and leaves nothing behind in the
    // cache folder.
    let pov = sample_cache(tmp.path(), "letter_s", "pov");
    let glb = tmp.path().join("letter_s_glb");
    let o = wisp(&run_args(
        &sample("letter_s"),
        &glb,
        &["--format", "glb", "-q"],
    ));
    assert!(o.status.success());
    let a = render_frame(&pov, &tmp.path().join("s"), "povray", 73, "160x120", &[]);
    let b = render_frame(&glb, &tmp.path().join("g"), "povray", 73, "160x120", &[]);
    let mean = a
        .as_raw()
        .iter()
        .zip(b.as_raw())
        .map(|(x, y)| f64::from(x.abs_diff(*y)))
        .sum::<f64>()
        / a.as_raw().len() as f64;
    assert!(mean < 1.0, "pov and glb frames render {mean} apart");
    assert!(coverage(&a).0 > 0.05);
    assert!(std::fs::read_dir(&pov).unwrap().all(|e| !e
        .unwrap()
        .file_name()
        .to_string_lossy()
        .starts_with(".wisp_render")));
}

/// `--motion-blur` smears moving particles along their velocity: POV-Ray
/// draws streaks, Cycles blurs by the points' velocity attribute.
#[test]
fn motion_blur_streaks_moving_particles() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = ball_to_word(tmp.path(), 3000);
    // Frame 5 is mid-flight: the particles move about 3 m/s.
    for (engine, gain) in [("povray", 1.15), ("blender", 1.08)] {
        let extra = ["--samples", "4"];
        let still = render_frame(
            &dir,
            &tmp.path().join(format!("still_{engine}")),
            engine,
            5,
            "320x180",
            &extra,
        );
        let blur = [&extra[..], &["--motion-blur", "1"]].concat();
        let blurred = render_frame(
            &dir,
            &tmp.path().join(format!("blur_{engine}")),
            engine,
            5,
            "320x180",
            &blur,
        );
        let (a, b) = (coverage(&still).0, coverage(&blurred).0);
        assert!(
            b > a * gain,
            "{engine}: blurred particles cover {b}, still ones {a}"
        );
    }
}

#[test]
fn blender_renders_howdy_and_the_image_morph_colours() {
    let tmp = tempfile::tempdir().unwrap();
    let h = sample_cache(tmp.path(), "howdy", "glb");
    let (all, border) = coverage(&render_frame(
        &h,
        &tmp.path().join("h"),
        "blender",
        61,
        "320x160",
        &["--samples", "8"],
    ));
    // The camera frames the formed word, whatever the turbulence does later.
    assert!(all > 0.03 && all < 0.6, "howdy coverage {all}");
    assert!(border < 0.01, "border not background: {border}");
    // The image morph starts with sun.png's warm colours and ends in ocean.png's blues.
    let m = sample_cache(tmp.path(), "image_morph", "glb");
    let out = tmp.path().join("m");
    let first = mean_particle_colour(&render_frame(
        &m,
        &out,
        "blender",
        1,
        "240x240",
        &["--samples", "8"],
    ));
    let last = mean_particle_colour(&render_frame(
        &m,
        &out,
        "blender",
        121,
        "240x240",
        &["--samples", "8"],
    ));
    assert!(
        first[0] > first[2] + 20.0,
        "sun colours should be warm: {first:?}"
    );
    assert!(
        last[2] > last[0] + 20.0,
        "ocean colours should be blue: {last:?}"
    );
}

#[test]
fn render_refuses_bad_requests() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = sample_cache(tmp.path(), "drift_and_return", "pc2");
    let d = dir.to_str().unwrap();
    for (args, fragment) in [
        (vec!["render", d, "--frames", "500"], "holds frames 1..145"),
        (vec!["render", "/nonexistent/cache"], "/nonexistent/cache"),
        (vec!["render", d, "--size", "0x10"], "size"),
        (vec!["render", d, "--engine", "povray"], "--format glb"),
        (
            vec!["render", d, "--camera", "frame:999"],
            "--camera frame:999",
        ),
        (
            vec!["render", d, "--eye", "0,1,0", "--look-at", "0,1,0"],
            "--eye",
        ),
        (vec!["render", d, "--motion-blur", "0"], "--motion-blur"),
        (
            vec!["render", d, "--camera-from", "x.blend"],
            "--camera-from",
        ),
        (
            vec![
                "render",
                d,
                "--engine",
                "blender",
                "--camera-from",
                "/no/x.blend",
            ],
            "not a file",
        ),
    ] {
        let o = wisp(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(fragment), "{args:?}: {err}");
    }
    // Missing renderers name the script that installs them.
    let glb = sample_cache(tmp.path(), "letter_s", "glb");
    for (engine, script) in [
        ("povray", "install-test-tools.sh"),
        ("blender", "blender/install.sh"),
    ] {
        let o = wisp_command(&["render", s(&glb), "--engine", engine, "--frames", "1"])
            .env("PATH", "/nonexistent")
            .env_remove("WISP_BLENDER")
            .env("WISP_TOOLS", "/nonexistent")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{engine}: {err}");
        assert!(err.contains(script), "{engine}: {err}");
    }
}
