//! The `usd` format, `wisp convert` and `wisp merge --format usd` end to end,
//! checked with Pixar's own USD library (usd-core, in the py-usd venv that
//! scripts/blender/install.sh makes; `tests/usd/check_usd.py`): the stage
//! opens, its samples equal the glb frames, USD's validation finds no error;
//! convert gives the bytes of a direct run; a referencing stage over three
//! shards holds the single run's points.
#![allow(clippy::unwrap_used)]

use crate::common;

use common::{assert_same_files, files, ok, refused, root, run_args, s};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The Python of the py-usd venv (`$WISP_TOOLS`, default `~/.cache/wisp-tools`).
fn usd_python() -> PathBuf {
    let tools = std::env::var_os("WISP_TOOLS")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(std::env::var_os("HOME").unwrap()).join(".cache/wisp-tools")
        });
    let py = tools.join("py-usd/bin/python");
    assert!(
        py.is_file(),
        "{} missing: run scripts/blender/install.sh",
        py.display()
    );
    py
}

/// Runs `tests/usd/check_usd.py ARGS` under Pixar's USD; it must pass.
fn check_usd(args: &[&str]) {
    let script = root().join("tests/usd/check_usd.py");
    let out = Command::new(usd_python())
        .arg(&script)
        .args(args)
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "check_usd.py {args:?}:\n{text}");
    assert!(
        text.contains("no errors"),
        "check_usd.py {args:?} did not validate:\n{text}"
    );
}

fn two_groups() -> PathBuf {
    root().join("tests/usd/two_groups.json")
}

#[test]
fn usd_stage_holds_the_glb_frames_and_validates() {
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path().join("tg");
    ok(&run_args(
        &two_groups(),
        &cache,
        &["--format", "glb,usd", "-q"],
    ));
    assert!(cache.join("two_groups.usd").is_file());
    check_usd(&["stage", s(&cache)]);
}

#[test]
fn usd_of_a_changing_count_from_convert_validates() {
    // The fixture's count changes halfway and its last frame is empty.
    let tmp = tempfile::tempdir().unwrap();
    let glb = tmp.path().join("anim");
    let fixture = root().join("tests/blender/wisp_fixture.py");
    let made = Command::new(usd_python())
        .arg(&fixture)
        .arg(&glb)
        .args(["--kind", "anim"])
        .output()
        .unwrap();
    assert!(
        made.status.success(),
        "{}",
        String::from_utf8_lossy(&made.stderr)
    );
    let usd = tmp.path().join("anim_usd");
    ok(&[
        "convert",
        s(&glb),
        "--format",
        "usd",
        "--out",
        s(&usd),
        "-q",
    ]);
    check_usd(&["stage", s(&usd), s(&glb)]);
}

#[test]
fn convert_glb_to_usd_gives_the_bytes_of_a_direct_run() {
    let tmp = tempfile::tempdir().unwrap();
    let (glb, direct, converted) = (
        tmp.path().join("glb"),
        tmp.path().join("direct"),
        tmp.path().join("conv"),
    );
    ok(&run_args(&two_groups(), &glb, &["--format", "glb", "-q"]));
    ok(&run_args(
        &two_groups(),
        &direct,
        &["--format", "usd", "-q"],
    ));
    ok(&[
        "convert",
        s(&glb),
        "--format",
        "usd",
        "--out",
        s(&converted),
        "-q",
    ]);
    // Every file, the manifest included.
    assert_same_files(
        &converted,
        &direct,
        "convert glb -> usd vs run --format usd",
    );
}

