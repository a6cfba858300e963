//! `--format vdb` end to end: with the feature, every points file read back
//! through the OpenVDB shim holds exactly what the glb frame holds; without
//! it, asking for vdb is a clear user error.
#![allow(clippy::unwrap_used)]

use crate::common;

use common::{run_args, sample, wisp};
use std::path::Path;

#[cfg(not(feature = "vdb"))]
fn run(out: &Path, formats: &str) -> std::process::Output {
    run_sample("drift_and_return", out, formats)
}

fn run_sample(name: &str, out: &Path, formats: &str) -> std::process::Output {
    let scene = sample(name);
    wisp(&run_args(&scene, out, &["--format", formats, "-q"]))
}

#[cfg(feature = "vdb")]
#[test]
fn points_read_back_through_openvdb_equal_the_glb_frames_for_every_sample() {
    let mut samples: Vec<String> = std::fs::read_dir(common::root().join("samples"))
        .unwrap()
        .filter_map(|e| e.unwrap().file_name().into_string().ok())
        .filter_map(|n| n.strip_suffix(".json").map(str::to_string))
        .collect();
    samples.sort();
    assert!(samples.len() >= 5, "{samples:?}");
    for name in samples {
        check_sample(&name);
    }
}

#[cfg(feature = "vdb")]
fn check_sample(name: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join(name);
    let o = run_sample(name, &out, "glb,vdb");
    assert!(
        o.status.success(),
        "{name}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let manifest = wisp_export::read_manifest(&out).unwrap();
    let last = manifest.frame_end;
    for frame in [1u32, last / 3, last / 2, last] {
        let glb = wisp_export::read_glb_frame(&out.join(format!("frame_{frame:04}.glb"))).unwrap();
        if glb.ids.is_none() {
            panic!("{name}: the sample's glb frames carry no ids");
        }
        let points =
            wisp_vdb_sys::read_points(&out.join(format!("points_{frame:04}.vdb")), Some("points"))
                .unwrap();
        assert_eq!(points.position.len(), glb.len(), "frame {frame}");
        assert!(out.join(format!("density_{frame:04}.vdb")).is_file());
        // OpenVDB stores points by voxel: match by id.
        let ids = points.id.as_ref().expect("id attribute");
        let glb_ids = glb.ids.as_ref().unwrap();
        let mut by_id = vec![usize::MAX; glb.len()];
        for (k, &id) in glb_ids.iter().enumerate() {
            by_id[id as usize] = k;
        }
        let vel = points.velocity.as_ref().unwrap();
        let cd = points.color.as_ref().unwrap();
        let alpha = points.alpha.as_ref().unwrap();
        let pscale = points.pscale.as_ref().unwrap();
        for (j, &id) in ids.iter().enumerate() {
            let k = by_id[id as usize];
            // Positions are stored voxel-relative: equal to float rounding.
            let d = glam::Vec3::from_array(points.position[j]).distance(glb.positions[k]);
            assert!(d < 1e-5, "{name} frame {frame} id {id}: {d} m apart");
            assert_eq!(vel[j], glb.velocities.as_ref().unwrap()[k].to_array());
            let c = glb.colors[k];
            assert_eq!(cd[j], [c.x, c.y, c.z]);
            assert_eq!(alpha[j], c.w);
            assert_eq!(pscale[j], glb.radii.as_ref().unwrap()[k]);
        }
    }
    assert!(manifest.formats.contains_key("vdb"));
}

#[cfg(not(feature = "vdb"))]
#[test]
fn vdb_without_the_feature_says_how_to_enable_it() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("drift");
    let o = run(&out, "glb,vdb");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--features vdb"), "{err}");
    assert!(!out.exists(), "no cache may be written");
}
