//! Inputs found by the fuzz targets of `fuzz/` (scripts/fuzz.sh), each named
//! after the crash it caused; the files live in `tests/fuzz_regressions/`.

use std::path::Path;
use wisp_scene::target::Target;

/// Saved targets (`target_glb` fuzz target) that crashed the reader, and what
/// the refusal must say:
/// - a GLB header declaring a length below 12 made the gltf crate subtract
///   with overflow before the `wisp_target` extras were read;
/// - a POSITION naming a missing accessor panicked inside the gltf crate's
///   validation;
/// - the same dangling POSITION behind a key with an invalid UTF-8 byte, which
///   the gltf parser skips unchecked but which made the pre-check's JSON parse
///   fail (so it let the file through).
#[test]
fn fuzz_glb_inputs_are_refused_with_the_reason() {
    let cases: [(&str, &[u8], &[&str]); 3] = [
        (
            "glb_header_length_underflow",
            include_bytes!("../../../../tests/fuzz_regressions/glb_header_length_underflow.bin"),
            &["t.glb", "less than the 12-byte header"],
        ),
        (
            "glb_dangling_position_accessor",
            include_bytes!("../../../../tests/fuzz_regressions/glb_dangling_position_accessor.glb"),
            &["t.glb", "POSITION refers to accessor 0"],
        ),
        (
            "glb_dangling_position_non_utf8_key",
            include_bytes!(
                "../../../../tests/fuzz_regressions/glb_dangling_position_non_utf8_key.glb"
            ),
            &["POSITION refers to accessor 0"],
        ),
    ];
    for (name, bytes, says) in cases {
        let Err(e) = Target::from_glb(bytes, Path::new("t.glb"), |_| None) else {
            panic!("{name}: the target was not refused")
        };
        let msg = e.to_string();
        for s in says {
            assert!(msg.contains(s), "{name}: {msg}");
        }
    }
}
