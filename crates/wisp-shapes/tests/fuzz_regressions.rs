//! Inputs found by the fuzz targets of `fuzz/` (scripts/fuzz.sh), each named
//! after the crash it caused; the files live in `tests/fuzz_regressions/`.

use std::path::Path;
use wisp_shapes::TriMesh;

fn input(name: &str) -> Vec<u8> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/fuzz_regressions")
        .join(name);
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// A GLB header declaring a total length below 12 made the gltf crate
/// subtract with overflow (a panic with overflow checks on).
#[test]
fn fuzz_glb_header_length_underflow() {
    let e = TriMesh::from_gltf(&input("glb_header_length_underflow.bin"), |_| None)
        .expect_err("refused");
    assert!(
        e.to_string().contains("less than the 12-byte header"),
        "{e}"
    );
    // A length of exactly 12 is past the check and fails later, in the JSON chunk.
    let mut ok_header = b"glTF".to_vec();
    ok_header.extend(2u32.to_le_bytes());
    ok_header.extend(12u32.to_le_bytes());
    let e = TriMesh::from_gltf(&ok_header, |_| None).expect_err("no JSON chunk");
    assert!(!e.to_string().contains("12-byte header"), "{e}");
}
