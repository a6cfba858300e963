//! STL loader (binary and ASCII), then both mesh fills and a few queries
//! (an open soup's volume fill goes through the winding number).
#![no_main]
use libfuzzer_sys::fuzz_target;
use wisp_shapes::TriMesh;

fuzz_target!(|data: &[u8]| {
    let Ok(mesh) = TriMesh::from_stl(data) else {
        return;
    };
    wisp_fuzz::exercise_mesh(&mesh);
});
