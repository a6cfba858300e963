//! Shapes that move, end to end: a swept ball collider keeps particles out
//! and carries those in its path; a moving boundary target is met exactly
//! where it is at `end` and ridden through the hold; a moving emitter gives
//! birth where it is (and its velocity with `inherit_velocity`).
#![allow(clippy::unwrap_used)]

use crate::common;

use common::{ok, run_args};
use glam::{Quat, Vec3};
use std::path::Path;
use wisp_export::FrameData;

const FPS: f32 = 24.0;

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn frame(out: &Path, f: u32) -> FrameData {
    wisp_export::read_glb_frame(&out.join(format!("frame_{f:04}.glb"))).unwrap()
}

/// A ball of radius 0.25 sweeps through a resting cloud at 2 m/s: no particle
/// is ever more than 1 cm inside it, and those it touches move with it.
#[test]
fn a_swept_ball_keeps_particles_out_and_carries_them_along() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = write(
        tmp.path(),
        "sweep.json",
        r#"{ "wisp": 1, "fps": 24, "substeps": 4, "frames": 37, "seed": 3,
  "groups": [ { "name": "dust", "count": 6000,
    "emit": { "box": { "min": [-1, 0.7, -0.15], "max": [1, 1.3, 0.15] } }, "radius": 0.005 } ],
  "colliders": [ { "sphere": { "center": [-1.5, 1, 0], "radius": 0.25 },
    "motion": [ { "t": 0 }, { "t": 1.5, "translate": [3, 0, 0] } ],
    "bounce": 0, "friction": 0 } ],
  "output": { "formats": ["glb"] } }"#,
    );
    let out = tmp.path().join("out");
    ok(&run_args(&scene, &out, &["-q"]));
    let mut carried = Vec::new();
    for f in 1..=37u32 {
        let t = (f - 1) as f32 / FPS;
        let c = Vec3::new(-1.5 + 2.0 * t.min(1.5), 1.0, 0.0);
        let fr = frame(&out, f);
        let vel = fr.velocities.clone().unwrap();
        for (p, v) in fr.positions.iter().zip(&vel) {
            let d = (*p - c).length();
            assert!(
                d > 0.25 - 0.01,
                "frame {f}: a particle {:.4} m inside the ball",
                0.25 - d
            );
            // In front of the ball and touching it (mid-sweep frames).
            if (8..=30).contains(&f) && d < 0.25 + 0.01 && (p.x - c.x) > 0.1 {
                carried.push(v.x);
            }
        }
    }
    assert!(
        carried.len() > 100,
        "only {} particles touched the ball",
        carried.len()
    );
    let mean = carried.iter().sum::<f32>() / carried.len() as f32;
    assert!(
        mean > 1.0,
        "particles in the ball's path move at {mean} m/s along x (ball: 2 m/s)"
    );
}

