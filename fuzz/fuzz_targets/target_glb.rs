//! Saved targets (`{ "file": "t.glb" }`): wisp_target extras, then the mesh and its shape.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(target) = wisp_scene::target::Target::from_glb(data, Path::new("t.glb"), |_| None) else {
        return;
    };
    if let Ok(shape) = target.shape() {
        wisp_fuzz::exercise_shape(shape.as_ref());
    }
});
