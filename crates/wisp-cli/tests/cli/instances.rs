//! samples/confetti.json end to end: instanced glb frames (EXT_mesh_gpu_instancing
//! over the quad) that pass the Khronos validator, whose orientations tumble
//! before the keyframe and lie flat on its target after, equal in PLY.
#![allow(clippy::unwrap_used)]

use crate::common::{ok, root, run_args};
use glam::Quat;
use std::process::Command;

fn angle(a: Quat, b: Quat) -> f32 {
    let r = a * b.conjugate();
    2.0 * r.xyz().length().atan2(r.w.abs())
}

#[test]
fn confetti_tumbles_lands_flat_and_passes_the_validator() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("confetti");
    let scene = root().join("samples/confetti.json");
    ok(&run_args(&scene, &out, &["--format", "glb,ply", "-q"]));
    let glb = |f: u32| wisp_export::read_glb_frame(&out.join(format!("frame_{f:04}.glb"))).unwrap();
    let ply = |f: u32| wisp_export::read_ply_frame(&out.join(format!("frame_{f:04}.ply"))).unwrap();
    let (early, next, landed) = (glb(20), glb(21), glb(80));
    let q = |d: &wisp_export::FrameData| d.orientations.clone().expect("orientations");
    for f in [1, 20, 56, 80, 144] {
        let d = glb(f);
        assert!(
            q(&d).iter().all(|o| (o.length() - 1.0).abs() < 1e-5),
            "frame {f}"
        );
        // PLY orient_* holds the same quaternions as the instances' ROTATION.
        assert_eq!(ply(f).orientations, d.orientations, "frame {f}");
    }
    // Before the keyframe lands: each card its own way, and turning.
    let e = q(&early);
    let spread = e.iter().map(|o| angle(*o, e[0])).fold(0.0, f32::max);
    assert!(spread > 1.0, "cards barely differ: {spread}");
    let turning = e
        .iter()
        .zip(q(&next))
        .filter(|(a, b)| angle(**a, *b) > 0.02)
        .count();
    assert!(
        turning > e.len() * 9 / 10,
        "only {turning} of {} turn",
        e.len()
    );
    // Held (3 s to 4.5 s): every card faces +Z, on `to`.
    let worst = q(&landed)
        .iter()
        .map(|o| angle(*o, Quat::IDENTITY))
        .fold(0.0, f32::max);
    assert!(worst < 1e-4, "a held card is {worst} rad off");

    let validator = root().join("tools/validate-gltf.js");
    assert!(
        root().join("tools/node_modules/gltf-validator").exists(),
        "the glTF-Validator is not installed: run scripts/install-test-tools.sh (scripts/test.sh does)"
    );
    let frames: Vec<String> = [1, 56, 80, 144]
        .iter()
        .map(|f| {
            out.join(format!("frame_{f:04}.glb"))
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    let o = Command::new("node")
        .arg(&validator)
        .args(&frames)
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&o.stdout);
    assert_eq!(report.lines().count(), frames.len(), "{report}");
    for line in report.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        assert_eq!(v["errors"], 0, "{line}");
        assert_eq!(v["warnings"], 0, "{line}");
    }
    let m = wisp_export::read_manifest(&out).unwrap();
    assert_eq!(m.formats["glb"].extra["instance"], "quad");
    assert!(m.attributes.iter().any(|a| a.name == "orientation"));
    let o = crate::common::wisp(&["inspect", out.to_str().unwrap()]);
    let shown = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && shown.contains("instances of quad, scale 1"),
        "{shown}"
    );
}

/// A mesh file as the instance: its triangles become the instanced mesh
/// (vertices shared), drawn at radius × scale, and the frames still validate.
#[test]
fn a_mesh_file_instance_is_the_frames_mesh() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(
        tmp.path().join("leaf.obj"),
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n",
    )
    .unwrap();
    let scene = tmp.path().join("leaves.json");
    std::fs::write(
        &scene,
        r#"{ "wisp": 1, "frames": 3, "groups": [ { "name": "l", "count": 50, "radius": 0.02,
             "emit": { "sphere": { "center": [0, 1, 0], "radius": 0.5 } }, "spin": { "speed": 3 } } ],
             "output": { "formats": ["glb"], "instance": { "mesh": "leaf.obj", "scale": 2 } } }"#,
    )
    .unwrap();
    let out = tmp.path().join("leaves");
    ok(&run_args(&scene, &out, &["-q"]));
    let path = out.join("frame_0002.glb");
    let bytes = std::fs::read(&path).unwrap();
    let len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let doc: serde_json::Value = serde_json::from_slice(&bytes[20..20 + len]).unwrap();
    let prim = &doc["meshes"][0]["primitives"][0];
    let count =
        |i: &serde_json::Value| doc["accessors"][i.as_u64().unwrap() as usize]["count"].clone();
    assert_eq!(count(&prim["indices"]), 12);
    assert_eq!(count(&prim["attributes"]["POSITION"]), 4);
    assert_eq!(prim["mode"], 4);
    let frame = wisp_export::read_glb_frame(&path).unwrap();
    assert_eq!(frame.len(), 50);
    let m = wisp_export::read_manifest(&out).unwrap();
    assert_eq!(m.formats["glb"].extra["instance"], "leaf.obj");
    assert_eq!(m.formats["glb"].extra["instance_scale"], 2.0);
    let o = Command::new("node")
        .arg(root().join("tools/validate-gltf.js"))
        .arg(&path)
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        (v["errors"].as_u64(), v["warnings"].as_u64()),
        (Some(0), Some(0)),
        "{v}"
    );
}
