//! `wisp run` end to end: determinism across thread counts and runs, the
//! Khronos glTF-Validator on every frame, and the sample's keyframe landing.
#![allow(clippy::unwrap_used)]

use crate::common;

use common::{files, ok, root, run_args, sample, wisp, SmallTmpfs};
use std::path::Path;
use std::process::Command;

fn run_sample(out: &Path, threads: &str, formats: &str) {
    let scene = root().join("samples/drift_and_return.json");
    let o = wisp(&run_args(
        &scene,
        out,
        &["--threads", threads, "--format", formats, "--quiet"],
    ));
    assert!(
        o.status.success(),
        "wisp run failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn caches_are_byte_identical_for_any_thread_count_and_across_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let mut reference: Option<Vec<(String, Vec<u8>)>> = None;
    for (i, threads) in ["1", "2", "8", "2"].iter().enumerate() {
        let out = tmp.path().join(format!("cache{i}"));
        run_sample(&out, threads, "glb,ply");
        let got = files(&out);
        assert!(got.len() > 145 * 2, "only {} files", got.len());
        match &reference {
            None => reference = Some(got),
            Some(r) => {
                assert_eq!(r.len(), got.len());
                for ((na, a), (nb, b)) in r.iter().zip(&got) {
                    assert_eq!(na, nb);
                    assert!(a == b, "{na} differs with --threads {threads}");
                }
            }
        }
        // Nothing but the cache itself was left beside it.
        let siblings: Vec<_> = std::fs::read_dir(tmp.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(siblings.len(), i + 1, "{siblings:?}");
    }
}

/// Births, deaths and moving shapes: the same bytes on 1, 2 and 8 threads.
#[test]
fn sparks_caches_are_byte_identical_for_any_thread_count() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = root().join("samples/sparks.json");
    let mut reference: Option<Vec<(String, Vec<u8>)>> = None;
    for threads in ["1", "2", "8"] {
        let out = tmp.path().join(format!("t{threads}"));
        let o = wisp(&run_args(
            &scene,
            &out,
            &["--threads", threads, "--format", "glb,ply", "--quiet"],
        ));
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let got = files(&out);
        match &reference {
            None => reference = Some(got),
            Some(r) => assert!(r == &got, "sparks differs with --threads {threads}"),
        }
    }
}

#[test]
fn morph_caches_are_byte_identical_for_any_thread_count() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = root().join("samples/text_morph.json");
    let mut reference: Option<Vec<(String, Vec<u8>)>> = None;
    for threads in ["1", "2", "8"] {
        let out = tmp.path().join(format!("t{threads}"));
        let o = wisp(&run_args(&scene, &out, &["--threads", threads, "--quiet"]));
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let got = files(&out);
        match &reference {
            None => reference = Some(got),
            Some(r) => assert!(r == &got, "text_morph differs with --threads {threads}"),
        }
    }
}

#[test]
fn sample_returns_home_exactly_and_every_glb_passes_the_khronos_validator() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("drift");
    run_sample(&out, "2", "glb");

    // The position keyframe ends at t = 3 s = frame 73 with target "initial".
    let first = wisp_export::read_glb_frame(&out.join("frame_0001.glb")).unwrap();
    let landed = wisp_export::read_glb_frame(&out.join("frame_0073.glb")).unwrap();
    let drifted = wisp_export::read_glb_frame(&out.join("frame_0037.glb")).unwrap();
    let max_err = first
        .positions
        .iter()
        .zip(&landed.positions)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0f32, f32::max);
    assert!(max_err < 1e-4, "landing error {max_err} m");
    let mean_drift = first
        .positions
        .iter()
        .zip(&drifted.positions)
        .map(|(a, b)| a.distance(*b))
        .sum::<f32>()
        / first.positions.len() as f32;
    assert!(
        mean_drift > 0.3,
        "the wind should have blown the ball apart (mean drift {mean_drift} m)"
    );
    // Held until 4 s (frame 97), then released.
    let held = wisp_export::read_glb_frame(&out.join("frame_0097.glb")).unwrap();
    assert!(held.positions == landed.positions, "held particles moved");
    let released = wisp_export::read_glb_frame(&out.join("frame_0110.glb")).unwrap();
    assert!(
        released.positions != landed.positions,
        "particles were not released"
    );

    let validator = root().join("tools/validate-gltf.js");
    assert!(
        root().join("tools/node_modules/gltf-validator").exists(),
        "the glTF-Validator is not installed: run scripts/install-test-tools.sh (scripts/test.sh does)"
    );
    let mut glbs: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "glb"))
        .map(|p| p.to_string_lossy().into_owned())
        .collect();
    glbs.sort();
    assert_eq!(glbs.len(), 145);
    let o = Command::new("node")
        .arg(&validator)
        .args(&glbs)
        .output()
        .expect("run node");
    let report = String::from_utf8_lossy(&o.stdout);
    let mut checked = 0;
    for line in report.lines() {
        let v: serde_json::Value = serde_json::from_str(line).expect("validator JSON line");
        assert_eq!(v["errors"], 0, "{line}");
        assert_eq!(v["warnings"], 0, "{line}");
        checked += 1;
    }
    assert_eq!(
        checked,
        145,
        "validator stderr: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(o.status.success());
}

