//! Inputs found by the fuzz targets of `fuzz/` (scripts/fuzz.sh), each named
//! after the crash it caused; the files live in `tests/fuzz_regressions/`.
#![allow(clippy::unwrap_used)] // tests: a panic is the failure report

use std::path::{Path, PathBuf};
use wisp_io::testing::fuzz_input as input;

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).expect("write the input");
    p
}

/// `cache_frame` fuzz target: a GLB header declaring a total length below 12
/// made the gltf crate subtract with overflow (a panic in builds with overflow
/// checks). Every glTF reader of this crate now refuses it, naming the file.
#[test]
fn fuzz_glb_header_length_underflow() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let crash = input("glb_header_length_underflow.bin");
    let mut v2 = b"glTF".to_vec();
    v2.extend(2u32.to_le_bytes());
    v2.extend(0u32.to_le_bytes());
    v2.extend(b"JSON");
    for (name, bytes) in [("crash.glb", crash), ("v2.glb", v2)] {
        let path = write(tmp.path(), name, &bytes);
        for e in [
            wisp_export::read_glb_frame(&path)
                .expect_err("refused")
                .to_string(),
            wisp_export::read_points(&path)
                .expect_err("refused")
                .to_string(),
        ] {
            assert!(e.contains(name), "{e}");
            assert!(e.contains("less than the 12-byte header"), "{e}");
        }
    }
}

/// `target_glb` fuzz target (the same bytes reach the point reader): a
/// POSITION naming a missing accessor panicked in the gltf crate's validation.
#[test]
fn fuzz_glb_dangling_position_accessor() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let path = write(
        tmp.path(),
        "p.glb",
        &input("glb_dangling_position_accessor.glb"),
    );
    let e = wisp_export::read_points(&path)
        .expect_err("refused")
        .to_string();
    assert!(
        e.contains("p.glb") && e.contains("POSITION refers to accessor 0"),
        "{e}"
    );
}

/// The dangling POSITION behind a key with an invalid UTF-8 byte (ignored
/// unchecked by the gltf parser) must be caught by the point reader too.
#[test]
fn fuzz_glb_dangling_position_non_utf8_key() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let path = write(
        tmp.path(),
        "p.glb",
        &input("glb_dangling_position_non_utf8_key.glb"),
    );
    let e = wisp_export::read_points(&path)
        .expect_err("refused")
        .to_string();
    assert!(e.contains("POSITION refers to accessor 0"), "{e}");
}
