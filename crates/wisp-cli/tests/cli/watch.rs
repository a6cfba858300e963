//! `wisp watch` (issue 20): a scene simulated in the process and again on
//! every edit of it or of a file it references, served through `wisp
//! view`'s server: generations, the located error of an invalid edit over
//! the last good frames, `--fraction`, a clean stop, and the page in a real
//! browser.
#![allow(clippy::unwrap_used)]

use crate::common::{ok, s, wisp};
use crate::view::{browse_while, json, lit_pixels, Viewer};
use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::path::Path;
use std::time::{Duration, Instant};

/// 2000 particles pulled onto the points of `target.ply` over frames 7–19.
const SCENE: &str = r#"{"wisp": 1, "seed": 3, "fps": 24, "substeps": 2, "frames": 24,
 "groups": [{"name": "dust", "count": 2000, "emit": {"sphere": {"center": [0, 1, 0], "radius": 0.4}},
   "velocity_jitter": 0.5, "color": [0.9, 0.5, 0.2, 1.0], "radius": 0.01}],
 "forces": [{"gravity": {}}],
 "keyframes": [{"position": {"group": "dust", "start": 0.25, "end": 0.75, "target": {"points": "target.ply"}}}],
 "output": {"formats": ["glb"]}}"#;

/// An ASCII PLY of a 10 × 10 grid of points at height `y`.
fn target_ply(y: f32) -> String {
    let mut text = "ply\nformat ascii 1.0\nelement vertex 100\nproperty float x\n\
                    property float y\nproperty float z\nend_header\n"
        .to_string();
    for i in 0..100 {
        let (x, z) = ((i % 10) as f32 * 0.1 - 0.45, (i / 10) as f32 * 0.1 - 0.45);
        text.push_str(&format!("{x} {y} {z}\n"));
    }
    text
}

/// The scene and its target in `dir`; returns the scene's path.
fn scene_in(dir: &Path) -> std::path::PathBuf {
    std::fs::write(dir.join("target.ply"), target_ply(1.5)).unwrap();
    let scene = dir.join("dust.json");
    std::fs::write(&scene, SCENE).unwrap();
    scene
}

/// Writes `text` to `path` by a rename over it, as many editors save.
fn save(path: &Path, text: &str) {
    let temp = path.with_extension("swp");
    std::fs::write(&temp, text).unwrap();
    std::fs::rename(&temp, path).unwrap();
}

fn status(v: &Viewer) -> serde_json::Value {
    let (code, body) = v.get("/api/status");
    assert_eq!(code, 200);
    json(&body)
}

