//! Meshes in: STL (binary and ASCII) and PLY (ascii and binary) give the
//! same boundary target as the same mesh in OBJ (a test mesh written five
//! ways; Blender's Suzanne exported three ways), and Blender's own Suzanne
//! (open: separate eyes, eye holes), subdivided once and exported by
//! Blender, fills by volume with at least 99 % of the particles inside by a
//! winding number computed here by brute force from the exported OBJ.
#![allow(clippy::unwrap_used)]

use crate::common::{ok, s};
use glam::{DVec3, Vec3};
use std::path::Path;
use std::process::Command;

/// A closed, non-convex test mesh: an octahedron with one face pushed in
/// (a dent), on coordinates that are exact in binary, decimal and f32.
fn test_mesh() -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let v = vec![
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(-1.0, 0.0, 0.0),
        Vec3::new(0.0, 1.5, 0.0),
        Vec3::new(0.0, -1.0, 0.0),
        Vec3::new(0.0, 0.0, 1.25),
        Vec3::new(0.0, 0.0, -1.0),
        Vec3::new(0.125, 0.25, 0.125),
    ];
    // Outward, counter-clockwise seen from outside; the +x+y+z face is a
    // dent of three triangles around vertex 6.
    let t = vec![
        [0, 2, 6],
        [2, 4, 6],
        [4, 0, 6],
        [2, 1, 4],
        [1, 3, 4],
        [3, 0, 4],
        [2, 0, 5],
        [1, 2, 5],
        [3, 1, 5],
        [0, 3, 5],
    ];
    (v, t)
}

fn obj(v: &[Vec3], t: &[[u32; 3]]) -> String {
    let mut s = String::from("o test\n");
    for p in v {
        s += &format!("v {} {} {}\n", p.x, p.y, p.z);
    }
    for f in t {
        s += &format!("f {} {} {}\n", f[0] + 1, f[1] + 1, f[2] + 1);
    }
    s
}

fn stl_ascii(v: &[Vec3], t: &[[u32; 3]]) -> String {
    let mut s = String::from("solid test\n");
    for f in t {
        s += "  facet normal 0 0 0\n    outer loop\n";
        for &i in f {
            let p = v[i as usize];
            s += &format!("      vertex {} {} {}\n", p.x, p.y, p.z);
        }
        s += "    endloop\n  endfacet\n";
    }
    s + "endsolid test\n"
}

fn stl_binary(v: &[Vec3], t: &[[u32; 3]]) -> Vec<u8> {
    let mut b = vec![0u8; 80];
    b.extend_from_slice(&(t.len() as u32).to_le_bytes());
    for f in t {
        b.extend_from_slice(&[0u8; 12]);
        for &i in f {
            for x in v[i as usize].to_array() {
                b.extend_from_slice(&x.to_le_bytes());
            }
        }
        b.extend_from_slice(&[0, 0]);
    }
    b
}

fn ply(v: &[Vec3], t: &[[u32; 3]], binary: bool) -> Vec<u8> {
    let format = if binary {
        "binary_little_endian"
    } else {
        "ascii"
    };
    let mut b = format!(
        "ply\nformat {format} 1.0\ncomment exported by a wisp test\nelement vertex {}\n\
         property float x\nproperty float y\nproperty float z\nelement face {}\n\
         property list uchar int vertex_indices\nend_header\n",
        v.len(),
        t.len()
    )
    .into_bytes();
    for p in v {
        if binary {
            p.to_array()
                .iter()
                .for_each(|x| b.extend_from_slice(&x.to_le_bytes()));
        } else {
            b.extend(format!("{} {} {}\n", p.x, p.y, p.z).bytes());
        }
    }
    for f in t {
        if binary {
            b.push(3);
            f.iter()
                .for_each(|&i| b.extend_from_slice(&(i as i32).to_le_bytes()));
        } else {
            b.extend(format!("3 {} {} {}\n", f[0], f[1], f[2]).bytes());
        }
    }
    b
}

