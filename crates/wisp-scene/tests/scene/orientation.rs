//! Orientation from a scene: groups spin and start at random orientations,
//! turbulence torque and angular drag act on them, and an orientation
//! keyframe with `align: "normal"` beside a boundary keyframe into a sphere
//! turns every particle's +Z radial at the end; one into flat text turns
//! it to the text's +Z. Bad orientation fields are refused, located.

use crate::support::{build, load_at};
use glam::Quat;
use std::path::Path;
use wisp_core::sink::{Frame, FrameSink, SinkError};
use wisp_core::{Simulation, Vec3};

#[derive(Default)]
struct Frames(Vec<(Vec<Vec3>, Vec<Quat>)>);

impl FrameSink for Frames {
    fn write_frame(&mut self, f: &Frame<'_>) -> Result<(), SinkError> {
        self.0.push((f.position.to_vec(), f.orientation.to_vec()));
        Ok(())
    }
}

fn scene(shape: &str, to: &str) -> String {
    format!(
        r#"{{ "wisp": 1, "seed": 3, "fps": 24, "substeps": 4, "frames": 60,
        "groups": [ {{ "name": "chips", "count": 800,
            "emit": {{ "sphere": {{ "center": [-1.5, 1, 0], "radius": 0.3 }} }},
            "spin": {{ "speed": 8, "jitter": 4 }}, "orientation": "random" }} ],
        "forces": [ {{ "turbulence": {{ "amplitude": 1.5, "torque": 2.0 }} }}, {{ "angular_drag": {{ "linear": 0.2 }} }} ],
        "keyframes": [
          {{ "boundary": {{ "group": "chips", "start": 0.25, "end": 2.0, "hold": 0.4, "shape": {shape} }} }},
          {{ "orientation": {{ "group": "chips", "start": 0.5, "end": 2.0, "hold": 0.4, "randomness": 0.5, "to": {to} }} }} ] }}"#
    )
}

fn run(text: &str) -> Frames {
    let loaded = load_at(text, Path::new("orient.json"));
    let mut sim = Simulation::new(build(&loaded)).expect("valid");
    let mut frames = Frames::default();
    sim.run(&mut frames, &mut |_, _| {}).expect("runs");
    frames
}

#[test]
fn normal_alignment_turns_z_radial_in_a_sphere_and_out_of_flat_text() {
    let center = Vec3::new(1.0, 1.0, 0.0);
    let f = run(&scene(
        r#"{ "sphere": { "center": [1, 1, 0], "radius": 0.5 } }"#,
        r#"{ "align": "normal" }"#,
    ));
    // Tumbling before: orientations change between frames 5 and 6.
    let (q5, q6) = (&f.0[5].1, &f.0[6].1);
    let moved = q5
        .iter()
        .zip(q6)
        .filter(|(a, b)| a.dot(**b).abs() < 0.999)
        .count();
    assert!(moved > 700, "{moved} of 800 turned");
    // Frame 49 is t = 2 s: +Z radial (to 1e-3 rad), and through the hold.
    for k in [48, 55] {
        let (ps, qs) = &f.0[k];
        let worst = ps
            .iter()
            .zip(qs)
            .filter(|(p, _)| p.distance(center) > 0.02)
            .map(|(p, q)| (*q * Vec3::Z).angle_between((*p - center).normalize()))
            .fold(0.0, f32::max);
        assert!(worst < 1e-3, "frame {}: {worst} rad off radial", k + 1);
    }
    let f = run(&scene(
        r#"{ "text": { "text": "Hi", "size": 0.5, "center": [1, 1, 0] } }"#,
        r#"{ "align": "normal", "up": [0, 1, 0] }"#,
    ));
    let worst = f.0[48]
        .1
        .iter()
        .map(|q| {
            (*q * Vec3::Z)
                .angle_between(Vec3::Z)
                .max((*q * Vec3::Y).angle_between(Vec3::Y))
        })
        .fold(0.0, f32::max);
    assert!(worst < 1e-3, "text: {worst}");
}

#[test]
fn bad_orientation_fields_are_refused_where_they_are() {
    let cases = [
        (r#"[0, 0, 0, 0]"#, "keyframes[1].orientation.to"),
        (r#""sideways""#, "keyframes[1].orientation.to"),
        (
            r#"{ "align": "normal", "up": [0, 0, 0] }"#,
            "keyframes[1].orientation.to.up",
        ),
    ];
    for (to, at) in cases {
        let text = scene(
            r#"{ "sphere": { "center": [1, 1, 0], "radius": 0.5 } }"#,
            to,
        );
        let err = wisp_scene::LoadedScene::from_bytes(text.into_bytes(), Path::new("orient.json"));
        let Err(e) = err else {
            panic!("{to} was accepted")
        };
        let msg = e.to_string();
        assert!(msg.contains(at), "{to}: {msg}");
    }
}