/// A boundary target that moves (translating and turning about a pivot):
/// members land exactly in it where it is at `end`, then ride with it.
#[test]
fn a_moving_target_is_met_where_it_is_and_ridden_through_the_hold() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = write(
        tmp.path(),
        "ride.json",
        r#"{ "wisp": 1, "fps": 24, "substeps": 4, "frames": 61, "seed": 9,
  "groups": [ { "name": "g", "count": 3000, "emit": { "sphere": { "center": [0, 0.5, 0], "radius": 0.4 } } } ],
  "forces": [ { "gravity": { "acceleration": [0, -9.81, 0] } } ],
  "keyframes": [ { "boundary": { "group": "g", "start": 0.25, "end": 1.0, "hold": 1.0,
    "shape": { "box": { "min": [0.5, 0.9, -0.05], "max": [1.1, 1.1, 0.05] },
      "motion": [ { "t": 0, "translate": [0.5, 0, 0] },
                  { "t": 2, "translate": [1.5, 0.5, 0], "rotate": [0, 0, 90] } ],
      "pivot": [0.8, 1.0, 0] } } } ],
  "output": { "formats": ["glb"] } }"#,
    );
    let out = tmp.path().join("out");
    ok(&run_args(&scene, &out, &["-q"]));
    // The box's pose at t: translate 0.5 + 0.5 t along x, 0.25 t along y,
    // turned 45 t degrees about z through the pivot.
    let pose = |t: f32, q: Vec3| {
        let pivot = Vec3::new(0.8, 1.0, 0.0);
        let r = Quat::from_rotation_z((45.0 * t).to_radians());
        pivot + r * (q - pivot) + Vec3::new(0.5 + 0.5 * t, 0.25 * t, 0.0)
    };
    let unpose = |t: f32, p: Vec3| {
        let pivot = Vec3::new(0.8, 1.0, 0.0);
        let r = Quat::from_rotation_z((45.0 * t).to_radians());
        pivot + r.inverse() * (p - Vec3::new(0.5 + 0.5 * t, 0.25 * t, 0.0) - pivot)
    };
    let end = frame(&out, 25); // t = 1.0
    for p in &end.positions {
        let q = unpose(1.0, *p);
        let inside = q.cmpge(Vec3::new(0.5, 0.9, -0.05) - 1e-4).all()
            && q.cmple(Vec3::new(1.1, 1.1, 0.05) + 1e-4).all();
        assert!(
            inside,
            "{p} is not in the box where it is at the end (at rest: {q})"
        );
    }
    for f in [31u32, 37, 49] {
        let t = (f - 1) as f32 / FPS;
        let held = frame(&out, f);
        assert_eq!(held.ids, end.ids);
        for (a, b) in end.positions.iter().zip(&held.positions) {
            let want = pose(t, unpose(1.0, *a));
            assert!(
                (want - *b).length() < 1e-4,
                "frame {f}: {b}, riding the target: {want}"
            );
        }
    }
}

/// An emitter moving at 1 m/s along x: each particle is born where it is at
/// its birth step; with `inherit_velocity: 1` it also moves on at 1 m/s.
#[test]
fn a_moving_emitter_gives_birth_where_it_is() {
    let tmp = tempfile::tempdir().unwrap();
    let group = |name: &str, inherit: f32| {
        format!(
            r#"{{ "name": "{name}", "radius": 0.005, "inherit_velocity": {inherit},
    "emit": {{ "sphere": {{ "radius": 0.02 }}, "motion": [ {{ "t": 0 }}, {{ "t": 2, "translate": [2, 0, 0] }} ] }},
    "emission": {{ "rate": 100, "start": 0, "end": 2 }} }}"#
        )
    };
    let scene = write(
        tmp.path(),
        "trail.json",
        &format!(
            r#"{{ "wisp": 1, "fps": 24, "substeps": 2, "frames": 49, "seed": 1,
  "groups": [ {}, {} ], "output": {{ "formats": ["glb"], "attributes": ["id", "age", "velocity"] }} }}"#,
            group("still", 0.0),
            group("inherit", 1.0)
        ),
    );
    let out = tmp.path().join("out");
    ok(&run_args(&scene, &out, &["-q"]));
    let last = frame(&out, 49); // t = 2.0
    let (ids, ages, vel) = (
        last.ids.unwrap(),
        last.ages.unwrap(),
        last.velocities.unwrap(),
    );
    assert_eq!(ids.len(), 400);
    for (k, ((&id, &age), p)) in ids.iter().zip(&ages).zip(&last.positions).enumerate() {
        let born = 2.0 - age; // on the step grid
        let x = if id < 200 { born } else { born + age };
        assert!(
            (p.x - x).abs() < 0.02 + 1e-3,
            "particle {id} at x = {}, born at {born} s",
            p.x
        );
        // Born on the emitter's last step: it stops there, so nothing to inherit.
        let vx = if id < 200 || born > 2.0 - 1.0 / 48.0 {
            0.0
        } else {
            1.0
        };
        assert!(
            (vel[k].x - vx).abs() < 1e-3,
            "particle {id}: vx {}",
            vel[k].x
        );
    }
}