/// A full disk is reported in one line naming the file, exit 2, and leaves
/// nothing behind. Needs root to mount a 1 MiB tmpfs (CI runs as root);
/// elsewhere the test says so and passes.
#[test]
fn a_full_disk_is_reported_and_leaves_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let mnt = tmp.path().join("small");
    let Some(tmpfs) = SmallTmpfs::mount_or_skip(&mnt) else {
        return;
    };
    let scene = sample("drift_and_return");
    let out = mnt.join("cache");
    let o = wisp(&run_args(&scene, &out, &["-q"]));
    let leftovers: Vec<_> = std::fs::read_dir(&mnt)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    drop(tmpfs);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("No space left on device"), "{err}");
    assert!(leftovers.is_empty(), "left behind: {leftovers:?}");
}

/// The manifest records each keyframe's statistics: plausibility ratings and
/// acceptance with collider rejections, and density region counts.
#[test]
fn manifest_records_keyframe_statistics() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |name: &str| {
        let out = tmp.path().join(name);
        let scene = root().join(format!("samples/{name}.json"));
        let o = wisp(&run_args(&scene, &out, &["-q"]));
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let text = std::fs::read_to_string(out.join("manifest.json")).unwrap();
        serde_json::from_str::<serde_json::Value>(&text).unwrap()
    };
    // The sample routes every path around its ball: nothing enters it.
    let obstacle = run("obstacle");
    let k = &obstacle["keyframes"][0];
    assert_eq!(k["routed"], 6000, "{k}");
    assert_eq!(k["plausibility"]["collider_rejections"], 0, "{k}");
    assert_eq!(k["path"]["collider_entry_fraction"], 0.0, "{k}");
    // With straight paths, plausibility rejects candidates that enter it.
    let text = std::fs::read_to_string(root().join("samples/obstacle.json")).unwrap();
    let straight = text.replace(
        "\"randomness\": 1.0,",
        "\"randomness\": 1.0, \"avoid_colliders\": false,",
    );
    assert_ne!(straight, text);
    let scene = tmp.path().join("straight.json");
    std::fs::write(&scene, straight).unwrap();
    let out = tmp.path().join("straight");
    ok(&run_args(&scene, &out, &["-q"]));
    let text = std::fs::read_to_string(out.join("manifest.json")).unwrap();
    let obstacle: serde_json::Value = serde_json::from_str(&text).unwrap();
    let k = &obstacle["keyframes"][0];
    assert!(k.get("routed").is_none(), "{k}");
    assert_eq!(k["keyframe"], "keyframes[0].boundary");
    assert_eq!(k["finished"], true);
    let p = &k["plausibility"];
    assert!(
        p["candidates"].as_u64().unwrap() > p["choices"].as_u64().unwrap(),
        "{p}"
    );
    assert!(p["collider_rejections"].as_u64().unwrap() > 0, "{p}");
    let rate = p["acceptance_rate"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&rate), "{p}");
    assert!(k["path"]["collider_entry_fraction"].as_f64().unwrap() < 0.5);

    let split = run("density_split");
    let counts: Vec<serde_json::Value> = split["keyframes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|k| k["density"]["region_counts"].clone())
        .collect();
    assert_eq!(
        counts,
        vec![
            serde_json::json!([3000, 3000]),
            serde_json::json!([2000, 2000, 2000])
        ]
    );
    // Read back by the export crate too: the field round-trips.
    let m = wisp_export::read_manifest(&tmp.path().join("density_split")).unwrap();
    assert_eq!(m.keyframes.len(), 2);
}

