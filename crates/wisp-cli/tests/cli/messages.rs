//! Messages that used to mislead (issue 22, item 6), each now saying what is
//! wrong, on one line, with exit 2.
#![allow(clippy::unwrap_used)]

use crate::common;

use common::{ok, refused, run_args, s, sample, SmallTmpfs};
use std::process::Command;

const GROUP: &str =
    r#""groups": [ { "name": "a", "count": 10, "emit": { "sphere": { "radius": 1 } } } ]"#;

/// A read-only output folder is said to be one, not "No space left on device".
#[test]
fn a_read_only_output_is_not_a_full_disk() {
    let tmp = tempfile::tempdir().unwrap();
    let mnt = tmp.path().join("ro");
    let Some(_fs) = SmallTmpfs::mount_or_skip(&mnt) else {
        return;
    };
    let st = Command::new("mount")
        .args(["-o", "remount,ro"])
        .arg(&mnt)
        .status()
        .unwrap();
    assert!(st.success());
    let out = mnt.join("cache");
    let err = refused(&run_args(&sample("letter_s"), &out, &["-q"]));
    assert!(
        err.contains("cannot be written (Read-only file system"),
        "{err}"
    );
    assert!(!err.contains("No space left"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
}

/// A 50 MB key gives an error line of a few hundred bytes, not 100 MB.
#[test]
fn a_huge_key_gives_a_short_line() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("key.json");
    let key = "k".repeat(50 << 20);
    std::fs::write(
        &scene,
        format!(r#"{{ "wisp": 1, "frames": 2, {GROUP}, "{key}": 1 }}"#),
    )
    .unwrap();
    let err = refused(&["validate", s(&scene)]);
    assert!(err.len() < 2000, "{} bytes", err.len());
    assert!(err.contains("unknown field `kkkk"), "{err}");
    assert!(err.contains("characters)…"), "{err}");
}

/// A shard frame with a damaged position is refused naming its file (the
/// cache writer's error named only a particle): its CRC-32 no longer matches.
#[test]
fn a_damaged_shard_frame_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let d = |n: &str| tmp.path().join(n);
    let scene = sample("letter_s");
    for i in 0..2 {
        let shard = format!("{i}/2");
        ok(&run_args(
            &scene,
            &d(&format!("s{i}")),
            &["--shard", &shard, "-q"],
        ));
    }
    let frame = d("s1").join("state_0005.bin");
    let mut bytes = std::fs::read(&frame).unwrap();
    // The header is 24 bytes; the first particle's x follows (a NaN).
    bytes[24..28].copy_from_slice(&f32::NAN.to_le_bytes());
    std::fs::write(&frame, bytes).unwrap();
    let err = refused(&["merge", s(&d("s0")), s(&d("s1")), "--out", s(&d("m"))]);
    assert!(
        err.contains("s1/state_0005.bin: damaged: its CRC-32 does not match"),
        "{err}"
    );
    assert!(!d("m").exists());
}

/// Every format the README lists for `output.formats` is accepted there.
#[test]
fn scenes_accept_the_pov_styles() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("pov.json");
    std::fs::write(
        &scene,
        format!(
            r#"{{ "wisp": 1, "frames": 2, {GROUP},
  "output": {{ "formats": ["pov-blob", "pov-smoke"], "attributes": ["radius"] }} }}"#
        ),
    )
    .unwrap();
    let out = tmp.path().join("pov");
    ok(&["run", s(&scene), "--out", s(&out), "-q"]);
    assert!(out.join("pov_blob_0002.pov").exists());
    assert!(out.join("pov_smoke_0002.pov").exists());
}

/// What `validate` advises, it takes: its refusals name `--force`, which
/// its `--help` lists.
#[test]
fn validate_takes_the_flag_it_advises() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("big.json");
    std::fs::write(
        &scene,
        r#"{ "wisp": 1, "frames": 3, "groups": [ { "name": "a", "count": 400000000,
             "emit": { "sphere": { "radius": 1 } } } ] }"#,
    )
    .unwrap();
    let err = refused(&["validate", s(&scene)]);
    assert!(err.contains("pass --force"), "{err}");
    let o = common::wisp(&["validate", "--help"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && text.contains("--force"), "{text}");
}

