//! `wisp run` refuses, before emitting a particle or writing a file, a run
//! whose estimated memory or cache size exceeds what is available (exit 2,
//! one line with the estimate and the limit); `--force` runs it anyway.
#![allow(clippy::unwrap_used)]

use crate::common;

use common::{run_args, s, sample, stderr, SmallTmpfs};
use std::process::{Command, Output};

/// `wisp ARGS` with its address space capped at 4 GiB, so that a check that
/// failed to refuse a huge run fails this test instead of exhausting the machine.
fn wisp_capped(args: &[&str]) -> Output {
    let mut cmd = Command::new("sh");
    cmd.arg("-c")
        .arg("ulimit -v 4194304; exec \"$0\" \"$@\"")
        .arg(env!("CARGO_BIN_EXE_wisp"))
        .args(args);
    cmd.output().expect("run wisp")
}

const BILLION: &str = r#"{ "wisp": 1, "frames": 48,
  "groups": [ { "name": "smoke", "count": 1000000000,
                "emit": { "sphere": { "center": [0, 1, 0], "radius": 1 } } } ] }"#;

#[test]
fn a_billion_particles_are_refused_up_front_with_the_estimate() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let scene = tmp.path().join("billion.json");
    std::fs::write(&scene, BILLION).expect("write");
    let o = wisp_capped(&["run", scene.to_str().expect("utf-8"), "-q"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("billion.json"), "{err}");
    assert!(err.contains("1000000000 particles"), "{err}");
    // 1e9 × (state 132 + 4 frame copies 208 + glb 48) B ≈ 361 GiB.
    assert!(
        err.contains("361.") && err.contains("GiB of memory"),
        "{err}"
    );
    assert!(
        err.contains("available") && err.contains("--force"),
        "{err}"
    );
    let left: Vec<_> = std::fs::read_dir(tmp.path())
        .expect("read")
        .map(|e| e.expect("entry").file_name())
        .collect();
    assert_eq!(left.len(), 1, "wrote something: {left:?}");
}

/// `wisp validate` builds the scene (emission included), so it refuses what
/// cannot fit in memory the same way rather than exhausting the machine.
#[test]
fn validate_refuses_what_cannot_be_built_in_memory() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let scene = tmp.path().join("billion.json");
    std::fs::write(&scene, BILLION).expect("write");
    let o = wisp_capped(&["validate", scene.to_str().expect("utf-8")]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("GiB of memory"), "{err}");
}

/// A cache that cannot fit on a 1 MiB tmpfs is refused before the run starts,
/// naming the estimate and the free space; with --force the run starts and
/// fails on the full disk instead. Needs root to mount (CI runs as root).
#[test]
fn a_cache_larger_than_the_free_disk_is_refused_up_front() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let mnt = tmp.path().join("small");
    let Some(tmpfs) = SmallTmpfs::mount_or_skip(&mnt) else {
        return;
    };
    let scene = sample("drift_and_return");
    let out = mnt.join("cache");
    let args = run_args(&scene, &out, &["-q"]);
    let refused = wisp_capped(&args);
    let left_refused: Vec<_> = std::fs::read_dir(&mnt).expect("read").collect();
    let forced = wisp_capped(&[&args[..], &["--force"]].concat());
    let left_forced: Vec<_> = std::fs::read_dir(&mnt).expect("read").collect();
    drop(tmpfs);

    let err = stderr(&refused);
    assert_eq!(refused.status.code(), Some(2), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    // 20 000 particles × 145 frames × 52 B (position, colour, velocity, id,
    // radius, age) + headers ≈ 145.4 MiB; the tmpfs has 1 MiB.
    assert!(err.contains("would need about 145.4 MiB"), "{err}");
    assert!(err.contains("145 frames of 20000 particles"), "{err}");
    assert!(err.contains("1.0 MiB free"), "{err}");
    assert!(left_refused.is_empty(), "refused run left files behind");

    let err = stderr(&forced);
    assert_eq!(forced.status.code(), Some(2), "{err}");
    assert!(
        !err.contains("would need about"),
        "--force still refused: {err}"
    );
    assert!(err.contains("No space left on device"), "{err}");
    assert!(left_forced.is_empty(), "forced run left files behind");
}

/// `wisp ARGS` under a 2 GiB address-space cap must refuse (exit 2, one
/// line) within 5 s; returns the line.
fn refused_quickly(args: &[&str]) -> String {
    let mut cmd = Command::new("sh");
    cmd.arg("-c")
        .arg("ulimit -v 2097152; exec \"$0\" \"$@\"")
        .arg(env!("CARGO_BIN_EXE_wisp"))
        .args(args);
    let started = std::time::Instant::now();
    let o = cmd.output().expect("run wisp");
    let secs = started.elapsed().as_secs_f64();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "wisp {args:?}: {err}");
    assert_eq!(err.trim().lines().count(), 1, "wisp {args:?}: {err}");
    assert!(secs < 5.0, "wisp {args:?} took {secs:.1} s");
    err.trim().to_string()
}

