//! Scene parser and validator: any bytes give a scene or a located error,
//! never a panic. Small valid scenes are also built (shapes sampled, targets
//! assigned) with their relative files resolving to a folder that does not exist.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let file = Path::new("/nonexistent-wisp-fuzz/scene.json");
    let Ok(loaded) = wisp_scene::LoadedScene::from_bytes(data.to_vec(), file) else {
        return;
    };
    // Building emits every particle: keep it to scenes small enough to be quick.
    let particles: u64 = loaded.scene.groups.iter().map(|g| g.count.unwrap_or(0)).sum();
    let steps = loaded.scene.frames as u64 * loaded.scene.substeps as u64;
    if particles <= 2_000 && steps <= 10_000 {
        let _ = loaded.output();
        let _ = loaded.build();
    }
});
