//! `wisp render` with the real renderers: POV-Ray and Blender (Cycles, CPU).
//! Both are installed by the test command (scripts/test.sh). Each picture is
//! checked: particle pixels differ from the background where the particles
//! project, and the border far from them is background.
#![allow(clippy::unwrap_used)]

use crate::common;

use common::{run_args, sample, wisp};
use std::path::{Path, PathBuf};

/// A cache of `samples/NAME.json` in the given formats.
fn sample_cache(tmp: &Path, name: &str, formats: &str) -> PathBuf {
    let out = tmp.join(name);
    let scene = sample(name);
    let o = wisp(&run_args(&scene, &out, &["--format", formats, "-q"]));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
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
    let frames = frame.to_string();
    let mut args = vec![
        "render",
        dir.to_str().unwrap(),
        "--engine",
        engine,
        "--frames",
        &frames,
        "--size",
        size,
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let o = wisp(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let png = out.join(format!("frame_{frame:04}.png"));
    image::open(&png)
        .unwrap_or_else(|e| panic!("{}: {e}", png.display()))
        .to_rgb8()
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

#[test]
fn povray_renders_the_landing_frame_and_leaves_the_cache_clean() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = sample_cache(tmp.path(), "drift_and_return", "glb,pov");
    let img = render_frame(&dir, &tmp.path().join("pov"), "povray", 73, "160x90", &[]);
    let (all, border) = coverage(&img);
    assert!(all > 0.01 && all < 0.6, "particle coverage {all}");
    assert!(border < 0.01, "border not background: {border}");
    // Nothing left in the cache folder by POV-Ray's detour.
    assert!(std::fs::read_dir(&dir).unwrap().all(|e| !e
        .unwrap()
        .file_name()
        .to_string_lossy()
        .starts_with(".wisp_render")));
}

#[test]
fn povray_renders_letter_s_as_spheres_and_howdy_as_smoke() {
    let tmp = tempfile::tempdir().unwrap();
    // The S is held from 2.5 s to 3.5 s: frame 73 is t = 3 s.
    let s = sample_cache(tmp.path(), "letter_s", "glb,pov");
    let (all, border) = coverage(&render_frame(
        &s,
        &tmp.path().join("s"),
        "povray",
        73,
        "160x120",
        &[],
    ));
    assert!(all > 0.01 && all < 0.6, "letter S coverage {all}");
    assert!(border < 0.01, "border not background: {border}");
    // "Howdy" is held from 2 s to 3 s: frame 61 is t = 2.5 s, as POV-Ray media.
    let h = sample_cache(tmp.path(), "howdy", "glb,pov-smoke");
    let (all, border) = coverage(&render_frame(
        &h,
        &tmp.path().join("h"),
        "povray",
        61,
        "200x100",
        &["--smoke"],
    ));
    assert!(all > 0.01 && all < 0.7, "smoke coverage {all}");
    assert!(border < 0.02, "border not background: {border}");
}

#[test]
fn blender_renders_the_landing_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = sample_cache(tmp.path(), "drift_and_return", "glb");
    let img = render_frame(
        &dir,
        &tmp.path().join("cycles"),
        "blender",
        73,
        "320x180",
        &["--samples", "8"],
    );
    let (all, border) = coverage(&img);
    // The camera frames the whole run, over which the ball is blown metres
    // apart: at frame 73 it is small, about 1 % of the picture.
    assert!(all > 0.001 && all < 0.6, "particle coverage {all}");
    assert!(border < 0.01, "border not background: {border}");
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
    // The camera frames the whole run, over which turbulence carries the
    // smoke metres away: the formed word covers a few tenths of a per cent
    // (0.3 % with the current noise field), far above a blank picture's 0.
    assert!(all > 0.001 && all < 0.6, "howdy coverage {all}");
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
    let dir = sample_cache(tmp.path(), "drift_and_return", "glb");
    let d = dir.to_str().unwrap();
    for (args, fragment) in [
        (vec!["render", d, "--frames", "500"], "holds frames 1..145"),
        (vec!["render", "/nonexistent/cache"], "/nonexistent/cache"),
        (vec!["render", d, "--size", "0x10"], "size"),
        (vec!["render", d, "--engine", "povray"], "--format pov"),
        (
            vec!["render", d, "--smoke", "--engine", "povray"],
            "--format pov-smoke",
        ),
    ] {
        let o = wisp(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(fragment), "{args:?}: {err}");
    }
}