/// Ctrl-C (SIGINT) or SIGTERM mid-run: exit 130, one line, and no cache and
/// no partial folder are left.
#[test]
fn an_interrupted_run_leaves_nothing() {
    for signal in ["-INT", "-TERM"] {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("cache");
        let scene = root().join("samples/drift_and_return.json");
        let child = Command::new(env!("CARGO_BIN_EXE_wisp"))
            .args([
                "run",
                scene.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
                "-q",
            ])
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        // Wait until frames are being written (the partial folder exists).
        let started = std::time::Instant::now();
        while std::fs::read_dir(tmp.path()).unwrap().next().is_none() {
            assert!(
                started.elapsed().as_secs() < 60,
                "the run never started writing"
            );
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        let killed = Command::new("kill")
            .arg(signal)
            .arg(child.id().to_string())
            .status()
            .unwrap();
        assert!(killed.success());
        let o = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        if o.status.success() {
            // The run finished before the signal landed: nothing to check.
            assert!(out.join("manifest.json").exists());
            continue;
        }
        assert_eq!(o.status.code(), Some(130), "{signal}: {err}");
        assert!(err.contains("interrupted"), "{err}");
        let left: Vec<_> = std::fs::read_dir(tmp.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert!(left.is_empty(), "{signal}: left behind {left:?}");
    }
}

/// Frames of 8 MiB and more go around the page cache (`O_DIRECT`): the cache
/// is byte-identical to one written through it (`WISP_DIRECT_IO=0`), and its
/// glb frames pass the Khronos validator and read back whole.
#[test]
fn big_frames_written_directly_are_the_same_bytes() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("big.json");
    // 200 000 particles: a 9.6 MB glb frame, a bigger ply.
    std::fs::write(
        &scene,
        r#"{ "wisp": 1, "seed": 3, "fps": 24, "substeps": 2, "frames": 3,
  "groups": [ { "name": "g", "count": 200000,
    "emit": { "sphere": { "center": [0, 1, 0], "radius": 0.5 } },
    "color": [0.2, 0.5, 0.9, 1.0], "radius": 0.01 } ],
  "forces": [ { "turbulence": { "amplitude": 2.0 } } ],
  "output": { "formats": ["glb", "ply"] } }"#,
    )
    .unwrap();
    let run = |out: &Path, direct: &str| {
        let o = Command::new(env!("CARGO_BIN_EXE_wisp"))
            .args([
                "run",
                scene.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
                "--quiet",
            ])
            .env("WISP_DIRECT_IO", direct)
            .output()
            .expect("run wisp");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let (direct, buffered) = (tmp.path().join("direct"), tmp.path().join("buffered"));
    run(&direct, "1");
    run(&buffered, "0");
    common::assert_same_files(&direct, &buffered, "direct vs buffered");
    let glb = direct.join("frame_0003.glb");
    assert!(std::fs::metadata(&glb).unwrap().len() > 8 << 20);
    let frame = wisp_export::read_glb_frame(&glb).unwrap();
    assert_eq!(frame.positions.len(), 200_000);

    let o = Command::new("node")
        .arg(root().join("tools/validate-gltf.js"))
        .arg(&glb)
        .output()
        .expect("run node");
    let report = String::from_utf8_lossy(&o.stdout);
    let v: serde_json::Value = serde_json::from_str(report.trim()).expect("validator JSON");
    assert_eq!(v["errors"], 0, "{report}");
    assert_eq!(v["warnings"], 0, "{report}");
}

/// A closed stderr or stdout (`wisp run … 2>&1 | head -1`) loses the
/// messages, not the run: exit 0 and a whole cache; a bad scene still exits 2.
#[test]
fn closed_output_pipes_do_not_fail_the_run() {
    use std::process::Stdio;
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("s");
    let scene = root().join("samples/letter_s.json");
    let run = |args: &[&str]| {
        let mut child = Command::new(env!("CARGO_BIN_EXE_wisp"))
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start wisp");
        // Close the read ends before wisp writes anything.
        drop(child.stdout.take());
        drop(child.stderr.take());
        child.wait().expect("wait for wisp")
    };
    let status = run(&run_args(&scene, &out, &[]));
    assert_eq!(status.code(), Some(0));
    assert!(out.join("manifest.json").exists());
    let status = run(&[
        "validate",
        tmp.path().join("missing.json").to_str().unwrap(),
    ]);
    assert_eq!(status.code(), Some(2));
    let status = run(&["--help"]);
    assert_eq!(status.code(), Some(0));
}
