//! The cache writer end to end: round trips of every attribute through glb and
//! ply, id encodings, atomic install and clean-up, replacement, manifest,
//! determinism across thread counts, and fuzzing of the frame readers.
#![allow(clippy::unwrap_used)] // tests: a panic is the failure report

use std::path::{Path, PathBuf};

use glam::{Quat, Vec3, Vec4};
use wisp_core::{Frame, FrameSink};
use wisp_export::manifest::{parse_manifest, Group};
use wisp_export::ply::{linear_to_srgb8, srgb8_to_linear};
use wisp_export::state::StateFrame;
use wisp_export::{
    read_glb_frame, read_manifest, read_ply_frame, read_points, Attributes, CacheWriter,
    EncoderConfig, EncoderRegistry, ExportError, FileInfo, FrameData, FrameEncoder, IdEncoding,
    RunInfo, WriterOptions,
};

/// Frame `number` of a deterministic, irregular particle set whose ids start at `first_id`.
fn make_frame(number: u32, n: usize, first_id: u32) -> StateFrame {
    let t = (number - 1) as f32 / 24.0;
    let f =
        |i: usize, k: u32| ((i as f32 * 0.618_034 + k as f32 * 0.414_213 + t).fract() - 0.5) * 3.0;
    StateFrame {
        number,
        time: t,
        position: (0..n)
            .map(|i| Vec3::new(f(i, 1), f(i, 2) + 1.0, f(i, 3)))
            .collect(),
        velocity: (0..n)
            .map(|i| Vec3::new(f(i, 4), -f(i, 5), f(i, 6) * 1e-3))
            .collect(),
        color: (0..n)
            .map(|i| {
                Vec4::new(
                    (f(i, 7) / 3.0 + 0.5).clamp(0.0, 1.0),
                    (f(i, 8) / 3.0 + 0.5).clamp(0.0, 1.0),
                    (i % 256) as f32 / 255.0,
                    (f(i, 9) / 3.0 + 0.5).clamp(0.0, 1.0),
                )
            })
            .collect(),
        radius: (0..n).map(|i| 0.01 + (i % 7) as f32 * 1e-3).collect(),
        id: (0..n as u32).map(|i| first_id + i).collect(),
        age: (0..n).map(|i| t + i as f32 * 1e-4).collect(),
        orientation: (0..n)
            .map(|i| Quat::from_xyzw(f(i, 10), f(i, 11), f(i, 12), f(i, 13) + 0.1).normalize())
            .collect(),
    }
}

fn run_info(frames: u32, particles: u32) -> RunInfo {
    RunInfo {
        scene: "test.json".into(),
        scene_hash: "sha256:00".into(),
        seed: 42,
        fps: 24.0,
        substeps: 4,
        frame_start: 1,
        frame_end: frames,
        groups: vec![Group {
            name: "smoke".into(),
            first: 0,
            count: particles,
        }],
        wisp_version: "0.1.0".into(),
        target_bounds: None,
        floor: None,
    }
}

fn hidden_siblings(dir: &Path) -> Vec<String> {
    let mut v = file_names(dir.parent().expect("parent"));
    v.retain(|n| n.starts_with('.'));
    v
}

/// The names in `folder`, sorted.
fn file_names(folder: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(folder)
        .expect("list")
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// Nothing hidden left beside `dir` (no temporary folder or file).
fn assert_no_hidden_siblings(dir: &Path) {
    let left = hidden_siblings(dir);
    assert!(left.is_empty(), "{left:?}");
}

/// Writes `frames` into `dir` with the builtin formats.
fn write_cache(
    dir: &Path,
    formats: &[&str],
    attributes: Attributes,
    frames: &[StateFrame],
    run: RunInfo,
) -> Result<wisp_export::CacheSummary, ExportError> {
    let mut w = CacheWriter::new(dir, formats, attributes, run)?;
    for f in frames {
        w.push(&f.frame())?;
    }
    w.commit()
}

#[test]
fn glb_round_trip_every_attribute() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("cache");
    let frames: Vec<StateFrame> = (1..=3).map(|k| make_frame(k, 1000, 0)).collect();
    let summary =
        write_cache(&dir, &["glb"], Attributes::ALL, &frames, run_info(3, 1000)).expect("write");
    assert_eq!(summary.files, 4);
    for f in &frames {
        let path = dir.join(format!("frame_{:04}.glb", f.number));
        let back = read_glb_frame(&path).expect("read glb");
        assert_eq!(back, FrameData::from_frame(&f.frame(), Attributes::ALL));
        // Our frames are valid point sets too.
        assert_eq!(read_points(&path).expect("points"), f.position);
    }
    assert_no_hidden_siblings(&dir);
}

