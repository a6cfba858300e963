//! PLY mesh loader (vertices and faces, ascii or binary, through wisp-io's
//! PLY reader), then both mesh fills and a few queries.
#![no_main]
use libfuzzer_sys::fuzz_target;
use wisp_shapes::TriMesh;

fuzz_target!(|data: &[u8]| {
    let Ok(mesh) = TriMesh::from_ply(data) else {
        return;
    };
    wisp_fuzz::exercise_mesh(&mesh);
});
