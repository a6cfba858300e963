//! Building a `SimSpec` from scenes: emission, selection, keyframes, forces,
//! colliders, output settings, and the contract's example scene.

use crate::support::{build, load_at, FORCE_KINDS};
use glam::{Vec3, Vec4};
use std::path::{Path, PathBuf};
use wisp_core::{AttributeTarget, ColliderShape, Force, Hold, Targets};
use wisp_scene::{ErrorKind, LoadedScene};

fn load(text: &str) -> LoadedScene {
    load_at(text, Path::new("scenes/test.json"))
}

const CONTRACT: &str = include_str!("../data/contract_example.json");

/// Two groups, a box and a sphere emitter.
const TWO_GROUPS: &str = r#"{
  "wisp": 1, "seed": 9, "frames": 24,
  "groups": [
    { "name": "ball", "count": 5000, "velocity": [1, 0, 0], "velocity_jitter": 0.5,
      "emit": { "sphere": { "center": [0, 1, 0], "radius": 0.5 } }, "color": [0.2, 0.4, 0.6] },
    { "name": "slab", "count": 3000, "radius": 0.02,
      "emit": { "box": { "min": [-1, 0, -2], "max": [1, 0.1, 2] } } }
  ]
}"#;

#[test]
fn contract_example_parses_validates_and_round_trips() {
    let l = load_at(CONTRACT, Path::new("howdy.json"));
    let s = &l.scene;
    assert_eq!((s.seed, s.fps, s.substeps, s.frames), (42, 24.0, 4, 120));
    let g = &s.groups[0];
    assert_eq!(
        (g.name.as_str(), g.count, g.radius, g.velocity_jitter),
        ("smoke", Some(6000), 0.006, 0.2)
    );
    let kinds: Vec<&str> = s.forces.iter().map(|f| f.kind()).collect();
    assert_eq!(kinds, FORCE_KINDS);
    let colliders: Vec<(&str, f32, f32)> = s
        .colliders
        .iter()
        .map(|c| (c.shape.kind(), c.bounce, c.friction))
        .collect();
    // Only the plane sets bounce and friction; the others take the defaults.
    assert_eq!(
        colliders,
        [
            ("plane", 0.2, 0.3),
            ("sphere", 0.2, 0.3),
            ("box", 0.2, 0.3),
            ("mesh", 0.2, 0.3)
        ]
    );
    let wisp_scene::types::Keyframe::Boundary(b) = &s.keyframes[0] else {
        panic!("boundary expected")
    };
    assert_eq!(
        (b.start, b.end, b.hold, b.randomness),
        (1.0, 3.0, wisp_scene::types::Hold::Seconds(1.5), 0.5)
    );
    let p = b.plausibility.expect("plausibility");
    assert_eq!(
        (p.attempts, p.lookahead, p.accept, p.sigma_d, p.k, p.c),
        (4, 8, 0.5, 0.3, 10.0, 1.0)
    );
    let wisp_scene::types::Shape::Text(t) = &b.shape.shape else {
        panic!("text expected")
    };
    assert_eq!(
        (t.text.as_str(), t.size, t.center),
        ("Howdy", 0.5, [0.0, 1.2, 0.0])
    );
    assert_eq!(s.keyframes[0].priority(), 2);
    assert_eq!(s.output.formats, [wisp_scene::types::Format::Glb]);

    // Serialise and parse again: nothing is lost.
    let json = serde_json::to_string_pretty(s).expect("serialise");
    let again = wisp_scene::parse(&json, Path::new("again.json")).expect("reparse");
    assert_eq!(&again, s);
}

#[test]
fn contract_example_matches_the_shared_contract_when_present() {
    // The copy in tests/data is what CI always has; when the shared contract
    // is next to the repository, make sure the copy has not drifted.
    let shared = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/scene-format.md");
    let Ok(md) = std::fs::read_to_string(shared) else {
        return;
    };
    let Some(start) = md.find("```json\n") else {
        panic!("no json block in the contract")
    };
    let rest = &md[start + 8..];
    let block = &rest[..rest.find("```").expect("closed block")];
    assert_eq!(block, CONTRACT);
}