/// Instanced frames (EXT_mesh_gpu_instancing over the quad) read back as the
/// same frame as point frames: TRANSLATION, ROTATION and `_COLOR_0` are the
/// positions, orientations and colours; SCALE is radius × the instance scale.
#[test]
fn instanced_glb_round_trips_and_scales_by_radius() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("cache");
    let frames: Vec<StateFrame> = (1..=2).map(|k| make_frame(k, 300, 0)).collect();
    let options = WriterOptions {
        instance: Some(std::sync::Arc::new(wisp_export::InstanceMesh::quad(1.5))),
        ..WriterOptions::default()
    };
    let registry = EncoderRegistry::builtin();
    let mut w = CacheWriter::with_registry(
        &dir,
        &["glb"],
        Attributes::ALL,
        run_info(2, 300),
        &registry,
        options,
    )
    .expect("writer");
    for f in &frames {
        w.push(&f.frame()).expect("push");
    }
    w.commit().expect("commit");
    for f in &frames {
        let path = dir.join(format!("frame_{:04}.glb", f.number));
        let back = read_glb_frame(&path).expect("read glb");
        assert_eq!(back, FrameData::from_frame(&f.frame(), Attributes::ALL));
        let bytes = std::fs::read(&path).unwrap();
        let doc = gltf::Gltf::from_slice(&bytes).expect("gltf");
        assert_eq!(
            doc.extensions_used().collect::<Vec<_>>(),
            ["EXT_mesh_gpu_instancing"]
        );
        let node = doc.nodes().next().unwrap();
        let ext = node
            .extension_value("EXT_mesh_gpu_instancing")
            .expect("extension");
        let scale = ext["attributes"]["SCALE"].as_u64().unwrap() as usize;
        let a = doc.accessors().nth(scale).unwrap();
        assert_eq!(
            (a.count(), a.dimensions()),
            (300, gltf::accessor::Dimensions::Vec3)
        );
        let view = a.view().unwrap();
        let bin = doc.blob.as_deref().unwrap();
        let at = view.offset() + a.offset();
        for (i, r) in f.radius.iter().enumerate() {
            for k in 0..3 {
                let o = at + 12 * i + 4 * k;
                let s = f32::from_le_bytes(bin[o..o + 4].try_into().unwrap());
                assert_eq!(s, r * 1.5, "particle {i}");
            }
        }
        let prim = node.mesh().unwrap().primitives().next().unwrap();
        assert_eq!(prim.mode(), gltf::mesh::Mode::Triangles);
    }
    let m = read_manifest(&dir).expect("manifest");
    assert_eq!(m.formats["glb"].extra["instance"], "quad");
    assert_eq!(m.formats["glb"].extra["instance_scale"], 1.5);
}

#[test]
fn glb_without_optional_attributes_has_none_of_them() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("c");
    let frames = vec![make_frame(1, 10, 0)];
    write_cache(
        &dir,
        &["glb", "ply"],
        Attributes::NONE,
        &frames,
        run_info(1, 10),
    )
    .expect("write");
    let g = read_glb_frame(&dir.join("frame_0001.glb")).expect("glb");
    assert_eq!(
        g,
        FrameData::from_frame(&frames[0].frame(), Attributes::NONE)
    );
    let p = read_ply_frame(&dir.join("frame_0001.ply")).expect("ply");
    assert!(p.velocities.is_none() && p.ids.is_none() && p.radii.is_none() && p.ages.is_none());
    let m = read_manifest(&dir).expect("manifest");
    let names: Vec<&str> = m.attributes.iter().map(|a| a.name.as_str()).collect();
    assert_eq!(names, ["position", "color"]);
}

