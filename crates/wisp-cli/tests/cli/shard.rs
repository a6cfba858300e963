//! `wisp run --shard I/N` and `wisp merge` end to end: merged shard caches
//! equal the single-machine cache byte for byte, for samples with position,
//! boundary (with a morph and plausibility, staggered, routed around a
//! collider), velocity, density and orientation keyframes (instanced), for 1, 2,
//! 3 and 7 shards; bad shard sets are refused with exit 2 and no output.
#![allow(clippy::unwrap_used)]

use crate::common;

use common::{assert_same_files, files, ok, root, run_args, s, wisp};
use std::path::{Path, PathBuf};

/// Run `sample` whole and in `counts` shard sets; every merge must equal the whole run.
fn check_sample(sample: &str, formats: &str, counts: &[u32]) {
    let tmp = tempfile::tempdir().unwrap();
    let scene = root().join(format!("samples/{sample}.json"));
    let whole = tmp.path().join("whole");
    ok(&run_args(&scene, &whole, &["--format", formats, "-q"]));
    let want = files(&whole);
    assert!(want.iter().any(|(n, _)| n == "manifest.json"));
    for &n in counts {
        let mut dirs = Vec::new();
        for i in 0..n {
            let d = tmp.path().join(format!("{n}-{i}"));
            let shard = format!("{i}/{n}");
            // Thread counts differ per shard: results must not depend on them.
            let threads = (1 + i % 3).to_string();
            ok(&[
                "run",
                s(&scene),
                "--shard",
                &shard,
                "--out",
                s(&d),
                "--format",
                formats,
                "--threads",
                &threads,
                "-q",
            ]);
            assert!(d.join("shard.json").is_file());
            dirs.push(d);
        }
        // Any order on the command line.
        dirs.reverse();
        let merged = tmp.path().join(format!("merged-{n}"));
        let mut args = vec!["merge"];
        args.extend(dirs.iter().map(|d| s(d)));
        args.extend(["--out", s(&merged), "-q"]);
        ok(&args);
        assert_same_files(&merged, &whole, &format!("{sample}, {n} shards"));
    }
}

/// Orientations (spin, a staggered orientation landing) in instanced glb
/// frames and PLY `orient_*`: the shards' state frames carry them and
/// shard.json the instance mesh.
#[test]
fn merged_confetti_shards_equal_the_single_run() {
    check_sample("confetti", "glb,ply", &[2, 3]);
}

/// Births and deaths (a shard owns a range of indices and their births),
/// a moving emitter, a swinging paddle and a rising, held word.
#[test]
fn merged_sparks_shards_equal_the_single_run() {
    check_sample("sparks", "glb,ply", &[1, 2, 3, 7]);
}

#[test]
fn merged_position_keyframe_shards_equal_the_single_run() {
    check_sample("drift_and_return", "glb,ply", &[1, 2, 3, 7]);
}

#[test]
fn merged_boundary_and_text_shards_equal_the_single_run() {
    check_sample("howdy", "glb,pov", &[2, 3, 7]);
}

#[test]
fn merged_morph_with_plausibility_shards_equal_the_single_run() {
    check_sample("square_to_triangle", "glb", &[3]);
}

#[test]
fn merged_staggered_shards_equal_the_single_run() {
    check_sample("wipe", "glb", &[3]);
}

#[test]
fn merged_routed_shards_with_a_velocity_keyframe_equal_the_single_run() {
    // Routes around the ball, plausibility, then a velocity keyframe.
    check_sample("obstacle", "glb", &[2, 3]);
}

#[test]
fn merged_text_morph_shards_equal_the_single_run() {
    check_sample("text_morph", "glb", &[2, 7]);
}

#[test]
fn merged_density_shards_equal_the_single_run() {
    check_sample("density_split", "glb,ply,pc2", &[1, 2, 3, 7]);
}

/// Shard caches in `tmp` to merge: `a0`..`a2`, the three shards of `scene`;
/// `b1`, a shard of `other`; and `whole`, `scene` run unsharded.
fn make_shard_caches(tmp: &Path, scene: &Path, other: &Path) {
    let d = |name: &str| tmp.join(name);
    for (i, dir) in [(0, "a0"), (1, "a1"), (2, "a2")] {
        ok(&[
            "run",
            s(scene),
            "--shard",
            &format!("{i}/3"),
            "--out",
            s(&d(dir)),
            "-q",
        ]);
    }
    ok(&[
        "run",
        s(other),
        "--shard",
        "1/3",
        "--out",
        s(&d("b1")),
        "-q",
    ]);
    ok(&run_args(scene, &d("whole"), &["-q"]));
}

/// Sets that are not one run's complete shards: each merge into `out` exits
/// 2 with one line that says why, and writes nothing.
fn assert_bad_sets_refused(tmp: &Path, out: &Path) {
    let d = |name: &str| tmp.join(name);
    let whole = d("whole");
    let cases: Vec<(Vec<PathBuf>, &str)> = vec![
        (vec![d("a0"), d("a2")], "shard 1/3 missing"),
        (vec![d("a0"), d("b1"), d("a2")], "not of one run"),
        (
            vec![d("a0"), d("a0"), d("a1"), d("a2")],
            "are both shard 0/3",
        ),
        (vec![d("a0"), whole.clone(), d("a2")], "not a shard cache"),
        (vec![d("a0"), d("nowhere"), d("a2")], "not a shard cache"),
    ];
    for (dirs, want) in cases {
        let mut args = vec!["merge".to_string()];
        args.extend(dirs.iter().map(|p| s(p).to_string()));
        args.extend(["--out".into(), s(out).into()]);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = wisp(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(want),
            "{args:?}: expected \"{want}\" in: {err}"
        );
        assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
        assert!(!out.exists(), "{args:?} wrote output");
    }
}

/// A damaged frame in a shard: refused, naming the file, nothing written.
fn assert_damaged_shard_refused(tmp: &Path, out: &Path) {
    let d = |name: &str| tmp.join(name);
    let frame = d("a1").join("state_0002.bin");
    let bytes = std::fs::read(&frame).unwrap();
    std::fs::write(&frame, &bytes[..bytes.len() / 2]).unwrap();
    let o = wisp(&[
        "merge",
        s(&d("a0")),
        s(&d("a1")),
        s(&d("a2")),
        "--out",
        s(out),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("state_0002.bin"), "{err}");
    assert!(!out.exists());
}

/// Bad `--shard` values, and a format a merge cannot make, are refused
/// before simulating: exit 2 and no output folder `c`.
fn assert_bad_shard_runs_refused(tmp: &Path, scene: &Path) {
    let c = tmp.join("c");
    for bad in ["3/3", "0/0", "x", "1/-2"] {
        let o = wisp(&["run", s(scene), "--shard", bad, "--out", s(&c)]);
        assert_eq!(o.status.code(), Some(2), "--shard {bad}");
        assert!(!c.exists());
    }
    // An unknown merged format is refused before simulating.
    let o = wisp(&[
        "run",
        s(scene),
        "--shard",
        "0/2",
        "--format",
        "gif",
        "--out",
        s(&c),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("gif"));
    assert!(!c.exists());
}

#[test]
fn bad_shard_sets_are_refused_with_exit_2_and_no_output() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = root().join("samples/letter_s.json");
    let other = root().join("samples/image_morph.json");
    make_shard_caches(tmp.path(), &scene, &other);
    let out = tmp.path().join("merged");
    assert_bad_sets_refused(tmp.path(), &out);
    assert_damaged_shard_refused(tmp.path(), &out);
    assert_bad_shard_runs_refused(tmp.path(), &scene);
}
