//! `read_points` on PLY (ascii, binary LE, binary BE) and glTF (glb, gltf with
//! an external buffer), node transforms, and the errors for broken files.
#![allow(clippy::unwrap_used)] // tests: a panic is the failure report

use std::path::{Path, PathBuf};

use glam::Vec3;
use wisp_export::{read_points, ExportError};

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).expect("write fixture");
    p
}

fn err_text(r: Result<Vec<Vec3>, ExportError>) -> String {
    match r {
        Ok(p) => panic!("expected an error, got {} points", p.len()),
        Err(e) => e.to_string(),
    }
}

const PTS: [[f64; 3]; 3] = [[0.5, -1.25, 2.0], [3.0, 4.5, -6.75], [1e-3, 0.0, 1e3]];

fn expected() -> Vec<Vec3> {
    PTS.iter()
        .map(|p| Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32))
        .collect()
}

/// A header with an element before `vertex`, properties before, between and
/// after x/y/z (including a list), and an element after.
fn header(format: &str) -> String {
    format!(
        "ply\nformat {format} 1.0\ncomment made by a test\n\
         element camera 1\nproperty float fov\nproperty list uchar int tags\n\
         element vertex 3\nproperty uchar red\nproperty double x\nproperty float nx\n\
         property list ushort float weights\nproperty double y\nproperty float z\nproperty int flag\n\
         element face 1\nproperty list uchar int vertex_indices\nend_header\n"
    )
}

fn binary_ply(big: bool) -> Vec<u8> {
    let fmt = if big {
        "binary_big_endian"
    } else {
        "binary_little_endian"
    };
    let mut b = header(fmt).into_bytes();
    macro_rules! put {
        ($v:expr) => {
            if big {
                b.extend_from_slice(&$v.to_be_bytes())
            } else {
                b.extend_from_slice(&$v.to_le_bytes())
            }
        };
    }
    // camera: fov, 2 tags
    put!(0.7f32);
    b.push(2);
    put!(7i32);
    put!(8i32);
    for (i, p) in PTS.iter().enumerate() {
        b.push(200);
        put!(p[0]);
        put!(1.0f32);
        put!(i as u16); // i weights
        for k in 0..i {
            put!(k as f32);
        }
        put!(p[1]);
        put!(p[2] as f32);
        put!(-1i32);
    }
    b.push(3);
    for k in 0..3i32 {
        put!(k);
    }
    b
}

#[test]
fn ply_binary_little_endian() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = write(dir.path(), "le.ply", &binary_ply(false));
    assert_eq!(read_points(&p).expect("read"), expected());
}

#[test]
fn ply_binary_big_endian() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = write(dir.path(), "be.ply", &binary_ply(true));
    assert_eq!(read_points(&p).expect("read"), expected());
}

#[test]
fn ply_ascii_with_crlf() {
    let mut s = header("ascii");
    s.push_str("0.7 2 7 8\n");
    for (i, p) in PTS.iter().enumerate() {
        let weights: Vec<String> = (0..i).map(|k| k.to_string()).collect();
        s.push_str(&format!(
            "200 {} 1.0 {} {} {} {} -1\n",
            p[0],
            i,
            weights.join(" "),
            p[1],
            p[2]
        ));
    }
    s.push_str("3 0 1 2\n");
    let s = s.replace('\n', "\r\n");
    let dir = tempfile::tempdir().expect("tempdir");
    let p = write(dir.path(), "a.ply", s.as_bytes());
    assert_eq!(read_points(&p).expect("read"), expected());
}

#[test]
fn ply_errors_name_the_file_and_the_problem() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "novertex.ply",
            b"ply\nformat ascii 1.0\nelement face 0\nproperty list uchar int v\nend_header\n".to_vec(),
            "no `vertex` element",
        ),
        (
            "nox.ply",
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float y\nproperty float z\nend_header\n1 2\n".to_vec(),
            "no `x` property",
        ),
        (
            "short.ply",
            b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n4 5 6\n".to_vec(),
            "truncated",
        ),
        (
            "long.ply",
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n4 5 6\n".to_vec(),
            "count mismatch",
        ),
        (
            "word.ply",
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 two 3\n".to_vec(),
            "`two` is not a number",
        ),
        (
            "noend.ply",
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n".to_vec(),
            "no `end_header`",
        ),
        (
            "type.ply",
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty quaternion x\nend_header\n".to_vec(),
            "unknown property type `quaternion`",
        ),
        (
            "nan.ply",
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 nan 3\n".to_vec(),
            "non-finite",
        ),
        (
            "huge.ply",
            b"ply\nformat binary_little_endian 1.0\nelement vertex 99999999999\nproperty float x\nproperty float y\nproperty float z\nend_header\n\0\0\0\0".to_vec(),
            "truncated",
        ),
        ("empty.ply", Vec::new(), "empty file"),
    ];
    for (name, bytes, needle) in cases {
        let p = write(dir.path(), name, &bytes);
        let msg = err_text(read_points(&p));
        assert!(
            msg.contains(name),
            "{name}: message does not name the file: {msg}"
        );
        assert!(
            msg.contains(needle),
            "{name}: expected `{needle}` in: {msg}"
        );
    }
    // Binary file cut in the middle of the second vertex.
    let full = binary_ply(false);
    let cut = &full[..full.len() - 40];
    let p = write(dir.path(), "cut.ply", cut);
    let msg = err_text(read_points(&p));
    assert!(msg.contains("truncated"), "{msg}");
}