#[test]
fn ply_round_trip_every_attribute() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("cache");
    let frames: Vec<StateFrame> = (1..=2).map(|k| make_frame(k, 777, 0)).collect();
    write_cache(&dir, &["ply"], Attributes::ALL, &frames, run_info(2, 777)).expect("write");
    for f in &frames {
        let path = dir.join(format!("frame_{:04}.ply", f.number));
        let back = read_ply_frame(&path).expect("read ply");
        assert_eq!(back.number, Some(f.number));
        assert_eq!(back.time, Some(f.time));
        assert_eq!(back.positions, f.position);
        assert_eq!(back.velocities.as_deref(), Some(&f.velocity[..]));
        assert_eq!(back.ids.as_deref(), Some(&f.id[..]));
        assert_eq!(back.radii.as_deref(), Some(&f.radius[..]));
        assert_eq!(back.ages.as_deref(), Some(&f.age[..]));
        assert_eq!(back.orientations.as_deref(), Some(&f.orientation[..]));
        // Colours are 8-bit sRGB on disk: equal after quantisation.
        for (a, b) in back.colors.iter().zip(&f.color) {
            for k in 0..3 {
                assert_eq!(linear_to_srgb8(a[k]), linear_to_srgb8(b[k]));
            }
            assert_eq!((a.w * 255.0).round(), (b.w * 255.0).round());
        }
        assert_eq!(read_points(&path).expect("points"), f.position);
    }
    // The header a MeshLab/Houdini user sees.
    let bytes = std::fs::read(dir.join("frame_0001.ply")).expect("read");
    let end = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .expect("end_header");
    let header = std::str::from_utf8(&bytes[..end]).expect("ascii header");
    assert!(header.starts_with("ply\nformat binary_little_endian 1.0\n"));
    assert!(header.contains(
        "element vertex 777\nproperty float x\nproperty float y\nproperty float z\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar alpha\n\
         property float vx\nproperty float vy\nproperty float vz\nproperty uint id\n\
         property float radius\nproperty float age\nproperty float orient_x\n\
         property float orient_y\nproperty float orient_z\nproperty float orient_w\n"
    ));
    assert_eq!(bytes.len() - end - 11, 777 * (12 + 4 + 12 + 4 + 4 + 4 + 16));
}

#[test]
fn srgb_quantisation_round_trips_every_code() {
    for v in 0..=255u8 {
        assert_eq!(linear_to_srgb8(srgb8_to_linear(v)), v);
    }
    assert_eq!(linear_to_srgb8(0.5), 188);
    assert_eq!(linear_to_srgb8(f32::NAN), 0);
    assert_eq!(linear_to_srgb8(7.0), 255);
}

/// Writes `f` as a glb and ply cache of `run` into `dir`, checks the id
/// encoding the manifest names and returns the glb frame read back.
fn id_cache(dir: &Path, f: &StateFrame, run: &RunInfo, encoding: &str) -> FrameData {
    let s = write_cache(
        dir,
        &["glb", "ply"],
        Attributes::ALL,
        std::slice::from_ref(f),
        run.clone(),
    )
    .expect("write");
    let named = s.manifest.attribute("id").and_then(|a| a.encoding.clone());
    assert_eq!(named.as_deref(), Some(encoding));
    read_glb_frame(&dir.join("frame_0001.glb")).expect("glb")
}

#[test]
fn ids_exact_at_the_f32_limit_and_beyond_it() {
    let tmp = tempfile::tempdir().expect("tempdir");
    // Largest f32-exact id: 2^24 - 1, cache of 2^24 ids.
    let dir = tmp.path().join("f32");
    let f = make_frame(1, 3, (1 << 24) - 3);
    let mut run = run_info(1, 1 << 24);
    let back = id_cache(&dir, &f, &run, "f32");
    assert_eq!(
        back.ids,
        Some(vec![(1 << 24) - 3, (1 << 24) - 2, (1 << 24) - 1])
    );

    // Above 2^24: the u16x2 path, exact up to u32::MAX.
    let dir = tmp.path().join("u16");
    let mut f = make_frame(1, 4, 0);
    f.id = vec![1 << 24, (1 << 24) + 1, 0x1234_5678, u32::MAX];
    run.groups[0].count = u32::MAX;
    let back = id_cache(&dir, &f, &run, "u16x2");
    assert_eq!(back.ids.as_deref(), Some(&f.id[..]));
    let back = read_ply_frame(&dir.join("frame_0001.ply")).expect("ply");
    assert_eq!(back.ids.as_deref(), Some(&f.id[..]));

    // An id the f32 encoding cannot hold is an error, not a silently rounded id.
    let dir = tmp.path().join("bad");
    let r = write_cache(&dir, &["glb"], Attributes::ALL, &[f], run_info(1, 4));
    let msg = r.expect_err("f32 cache with an id above 2^24").to_string();
    assert!(msg.contains("2^24"), "{msg}");
    assert!(!dir.exists());
    assert_no_hidden_siblings(&dir);
}

