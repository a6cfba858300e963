//! Ctrl-C and SIGTERM are honoured within 0.5 s anywhere in a run: inside a
//! frame's plausibility candidates and substeps (the solver reads the flag
//! between blocks of particles), inside a keyframe's nearest assignment and while the scene is being built (nothing
//! is written yet, so the process ends at once). Either way exit 130 and no
//! cache, complete or hidden, is left (issue 22).
#![allow(clippy::unwrap_used)]

use crate::common::s;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Sends `sig` to `child` and returns its exit code, its stderr and the
/// seconds from the signal to its exit.
fn stop(child: Child, sig: &str) -> (Option<i32>, String, f64) {
    let pid = child.id().to_string();
    let sent = Instant::now();
    assert!(Command::new("kill")
        .args([sig, &pid])
        .status()
        .unwrap()
        .success());
    let out = child.wait_with_output().unwrap();
    let secs = sent.elapsed().as_secs_f64();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    (out.status.code(), err, secs)
}

fn start(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_wisp"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start wisp")
}

/// Waits until `dir` holds a hidden partial cache with a first frame.
fn wait_for_first_frame(dir: &Path, child: &mut Child) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while Instant::now() < deadline {
        let framed = std::fs::read_dir(dir).unwrap().any(|e| {
            let p = e.unwrap().path();
            p.to_string_lossy().contains(".partial-") && p.join("frame_0001.glb").exists()
        });
        if framed {
            return;
        }
        assert!(child.try_wait().unwrap().is_none(), "wisp ended early");
        std::thread::sleep(Duration::from_millis(10));
    }
    panic!("no first frame appeared");
}

/// 20 000 particles, 100 candidates each over a 2 s keyframe starting in
/// frame 2: that frame takes seconds (it took 11 s to honour Ctrl-C).
const HEAVY: &str = r#"{ "wisp": 1, "fps": 24, "substeps": 4, "frames": 60,
  "groups": [ { "name": "a", "count": 20000, "emit": { "sphere": { "radius": 1 } } } ],
  "forces": [ { "turbulence": { "amplitude": 2 } } ],
  "keyframes": [ { "position": { "group": "a", "start": 0.05, "end": 2.0, "target": "initial",
    "randomness": 0.5, "plausibility": { "attempts": 100, "lookahead": 1000 } } } ] }"#;

#[test]
fn a_signal_inside_a_heavy_frame_stops_the_run_within_half_a_second() {
    for sig in ["-INT", "-TERM"] {
        let tmp = tempfile::tempdir().unwrap();
        let scene = tmp.path().join("heavy.json");
        std::fs::write(&scene, HEAVY).unwrap();
        let out = tmp.path().join("heavy");
        let mut child = start(&["run", s(&scene), "--out", s(&out), "--format", "glb"]);
        wait_for_first_frame(tmp.path(), &mut child);
        // Well inside frame 2's candidates (seconds of work).
        std::thread::sleep(Duration::from_millis(300));
        let (code, err, secs) = stop(child, sig);
        assert_eq!(code, Some(130), "{err}");
        assert!(err.contains("interrupted"), "{err}");
        assert!(secs < 0.5, "{sig}: {secs:.2} s to stop");
        let left: Vec<_> = std::fs::read_dir(tmp.path()).unwrap().collect();
        assert_eq!(left.len(), 1, "left behind: {left:?}");
    }
}

/// 250 000 particles matched to "Howdy" by nearest assignment when the
/// keyframe starts (frame 2): the auction takes seconds inside the run (it
/// took 3.4 s to honour Ctrl-C); it asks the flag every 65 536 bids.
const MATCHING: &str = r#"{ "wisp": 1, "frames": 3, "substeps": 1,
  "groups": [ { "name": "a", "count": 250000, "emit": { "sphere": { "center": [0, 1, 0], "radius": 0.5 } } } ],
  "keyframes": [ { "boundary": { "group": "a", "start": 0.04, "end": 0.1,
    "shape": { "text": { "text": "Howdy", "size": 0.5, "center": [0, 1, 0] } }, "assignment": "nearest" } } ] }"#;

