//! glTF / GLB mesh loader (`mesh` shapes, mesh colliders), then both fills.
#![no_main]
use libfuzzer_sys::fuzz_target;
use wisp_shapes::TriMesh;

fuzz_target!(|data: &[u8]| {
    let Ok(mesh) = TriMesh::from_gltf(data, |_| None) else {
        return;
    };
    wisp_fuzz::exercise_mesh(&mesh);
});