/// Every frame of two glb caches: same attributes bit for bit but colour,
/// which went through 8-bit sRGB codes: within half a code, which in linear
/// terms is at most 0.5/255 times the sRGB curve's steepest slope (2.28, at 1).
fn assert_glb_frames_match(got: &Path, want: &Path, frames: u32) {
    for f in 1..=frames {
        let name = format!("frame_{f:04}.glb");
        let a = wisp_export::read_glb_frame(&got.join(&name)).unwrap();
        let b = wisp_export::read_glb_frame(&want.join(&name)).unwrap();
        assert_eq!(a.positions, b.positions, "{name}: positions");
        assert_eq!(
            (&a.velocities, &a.ids, &a.radii, &a.ages),
            (&b.velocities, &b.ids, &b.radii, &b.ages),
            "{name}"
        );
        for (x, y) in a.colors.iter().zip(&b.colors) {
            assert!(
                (*x - *y).abs().max_element() <= 0.5 / 255.0 * 2.28 + 1e-6,
                "{name}: colour {x} vs {y}"
            );
        }
    }
}

#[test]
fn convert_glb_ply_glb_round_trips() {
    let tmp = tempfile::tempdir().unwrap();
    let d = |n: &str| tmp.path().join(n);
    ok(&run_args(
        &two_groups(),
        &d("glb"),
        &["--format", "glb", "-q"],
    ));
    ok(&[
        "convert",
        s(&d("glb")),
        "--format",
        "ply",
        "--out",
        s(&d("ply")),
        "-q",
    ]);
    ok(&[
        "convert",
        s(&d("ply")),
        "--format",
        "glb",
        "--out",
        s(&d("glb2")),
        "-q",
    ]);
    assert_glb_frames_match(&d("glb2"), &d("glb"), 12);
    // Once in 8-bit colour, the round trip is exact: ply -> glb -> ply is byte-identical.
    ok(&[
        "convert",
        s(&d("glb2")),
        "--format",
        "ply",
        "--out",
        s(&d("ply2")),
        "-q",
    ]);
    assert_same_files(&d("ply2"), &d("ply"), "ply -> glb -> ply");
}

#[test]
fn referencing_stage_over_three_shards_holds_the_single_run() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = two_groups();
    let whole = tmp.path().join("whole");
    ok(&run_args(&scene, &whole, &["--format", "glb,usd", "-q"]));
    let mut shards = Vec::new();
    for i in 0..3 {
        let d = tmp.path().join(format!("shard-{i}"));
        let shard = format!("{i}/3");
        ok(&[
            "run",
            s(&scene),
            "--shard",
            &shard,
            "--out",
            s(&d),
            "--format",
            "glb,usd",
            "-q",
        ]);
        assert!(
            d.join("two_groups.usd").is_file(),
            "a shard writes its own stage"
        );
        shards.push(d);
    }
    let merged = tmp.path().join("merged");
    let mut args = vec!["merge", "--format", "usd"];
    args.extend(shards.iter().map(|d| s(d)));
    args.extend(["--out", s(&merged), "-q"]);
    ok(&args);
    let stage = merged.join("two_groups.usd");
    check_usd(&["same", s(&stage), s(&whole.join("two_groups.usd"))]);
    let shard_bytes: usize = shards
        .iter()
        .flat_map(|d| files(d))
        .map(|(_, b)| b.len())
        .sum();
    let stage_bytes = std::fs::metadata(&stage).unwrap().len() as usize;
    assert!(
        stage_bytes * 100 < shard_bytes,
        "{stage_bytes} B of {shard_bytes} B of shards"
    );
    // An ordinary merge still writes the whole cache, usd included, byte for byte.
    let full = tmp.path().join("full");
    let mut args = vec!["merge"];
    args.extend(shards.iter().map(|d| s(d)));
    args.extend(["--out", s(&full), "-q"]);
    ok(&args);
    assert_same_files(&full, &whole, "merge of usd shards");
}

