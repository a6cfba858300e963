//! `wisp render` with the real renderers: POV-Ray and Blender (Cycles, CPU).
//! Both are installed by the test command (scripts/test.sh).

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn wisp(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_wisp"))
        .args(args)
        .output()
        .expect("run wisp")
}

/// A cache of the sample with glb and POV-Ray frames.
fn cache(tmp: &Path) -> PathBuf {
    let out = tmp.join("drift");
    let scene = root().join("samples/drift_and_return.json");
    let o = wisp(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--format",
        "glb,pov",
        "-q",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}

/// Fraction of pixels that differ from the corner (background) colour.
fn coverage(png: &Path) -> (f64, f64) {
    let img = image::open(png)
        .unwrap_or_else(|e| panic!("{}: {e}", png.display()))
        .to_rgb8();
    let bg = *img.get_pixel(0, 0);
    let differs = |p: &image::Rgb<u8>| p.0.iter().zip(bg.0).any(|(a, b)| a.abs_diff(b) > 12);
    let all =
        img.pixels().filter(|p| differs(p)).count() as f64 / (img.width() * img.height()) as f64;
    // A border strip far from the centred particles must be background.
    let (w, h) = img.dimensions();
    let border = (0..w)
        .flat_map(|x| [(x, 0), (x, h - 1)])
        .filter(|&(x, y)| differs(img.get_pixel(x, y)))
        .count() as f64
        / (2 * w) as f64;
    (all, border)
}

#[test]
fn povray_renders_the_landing_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = cache(tmp.path());
    let out = tmp.path().join("pov");
    let o = wisp(&[
        "render",
        dir.to_str().unwrap(),
        "--engine",
        "povray",
        "--frames",
        "73",
        "--size",
        "160x90",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (all, border) = coverage(&out.join("frame_0073.png"));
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
fn blender_renders_the_landing_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = cache(tmp.path());
    let out = tmp.path().join("cycles");
    let o = wisp(&[
        "render",
        dir.to_str().unwrap(),
        "--engine",
        "blender",
        "--frames",
        "73",
        "--size",
        "160x90",
        "--samples",
        "4",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (all, border) = coverage(&out.join("frame_0073.png"));
    // 8 mm particles at this size are a few pixels each: the ball covers less.
    assert!(all > 0.004 && all < 0.6, "particle coverage {all}");
    assert!(border < 0.01, "border not background: {border}");
}

#[test]
fn render_refuses_bad_requests() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = cache(tmp.path());
    let d = dir.to_str().unwrap();
    for (args, fragment) in [
        (vec!["render", d, "--frames", "500"], "holds frames 1..145"),
        (vec!["render", "/nonexistent/cache"], "/nonexistent/cache"),
        (vec!["render", d, "--size", "0x10"], "size"),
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
