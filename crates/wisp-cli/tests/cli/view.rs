//! `wisp view` (issue 20): the HTTP API over a real cache, nothing served
//! outside it or beyond 127.0.0.1, a clean stop on Ctrl-C, the vendored
//! three.js equal to the pinned npm package, and the page in a real browser
//! (Debian's chromium, headless, driven by tools/view-check.js).
#![allow(clippy::unwrap_used)]

use crate::common::{ok, root, s, wisp};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{Ipv4Addr, SocketAddr, TcpStream, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const SCENE: &str = r#"{"wisp": 1, "seed": 3, "fps": 24, "substeps": 2, "frames": 24,
 "groups": [{"name": "dust", "count": 3000, "emit": {"sphere": {"center": [0, 1, 0], "radius": 0.4}},
   "velocity_jitter": 0.5, "color": [0.9, 0.5, 0.2, 1.0], "radius": 0.01}],
 "forces": [{"gravity": {}}],
 "keyframes": [{"position": {"group": "dust", "start": 0.25, "end": 0.75, "target": "initial"}}],
 "output": {"formats": ["glb"]}}"#;

/// A 24-frame glb cache of 3000 falling particles pulled back by a keyframe
/// (frames 7–19), with its scene beside it.
fn cache(tmp: &Path) -> PathBuf {
    let scene = tmp.join("dust.json");
    std::fs::write(&scene, SCENE).unwrap();
    let out = tmp.join("dust");
    ok(&["run", s(&scene), "--out", s(&out)]);
    out
}

/// A running `wisp view` (or `wisp watch`), killed when dropped.
pub struct Viewer {
    pub child: Child,
    pub port: u16,
}

impl Viewer {
    fn start(cache: &Path) -> Self {
        Self::spawn(&["view", s(cache), "--port", "0"])
    }

    /// `wisp ARGS`, once it has printed the `serving` line.
    pub fn spawn(args: &[&str]) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_wisp"))
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let port = line
            .trim()
            .strip_prefix("serving http://127.0.0.1:")
            .and_then(|p| p.strip_suffix('/'))
            .unwrap_or_else(|| panic!("first line: {line:?}"))
            .parse()
            .unwrap();
        Self { child, port }
    }

    pub fn url(&self) -> String {
        format!("http://127.0.0.1:{}/", self.port)
    }

    /// GET `target` sent as is (no normalisation), with `host` as `Host`.
    pub fn get_as(&self, target: &str, host: &str) -> (u16, Vec<u8>) {
        let mut c = TcpStream::connect(("127.0.0.1", self.port)).unwrap();
        write!(
            c,
            "GET {target} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n"
        )
        .unwrap();
        let mut raw = Vec::new();
        c.read_to_end(&mut raw).unwrap();
        let split = raw.windows(4).position(|w| w == b"\r\n\r\n").unwrap();
        let head = String::from_utf8_lossy(&raw[..split]).into_owned();
        let status = head.split(' ').nth(1).unwrap().parse().unwrap();
        (status, raw[split + 4..].to_vec())
    }

    pub fn get(&self, target: &str) -> (u16, Vec<u8>) {
        self.get_as(target, &format!("127.0.0.1:{}", self.port))
    }

    /// Sends `sig`; returns the exit code, stderr and the seconds to exit.
    pub fn stop(mut self, sig: &str) -> (Option<i32>, String, f64) {
        let sent = Instant::now();
        let pid = self.child.id().to_string();
        assert!(Command::new("kill")
            .args([sig, &pid])
            .status()
            .unwrap()
            .success());
        let status = self.child.wait().unwrap();
        let secs = sent.elapsed().as_secs_f64();
        let mut err = String::new();
        self.child
            .stderr
            .take()
            .unwrap()
            .read_to_string(&mut err)
            .unwrap();
        (status.code(), err, secs)
    }
}

impl Drop for Viewer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub fn json(body: &[u8]) -> serde_json::Value {
    serde_json::from_slice(body).unwrap()
}