/// An encoder that fails on frame `fail_at`.
struct Failing {
    fail_at: u32,
}

impl FrameEncoder for Failing {
    fn name(&self) -> &str {
        "failing"
    }
    fn manifest_entry(&self) -> wisp_export::manifest::FormatEntry {
        wisp_export::manifest::FormatEntry::new("fail_%04d.bin")
    }
    fn encode(&mut self, frame: &Frame<'_>, dir: &Path) -> Result<Vec<FileInfo>, ExportError> {
        if frame.number == self.fail_at {
            return Err(ExportError::io(
                dir.join("fail.bin"),
                std::io::Error::other("disk full"),
            ));
        }
        let path = dir.join(format!("fail_{:04}.bin", frame.number));
        std::fs::write(&path, b"x").map_err(|e| ExportError::io(&path, e))?;
        Ok(vec![FileInfo {
            path,
            bytes: 1,
            crc32: None,
        }])
    }
}

fn failing_registry() -> EncoderRegistry {
    let mut r = EncoderRegistry::builtin();
    r.register(
        "failing",
        |_c: &EncoderConfig| -> Result<Box<dyn FrameEncoder>, ExportError> {
            Ok(Box::new(Failing { fail_at: 3 }))
        },
    );
    r
}

#[test]
fn a_failing_sink_leaves_no_folder_and_no_temp_folder() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("cache");
    let mut w = CacheWriter::with_registry(
        &dir,
        &["glb", "failing"],
        Attributes::default(),
        run_info(10, 50),
        &failing_registry(),
        WriterOptions {
            queue_depth: 0,
            ..WriterOptions::default()
        },
    )
    .expect("writer");
    assert!(w.temp_dir().exists());
    let temp = w.temp_dir().to_path_buf();
    let name = temp
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    assert_eq!(name, format!(".cache.partial-{}", std::process::id()));
    let frames: Vec<StateFrame> = (1..=10).map(|k| make_frame(k, 50, 0)).collect();
    let mut err = None;
    for f in &frames {
        if let Err(e) = w.write_frame(&f.frame()) {
            err = Some(e.to_string());
            break;
        }
    }
    // The error surfaces at a later push or at finish, naming the cause.
    let err = match err {
        Some(e) => e,
        None => w
            .finish()
            .expect_err("finish after a failed frame")
            .to_string(),
    };
    assert!(err.contains("disk full"), "{err}");
    drop(w);
    assert!(!dir.exists());
    assert!(!temp.exists());
    assert_no_hidden_siblings(&dir);
}

#[test]
fn a_panic_mid_run_leaves_nothing() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("cache");
    let d = dir.clone();
    let r = std::panic::catch_unwind(move || {
        let mut w = CacheWriter::new(&d, &["glb", "ply"], Attributes::ALL, run_info(5, 20))
            .expect("writer");
        for k in 1..=3 {
            w.push(&make_frame(k, 20, 0).frame()).expect("push");
        }
        panic!("solver bug");
    });
    assert!(r.is_err());
    assert!(!dir.exists());
    assert_no_hidden_siblings(&dir);
}

#[test]
fn missing_or_out_of_order_frames_are_errors() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("cache");
    let mut w = CacheWriter::new(&dir, &["glb"], Attributes::ALL, run_info(3, 20)).expect("writer");
    w.push(&make_frame(1, 20, 0).frame()).expect("push 1");
    let msg = w
        .push(&make_frame(3, 20, 0).frame())
        .expect_err("skip")
        .to_string();
    assert!(msg.contains("expected frame 2"), "{msg}");
    let mut bad = make_frame(2, 20, 0);
    bad.age.pop();
    let msg = w.push(&bad.frame()).expect_err("short age").to_string();
    assert!(msg.contains("age has 19 values for 20 positions"), "{msg}");
    w.push(&make_frame(2, 20, 0).frame()).expect("push 2");
    let msg = w.commit().expect_err("frame 3 missing").to_string();
    assert!(msg.contains("only frames 1..3 of 1..=3"), "{msg}");
    drop(w);
    assert!(!dir.exists());
    assert_no_hidden_siblings(&dir);
}

