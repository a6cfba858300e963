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
        // Ids run up to the particles ever born (frames of scenes with
        // births and deaths hold fewer).
        let top = glb_ids.iter().max().map_or(0, |&m| m as usize + 1);
        let mut by_id = vec![usize::MAX; top];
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

/// Three frames of points as another tool would write them (through the
/// OpenVDB shim): frame numbers from 11, ids shuffled, the count changing.
#[cfg(feature = "vdb")]
fn write_foreign_vdb_folder(dir: &Path) -> Vec<Vec<([f32; 3], i32)>> {
    std::fs::create_dir_all(dir).unwrap();
    let mut frames = Vec::new();
    for (k, n) in [40usize, 40, 25].into_iter().enumerate() {
        let id: Vec<i32> = (0..n as i32).rev().collect();
        let position: Vec<[f32; 3]> = id
            .iter()
            .map(|&i| [i as f32 * 0.01, k as f32 * 0.1, -(i as f32) * 0.02])
            .collect();
        let color = vec![[0.2f32, 0.4, 0.8]; n];
        let pscale = vec![0.03f32; n];
        let points = wisp_vdb_sys::PointAttributes {
            position: &position,
            velocity: None,
            color: Some(&color),
            alpha: None,
            pscale: Some(&pscale),
            id: Some(&id),
            age: None,
            orient: None,
        };
        let path = dir.join(format!("sim.{:04}.vdb", 11 + k));
        wisp_vdb_sys::write_points(&path, &points, &wisp_vdb_sys::PointsOptions::default())
            .unwrap();
        frames.push(position.into_iter().zip(id).collect());
    }
    frames
}

#[cfg(feature = "vdb")]
#[test]
fn a_folder_of_foreign_vdb_points_converts_to_a_cache_the_addon_reads() {
    let tmp = tempfile::tempdir().unwrap();
    let folder = tmp.path().join("houdini");
    let want = write_foreign_vdb_folder(&folder);
    let out = tmp.path().join("cache");
    common::ok(&[
        "convert",
        common::s(&folder),
        "--fps",
        "25",
        "--format",
        "glb",
        "--out",
        common::s(&out),
        "-q",
    ]);
    let m = wisp_export::read_manifest(&out).unwrap();
    assert_eq!((m.frame_start, m.frame_end, m.fps), (11, 13, 25.0));
    for (k, frame) in want.iter().enumerate() {
        let got =
            wisp_export::read_glb_frame(&out.join(format!("frame_{:04}.glb", 11 + k))).unwrap();
        let mut frame = frame.clone();
        frame.sort_by_key(|(_, id)| *id);
        let ids: Vec<u32> = frame.iter().map(|(_, i)| *i as u32).collect();
        assert_eq!(
            got.ids.as_deref(),
            Some(&ids[..]),
            "frame {}: in id order",
            11 + k
        );
        // OpenVDB stores a point relative to its voxel: equal to rounding.
        assert_eq!(got.positions.len(), frame.len());
        for (g, (w, _)) in got.positions.iter().zip(&frame) {
            assert!(
                (*g - glam::Vec3::from(*w)).abs().max_element() < 1e-6,
                "{g} vs {w:?}"
            );
        }
        assert_eq!(got.radii.as_deref().unwrap()[0], 0.03);
        assert_eq!(got.colors[0].to_array(), [0.2, 0.4, 0.8, 1.0]);
    }
    // The addon's own reader (bpy-free, as Blender runs it) loads every frame.
    let tools = std::env::var_os("WISP_TOOLS")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| {
            std::path::PathBuf::from(std::env::var_os("HOME").unwrap()).join(".cache/wisp-tools")
        });
    let script = "import sys; sys.path.insert(0, sys.argv[1]); from wisp_blender import cache\n\
                  m = cache.load_manifest(sys.argv[2])\n\
                  print(sum(cache.read_frame(m, f).count for f in range(m.frame_start, m.frame_end + 1)))";
    let o = std::process::Command::new(tools.join("py-tests/bin/python"))
        .args([
            "-c",
            script,
            common::s(&common::root().join("blender_addon")),
            common::s(&out),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(String::from_utf8_lossy(&o.stdout).trim(), "105");
    // Frames must not skip; a wisp cache has its own fps.
    std::fs::remove_file(folder.join("sim.0012.vdb")).unwrap();
    let err = common::refused(&[
        "convert",
        common::s(&folder),
        "--format",
        "glb",
        "--out",
        common::s(&tmp.path().join("x")),
    ]);
    assert!(
        err.contains("sim.0013.vdb") && err.contains("skip"),
        "{err}"
    );
    let err = common::refused(&[
        "convert",
        common::s(&out),
        "--fps",
        "30",
        "--format",
        "ply",
        "--out",
        common::s(&tmp.path().join("y")),
    ]);
    assert!(err.contains("--fps"), "{err}");
}

#[cfg(not(feature = "vdb"))]
#[test]
fn a_vdb_folder_without_the_feature_is_a_clear_user_error() {
    let tmp = tempfile::tempdir().unwrap();
    let folder = tmp.path().join("houdini");
    std::fs::create_dir_all(&folder).unwrap();
    std::fs::write(folder.join("sim.0001.vdb"), b"not read").unwrap();
    let out = tmp.path().join("out");
    let err = common::refused(&[
        "convert",
        common::s(&folder),
        "--format",
        "glb",
        "--out",
        common::s(&out),
    ]);
    assert!(err.contains("--features vdb"), "{err}");
    assert!(!out.exists());
}

#[cfg(feature = "vdb")]
#[test]
fn an_oriented_cache_converts_to_vdb_orient_and_back() {
    let tmp = tempfile::tempdir().unwrap();
    // Two spinning groups whose cache carries `orientation` (glb frames).
    let cache = tmp.path().join("spin");
    let scene = common::root().join("tests/usd/spin.json");
    common::ok(&run_args(&scene, &cache, &["-q"]));
    let vdb = tmp.path().join("vdb");
    common::ok(&[
        "convert",
        common::s(&cache),
        "--format",
        "vdb",
        "--out",
        common::s(&vdb),
        "-q",
    ]);
    // The points files alone are a folder as Houdini writes them: back to glb.
    let folder = tmp.path().join("houdini");
    std::fs::create_dir_all(&folder).unwrap();
    for f in 1..=8 {
        let name = format!("points_{f:04}.vdb");
        std::fs::copy(vdb.join(&name), folder.join(&name)).unwrap();
    }
    let back = tmp.path().join("back");
    common::ok(&[
        "convert",
        common::s(&folder),
        "--format",
        "glb",
        "--out",
        common::s(&back),
        "-q",
    ]);
    let m = wisp_export::read_manifest(&back).unwrap();
    assert!(m.attributes.iter().any(|a| a.name == "orientation"));
    let mut spun = 0;
    for f in [1u32, 4, 8] {
        let want = wisp_export::read_glb_frame(&cache.join(format!("frame_{f:04}.glb"))).unwrap();
        let got = wisp_export::read_glb_frame(&back.join(format!("frame_{f:04}.glb"))).unwrap();
        // Both in id order: the quaternions are the simulated ones, bit for bit.
        assert_eq!(got.ids, want.ids, "frame {f}");
        let (w, g) = (want.orientations.unwrap(), got.orientations.unwrap());
        assert_eq!(g, w, "frame {f}");
        spun += w.iter().filter(|q| q.w.abs() < 0.999).count();
    }
    assert!(spun > 900, "the scene really spins: {spun}");
}