#[test]
fn stl_and_ply_give_the_same_boundary_target_as_obj() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let (v, t) = test_mesh();
    let files: Vec<(&str, Vec<u8>)> = vec![
        ("mesh.obj", obj(&v, &t).into_bytes()),
        ("ascii.stl", stl_ascii(&v, &t).into_bytes()),
        ("binary.stl", stl_binary(&v, &t)),
        ("ascii.ply", ply(&v, &t, false)),
        ("binary.ply", ply(&v, &t, true)),
    ];
    let mut targets = Vec::new();
    for (name, bytes) in &files {
        let mesh = d.join(name);
        std::fs::write(&mesh, bytes).unwrap();
        let out = d.join(format!("{name}.target.glb"));
        for fill in ["volume", "surface"] {
            let o = crate::common::wisp(&["boundary", s(&mesh), "--fill", fill, "--out", s(&out)]);
            assert!(o.status.success(), "{name}: {}", crate::common::stderr(&o));
            let summary = String::from_utf8_lossy(&o.stdout).into_owned();
            assert!(summary.contains("10 triangles"), "{name}: {summary}");
            targets.push((format!("{name} {fill}"), std::fs::read(&out).unwrap()));
        }
    }
    for (name, bytes) in &targets[2..] {
        let want = &targets[usize::from(name.ends_with("surface"))];
        assert!(bytes == &want.1, "{name} differs from {}", want.0);
    }
}

#[test]
fn bad_stl_and_ply_meshes_are_one_line_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let (v, t) = test_mesh();
    let mut short = stl_binary(&v, &t);
    short.truncate(short.len() - 7);
    let mut bad_index = ply(&v, &t, false);
    bad_index.truncate(bad_index.len() - 2);
    bad_index.extend(b"9\n");
    let cases: [(&str, Vec<u8>, &str); 4] = [
        ("short.stl", short, "declares 10 triangles"),
        (
            "typo.stl",
            stl_ascii(&v, &t)
                .replacen("vertex", "vertx", 1)
                .into_bytes(),
            "STL: facet 1:",
        ),
        (
            "index.ply",
            bad_index,
            "face 10: vertex index 9 is not one of the 7 vertices",
        ),
        (
            "points.ply",
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n\
              property float z\nend_header\n0 0 0\n"
                .to_vec(),
            "no `face` element",
        ),
    ];
    for (name, bytes, fragment) in cases {
        let path = tmp.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        let out = tmp.path().join("x.glb");
        let o = crate::common::wisp(&["boundary", s(&path), "--out", s(&out)]);
        let err = crate::common::stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{name}: {err}");
        assert!(
            err.contains(s(&path)) && err.contains(fragment),
            "{name}: {err}"
        );
        assert!(!out.exists(), "{name}: no half-written target");
    }
}