#[test]
fn a_non_finite_position_is_an_error_naming_the_particle() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("cache");
    let mut f = make_frame(1, 20, 0);
    f.position[7].y = f32::NAN;
    let msg = write_cache(&dir, &["glb"], Attributes::ALL, &[f], run_info(1, 20))
        .expect_err("NaN")
        .to_string();
    assert!(msg.contains("particle 7"), "{msg}");
    assert!(!dir.exists());
}

/// The manifest lists every file but itself, and the CRC-32 of each written
/// (pc2's growing file too, read back at commit), equal to the bytes on disk.
#[test]
fn the_manifest_lists_the_files_with_their_crc() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("cache");
    let a: Vec<StateFrame> = (1..=3).map(|k| make_frame(k, 30, 0)).collect();
    write_cache(
        &dir,
        &["glb", "ply", "pc2"],
        Attributes::ALL,
        &a,
        run_info(3, 30),
    )
    .expect("cache");
    let m = read_manifest(&dir).expect("manifest");
    let mut names = file_names(&dir);
    names.retain(|n| n != "manifest.json");
    assert_eq!(m.files, names);
    // Every file: pc2's growing file is read back once at commit.
    assert_eq!(m.crc32.len(), 7, "{:?}", m.crc32);
    assert!(m.crc32.contains_key("particles_from_0001.pc2"));
    for (name, crc) in &m.crc32 {
        let bytes = std::fs::read(dir.join(name)).expect("read");
        assert_eq!(crc32fast::hash(&bytes), *crc, "{name}");
    }
}

#[test]
fn replacing_an_existing_cache() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("cache");
    let a: Vec<StateFrame> = (1..=4).map(|k| make_frame(k, 30, 0)).collect();
    write_cache(&dir, &["glb", "ply"], Attributes::ALL, &a, run_info(4, 30)).expect("first");
    let b: Vec<StateFrame> = (1..=2).map(|k| make_frame(k, 5, 0)).collect();
    write_cache(&dir, &["glb"], Attributes::NONE, &b, run_info(2, 5)).expect("second");
    let m = read_manifest(&dir).expect("manifest");
    assert_eq!((m.frame_end, m.particle_count), (2, 5));
    assert_eq!(
        file_names(&dir),
        ["frame_0001.glb", "frame_0002.glb", "manifest.json"]
    );
    assert_no_hidden_siblings(&dir);
}

#[test]
fn refuses_to_replace_a_folder_that_is_not_a_cache() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("Documents");
    std::fs::create_dir(&dir).expect("mkdir");
    std::fs::write(dir.join("thesis.tex"), b"precious").expect("write");
    let msg = CacheWriter::new(&dir, &["glb"], Attributes::ALL, run_info(1, 1))
        .expect_err("not a cache")
        .to_string();
    assert!(msg.contains("not a wisp cache"), "{msg}");
    assert_eq!(
        std::fs::read(dir.join("thesis.tex")).expect("still there"),
        b"precious"
    );
    assert_no_hidden_siblings(&dir);
    // An empty folder is fine.
    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).expect("mkdir");
    write_cache(
        &empty,
        &["glb"],
        Attributes::ALL,
        &[make_frame(1, 3, 0)],
        run_info(1, 3),
    )
    .expect("into an empty folder");
    assert!(empty.join("manifest.json").exists());
}

#[test]
fn unknown_and_duplicate_formats_are_errors() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("cache");
    let msg = CacheWriter::new(&dir, &["glb", "fbx"], Attributes::ALL, run_info(1, 1))
        .expect_err("fbx")
        .to_string();
    assert!(
        msg.starts_with("unknown output format \"fbx\" (known: glb, ") && msg.contains("ply"),
        "{msg}"
    );
    let msg = CacheWriter::new(&dir, &["glb", "glb"], Attributes::ALL, run_info(1, 1))
        .expect_err("twice")
        .to_string();
    assert!(msg.contains("twice"), "{msg}");
    assert!(!dir.exists());
    assert_no_hidden_siblings(&dir);
}

