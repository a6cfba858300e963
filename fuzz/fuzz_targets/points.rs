//! Target point sets (`{ "points": "p.ply" }`): PLY (ascii, binary LE/BE) and glTF.
//! The first byte picks the extension, so both parsers see every input.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((first, rest)) = data.split_first() else {
        return;
    };
    let ext = ["ply", "glb", "gltf"][*first as usize % 3];
    let path = wisp_fuzz::write_scratch(ext, rest);
    if let Ok(points) = wisp_export::read_points(&path) {
        assert!(points.iter().all(|p| p.is_finite()), "non-finite point accepted");
    }
});