#[test]
fn view_serves_the_status_the_summary_and_each_frame_as_its_glb() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = cache(tmp.path());
    let v = Viewer::start(&dir);
    let (code, body) = v.get("/api/status");
    assert_eq!(code, 200);
    assert_eq!(
        json(&body),
        serde_json::json!({"generation": 1, "frames": 24, "simulated": 24, "error": null})
    );
    let summary = json(&v.get("/api/cache").1);
    assert_eq!(summary["fps"], 24.0);
    assert_eq!(summary["frame_end"], 24);
    // The position keyframe's window, 0.25 s to 0.75 s at 24 fps (frame 1 is t = 0).
    let k = &summary["keyframes"][0];
    assert_eq!(
        (k["kind"].as_str(), k["start"].as_i64(), k["end"].as_i64()),
        (Some("position"), Some(7), Some(19))
    );
    for n in [1, 13, 24] {
        let (code, body) = v.get(&format!("/api/frame/{n}"));
        assert_eq!(code, 200);
        let file = std::fs::read(dir.join(format!("frame_{n:04}.glb"))).unwrap();
        assert!(
            body == file,
            "frame {n}: {} bytes served, {} in the file",
            body.len(),
            file.len()
        );
    }
    for n in ["0", "25", "01x", "-1", "4294967296"] {
        assert_eq!(v.get(&format!("/api/frame/{n}")).0, 404, "frame {n}");
    }
    let (code, page) = v.get("/?frame=3");
    assert_eq!(code, 200);
    assert!(String::from_utf8_lossy(&page).contains("/viewer.js"));
}

#[test]
fn paths_outside_the_cache_and_foreign_hosts_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = cache(tmp.path());
    std::fs::write(tmp.path().join("secret.txt"), "SECRET").unwrap();
    let v = Viewer::start(&dir);
    for target in [
        "/../secret.txt",
        "/..%2fsecret.txt",
        "/%2e%2e/secret.txt",
        "/%2E%2E%2Fsecret.txt",
        "/..%5csecret.txt",
        "/three/../../secret.txt",
        "/three/%2e%2e/%2e%2e/secret.txt",
        "/three/build/..%2f..%2f..%2fCargo.toml",
        "/api/frame/1/../../secret.txt",
        "/api/frame/..%2f..%2fsecret.txt",
        "/api/frame/%31",
        "/manifest.json",
        "/frame_0001.glb",
        "//etc/passwd",
        "/%2fetc%2fpasswd",
        "/....//secret.txt",
    ] {
        let (code, body) = v.get(target);
        assert_eq!(code, 404, "{target}");
        assert!(
            !String::from_utf8_lossy(&body).contains("SECRET"),
            "{target}"
        );
    }
    // A page of another origin reaching 127.0.0.1 through a rebound DNS name.
    assert_eq!(v.get_as("/api/status", "evil.example:80").0, 403);
    assert_eq!(
        v.get_as("/api/status", &format!("evil.example:{}", v.port))
            .0,
        403
    );
    assert_eq!(
        v.get_as("/api/status", &format!("localhost:{}", v.port)).0,
        200
    );
}

/// A manifest is data: a frame pattern leading out of the cache folder is
/// refused with the manifest (exit 2), and a frame file that is a symbolic
/// link to a file outside the folder is not served.
#[test]
fn frames_outside_the_cache_folder_are_not_served() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = cache(tmp.path());
    let outside = tmp.path().join("outside_0001.glb");
    std::fs::copy(dir.join("frame_0001.glb"), &outside).unwrap();
    std::fs::remove_file(dir.join("frame_0001.glb")).unwrap();
    std::os::unix::fs::symlink(&outside, dir.join("frame_0001.glb")).unwrap();
    let v = Viewer::start(&dir);
    assert_eq!(v.get("/api/frame/1").0, 404);
    assert_eq!(v.get("/api/frame/2").0, 200);
    drop(v);

    let manifest = dir.join("manifest.json");
    let text = std::fs::read_to_string(&manifest).unwrap();
    let bent = text.replace("\"frame_%04d.glb\"", "\"../outside_%04d.glb\"");
    assert_ne!(bent, text, "the manifest names its glb pattern so");
    std::fs::write(&manifest, bent).unwrap();
    let o = wisp(&["view", s(&dir), "--port", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("formats.glb.pattern"));
    assert!(o.stdout.is_empty(), "nothing was served");
}