#[test]
fn contract_example_build_gets_past_its_keyframe_to_the_missing_mesh() {
    // The text shape builds (embedded font) and plausibility maps onto the
    // solver; what is missing is the collider's `rock.obj` beside the scene.
    let l = load_at(CONTRACT, Path::new("howdy.json"));
    let e = wisp_scene::build(&l).expect_err("rock.obj is not there");
    assert_eq!(e.kind(), Some(ErrorKind::Reference));
    assert_eq!(e.path(), Some("colliders[3].mesh.path"), "{e}");
    assert!(e.to_string().contains("rock.obj"), "{e}");
}

#[test]
fn emission_fills_groups_in_order_with_their_attributes() {
    let spec = build(&load(TWO_GROUPS));
    let p = &spec.particles;
    assert_eq!(p.len(), 8000);
    assert_eq!(spec.groups, ["ball", "slab"]);
    assert!(p.group[..5000].iter().all(|&g| g == 0) && p.group[5000..].iter().all(|&g| g == 1));
    assert!(p.id.iter().enumerate().all(|(i, &id)| id == i as u32));
    assert_eq!(p.initial_position, p.position);
    assert!(p.age.iter().all(|&a| a == 0.0));
    assert_eq!(p.color[0], Vec4::new(0.2, 0.4, 0.6, 1.0));
    assert_eq!(p.color[5000], Vec4::ONE);
    assert_eq!((p.radius[0], p.radius[7999]), (0.01, 0.02));

    let center = Vec3::new(0.0, 1.0, 0.0);
    assert!(p.position[..5000]
        .iter()
        .all(|x| x.distance(center) <= 0.5 + 1e-6));
    let lo = Vec3::new(-1.0, 0.0, -2.0);
    let hi = Vec3::new(1.0, 0.1, 2.0);
    assert!(p.position[5000..]
        .iter()
        .all(|x| x.cmpge(lo).all() && x.cmple(hi).all()));
    // Uniform in the ball: mean near the centre, mean squared radius 3/5 r².
    let mean = p.position[..5000].iter().copied().sum::<Vec3>() / 5000.0;
    assert!(mean.distance(center) < 0.02, "{mean}");
    let r2 = p.position[..5000]
        .iter()
        .map(|x| x.distance_squared(center))
        .sum::<f32>()
        / 5000.0;
    assert!((r2 - 0.15).abs() < 0.01, "{r2}");
    // Velocity = base + jitter in a ball of radius 0.5; no jitter in the slab.
    let base = Vec3::X;
    assert!(p.velocity[..5000]
        .iter()
        .all(|v| v.distance(base) <= 0.5 + 1e-6));
    assert!(p.velocity[..5000].iter().any(|v| v.distance(base) > 0.25));
    assert!(p.velocity[5000..].iter().all(|v| *v == Vec3::ZERO));
}

#[test]
fn emission_is_deterministic_and_independent_of_thread_count() {
    let l = load(TWO_GROUPS);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        pool.install(|| build(&l)).particles
    };
    let one = run(1);
    let three = run(3);
    assert_eq!(one.position, three.position);
    assert_eq!(one.velocity, three.velocity);
    assert_eq!(one, build(&l).particles);

    // Another seed, other positions.
    let other = build(&load(&TWO_GROUPS.replace("\"seed\": 9", "\"seed\": 10"))).particles;
    let same = one
        .position
        .iter()
        .zip(&other.position)
        .filter(|(a, b)| a == b)
        .count();
    assert_eq!(same, 0);
}

#[test]
fn a_particle_does_not_move_when_another_group_grows() {
    // Draws are keyed by particle id: the first group is unchanged when a
    // later group changes size.
    let a = build(&load(TWO_GROUPS)).particles;
    let b = build(&load(
        &TWO_GROUPS.replace("\"count\": 3000", "\"count\": 10"),
    ))
    .particles;
    assert_eq!(a.position[..5000], b.position[..5000]);
}

fn keyframed(keyframes: &str) -> String {
    TWO_GROUPS.replace(
        "\n  ]\n}",
        &format!("\n  ],\n  \"keyframes\": [ {keyframes} ]\n}}"),
    )
}