/// Files left in `dir` besides `keep`.
fn others(dir: &std::path::Path, keep: &[&str]) -> Vec<String> {
    std::fs::read_dir(dir)
        .expect("read")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|n| !keep.contains(&n.as_str()))
        .collect()
}

/// 100 000 alpha keyframes on 200 000 particles: 2e10 keyframe members of
/// 24 B each (447 GiB) in an 8 MB scene. The estimate used to count no
/// attribute keyframe but colour ones (20 000 particles passed 3 GB in 1.7 s).
#[test]
fn attribute_keyframe_members_count_in_the_memory_estimate() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let scene = tmp.path().join("alphas.json");
    let key = r#"{ "alpha": { "group": "a", "start": 0, "end": 0.05, "to": 0.5 } }"#;
    let text = format!(
        r#"{{ "wisp": 1, "frames": 3, "groups": [ {{ "name": "a", "count": 200000,
             "emit": {{ "sphere": {{ "radius": 1 }} }} }} ], "keyframes": [{}] }}"#,
        vec![key; 100_000].join(",")
    );
    std::fs::write(&scene, text).expect("write");
    let out = tmp.path().join("out");
    for sub in ["run", "validate"] {
        let mut args = vec![sub, scene.to_str().expect("utf-8")];
        if sub == "run" {
            args.extend(["--out", out.to_str().expect("utf-8")]);
        }
        let err = refused_quickly(&args);
        assert!(
            err.contains("447.")
                && err.contains(
                    "GiB of memory for 200000 particles and 20000000000 keyframe members"
                ),
            "{err}"
        );
    }
    assert!(others(tmp.path(), &["alphas.json"]).is_empty());
}

/// `wisp preview` builds and simulates the scene, so it applies the limits
/// `run` and `validate` apply (4e8 particles used to climb to 8 GB).
#[test]
fn preview_refuses_what_run_refuses() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let scene = tmp.path().join("big.json");
    std::fs::write(
        &scene,
        r#"{ "wisp": 1, "frames": 3, "groups": [ { "name": "a", "count": 400000000,
             "emit": { "sphere": { "radius": 1 } } } ] }"#,
    )
    .expect("write");
    let png = tmp.path().join("big.png");
    let err = refused_quickly(&["preview", s(&scene), "--out", s(&png)]);
    assert!(
        err.starts_with(&format!(
            "wisp: {}: the run would need about 144.",
            s(&scene)
        )),
        "{err}"
    );
    assert!(
        err.contains("GiB of memory for 400000000 particles"),
        "{err}"
    );
    assert!(others(tmp.path(), &["big.json"]).is_empty());
}

/// Plausibility's candidates are work too: 1e6 members × 24 000 steps ×
/// 1000 candidates (2.4e13 particle-steps) is refused by run, validate and
/// preview at the `attempts` field, before a particle is emitted.
#[test]
fn a_run_past_the_work_budget_is_refused_at_the_field() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let scene = tmp.path().join("work.json");
    std::fs::write(
        &scene,
        r#"{ "wisp": 1, "fps": 24, "substeps": 10, "frames": 2401,
  "groups": [ { "name": "a", "count": 1000000, "emit": { "sphere": { "radius": 1 } } } ],
  "keyframes": [ { "position": { "group": "a", "start": 0, "end": 100, "target": "initial",
    "randomness": 0.5, "plausibility": { "attempts": 1000 } } } ] }"#,
    )
    .expect("write");
    let out = tmp.path().join("out");
    let png = tmp.path().join("w.png");
    for args in [
        vec!["run", s(&scene), "--out", s(&out)],
        vec!["validate", s(&scene)],
        vec!["preview", s(&scene), "--out", s(&png)],
    ] {
        let err = refused_quickly(&args);
        assert!(
            err.contains("work.json: keyframes[0].position.plausibility.attempts (line 4, col"),
            "{err}"
        );
        assert!(
            err.contains("2.4e13 particle-steps (1000000 members × 24000 steps × 1000 candidates"),
            "{err}"
        );
        assert!(err.contains("--force"), "{err}");
    }
    assert!(others(tmp.path(), &["work.json"]).is_empty());
}

/// `--threads` beyond 8 per core is refused (5 000 threads made a 0.06 s
/// run take 110 s); the cache does not depend on it.
#[test]
fn threads_past_eight_per_core_are_refused() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("out");
    let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
    let scene = sample("letter_s");
    for n in ["0", "100000", &(8 * cores + 1).to_string()] {
        let err = refused_quickly(&run_args(&scene, &out, &["--threads", n]));
        assert_eq!(
            err,
            format!(
                "wisp: --threads {n}: expected 1 to {} (8 per core, {cores} cores here); \
                 the cache is the same for any thread count",
                8 * cores
            )
        );
    }
    assert!(!out.exists());
}