/// The address of this machine's default route, when it has one.
fn non_loopback_address() -> Option<Ipv4Addr> {
    let socket = UdpSocket::bind("0.0.0.0:0").ok()?;
    socket.connect("192.0.2.1:9").ok()?; // UDP connect sends nothing
    match socket.local_addr().ok()? {
        SocketAddr::V4(a) if !a.ip().is_loopback() && !a.ip().is_unspecified() => Some(*a.ip()),
        _ => None,
    }
}

#[test]
fn view_listens_on_127_0_0_1_only_and_stops_cleanly_on_a_signal() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = cache(tmp.path());
    for sig in ["-INT", "-TERM"] {
        let v = Viewer::start(&dir);
        let refused = |ip: Ipv4Addr| {
            TcpStream::connect_timeout(&SocketAddr::from((ip, v.port)), Duration::from_secs(2))
                .is_err()
        };
        // Bound to 127.0.0.1 exactly, not to every address: 127.0.0.2 is
        // loopback too, and the machine's own address is not.
        assert!(refused(Ipv4Addr::new(127, 0, 0, 2)));
        if let Some(ip) = non_loopback_address() {
            assert!(refused(ip), "{ip} answered");
        }
        assert_eq!(v.get("/api/status").0, 200);
        let (code, err, secs) = v.stop(sig);
        assert_eq!(code, Some(0), "{sig}: {err}");
        assert!(err.contains("wisp view: stopped"), "{sig}: {err}");
        assert!(secs < 2.0, "{sig}: {secs} s to stop");
    }
}