/// Polls the status until `done` holds (30 s at most).
fn wait_for(
    v: &Viewer,
    what: &str,
    done: impl Fn(&serde_json::Value) -> bool,
) -> serde_json::Value {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let st = status(v);
        if done(&st) {
            return st;
        }
        assert!(
            Instant::now() < deadline,
            "timed out waiting for {what}: {st}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Waits for generation `g` to be simulated whole.
fn complete(v: &Viewer, g: u64) -> serde_json::Value {
    wait_for(v, &format!("generation {g}"), |st| {
        st["generation"] == g && st["simulated"] == st["frames"] && st["frames"] != 0
    })
}

fn frame(v: &Viewer, n: u32) -> Vec<u8> {
    let (code, body) = v.get(&format!("/api/frame/{n}"));
    assert_eq!(code, 200, "frame {n}");
    body
}

/// What `wisp validate` says of `scene`, without its `wisp: `.
fn validate_error(scene: &Path) -> String {
    let o = wisp(&["validate", s(scene)]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    err.trim().strip_prefix("wisp: ").unwrap().to_string()
}

#[test]
fn watch_re_simulates_on_every_edit_and_keeps_the_last_frames_through_an_invalid_one() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = scene_in(tmp.path());
    let v = Viewer::spawn(&["watch", s(&scene), "--port", "0"]);
    let st = complete(&v, 1);
    assert_eq!(st["frames"], 24);
    assert_eq!(st["error"], serde_json::Value::Null);
    let summary = json(&v.get("/api/cache").1);
    assert_eq!(
        (
            summary["generation"].as_u64(),
            summary["particle_count"].as_u64()
        ),
        (Some(1), Some(2000))
    );
    let k = &summary["keyframes"][0];
    assert_eq!(
        (k["start"].as_u64(), k["end"].as_u64()),
        (Some(7), Some(19))
    );
    let first = frame(&v, 1);
    assert_eq!(v.get("/api/frame/25").0, 404);
    // The cache's own glb encoder: the frames `wisp run` writes, byte for byte.
    let cache = tmp.path().join("cache");
    ok(&["run", s(&scene), "--out", s(&cache), "-q"]);
    for n in [1, 12, 24] {
        let file = std::fs::read(cache.join(format!("frame_{n:04}.glb"))).unwrap();
        assert!(frame(&v, n) == file, "frame {n} differs from the cache's");
    }

    // A new colour: generation 2, other bytes.
    save(
        &scene,
        &SCENE.replace("[0.9, 0.5, 0.2, 1.0]", "[0.2, 0.5, 0.9, 1.0]"),
    );
    complete(&v, 2);
    let second = frame(&v, 1);
    assert_ne!(first, second, "frame 1 of generation 2");

    // Invalid edits: the error `wisp validate` prints, generation 2 still served.
    let broken = [
        SCENE.replace("\"seed\": 3,", "\"seed\": 3,,"),
        SCENE.replace("\"radius\": 0.01}", "\"radius\": 0.01, \"colour\": 1}"),
        SCENE.replace("target.ply", "missing.ply"),
        SCENE.replace("\"end\": 0.75", "\"end\": 0.2"),
    ];
    for text in &broken {
        save(&scene, text);
        let want = validate_error(&scene);
        assert!(want.contains("dust.json"), "{want}");
        let st = wait_for(&v, "the error", |st| st["error"] == want.as_str());
        assert_eq!(st["generation"], 2);
        assert_eq!(frame(&v, 1), second, "the last good frames stay");
    }
    // Fixed: the error clears with generation 3.
    save(&scene, SCENE);
    let st = complete(&v, 3);
    assert_eq!(st["error"], serde_json::Value::Null);
    assert_eq!(frame(&v, 1), first, "the same scene, the same frame");

    // The target file the scene reads: generation 4, frame 24 elsewhere.
    let before = frame(&v, 24);
    std::fs::write(tmp.path().join("target.ply"), target_ply(0.5)).unwrap();
    complete(&v, 4);
    assert_ne!(frame(&v, 24), before, "frame 24 after moving the target");
    assert_eq!(frame(&v, 1), first, "frame 1 does not see the target");

    // Files beside the scene that it does not read start nothing.
    std::fs::write(tmp.path().join("notes.txt"), "x").unwrap();
    std::thread::sleep(Duration::from_millis(600));
    assert_eq!(status(&v)["generation"], 4);
    let (code, err, secs) = v.stop("-INT");
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("wisp watch: stopped"), "{err}");
    assert!(secs < 2.0, "{secs} s to stop");
}

/// The number of points in a glb frame.
fn points(glb: &[u8], dir: &Path) -> usize {
    let path = dir.join("frame.glb");
    std::fs::write(&path, glb).unwrap();
    wisp_export::read_glb_frame(&path).unwrap().positions.len()
}

#[test]
fn watch_fraction_simulates_a_quarter_of_each_group() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = scene_in(tmp.path());
    let v = Viewer::spawn(&["watch", s(&scene), "--port", "0", "--fraction", "0.25"]);
    complete(&v, 1);
    assert_eq!(points(&frame(&v, 1), tmp.path()), 500);
    assert_eq!(json(&v.get("/api/cache").1)["particle_count"], 500);
    drop(v);
    // 3 million particles over 1500 frames, every frame held in memory
    // (over 200 GiB): refused with the way out, before emission.
    let huge = SCENE
        .replace("\"count\": 2000", "\"count\": 3000000")
        .replace("\"frames\": 24", "\"frames\": 1500");
    std::fs::write(&scene, huge).unwrap();
    let v = Viewer::spawn(&["watch", s(&scene), "--port", "0"]);
    let st = wait_for(&v, "the memory error", |st| !st["error"].is_null());
    let err = st["error"].as_str().unwrap();
    assert!(
        err.contains("held in memory") && err.contains("--fraction"),
        "{err}"
    );
    assert_eq!(st["generation"], 0);
    drop(v);
    for bad in ["0", "1.5", "-1", "half"] {
        let arg = format!("--fraction={bad}");
        let o = wisp(&["watch", s(&scene), "--port", "0", &arg]);
        assert_eq!(o.status.code(), Some(2), "--fraction {bad}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("--fraction"), "{err}");
        assert!(o.stdout.is_empty(), "nothing was served");
    }
    let o = wisp(&["watch", s(&tmp.path().join("nope.json")), "--port", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("nope.json"));
}

/// `GET /api/events` after its response head (checked).
fn events(v: &Viewer) -> BufReader<TcpStream> {
    let mut c = TcpStream::connect(("127.0.0.1", v.port)).unwrap();
    c.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    write!(
        c,
        "GET /api/events HTTP/1.1\r\nHost: 127.0.0.1:{}\r\n\r\n",
        v.port
    )
    .unwrap();
    let mut r = BufReader::new(c);
    let mut head = String::new();
    while !head.ends_with("\r\n\r\n") {
        assert_ne!(r.read_line(&mut head).unwrap(), 0, "{head}");
    }
    assert!(head.starts_with("HTTP/1.1 200"), "{head}");
    assert!(head.contains("Content-Type: text/event-stream"), "{head}");
    r
}

/// A long run is interrupted by Ctrl-C within a moment; an edit cancels
/// it and starts the next generation; the server refuses what `wisp view`
/// refuses.
#[test]
fn watch_cancels_a_run_on_an_edit_and_stops_promptly_on_ctrl_c() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = scene_in(tmp.path());
    let long = SCENE
        .replace("\"count\": 2000", "\"count\": 60000")
        .replace("\"frames\": 24", "\"frames\": 2400");
    std::fs::write(&scene, &long).unwrap();
    let v = Viewer::spawn(&["watch", s(&scene), "--port", "0"]);
    wait_for(&v, "frames of generation 1", |st| {
        st["generation"] == 1 && st["simulated"].as_u64() > Some(1)
    });
    let mut stream = events(&v);
    save(&scene, &long.replace("\"seed\": 3", "\"seed\": 4"));
    let st = wait_for(&v, "generation 2", |st| st["generation"] == 2);
    assert_eq!(st["frames"], 2400, "{st}");
    // The event stream told of it too.
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        assert!(Instant::now() < deadline, "no event of generation 2");
        let mut line = String::new();
        stream.read_line(&mut line).unwrap();
        if let Some(data) = line.strip_prefix("data: ") {
            if json(data.as_bytes())["generation"] == 2 {
                break;
            }
        }
    }
    for target in [
        "/../dust.json",
        "/%2e%2e/dust.json",
        "/dust.json",
        "/target.ply",
    ] {
        assert_eq!(v.get(target).0, 404, "{target}");
    }
    assert_eq!(v.get_as("/api/status", "evil.example:80").0, 403);
    let loopback_2 = std::net::SocketAddr::from(([127, 0, 0, 2], v.port));
    assert!(TcpStream::connect_timeout(&loopback_2, Duration::from_secs(2)).is_err());
    let (code, err, secs) = v.stop("-INT");
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("wisp watch: stopped"), "{err}");
    assert!(secs < 2.0, "{secs} s to stop");
}

