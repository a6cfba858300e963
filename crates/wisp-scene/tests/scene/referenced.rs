//! `LoadedScene::referenced_files` (what `wisp watch` watches): every file
//! building a scene went to read, in the order read, a missing one too.

use crate::support::{build, load_at};
use std::path::Path;

fn samples() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../samples")
}

#[test]
fn referenced_files_are_the_files_building_read() {
    let scene = samples().join("referenced.json");
    let text = r#"{"wisp": 1, "frames": 4,
      "groups": [
        {"name": "ring", "count": 50, "emit": {"mesh": {"path": "assets/torus.obj"}},
         "color": {"image": {"path": "assets/sun.png", "width": 2}}},
        {"name": "dot", "count": 5, "emit": {"sphere": {"center": [0, 0, 0], "radius": 1}}}],
      "keyframes": [{"position": {"group": "dot", "start": 0, "end": 0.1,
        "target": {"image": {"path": "assets/sun.png", "width": 1}}}}]}"#;
    let loaded = load_at(text, &scene);
    assert!(
        loaded.referenced_files().is_empty(),
        "nothing read before building"
    );
    build(&loaded);
    let folder = samples();
    assert_eq!(
        loaded.referenced_files(),
        [
            folder.join("assets/torus.obj"),
            folder.join("assets/sun.png")
        ],
        "each file once, in the order read"
    );

    let missing = text.replace(
        r#"{"image": {"path": "assets/sun.png", "width": 1}}"#,
        r#"{"points": "assets/nowhere.ply"}"#,
    );
    let loaded = load_at(&missing, &scene);
    assert!(wisp_scene::build(&loaded).is_err());
    assert!(
        loaded
            .referenced_files()
            .contains(&folder.join("assets/nowhere.ply")),
        "{:?}",
        loaded.referenced_files()
    );
}