#[test]
fn view_refuses_what_it_cannot_show() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("dust.json");
    std::fs::write(&scene, SCENE.replace("[\"glb\"]", "[\"ply\"]")).unwrap();
    let ply = tmp.path().join("ply");
    ok(&["run", s(&scene), "--out", s(&ply)]);
    let o = wisp(&["view", s(&ply), "--port", "0"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("manifest.json: formats: the cache has no glb frames (it has ply)"),
        "{err}"
    );
    let o = wisp(&["view", s(&tmp.path().join("missing")), "--port", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing"));
    assert!(o.stdout.is_empty(), "nothing was served");
}

/// The copy of three.js compiled into `wisp` is the npm package pinned in
/// tools/package.json, file for file.
#[test]
fn the_vendored_three_js_is_the_pinned_npm_package() {
    let npm = root().join("tools/node_modules/three");
    assert!(
        npm.join("package.json").exists(),
        "three is not installed: run scripts/install-test-tools.sh (scripts/test.sh does)"
    );
    let pin: serde_json::Value =
        serde_json::from_slice(&std::fs::read(root().join("tools/package.json")).unwrap()).unwrap();
    let vendor = root().join("crates/wisp-cli/vendor/three");
    let ours: serde_json::Value =
        serde_json::from_slice(&std::fs::read(vendor.join("package.json")).unwrap()).unwrap();
    assert_eq!(pin["dependencies"]["three"], ours["version"]);
    for f in [
        "LICENSE",
        "package.json",
        "build/three.core.js",
        "build/three.module.js",
        "examples/jsm/controls/OrbitControls.js",
        "examples/jsm/loaders/GLTFLoader.js",
        "examples/jsm/utils/BufferGeometryUtils.js",
        "examples/jsm/utils/SkeletonUtils.js",
    ] {
        assert!(
            std::fs::read(vendor.join(f)).unwrap() == std::fs::read(npm.join(f)).unwrap(),
            "{f}"
        );
    }
}

/// Pixels of `png` above the page's bottom bar that differ from the
/// background, and the image itself.
pub fn lit_pixels(png: &Path) -> (usize, image::RgbImage) {
    let img = image::open(png).unwrap().to_rgb8();
    let background = [32u8, 36, 40];
    let rows = img.height().saturating_sub(100); // the bar and the title line
    let lit = img
        .enumerate_pixels()
        .filter(|(_, y, p)| {
            *y < rows && p.0.iter().zip(background).any(|(a, b)| a.abs_diff(b) > 24)
        })
        .count();
    (lit, img)
}

/// Drives headless chromium over the page of `v` (grid off) through
/// tools/view-check.js, opening on the first of `frames` and scrubbing to the
/// rest, a screenshot each as `prefix<frame>.png`; asserts it ran and saw no
/// console error, and returns its report.
pub fn browse(v: &Viewer, prefix: &Path, frames: &[&str]) -> serde_json::Value {
    browse_while(v, prefix, frames, || {})
}

/// [`browse`], calling `during` while the browser runs (`wisp watch`'s
/// test edits the scene meanwhile; view-check.js's `gN` and `error` steps
/// wait for what the edits bring).
pub fn browse_while(
    v: &Viewer,
    prefix: &Path,
    frames: &[&str],
    during: impl FnOnce(),
) -> serde_json::Value {
    assert!(
        root().join("tools/view-check.js").exists()
            && Command::new("chromium")
                .arg("--version")
                .output()
                .is_ok_and(|o| o.status.success()),
        "chromium is not installed: run scripts/install-test-tools.sh (scripts/test.sh does)"
    );
    let node = Command::new("node")
        .arg(root().join("tools/view-check.js"))
        .arg(format!("{}?grid=0", v.url()))
        .arg(prefix)
        .args(frames)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    during();
    let o = node.wait_with_output().unwrap();
    let report = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{report} {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let report: serde_json::Value = serde_json::from_str(report.trim()).unwrap();
    assert_eq!(report["errors"], serde_json::json!([]), "console errors");
    report
}

#[test]
fn a_real_browser_shows_the_cache_and_the_scrubber_changes_the_picture() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = cache(tmp.path());
    let v = Viewer::start(&dir);
    let report = browse(&v, &tmp.path().join("shot_"), &["1", "12", "24"]);
    assert_eq!(report["frames"], serde_json::json!([1, 12, 24]));
    let shots: Vec<_> = [1, 12, 24]
        .iter()
        .map(|f| lit_pixels(&tmp.path().join(format!("shot_{f}.png"))))
        .collect();
    for (f, (lit, _)) in [1, 12, 24].iter().zip(&shots) {
        assert!(*lit > 2000, "frame {f}: only {lit} pixels show points");
    }
    let changed = shots[0]
        .1
        .pixels()
        .zip(shots[1].1.pixels())
        .filter(|(a, b)| a.0.iter().zip(b.0).any(|(x, y)| x.abs_diff(y) > 24))
        .count();
    let lit: Vec<usize> = shots.iter().map(|(n, _)| *n).collect();
    eprintln!("lit pixels of frames 1, 12, 24: {lit:?}; changed by scrubbing 1 -> 12: {changed}");
    assert!(
        changed > 1000,
        "scrubbing from 1 to 12 changed {changed} pixels"
    );
}

/// An instanced cache (samples/confetti.json: EXT_mesh_gpu_instancing over a
/// quad) shows in the browser as its cards, with no console error.
#[test]
fn a_real_browser_shows_an_instanced_cache() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("confetti");
    let scene = root().join("samples/confetti.json");
    ok(&["run", s(&scene), "--out", s(&dir), "-q"]);
    let v = Viewer::start(&dir);
    browse(&v, &tmp.path().join("cards_"), &["80"]);
    let (lit, _) = lit_pixels(&tmp.path().join("cards_80.png"));
    assert!(lit > 5000, "only {lit} pixels show the cards");
}

/// A cache whose count changes every frame (samples/sparks.json: births and
/// deaths) scrubs in the browser with no console error, from 16 points in
/// frame 1 to thousands in frame 40, more lit pixels as the stream grows.
#[test]
fn a_real_browser_follows_a_changing_particle_count() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("sparks");
    let scene = root().join("samples/sparks.json");
    ok(&["run", s(&scene), "--out", s(&dir), "-q"]);
    let v = Viewer::start(&dir);
    let report = browse(&v, &tmp.path().join("sparks_"), &["1", "40", "90"]);
    assert_eq!(report["frames"], serde_json::json!([1, 40, 90]));
    let lit: Vec<usize> = [1, 40, 90]
        .iter()
        .map(|f| lit_pixels(&tmp.path().join(format!("sparks_{f}.png"))).0)
        .collect();
    assert!(
        lit[1] > 4 * lit[0].max(1) && lit[1] > 2000,
        "lit pixels of frames 1, 40, 90: {lit:?}"
    );
    assert!(lit[2] > 2000, "lit pixels of frames 1, 40, 90: {lit:?}");
}