#[test]
fn position_keyframes_map_every_field() {
    let text = keyframed(
        r#"{ "position": { "group": "slab", "start": 0.25, "end": 0.75, "target": "initial",
             "hold": { "duration": 0.5, "spring": 16 }, "scaling": "ease_out", "randomness": 0.3,
             "arrival_velocity": "zero", "select": { "count": 1000 } } },
           { "position": { "group": "ball", "start": 0, "end": 0.5, "target": "initial", "hold": 0.2,
             "priority": 7, "arrival_velocity": [0, 1, 0], "select": { "fraction": 0.25 } } }"#,
    );
    let spec = build(&load(&text));
    let [a, b] = &spec.position_keyframes[..] else {
        panic!("two keyframes")
    };
    assert_eq!(a.label, "keyframes[0].position");
    assert_eq!(a.targets, Targets::Initial);
    assert_eq!(
        (a.window.start, a.window.end, a.window.hold),
        (0.25, 0.75, 0.5)
    );
    assert_eq!(
        a.hold_mode,
        Hold::Spring {
            stiffness: 16.0,
            damping: 8.0
        }
    );
    assert_eq!(a.scaling, wisp_core::Scaling::EaseOut);
    assert_eq!(
        (a.randomness, a.priority, a.arrival_velocity),
        (0.3, 3, Some(Vec3::ZERO))
    );
    assert_eq!(a.members.len(), 1000);
    assert!(a.members.windows(2).all(|w| w[0] < w[1]), "sorted, unique");
    assert!(
        a.members.iter().all(|&m| (5000..8000).contains(&m)),
        "within the slab"
    );
    // A random subset, not the first 1000.
    assert!(*a.members.last().expect("members") > 6500);

    assert_eq!(b.label, "keyframes[1].position");
    assert_eq!(
        (b.window.hold, b.hold_mode, b.priority),
        (0.2, Hold::Pin, 7)
    );
    assert_eq!(b.arrival_velocity, Some(Vec3::Y));
    assert_eq!(b.members.len(), 1250);
    assert!(b.members.iter().all(|&m| m < 5000));

    // Same scene, same subset; another seed, another.
    assert_eq!(build(&load(&text)).position_keyframes[0].members, a.members);
    let reseeded = build(&load(&text.replace("\"seed\": 9", "\"seed\": 1")));
    assert_ne!(reseeded.position_keyframes[0].members, a.members);
}

#[test]
fn points_targets_are_read_relative_to_the_scene() {
    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::create_dir(dir.path().join("targets")).expect("mkdir");
    let ply = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n1 0 0\n0 2 0\n";
    std::fs::write(dir.path().join("targets/tri.ply"), ply).expect("write ply");
    let text = keyframed(
        r#"{ "position": { "group": "slab", "start": 0, "end": 1, "target": { "points": "targets/tri.ply" },
             "assignment": "nearest" } }"#,
    );
    let file = dir.path().join("scene.json");
    let spec = build(&load_at(&text, &file));
    assert_eq!(
        spec.position_keyframes[0].targets,
        Targets::Points {
            points: vec![Vec3::ZERO, Vec3::X, Vec3::new(0.0, 2.0, 0.0)],
            colors: None,
            assignment: wisp_core::Assignment::Nearest
        }
    );

    // Missing and broken files: errors at the field, naming the file.
    let missing = text.replace("targets/tri.ply", "targets/none.ply");
    let e = wisp_scene::build(&load_at(&missing, &file)).expect_err("missing");
    assert_eq!(e.kind(), Some(ErrorKind::Reference));
    assert_eq!(e.path(), Some("keyframes[0].position.target.points"));
    assert!(e.to_string().contains("none.ply"), "{e}");
    assert!(e.line_col().is_some());

    std::fs::write(
        dir.path().join("targets/bad.ply"),
        "ply\nformat ascii 1.0\nelement vertex 3\n",
    )
    .expect("write");
    let broken = text.replace("targets/tri.ply", "targets/bad.ply");
    let e = wisp_scene::build(&load_at(&broken, &file)).expect_err("broken");
    assert_eq!(e.kind(), Some(ErrorKind::Reference));
    assert!(e.message().starts_with("cannot read the points: "), "{e}");
    assert!(e.message().contains("bad.ply"), "{e}");
}