#[test]
fn missing_file_is_an_io_error_naming_it() {
    let msg = err_text(read_points(Path::new("/nonexistent/where.ply")));
    assert!(msg.contains("/nonexistent/where.ply"), "{msg}");
}

/// A glTF JSON document with two mesh nodes (one a child with a translation
/// under a scaled parent), one node outside the default scene, and a buffer
/// `uri` (None for a glb's BIN chunk).
fn gltf_json(uri: Option<&str>, buffer_len: usize) -> String {
    let buffer = match uri {
        Some(u) => format!(r#"{{"byteLength":{buffer_len},"uri":"{u}"}}"#),
        None => format!(r#"{{"byteLength":{buffer_len}}}"#),
    };
    format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":1,
        "scenes":[{{"nodes":[2]}},{{"nodes":[0]}}],
        "nodes":[
          {{"mesh":0,"scale":[2,2,2],"children":[1]}},
          {{"mesh":1,"translation":[10,0,0]}},
          {{"mesh":0}}
        ],
        "meshes":[
          {{"primitives":[{{"attributes":{{"POSITION":0}},"mode":0}}]}},
          {{"primitives":[{{"attributes":{{"POSITION":1}},"mode":4}}]}}
        ],
        "accessors":[
          {{"bufferView":0,"componentType":5126,"count":2,"type":"VEC3","min":[0,0,0],"max":[1,1,1]}},
          {{"bufferView":0,"byteOffset":12,"componentType":5126,"count":1,"type":"VEC3","min":[1,1,1],"max":[1,1,1]}}
        ],
        "bufferViews":[{{"buffer":0,"byteLength":24}}],
        "buffers":[{buffer}]}}"#
    )
}

fn bin() -> Vec<u8> {
    let v: [f32; 6] = [0.0, 0.5, 0.0, 1.0, 1.0, 1.0];
    v.iter().flat_map(|f| f.to_le_bytes()).collect()
}

/// A GLB file of `json` and `bin`, framed by the writer wisp's files use.
fn glb(json: &str, bin: &[u8]) -> Vec<u8> {
    wisp_io::glb::glb_bytes(json.as_bytes(), Some(bin)).unwrap()
}

/// Scene 1 holds node 0 (scale 2, mesh 0 = two points) and its child node 1
/// (translation 10 in the parent's frame, mesh 1 = one point): the child's
/// world transform is scale 2 then translate (20, 0, 0).
fn gltf_expected() -> Vec<Vec3> {
    vec![
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::new(2.0, 2.0, 2.0),
        Vec3::new(22.0, 2.0, 2.0),
    ]
}

#[test]
fn glb_with_node_transforms() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = write(dir.path(), "t.glb", &glb(&gltf_json(None, 24), &bin()));
    assert_eq!(read_points(&p).expect("read"), gltf_expected());
}

#[test]
fn gltf_with_external_buffer() {
    let dir = tempfile::tempdir().expect("tempdir");
    write(dir.path(), "t.bin", &bin());
    let p = write(
        dir.path(),
        "t.gltf",
        gltf_json(Some("t.bin"), 24).as_bytes(),
    );
    assert_eq!(read_points(&p).expect("read"), gltf_expected());
}

#[test]
fn gltf_errors() {
    let dir = tempfile::tempdir().expect("tempdir");
    // Buffer declared longer than the BIN chunk.
    let p = write(dir.path(), "short.glb", &glb(&gltf_json(None, 400), &bin()));
    let msg = err_text(read_points(&p));
    assert!(msg.contains("short.glb"), "{msg}");
    // Accessor reaching past its buffer view.
    let json = gltf_json(None, 24).replace(r#""count":2"#, r#""count":5"#);
    let p = write(dir.path(), "over.glb", &glb(&json, &bin()));
    let msg = err_text(read_points(&p));
    assert!(msg.contains("do not fit"), "{msg}");
    // External buffer missing.
    let p = write(
        dir.path(),
        "nobin.gltf",
        gltf_json(Some("gone.bin"), 24).as_bytes(),
    );
    let msg = err_text(read_points(&p));
    assert!(msg.contains("nobin.gltf"), "{msg}");
    // Truncated glb.
    let full = glb(&gltf_json(None, 24), &bin());
    let p = write(dir.path(), "cut.glb", &full[..full.len() / 2]);
    let msg = err_text(read_points(&p));
    assert!(msg.contains("cut.glb"), "{msg}");
    // Not a point file at all.
    let p = write(dir.path(), "x.txt", b"hello");
    let msg = err_text(read_points(&p));
    assert!(msg.contains("not a point file"), "{msg}");
}

mod fuzz {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        /// Random bytes, and random corruptions of valid files, never panic.
        #[test]
        fn read_points_never_panics(
            bytes in proptest::collection::vec(any::<u8>(), 0..512),
            flips in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..8),
            cut in any::<prop::sample::Index>(),
            which in 0usize..4,
        ) {
            let dir = tempfile::tempdir().expect("tempdir");
            let mut base = match which {
                0 => bytes.clone(),
                1 => binary_ply(false),
                2 => binary_ply(true),
                _ => glb(&gltf_json(None, 24), &bin()),
            };
            if which > 0 {
                for (i, v) in &flips {
                    let i = i.index(base.len());
                    base[i] = *v;
                }
                base.truncate(cut.index(base.len() + 1));
            }
            for name in ["f.ply", "f.glb", "f.gltf"] {
                let p = write(dir.path(), name, &base);
                let _ = read_points(&p);
            }
        }
    }
}