#[test]
fn a_signal_inside_a_keyframes_matching_stops_the_run_within_half_a_second() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("matching.json");
    std::fs::write(&scene, MATCHING).unwrap();
    let out = tmp.path().join("matching");
    let mut child = start(&["run", s(&scene), "--out", s(&out), "--format", "glb"]);
    wait_for_first_frame(tmp.path(), &mut child);
    std::thread::sleep(Duration::from_millis(400));
    let (code, err, secs) = stop(child, "-INT");
    assert_eq!(code, Some(130), "{err}");
    assert!(secs < 0.5, "{secs:.2} s to stop inside the matching");
    let left: Vec<_> = std::fs::read_dir(tmp.path()).unwrap().collect();
    assert_eq!(left.len(), 1, "left behind: {left:?}");
}

/// A density keyframe on 400 000 particles matches each target region's
/// 200 000 members to their destinations when it starts (tens of seconds):
/// a signal inside it stops the run at once.
const DENSITY: &str = r#"{ "wisp": 1, "fps": 24, "substeps": 1, "frames": 8,
  "groups": [ { "name": "a", "count": 400000, "emit": { "sphere": { "center": [0, 1, 0], "radius": 0.35 } } } ],
  "keyframes": [ { "density": { "group": "a", "start": 0.04, "end": 0.2,
    "source": { "sphere": { "center": [0, 1, 0], "radius": 1 } },
    "targets": [ { "region": { "sphere": { "center": [-1, 1, 0], "radius": 0.3 } }, "count": 200000 },
                 { "region": { "sphere": { "center": [1, 1, 0], "radius": 0.3 } }, "count": 200000 } ] } } ] }"#;

#[test]
fn a_signal_inside_a_density_keyframes_matching_stops_the_run_within_half_a_second() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("density.json");
    std::fs::write(&scene, DENSITY).unwrap();
    let out = tmp.path().join("density");
    let mut child = start(&["run", s(&scene), "--out", s(&out), "--format", "glb"]);
    wait_for_first_frame(tmp.path(), &mut child);
    std::thread::sleep(Duration::from_millis(1500));
    let (code, err, secs) = stop(child, "-INT");
    assert_eq!(code, Some(130), "{err}");
    assert!(
        secs < 0.5,
        "{secs:.2} s to stop inside the density matching"
    );
    let left: Vec<_> = std::fs::read_dir(tmp.path()).unwrap().collect();
    assert_eq!(left.len(), 1, "left behind: {left:?}");
}

/// Building 2 million blue-noise destinations and their nearest assignment
/// takes seconds before anything is written: a signal then ends it at once.
#[test]
fn a_signal_while_the_scene_is_built_stops_at_once() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("load.json");
    std::fs::write(
        &scene,
        r#"{ "wisp": 1, "fps": 24, "frames": 2,
  "groups": [ { "name": "a", "count": 2000000, "emit": { "sphere": { "radius": 1 } } } ],
  "keyframes": [ { "boundary": { "group": "a", "start": 0, "end": 0.04,
    "shape": { "sphere": { "radius": 2 } }, "sampling": "blue_noise", "assignment": "nearest" } } ] }"#,
    )
    .unwrap();
    let out = tmp.path().join("load");
    for sub in ["run", "validate"] {
        let args: Vec<&str> = match sub {
            "run" => vec!["run", s(&scene), "--out", s(&out)],
            _ => vec!["validate", s(&scene)],
        };
        let child = start(&args);
        std::thread::sleep(Duration::from_millis(1500));
        let (code, err, secs) = stop(child, "-INT");
        assert_eq!(code, Some(130), "{sub}: {err}");
        assert_eq!(
            err.trim(),
            "wisp: interrupted: nothing was written",
            "{sub}"
        );
        assert!(secs < 0.5, "{sub}: {secs:.2} s to stop");
        let left: Vec<_> = std::fs::read_dir(tmp.path()).unwrap().collect();
        assert_eq!(left.len(), 1, "left behind: {left:?}");
    }
}