#[test]
fn attribute_keyframes() {
    let text = keyframed(
        r#"{ "color": { "group": "ball", "start": 0, "end": 1, "to": [1, 0, 0] } },
           { "color": { "group": "ball", "start": 0, "end": 1, "to": [1, 0, 0, 0.5], "scaling": "smooth", "randomness": 0.5 } },
           { "alpha": { "group": "slab", "start": 0.5, "end": 1, "to": 0 } },
           { "radius": { "group": "slab", "start": 0.5, "end": 1, "to": 0.05, "select": { "count": 10 } } }"#,
    );
    let spec = build(&load(&text));
    let targets: Vec<&AttributeTarget> =
        spec.attribute_keyframes.iter().map(|k| &k.target).collect();
    assert_eq!(
        targets,
        [
            &AttributeTarget::Rgb(Vec3::X),
            &AttributeTarget::Rgba(Vec4::new(1.0, 0.0, 0.0, 0.5)),
            &AttributeTarget::Alpha(0.0),
            &AttributeTarget::Radius(0.05)
        ]
    );
    let k = &spec.attribute_keyframes[1];
    assert_eq!(
        (k.label.as_str(), k.scaling, k.randomness),
        ("keyframes[1].color", wisp_core::Scaling::Smooth, 0.5)
    );
    assert_eq!(k.members.len(), 5000);
    assert_eq!(spec.attribute_keyframes[3].members.len(), 10);
    assert!(spec.position_keyframes.is_empty());
}

#[test]
fn forces_and_colliders_map_to_core() {
    let l = load_at(CONTRACT, Path::new("howdy.json"));
    // Drop the keyframe and the mesh collider, which need wisp-shapes.
    let mut scene = l.scene.clone();
    scene.keyframes.clear();
    scene.colliders.pop();
    let mut l2 = l.clone();
    l2.scene = scene;
    let spec = build(&l2);
    assert_eq!(
        spec.forces[0],
        Force::Gravity {
            acceleration: Vec3::new(0.0, -9.81, 0.0)
        }
    );
    assert_eq!(
        spec.forces[2],
        Force::Drag {
            linear: 0.8,
            quadratic: 0.0
        }
    );
    assert_eq!(
        spec.forces[3],
        Force::Wind {
            velocity: Vec3::new(0.6, 0.0, 0.0),
            strength: 0.5
        }
    );
    let Force::Turbulence {
        amplitude,
        frequency,
        evolution,
        seed,
    } = spec.forces[4]
    else {
        panic!()
    };
    assert_eq!((amplitude, frequency, evolution), (1.5, 1.2, 0.4));
    assert_eq!(spec.colliders.len(), 3);
    assert!(
        matches!(spec.colliders[0].shape, ColliderShape::Plane { normal, .. } if normal == Vec3::Y)
    );
    assert!(
        matches!(spec.colliders[1].shape, ColliderShape::Sphere { radius, .. } if radius == 0.2)
    );
    assert!(
        matches!(spec.colliders[2].shape, ColliderShape::Box { min, .. } if min == Vec3::new(-2.0, -1.0, -1.0))
    );
    assert_eq!(
        (spec.colliders[1].bounce, spec.colliders[1].friction),
        (0.2, 0.3)
    );

    // The turbulence seed comes from the scene seed: another seed, another field.
    let mut l3 = l2.clone();
    l3.scene.seed = 43;
    let Force::Turbulence { seed: seed2, .. } = build(&l3).forces[4] else {
        panic!()
    };
    assert_ne!(seed, seed2);
    // An explicit seed is kept.
    let text = TWO_GROUPS.replace("\"frames\": 24,", "\"frames\": 24, \"forces\": [ { \"turbulence\": { \"amplitude\": 1, \"seed\": 77 } }, { \"turbulence\": { \"amplitude\": 1 } } ],");
    let spec = build(&load(&text));
    assert!(matches!(spec.forces[0], Force::Turbulence { seed: 77, .. }));
    assert!(matches!(spec.forces[1], Force::Turbulence { seed, .. } if seed != 77));
}

#[test]
fn velocity_keyframes_map_onto_the_solver() {
    let spec = build(&load(&keyframed(
        r#"{ "velocity": { "group": "ball", "start": 0.1, "end": 0.6, "to": [0, 1, 0], "scaling": "smooth" } }"#,
    )));
    let v = &spec.velocity_keyframes[0];
    assert_eq!(v.label, "keyframes[0].velocity");
    assert_eq!(v.to, wisp_core::Vec3::Y);
    assert_eq!((v.window.start, v.window.end), (0.1, 0.6));
    assert!(!v.members.is_empty());
}