/// A unit cube as OBJ text.
const CUBE_OBJ: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 3 4 8 7\nf 2 3 7 6\nf 1 5 8 4\n";

/// A link inside the scene's folder is followed only to a file inside it
/// (issue 22): a link to a file elsewhere is refused at the field, naming
/// where it leads, unless the scene sets `allow_outside_paths`.
#[test]
fn a_link_must_lead_inside_the_scene_folder() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("shot");
    std::fs::create_dir_all(dir.join("assets")).unwrap();
    std::fs::write(dir.join("assets/cube.obj"), CUBE_OBJ).unwrap();
    std::fs::write(tmp.path().join("private.obj"), CUBE_OBJ).unwrap();
    std::os::unix::fs::symlink(dir.join("assets/cube.obj"), dir.join("inside.obj")).unwrap();
    std::os::unix::fs::symlink(tmp.path().join("private.obj"), dir.join("outside.obj")).unwrap();
    let scene = |name: &str, mesh: &str, allow: bool| {
        let path = dir.join(name);
        std::fs::write(
            &path,
            format!(
                r#"{{ "wisp": 1, "frames": 2, "allow_outside_paths": {allow},
  "groups": [ {{ "name": "a", "count": 10, "emit": {{ "mesh": {{ "path": "{mesh}" }} }} }} ] }}"#
            ),
        )
        .unwrap();
        path
    };
    let ok = scene("inside.json", "inside.obj", false);
    let o = common::wisp(&["validate", s(&ok)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let bad = scene("outside.json", "outside.obj", false);
    let real = tmp.path().join("private.obj").canonicalize().unwrap();
    for sub in ["validate", "run"] {
        let err = refused_quickly(&[sub, s(&bad)]);
        assert!(err.contains("groups[0].emit.mesh.path"), "{err}");
        assert!(
            err.contains(&format!(
                "is a link to {}, outside the scene's folder",
                real.display()
            )),
            "{err}"
        );
    }
    assert!(!dir.join("outside").exists());
    let allowed = scene("allowed.json", "outside.obj", true);
    let o = common::wisp(&["validate", s(&allowed)]);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// A FIFO given as the scene, a mesh or an image, and a link inside the
/// scene's folder to /dev/zero, are refused from their metadata (they used
/// to block until SIGKILL, or read without end), naming the field.
#[test]
fn special_files_are_refused_without_blocking() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    for name in ["pipe.json", "pipe.obj", "pipe.png"] {
        let st = Command::new("mkfifo")
            .arg(dir.join(name))
            .status()
            .expect("mkfifo");
        assert!(st.success());
    }
    std::os::unix::fs::symlink("/dev/zero", dir.join("zero.obj")).expect("symlink");
    let group = |emit: &str| {
        format!(
            r#"{{ "wisp": 1, "frames": 2, "groups": [ {{ "name": "a", "count": 10,
                 "emit": {emit} }} ] }}"#
        )
    };
    let scenes = [
        (
            "mesh.json",
            group(r#"{ "mesh": { "path": "pipe.obj" } }"#),
            "groups[0].emit.mesh.path",
        ),
        (
            "zero.json",
            group(r#"{ "mesh": { "path": "zero.obj" } }"#),
            "groups[0].emit.mesh.path",
        ),
        (
            "image.json",
            group(r#"{ "image": { "path": "pipe.png", "width": 1 } }"#),
            "groups[0].emit.image.path",
        ),
    ];
    for (name, text, _) in &scenes {
        std::fs::write(dir.join(name), text).expect("write");
    }
    let err = refused_quickly(&["validate", s(&dir.join("pipe.json"))]);
    assert!(
        err.contains("pipe.json") && err.contains("a FIFO (named pipe), not a regular file"),
        "{err}"
    );
    for (name, _, field) in &scenes {
        let scene = dir.join(name);
        for sub in ["run", "validate"] {
            let err = refused_quickly(&[sub, s(&scene)]);
            assert!(err.contains(field), "{err}");
            let what = if *name == "zero.json" {
                "is a link to /dev/zero, outside the scene's folder"
            } else {
                "a FIFO (named pipe), not a regular file"
            };
            assert!(err.contains(what), "{err}");
        }
    }
    let err = refused_quickly(&[
        "boundary",
        s(&dir.join("pipe.obj")),
        "--out",
        s(&dir.join("t.glb")),
    ]);
    assert!(
        err.contains("a FIFO (named pipe), not a regular file"),
        "{err}"
    );
    assert!(!dir.join("t.glb").exists());
}