/// Waits until the file at `path` exists (view-check.js wrote its screenshot).
fn appears(path: &Path) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while !path.exists() {
        assert!(Instant::now() < deadline, "{} never came", path.display());
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// In a real browser: the watch page shows the points, follows an edit
/// that changes the number of particles to generation 2, and shows an
/// invalid edit's error over the picture, with no console error.
#[test]
fn a_real_browser_follows_the_edits_and_shows_the_error_over_the_picture() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = scene_in(tmp.path());
    let v = Viewer::spawn(&["watch", s(&scene), "--port", "0"]);
    complete(&v, 1);
    let shot = |step: &str| tmp.path().join(format!("watch_{step}.png"));
    let broken = SCENE.replace("\"seed\": 3,", "\"seed\": 3,,");
    let report = browse_while(
        &v,
        &tmp.path().join("watch_"),
        &["1", "g2", "error"],
        || {
            appears(&shot("1"));
            save(&scene, &SCENE.replace("\"count\": 2000", "\"count\": 5000"));
            appears(&shot("g2"));
            save(&scene, &broken);
        },
    );
    assert_eq!(report["frames"], serde_json::json!([1, "g2", "error"]));
    assert_eq!(report["banner"], validate_error(&scene).as_str());
    let lit: Vec<usize> = ["1", "g2", "error"]
        .iter()
        .map(|f| lit_pixels(&shot(f)).0)
        .collect();
    eprintln!("lit pixels of frame 1 in generations 1, 2 and with the error: {lit:?}");
    assert!(lit[0] > 1000, "generation 1 shows {} pixels", lit[0]);
    assert!(
        lit[1] > lit[0],
        "5000 particles cover more than 2000: {lit:?}"
    );
    // The banner's red over the picture, which stays.
    let (_, img) = lit_pixels(&shot("error"));
    let red = img.pixels().filter(|p| p.0 == [90, 29, 29]).count();
    assert!(red > 5000, "{red} pixels of the error banner");
    assert!(
        lit[2] > lit[1],
        "the picture stays under the banner: {lit:?}"
    );
}