#[test]
fn bad_usd_merges_and_converts_are_refused_without_output() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = two_groups();
    let shard = tmp.path().join("s0");
    ok(&[
        "run",
        s(&scene),
        "--shard",
        "0/1",
        "--out",
        s(&shard),
        "--format",
        "glb",
        "-q",
    ]);
    let out = tmp.path().join("out");
    let err = refused(&["merge", "--format", "usd", s(&shard), "--out", s(&out)]);
    assert!(err.contains("no USD stage"), "{err}");
    assert!(!out.exists(), "nothing is created for a refused merge");
    let err = refused(&["merge", "--format", "glb", s(&shard), "--out", s(&out)]);
    assert!(err.contains("--format glb"), "{err}");
    let err = refused(&[
        "convert",
        s(&tmp.path().join("none")),
        "--format",
        "usd",
        "--out",
        s(&out),
    ]);
    assert!(err.contains("manifest.json"), "{err}");
    let err = refused(&["convert", s(&shard), "--format", "usd", "--out", s(&out)]);
    assert!(err.contains("formats"), "{err}");
    let err = refused(&["convert", s(&shard), "--format", "nope", "--out", s(&out)]);
    assert!(err.contains("unknown output format"), "{err}");
    assert!(!out.exists(), "nothing is written for a refused convert");
}

fn spin() -> PathBuf {
    root().join("tests/usd/spin.json")
}

/// What `check_usd.py instancer` expects at `frames` of the glb cache
/// `glb`: ids, positions, orientations (x y z w) and radii (the instance
/// scale is 1), read by wisp's own glb reader.
fn want_instances(glb: &Path, frames: &[u32], out: &Path) {
    let mut all = serde_json::Map::new();
    for &f in frames {
        let d = wisp_export::read_glb_frame(&glb.join(format!("frame_{f:04}.glb"))).unwrap();
        let q: Vec<[f32; 4]> = d
            .orientations
            .unwrap()
            .iter()
            .map(|q| q.to_array())
            .collect();
        let p: Vec<[f32; 3]> = d.positions.iter().map(|p| p.to_array()).collect();
        all.insert(
            f.to_string(),
            serde_json::json!({ "ids": d.ids.unwrap(), "positions": p,
                "orientations": q, "scales": d.radii.unwrap() }),
        );
    }
    let text = serde_json::json!({ "frames": all }).to_string();
    std::fs::write(out, text).unwrap();
}

#[test]
fn oriented_usd_has_point_instancers_with_the_glb_quaternions() {
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path().join("spin");
    ok(&run_args(&spin(), &cache, &["--format", "glb,usd", "-q"]));
    let want = tmp.path().join("want.json");
    want_instances(&cache, &[1, 4, 8], &want);
    check_usd(&["instancer", s(&cache), s(&want)]);
    // The Points prims are as without orientation.
    check_usd(&["stage", s(&cache)]);
    // convert glb -> usd writes the same stage, clips and manifest.
    let glb = tmp.path().join("glb");
    ok(&run_args(&spin(), &glb, &["--format", "glb", "-q"]));
    let converted = tmp.path().join("conv");
    let args = [
        "convert",
        s(&glb),
        "--format",
        "usd",
        "--out",
        s(&converted),
        "-q",
    ];
    ok(&args);
    let direct = tmp.path().join("direct");
    ok(&run_args(&spin(), &direct, &["--format", "usd", "-q"]));
    assert_same_files(
        &converted,
        &direct,
        "convert glb -> usd of an oriented cache",
    );
    // Two shards referenced by one stage hold the same instances.
    let scene = spin();
    let mut shards = Vec::new();
    for i in 0..2 {
        let d = tmp.path().join(format!("shard-{i}"));
        let shard = format!("{i}/2");
        let args = [
            "run",
            s(&scene),
            "--shard",
            &shard,
            "--out",
            s(&d),
            "--format",
            "usd",
            "-q",
        ];
        ok(&args);
        shards.push(d);
    }
    let merged = tmp.path().join("merged");
    ok(&[
        "merge",
        "--format",
        "usd",
        s(&shards[0]),
        s(&shards[1]),
        "--out",
        s(&merged),
        "-q",
    ]);
    check_usd(&["instancer", s(&merged.join("spin.usd")), s(&want)]);
    // An ordinary merge of the shards is the single run, instancers and all, byte for byte.
    let full = tmp.path().join("full");
    ok(&[
        "merge",
        s(&shards[0]),
        s(&shards[1]),
        "--out",
        s(&full),
        "-q",
    ]);
    assert_same_files(&full, &direct, "merge of oriented usd shards");
}