#[test]
fn stale_temp_folders_of_dead_processes_are_removed() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("cache");
    // pid 4194304 is above Linux's pid_max limit: never alive.
    let stale = tmp.path().join(".cache.partial-4194304");
    std::fs::create_dir(&stale).expect("mkdir");
    let other = tmp.path().join(".othercache.partial-4194304");
    std::fs::create_dir(&other).expect("mkdir");
    write_cache(
        &dir,
        &["glb"],
        Attributes::ALL,
        &[make_frame(1, 3, 0)],
        run_info(1, 3),
    )
    .expect("write");
    if Path::new("/proc/self").exists() {
        assert!(!stale.exists());
    }
    assert!(other.exists(), "another cache's folder is left alone");
}

#[test]
fn manifest_round_trip_and_content() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("cache");
    let mut frames: Vec<StateFrame> = (1..=3).map(|k| make_frame(k, 40, 0)).collect();
    let s = write_cache(
        &dir,
        &["ply", "glb"],
        Attributes::ALL,
        &frames,
        run_info(3, 40),
    )
    .expect("write");
    let m = read_manifest(&dir).expect("read");
    assert_eq!(m, s.manifest);
    assert_eq!(
        read_manifest(&dir.join("manifest.json")).expect("by file"),
        m
    );
    assert_eq!(m.format, "wisp-cache");
    assert_eq!((m.frame_start, m.frame_end, m.particle_count), (1, 3, 40));
    assert!(m.fixed_count);
    assert_eq!(m.formats.keys().collect::<Vec<_>>(), ["glb", "ply"]);
    assert_eq!(m.formats["glb"].pattern, "frame_%04d.glb");
    assert_eq!(
        m.frame_path(&dir, "ply", 12),
        Some(dir.join("frame_0012.ply"))
    );
    assert_eq!(m.frames.len(), 3);
    for (e, f) in m.frames.iter().zip(&frames) {
        assert_eq!((e.frame, e.time, e.count), (f.number, f.time, 40));
        let b = e.bounds.expect("bounds");
        let lo = f.position.iter().fold(Vec3::INFINITY, |a, p| a.min(*p));
        let hi = f.position.iter().fold(Vec3::NEG_INFINITY, |a, p| a.max(*p));
        assert_eq!((b.min, b.max), (lo.to_array(), hi.to_array()));
    }
    let all = m.bounds.expect("bounds");
    assert!(all.min[0] <= m.frames[1].bounds.expect("b").min[0]);

    // Later versions of format 1 may add fields: ignored.
    let text = std::fs::read_to_string(dir.join("manifest.json")).expect("read");
    let added = text.replacen('{', "{\n  \"shards\": [1, 2],", 1);
    assert_eq!(
        parse_manifest(Path::new("m.json"), &added).expect("extra field"),
        m
    );
    // Another format_version is refused with its number.
    let v2 = text.replace("\"format_version\": 1", "\"format_version\": 2");
    let msg = parse_manifest(Path::new("m.json"), &v2)
        .expect_err("v2")
        .to_string();
    assert!(msg.contains("format_version 2 is not supported"), "{msg}");
    // A mistyped field names its JSON path.
    let bad = text.replace("\"fps\": 24.0", "\"fps\": \"fast\"");
    let msg = parse_manifest(Path::new("m.json"), &bad)
        .expect_err("fps")
        .to_string();
    assert!(msg.contains("m.json: fps"), "{msg}");
    let bad = text.replace("frame_%04d.glb", "../frame_%04d.glb");
    let msg = parse_manifest(Path::new("m.json"), &bad)
        .expect_err("pattern")
        .to_string();
    assert!(msg.contains("formats.glb.pattern"), "{msg}");

    // Not fixed-count once a frame's ids differ.
    let tmp2 = tmp.path().join("varying");
    frames[2].id.reverse();
    let s = write_cache(&tmp2, &["glb"], Attributes::ALL, &frames, run_info(3, 40)).expect("write");
    assert!(!s.manifest.fixed_count);
}

