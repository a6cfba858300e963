//! Inputs found by the fuzz targets of `fuzz/` (scripts/fuzz.sh), each named
//! after the crash it caused; the files live in `tests/fuzz_regressions/`.

use std::path::Path;
use wisp_io::testing::fuzz_input as input;
use wisp_scene::target::Target;

/// A saved target whose GLB header declares a length below 12 made the gltf
/// crate subtract with overflow before the `wisp_target` extras were read.
#[test]
fn fuzz_glb_header_length_underflow() {
    let bytes = input("glb_header_length_underflow.bin");
    let e = Target::from_glb(&bytes, Path::new("t.glb"), |_| None)
        .err()
        .expect("refused");
    let msg = e.to_string();
    assert!(msg.contains("t.glb"), "{msg}");
    assert!(msg.contains("less than the 12-byte header"), "{msg}");
}

/// `target_glb` fuzz target: a saved target whose POSITION names a missing
/// accessor panicked inside the gltf crate's validation.
#[test]
fn fuzz_glb_dangling_position_accessor() {
    let bytes = input("glb_dangling_position_accessor.glb");
    let msg = Target::from_glb(&bytes, Path::new("t.glb"), |_| None)
        .err()
        .expect("refused")
        .to_string();
    assert!(msg.contains("t.glb"), "{msg}");
    assert!(msg.contains("POSITION refers to accessor 0"), "{msg}");
}

/// `target_glb` fuzz target, again: the same dangling POSITION behind a key
/// with an invalid UTF-8 byte, which the gltf parser skips unchecked but
/// which made the pre-check's JSON parse fail (so it let the file through).
#[test]
fn fuzz_glb_dangling_position_non_utf8_key() {
    let bytes = input("glb_dangling_position_non_utf8_key.glb");
    let msg = Target::from_glb(&bytes, Path::new("t.glb"), |_| None)
        .err()
        .expect("refused")
        .to_string();
    assert!(msg.contains("POSITION refers to accessor 0"), "{msg}");
}