/// The backticked names in `text` that look like format names.
fn format_names(text: &str) -> std::collections::BTreeSet<String> {
    text.split('`')
        .skip(1)
        .step_by(2)
        .filter(|t| {
            !t.is_empty()
                && !t.starts_with('-')
                && t.chars()
                    .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-')
        })
        .map(String::from)
        .collect()
}

/// The README's list of formats is what `output.formats` accepts: the same
/// names as the scene parser's own list of them.
#[test]
fn the_readme_lists_the_formats_scenes_accept() {
    let readme = std::fs::read_to_string(common::root().join("README.md")).unwrap();
    let from = readme
        .find("Formats for `--format` / `output.formats`:")
        .unwrap();
    let paragraph = &readme[from..from + readme[from..].find("\n\n").unwrap()];
    let listed = format_names(paragraph.split_once(':').unwrap().1);
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("f.json");
    let write = |formats: &str| {
        let text = format!(
            r#"{{ "wisp": 1, "frames": 2, {GROUP}, "output": {{ "formats": [{formats}] }} }}"#
        );
        std::fs::write(&scene, text).unwrap();
    };
    write(r#""nope""#);
    let err = refused(&["validate", s(&scene)]);
    let accepted = format_names(err.split_once("expected one of").unwrap().1);
    assert_eq!(listed, accepted, "README: {paragraph}");
    let all: Vec<String> = listed.iter().map(|f| format!("\"{f}\"")).collect();
    write(&all.join(", "));
    ok(&["validate", s(&scene)]);
}

/// A run that overflows although validation let it through (a steering
/// keyframe catching particles at 1e38 m/s) exits 2 naming the field that
/// carries them farthest, never 1 naming a particle.
#[test]
fn a_run_that_overflows_names_the_field() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("fast.json");
    std::fs::write(
        &scene,
        r#"{ "wisp": 1, "fps": 24, "frames": 48,
  "groups": [ { "name": "a", "count": 100, "emit": { "sphere": { "radius": 1 } },
                "velocity": [1e38, 0, 0] } ],
  "keyframes": [ { "boundary": { "group": "a", "start": 1, "end": 1.5,
                   "shape": { "sphere": { "radius": 1 } } } } ] }"#,
    )
    .unwrap();
    ok(&["validate", s(&scene)]);
    let out = tmp.path().join("fast");
    let err = refused(&["run", s(&scene), "--out", s(&out), "-q"]);
    assert!(
        err.contains("fast.json: groups[0].velocity (line 3, col"),
        "{err}"
    );
    assert!(
        err.contains("the run overflowed single precision (frame "),
        "{err}"
    );
    assert!(
        err.contains("a speed of 1e38 m/s carries particles farthest"),
        "{err}"
    );
    assert!(!out.exists());
}

/// A cache frame cut or flipped after the run no longer has the CRC-32 its
/// manifest records: `wisp convert` refuses it, naming the frame.
#[test]
fn a_damaged_frame_is_not_converted() {
    let tmp = tempfile::tempdir().unwrap();
    let cache = tmp.path().join("c");
    ok(&run_args(
        &sample("letter_s"),
        &cache,
        &["--format", "glb", "-q"],
    ));
    let frame = cache.join("frame_0040.glb");
    let mut bytes = std::fs::read(&frame).unwrap();
    let last = bytes.len() - 7;
    bytes[last] ^= 0x01;
    std::fs::write(&frame, &bytes).unwrap();
    let out = tmp.path().join("p");
    let err = refused(&["convert", s(&cache), "--format", "ply", "--out", s(&out)]);
    assert!(
        err.contains("frame_0040.glb: damaged: its CRC-32 is"),
        "{err}"
    );
    assert!(!out.exists());
}