#[test]
fn empty_frames_round_trip() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().join("cache");
    let frames = vec![make_frame(1, 0, 0), make_frame(2, 5, 0)];
    let s = write_cache(
        &dir,
        &["glb", "ply"],
        Attributes::ALL,
        &frames,
        run_info(2, 5),
    )
    .expect("write");
    assert_eq!(s.manifest.frames[0].count, 0);
    assert!(s.manifest.frames[0].bounds.is_none());
    assert!(!s.manifest.fixed_count);
    let g = read_glb_frame(&dir.join("frame_0001.glb")).expect("glb");
    assert!(g.is_empty());
    assert_eq!(g.number, Some(1));
    let p = read_ply_frame(&dir.join("frame_0001.ply")).expect("ply");
    assert!(p.is_empty());
    assert_eq!(p.ids, Some(Vec::new()));
}

/// Every file of the cache, by name.
fn cache_bytes(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .expect("list")
        .flatten()
        .map(|e| {
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).expect("read"),
            )
        })
        .collect();
    v.sort();
    v
}

#[test]
fn byte_identical_whatever_the_thread_count() {
    let tmp = tempfile::tempdir().expect("tempdir");
    // Enough particles for the ply encoder to split work across tasks.
    let frames: Vec<StateFrame> = (1..=3).map(|k| make_frame(k, 40_000, 0)).collect();
    let mut outputs: Vec<Vec<(String, Vec<u8>)>> = Vec::new();
    for threads in [1usize, 3] {
        let dir: PathBuf = tmp.path().join(format!("t{threads}"));
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        pool.install(|| {
            write_cache(
                &dir,
                &["glb", "ply"],
                Attributes::ALL,
                &frames,
                run_info(3, 40_000),
            )
        })
        .expect("write");
        outputs.push(cache_bytes(&dir));
    }
    assert_eq!(outputs[0].len(), 7);
    assert!(
        outputs[0] == outputs[1],
        "caches differ between thread counts"
    );
}

#[test]
fn the_writer_can_go_into_a_multi_sink() {
    fn assert_send<T: Send + 'static>() {}
    assert_send::<CacheWriter>();
}

#[test]
fn attributes_from_scene_names() {
    let a = Attributes::from_names(["velocity", "age", "density"]).expect("names");
    assert_eq!(
        a,
        Attributes {
            velocity: true,
            id: false,
            radius: false,
            age: true,
            orientation: false,
        }
    );
    let msg = Attributes::from_names(["colour"])
        .expect_err("colour")
        .to_string();
    assert!(msg.contains("unknown attribute \"colour\""), "{msg}");
    assert_eq!(IdEncoding::for_id_limit(1 << 24), IdEncoding::F32);
    assert_eq!(IdEncoding::for_id_limit((1 << 24) + 1), IdEncoding::U16x2);
}

mod fuzz {
    use super::*;
    use proptest::prelude::*;

    fn sample(ext: &str) -> Vec<u8> {
        let tmp = tempfile::tempdir().expect("tempdir");
        let dir = tmp.path().join("c");
        write_cache(
            &dir,
            &[ext],
            Attributes::ALL,
            &[make_frame(1, 6, 0)],
            run_info(1, 6),
        )
        .expect("write");
        std::fs::read(dir.join(format!("frame_0001.{ext}"))).expect("read")
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        /// Random bytes and corrupted real frames never panic the readers.
        #[test]
        fn frame_readers_never_panic(
            bytes in proptest::collection::vec(any::<u8>(), 0..600),
            flips in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..6),
            cut in any::<prop::sample::Index>(),
            which in 0usize..3,
        ) {
            let mut data = match which {
                0 => bytes,
                1 => sample("glb"),
                _ => sample("ply"),
            };
            if which > 0 {
                for (i, v) in &flips {
                    let i = i.index(data.len());
                    data[i] = *v;
                }
                data.truncate(cut.index(data.len() + 1));
            }
            let tmp = tempfile::tempdir().expect("tempdir");
            let p = tmp.path().join("f.glb");
            std::fs::write(&p, &data).expect("write");
            let _ = read_glb_frame(&p);
            let _ = read_ply_frame(&p);
            let _ = read_points(&p);
            let _ = parse_manifest(&p, &String::from_utf8_lossy(&data));
        }
    }
}
