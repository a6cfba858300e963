//! Warnings: valid scenes whose settings do nothing useful get one line on
//! stderr naming the file and the field, and still run (exit 0).
#![allow(clippy::unwrap_used)]

use crate::common;

use common::{ok, run_args, s};

const SCENE: &str = r#"{ "wisp": 1, "seed": 1, "frames": 30,
  "groups": [ { "name": "a", "count": 400, "emit": { "box": { "min": [-1, 0, -1], "max": [1, 1, 1] } } } ],
  "forces": [ { "turbulence": { "amplitude": 3.0 } } ],
  "keyframes": [
    { "boundary": { "group": "a", "start": 0.1, "end": 0.5, "confine": 0.5, "plausibility": {},
        "shape": { "sphere": { "center": [0, 0, 0], "radius": 0.5 } } } },
    { "density": { "group": "a", "start": 0.6, "end": 1.0, "refine": "none",
        "source": { "box": { "min": [-5, -5, -5], "max": [5, 5, 5] } },
        "targets": [ { "region": { "box": { "min": [2, 0, 0], "max": [2.3, 0.3, 0.3] } }, "count": 200 },
                     { "region": { "box": { "min": [-2.3, 0, 0], "max": [-2, 0.3, 0.3] } }, "count": 200 } ] } } ] }"#;

fn warnings(err: &str) -> Vec<&str> {
    err.lines().filter(|l| l.starts_with("warning: ")).collect()
}

#[test]
fn useless_settings_are_warned_about_and_the_scene_still_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("warn.json");
    std::fs::write(&scene, SCENE).unwrap();
    let err = ok(&["validate", s(&scene)]);
    let w = warnings(&err);
    assert_eq!(w.len(), 2, "{err}");
    assert!(
        w[0].contains("warn.json: keyframes[0].boundary.plausibility")
            && w[0].contains("randomness 0")
    );
    assert!(w[1].contains("keyframes[0].boundary.confine") && w[1].contains("morph_from"));

    let out = tmp.path().join("cache");
    let err = ok(&run_args(&scene, &out, &["--quiet"]));
    let w = warnings(&err);
    assert_eq!(w.len(), 3, "{err}");
    assert!(
        w[2].contains("keyframes[1].density.refine") && w[2].contains("on their destination"),
        "{err}"
    );
    assert!(out.join("manifest.json").is_file());
}

#[test]
fn the_samples_draw_no_warning() {
    for sample in [
        "square_to_triangle",
        "text_morph",
        "ball_to_torus",
        "howdy",
        "density_split",
        "obstacle",
        "wipe",
    ] {
        let err = ok(&["validate", s(&common::sample(sample))]);
        assert!(warnings(&err).is_empty(), "{sample}: {err}");
    }
}

#[test]
fn a_stagger_beside_colliders_is_warned_that_it_is_not_routed() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = tmp.path().join("stagger.json");
    let text = r#"{ "wisp": 1, "seed": 1, "frames": 20,
      "groups": [ { "name": "a", "count": 100, "emit": { "sphere": { "center": [0, 1, 0], "radius": 0.3 } } } ],
      "colliders": [ { "plane": { "point": [0, 0, 0], "normal": [0, 1, 0] } } ],
      "keyframes": [
        { "boundary": { "group": "a", "start": 0.1, "end": 0.6, "stagger": { "by": "x", "spread": 0.2 },
            "shape": { "sphere": { "center": [1, 1, 0], "radius": 0.3 } } } },
        { "boundary": { "group": "a", "start": 0.6, "end": 0.8, "stagger": { "by": "x", "spread": 0.1 },
            "avoid_colliders": false,
            "shape": { "sphere": { "center": [0, 1, 0], "radius": 0.3 } } } } ] }"#;
    std::fs::write(&scene, text).unwrap();
    let err = ok(&["validate", s(&scene)]);
    let w = warnings(&err);
    assert_eq!(w.len(), 1, "{err}");
    assert!(
        w[0].contains("stagger.json: keyframes[0].boundary.stagger") && w[0].contains("routed"),
        "{err}"
    );
}

#[test]
fn an_open_mesh_whose_winding_number_is_ambiguous_warns_once_and_still_fills() {
    let tmp = tempfile::tempdir().unwrap();
    let mesh = tmp.path().join("open_box.obj");
    std::fs::copy(common::root().join("tests/bad_scenes/open_box.obj"), &mesh).unwrap();
    let scene = tmp.path().join("open.json");
    std::fs::write(
        &scene,
        r#"{ "wisp": 1, "frames": 12, "groups": [ { "name": "a", "count": 300,
  "emit": { "mesh": { "path": "open_box.obj" } } } ],
  "colliders": [ { "mesh": { "path": "open_box.obj", "translate": [3, 0, 0] } } ] }"#,
    )
    .unwrap();
    let err = ok(&["validate", s(&scene)]);
    let w = warnings(&err);
    assert_eq!(w.len(), 2, "{err}");
    for (line, at) in w
        .iter()
        .zip(["groups[0].emit.mesh.path", "colliders[0].mesh.path"])
    {
        assert!(
            line.contains(&format!("open.json: {at}: "))
                && line.contains("open_box.obj: the mesh is not closed")
                && line.contains("ambiguous"),
            "{line}"
        );
    }
    let out = tmp.path().join("cache");
    assert_eq!(
        warnings(&ok(&run_args(&scene, &out, &["--quiet"]))).len(),
        2
    );
    let target = tmp.path().join("t.glb");
    let err = ok(&["boundary", s(&mesh), "--out", s(&target)]);
    assert_eq!(warnings(&err).len(), 1, "{err}");
    assert!(target.is_file());
}