#[test]
fn output_settings_resolve_against_the_scene_folder() {
    let l = load_at(TWO_GROUPS, Path::new("shots/howdy.json"));
    let o = l.output();
    assert_eq!(o.dir, PathBuf::from("shots/howdy"));
    assert_eq!(o.formats, [wisp_scene::types::Format::Glb]);
    let names: Vec<&str> = o.attributes.iter().map(|a| a.as_str()).collect();
    assert_eq!(names, ["velocity", "id", "radius"]);

    let text = TWO_GROUPS.replace(
        "\"frames\": 24,",
        "\"frames\": 24, \"allow_outside_paths\": true, \"output\": { \"formats\": [\"ply\", \"pc2\"], \"dir\": \"../caches/h\", \"attributes\": [\"age\"] },",
    );
    let o = load_at(&text, Path::new("shots/howdy.json")).output();
    assert_eq!(o.dir, PathBuf::from("shots/../caches/h"));
    assert_eq!(
        o.formats,
        [
            wisp_scene::types::Format::Ply,
            wisp_scene::types::Format::Pc2
        ]
    );
    assert_eq!(o.attributes, [wisp_scene::types::Attribute::Age]);

    let bare = load_at(TWO_GROUPS, Path::new("howdy.json"));
    assert_eq!(bare.folder, PathBuf::from("."));
    assert_eq!(bare.output().dir, PathBuf::from("./howdy"));
}

#[test]
fn scene_hash_is_sha256_of_the_bytes() {
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("h.json");
    std::fs::write(&file, TWO_GROUPS).expect("write");
    let l = wisp_scene::load(&file).expect("load");
    assert_eq!(l.text, TWO_GROUPS);
    assert_eq!(l.file, file);
    assert_eq!(l.folder, dir.path());
    // Computed independently with Python's hashlib over the same text.
    assert_eq!(
        l.scene_hash,
        "sha256:0a9504cd56cfc6b8221188101d37d7f32f9f66fa74cfa76a8802dee3cb51e8bb"
    );
}

#[test]
fn the_solver_accepts_the_spec_and_its_errors_map_back() {
    let text = keyframed(
        r#"{ "position": { "group": "ball", "start": 0.25, "end": 0.5, "target": "initial" } }"#,
    )
    .replace(
        "\"frames\": 24,",
        "\"frames\": 13, \"forces\": [ { \"gravity\": {} } ],",
    );
    let l = load(&text);
    let spec = build(&l);
    let initial = spec.particles.initial_position.clone();
    let mut sim = wisp_core::Simulation::new(spec).expect("solver accepts the spec");
    let mut sink = wisp_core::sink::NullSink;
    sim.run(&mut sink, &mut |_, _| {}).expect("runs");
    // Frame 13 is t = 0.5: the ball is back where it was emitted.
    let worst = sim.particles().position[..5000]
        .iter()
        .zip(&initial)
        .map(|(p, q)| p.distance(*q))
        .fold(0.0f32, f32::max);
    assert!(worst < 1e-4, "{worst}");

    let err = wisp_core::SimError::Keyframe {
        label: "keyframes[0].position".into(),
        message: "no target points".into(),
    };
    let e = l.locate_sim_error(&err).expect("a scene error");
    assert_eq!(e.path(), Some("keyframes[0].position"));
    assert!(e.line_col().is_some());
    assert!(
        e.to_string()
            .starts_with("scenes/test.json: keyframes[0].position (line "),
        "{e}"
    );
    let sink_err = wisp_core::SimError::Sink {
        frame: 1,
        source: "disk full".into(),
    };
    assert!(l.locate_sim_error(&sink_err).is_none());
}

/// Paths stay inside the scene's folder unless the scene opts out: the same
/// `..` that is refused by default resolves beside the folder with
/// `"allow_outside_paths": true`.
#[test]
fn paths_outside_the_scene_folder_need_allow_outside_paths() {
    let text = TWO_GROUPS.replace(
        "\"frames\": 24,",
        "\"frames\": 24, \"output\": { \"dir\": \"../caches/h\" },",
    );
    let e = LoadedScene::from_bytes(text.as_bytes().to_vec(), Path::new("shots/howdy.json"))
        .expect_err("a `..` above the folder is refused");
    assert_eq!(e.path(), Some("output.dir"));
    assert!(e.to_string().contains("allow_outside_paths"), "{e}");
    let inside = TWO_GROUPS.replace(
        "\"frames\": 24,",
        "\"frames\": 24, \"output\": { \"dir\": \"caches/../h\" },",
    );
    let o = load_at(&inside, Path::new("shots/howdy.json")).output();
    assert_eq!(o.dir, PathBuf::from("shots/caches/../h"));
}
