//! `wisp run` refuses, before emitting a particle or writing a file, a run
//! whose estimated memory or cache size exceeds what is available (exit 2,
//! one line with the estimate and the limit); `--force` runs it anyway.
#![allow(clippy::unwrap_used)]

use crate::common;

use common::{run_args, sample, stderr, SmallTmpfs};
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