/// Blender 3.4 (Debian's `blender`) adds Suzanne with a subdivision surface
/// modifier at level 1 and exports it as OBJ, binary STL and binary PLY, in
/// wisp's +Y-up frame.
fn blender_suzanne(dir: &Path) {
    let script = r#"
import bpy, sys
d = sys.argv[sys.argv.index("--") + 1]
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.mesh.primitive_monkey_add()
m = bpy.context.active_object.modifiers.new("subdivision", "SUBSURF")
m.levels = 1
m.render_levels = 1
bpy.ops.wm.obj_export(filepath=d + "/suzanne.obj", export_materials=False, export_uv=False, export_normals=False)
bpy.ops.export_mesh.stl(filepath=d + "/suzanne.stl", axis_forward='-Z', axis_up='Y')
bpy.ops.export_mesh.ply(filepath=d + "/suzanne.ply", axis_forward='-Z', axis_up='Y',
                        use_normals=False, use_uv_coords=False, use_colors=False)
"#;
    let py = dir.join("suzanne.py");
    std::fs::write(&py, script).unwrap();
    let o = Command::new("blender")
        .args([
            "-b",
            "--factory-startup",
            "--python-exit-code",
            "1",
            "--python",
        ])
        .arg(&py)
        .arg("--")
        .arg(dir)
        .output()
        .expect("run blender (scripts/blender/install.sh installs it)");
    assert!(
        o.status.success(),
        "blender failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The triangles of a Blender OBJ (`v x y z`, `f a b c ...` without slashes,
/// polygons fanned), parsed here rather than by the loader under test.
fn obj_triangles(text: &str) -> Vec<[DVec3; 3]> {
    let mut v = Vec::new();
    let mut tris = Vec::new();
    for line in text.lines() {
        let mut w = line.split_whitespace();
        match w.next() {
            Some("v") => v.push(DVec3::from_array(
                [0, 1, 2].map(|_| w.next().unwrap().parse::<f64>().unwrap()),
            )),
            Some("f") => {
                let ids: Vec<usize> = w
                    .map(|x| x.split('/').next().unwrap().parse::<usize>().unwrap() - 1)
                    .collect();
                for k in 1..ids.len() - 1 {
                    tris.push([v[ids[0]], v[ids[k]], v[ids[k + 1]]]);
                }
            }
            _ => {}
        }
    }
    tris
}

/// The exact generalized winding number at `p`: every triangle's signed
/// solid angle (Van Oosterom and Strackee), summed, over 4π. No hierarchy.
fn brute_winding(tris: &[[DVec3; 3]], p: DVec3) -> f64 {
    let mut omega = 0.0;
    for t in tris {
        let [a, b, c] = t.map(|x| x - p);
        let (la, lb, lc) = (a.length(), b.length(), c.length());
        let det = a.dot(b.cross(c));
        let div = la * lb * lc + a.dot(b) * lc + a.dot(c) * lb + b.dot(c) * la;
        omega += 2.0 * det.atan2(div);
    }
    omega / (4.0 * std::f64::consts::PI)
}

/// The number on the line of `wisp boundary`'s summary after `key`.
fn summary_number(summary: &str, key: &str) -> f64 {
    let rest = &summary[summary.find(key).unwrap() + key.len()..];
    rest.split_whitespace().next().unwrap().parse().unwrap()
}

#[test]
fn blenders_suzanne_subdivided_fills_by_volume() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    blender_suzanne(d);
    let tris = obj_triangles(&std::fs::read_to_string(d.join("suzanne.obj")).unwrap());
    assert_eq!(tris.len(), 3936, "Suzanne at subdivision level 1");
    // Once refused ("the mesh is not closed"); now a target from each
    // export, the same solid within the volume estimate's 1 %.
    let mut volumes = Vec::new();
    for ext in ["obj", "stl", "ply"] {
        let mesh = d.join(format!("suzanne.{ext}"));
        let out = d.join(format!("{ext}.target.glb"));
        let o = crate::common::wisp(&["boundary", s(&mesh), "--out", s(&out)]);
        assert!(o.status.success(), "{ext}: {}", crate::common::stderr(&o));
        assert!(
            !crate::common::stderr(&o).contains("warning"),
            "{ext}: Suzanne is not ambiguous"
        );
        let summary = String::from_utf8_lossy(&o.stdout).into_owned();
        assert!(summary.contains("3936 triangles"), "{summary}");
        volumes.push(summary_number(&summary, "volume"));
    }
    for v in &volumes[1..] {
        assert!((v / volumes[0] - 1.0).abs() < 0.02, "volumes {volumes:?}");
    }
    // Blender's STL and PLY hold the same f32 triangles in the same order:
    // the same target, byte for byte. Its OBJ rounds to 6 decimals: the
    // same triangles, vertices within 1e-6 m.
    let read = |ext: &str| std::fs::read(d.join(format!("{ext}.target.glb"))).unwrap();
    assert!(read("stl") == read("ply"), "STL and PLY targets differ");
    let target = |ext: &str| {
        wisp_scene::target::Target::read(&d.join(format!("{ext}.target.glb")))
            .unwrap()
            .mesh
    };
    let (o, t) = (target("obj"), target("stl"));
    assert_eq!(o.triangles, t.triangles);
    let worst = o
        .positions
        .iter()
        .zip(&t.positions)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0f32, f32::max);
    assert!(worst < 2e-6, "OBJ and STL vertices differ by {worst} m");
    // A scene filling Suzanne (the STL export) by volume.
    let scene = d.join("suzanne.json");
    std::fs::write(
        &scene,
        r#"{ "wisp": 1, "seed": 3, "frames": 1,
  "groups": [ { "name": "fill", "count": 20000,
    "emit": { "mesh": { "path": "suzanne.stl" } } } ],
  "output": { "formats": ["glb"] } }"#,
    )
    .unwrap();
    let out = d.join("cache");
    let err = ok(&["run", s(&scene), "--out", s(&out), "--quiet"]);
    assert!(!err.contains("warning"), "{err}");
    let frame = wisp_export::read_glb_frame(&out.join("frame_0001.glb")).unwrap();
    assert_eq!(frame.positions.len(), 20000);
    let inside = frame
        .positions
        .iter()
        .filter(|p| brute_winding(&tris, p.as_dvec3()) >= 0.5)
        .count();
    let share = inside as f64 / frame.positions.len() as f64;
    eprintln!("Suzanne: {inside} of 20000 particles inside by the brute-force winding number");
    assert!(share >= 0.99, "{inside} of 20000 inside ({share})");
}
