//! Every bad scene of `tests/bad_scenes/` exits 2 with one line that names the
//! problem, never panics, and leaves no output behind.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

fn corpus() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/bad_scenes")
}

/// (case, fragments the one-line message must contain)
const CASES: &[(&str, &[&str])] = &[
    ("malformed_json", &["malformed_json.json", "line"]),
    ("confine_above_one", &["keyframes[0].boundary.confine"]),
    (
        "stagger_longer_than_window",
        &["keyframes[0].boundary.stagger.spread", "window"],
    ),
    (
        "zero_plausibility_target",
        &["keyframes[0].boundary.plausibility.target"],
    ),
    ("truncated_json", &["truncated_json.json", "line"]),
    ("empty_file", &["empty_file.json"]),
    ("not_an_object", &["not_an_object.json"]),
    ("unknown_top_field", &["unknown field `gravity`"]),
    ("misspelled_fps", &["unknown field `fsp`", "fps"]),
    (
        "unknown_group_field",
        &["groups[0]", "unknown field `colour`"],
    ),
    ("unknown_force", &["forces[0]", "gravty"]),
    ("wrong_type_fps", &["fps", "line"]),
    ("wrong_type_center", &["groups[0].emit.sphere.center"]),
    ("negative_fps", &["fps"]),
    ("zero_fps", &["fps"]),
    ("zero_substeps", &["substeps"]),
    ("zero_frames", &["frames"]),
    ("negative_frames", &["frames"]),
    ("zero_count", &["groups[0].count"]),
    ("negative_count", &["groups[0].count"]),
    ("absurd_count", &["groups[0].count"]),
    ("end_before_start", &["keyframes[0].position.end", "start"]),
    ("end_equals_start", &["keyframes[0].position.end"]),
    ("shorter_than_a_step", &["keyframes[0].position", "step"]),
    ("unknown_group", &["keyframes[0].position.group", "smoke"]),
    (
        "missing_points_file",
        &["nowhere.ply", "keyframes[0].position.target"],
    ),
    (
        "truncated_glb",
        &["truncated.glb", "keyframes[0].position.target"],
    ),
    ("wrong_version", &["wisp"]),
    (
        "randomness_out_of_range",
        &["keyframes[0].position.randomness"],
    ),
    ("duplicate_group", &["groups[1].name"]),
    ("unknown_format", &["output.formats", "fbx"]),
    ("select_too_many", &["keyframes[0].position.select"]),
    (
        "select_more_than_alive",
        &["keyframes[0].position.select.count", "only 52", "alive"],
    ),
    (
        "keyframe_before_births",
        &["keyframes[0].position.start", "no particle", "alive"],
    ),
    (
        "pc2_with_emission",
        &["output.formats", "pc2", "groups[0].emission"],
    ),
    (
        "lifetime_jitter_reaches_zero",
        &["groups[0].lifetime.jitter", "below `mean`"],
    ),
    (
        "negative_lifetime",
        &["groups[0].lifetime", "greater than 0"],
    ),
    (
        "emission_end_before_start",
        &["groups[0].emission.end", "before"],
    ),
    (
        "count_disagrees_with_rate",
        &["groups[0].count", "emission.rate"],
    ),
    (
        "unknown_emission_field",
        &["groups[0].emission.every", "unknown field"],
    ),
    (
        "emission_without_count_or_rate",
        &["groups[0].count", "emission.rate"],
    ),
    (
        "motion_on_density_region",
        &["keyframes[0].density.targets[0].region", "cannot move"],
    ),
    ("negative_radius", &["groups[0].radius"]),
    ("huge_number", &["fps"]),
    ("negative_start", &["keyframes[0].position.start"]),
    ("no_groups", &["groups"]),
    (
        "flat_mesh_volume",
        &[
            "keyframes[0].boundary.shape.mesh.path",
            "sheet.obj",
            "encloses no volume",
        ],
    ),
    (
        "nan_mesh_vertex",
        &[
            "groups[0].emit.mesh.path",
            "nan_vertex.obj",
            "not a finite number",
        ],
    ),
    (
        "empty_text",
        &["keyframes[0].boundary.shape.text.text", "empty"],
    ),
    (
        "missing_glyph",
        &[
            "keyframes[0].boundary.shape.text.text",
            "no glyph",
            "U+10FFFF",
        ],
    ),
    (
        "image_below_threshold",
        &["groups[0].emit.image.path", "black.png", "threshold"],
    ),
    (
        "corrupt_font",
        &[
            "keyframes[0].boundary.shape.text.font",
            "not_a_font.ttf",
            "invalid font",
        ],
    ),
    (
        "corrupt_glb_mesh",
        &["keyframes[0].boundary.shape.mesh.path", "truncated.glb"],
    ),
    (
        "corrupt_obj",
        &["groups[0].emit.mesh.path", "corrupt.obj", "OBJ"],
    ),
    (
        "zero_area_polygon",
        &["keyframes[0].boundary.shape.polygon.points", "no area"],
    ),
    ("missing_mesh", &["groups[0].emit.mesh.path", "nowhere.obj"]),
    (
        "flat_mesh_collider",
        &["colliders[0].mesh.path", "sheet.obj", "encloses no volume"],
    ),
    (
        "corrupt_target_file",
        &["keyframes[0].boundary.shape.file", "truncated.glb"],
    ),
    (
        "target_not_a_glb",
        &["keyframes[0].boundary.shape.file", "black.png"],
    ),
    (
        "missing_color_image",
        &["keyframes[0].color.to.image.path", "nowhere.png"],
    ),
    // Malformed and truncated JSON.
    (
        "trailing_garbage",
        &["trailing_garbage.json", "trailing characters"],
    ),
    ("truncated_in_string", &["groups[0].name", "EOF"]),
    ("duplicate_key", &["duplicate field `fps`"]),
    ("nan_literal", &["fps", "expected value"]),
    ("comment_in_json", &["line 1, col 1", "JSON object"]),
    ("byte_order_mark", &["line 1, col 1", "JSON object"]),
    // Wrong types.
    ("wrong_type_groups", &["groups", "expected a sequence"]),
    ("wrong_type_count", &["groups[0].count", "whole number"]),
    ("fractional_count", &["groups[0].count", "1.5"]),
    (
        "short_vector",
        &["groups[0].emit.sphere.center", "length 3"],
    ),
    ("wrong_type_target", &["keyframes[0].position.target"]),
    ("two_shape_kinds", &["groups[0].emit", "one kind"]),
    // Absurd numbers.
    (
        "count_10e12_in_two_groups",
        &["groups[1].count", "3000000000", "GB"],
    ),
    ("frames_beyond_u32", &["frames", "10000000000"]),
    ("substeps_too_many", &["substeps", "1001"]),
    (
        "gravity_overflows_f32",
        &[
            "forces[0].gravity.acceleration[1]",
            "too large for wisp's single-precision numbers",
        ],
    ),
    (
        "radius_underflows_to_zero",
        &["groups[0].emit.sphere.radius", "1e-50 is too close to 0"],
    ),
    ("negative_jitter", &["groups[0].velocity_jitter"]),
    (
        "zero_select_fraction",
        &["keyframes[0].position.select.fraction"],
    ),
    (
        "zero_plausibility_attempts",
        &["keyframes[0].position.plausibility.attempts"],
    ),
    // Counts with a cost: ranges, and the work budget (issue 22).
    (
        "plausibility_attempts_1e9",
        &[
            "keyframes[0].position.plausibility.attempts",
            "must be 1 to 1000, got 1000000000",
        ],
    ),
    (
        "plausibility_lookahead_past_range",
        &[
            "keyframes[0].position.plausibility.lookahead",
            "must be 1 to 1000000, got 4000000000",
        ],
    ),
    (
        "plausibility_work_past_budget",
        &[
            "keyframes[0].position.plausibility.attempts",
            "2.4e13 particle-steps",
            "--force",
        ],
    ),
    (
        "zero_turbulence_frequency",
        &["forces[0].turbulence.frequency"],
    ),
    (
        "zero_vortex_axis",
        &["forces[0].vortex.axis", "zero vector"],
    ),
    (
        "zero_plane_normal",
        &["colliders[0].plane.normal", "zero vector"],
    ),
    ("bounce_above_one", &["colliders[0].bounce", "1.5"]),
    ("alpha_above_one", &["groups[0].color[3]"]),
    (
        "box_max_below_min",
        &["groups[0].emit.box.max[1]", "axis y"],
    ),
    ("zero_mesh_scale", &["groups[0].emit.mesh.scale"]),
    // Unknown groups.
    (
        "unknown_group_color",
        &["keyframes[0].color.group", "\"b\""],
    ),
    (
        "unknown_group_density",
        &["keyframes[0].density.group", "\"A\""],
    ),
    // Cycles of `file` targets: a target cannot name another target, so the
    // only loops are a file naming the scene itself or a buffer naming its own file.
    (
        "file_target_is_the_scene",
        &[
            "keyframes[0].boundary.shape.file",
            "file_target_is_the_scene.json",
        ],
    ),
    (
        "file_target_buffer_cycle",
        &[
            "keyframes[0].boundary.shape.file",
            "self_buffer.gltf",
            "declared",
        ],
    ),
    // Paths leaving the scene's folder.
    (
        "dotdot_mesh_path",
        &[
            "keyframes[0].boundary.shape.mesh.path",
            "outside the scene's folder",
        ],
    ),
    (
        "absolute_font_path",
        &["keyframes[0].boundary.shape.text.font", "absolute path"],
    ),
    (
        "absolute_points_path",
        &["keyframes[0].position.target.points", "absolute path"],
    ),
    (
        "dotdot_output_dir",
        &["output.dir", "outside the scene's folder"],
    ),
    (
        "dotdot_image_path",
        &["groups[0].emit.image.path", "outside the scene's folder"],
    ),
    (
        "gltf_buffer_outside_folder",
        &[
            "keyframes[0].position.target.points",
            "escaping_buffer.gltf",
            "outside the file's folder",
        ],
    ),
    // Meshes.
    (
        "empty_obj",
        &[
            "groups[0].emit.mesh.path",
            "empty.obj",
            "no non-degenerate triangles",
        ],
    ),
    (
        "obj_bad_face_index",
        &[
            "groups[0].emit.mesh.path",
            "bad_face_index.obj",
            "out of bounds",
        ],
    ),
    // Fonts without the glyph.
    (
        "missing_glyph_emoji",
        &["keyframes[0].boundary.shape.text.text", "U+1F642"],
    ),
    // Zero-area shapes.
    (
        "zero_radius_sphere",
        &["keyframes[0].boundary.shape.sphere.radius"],
    ),
    (
        "flat_box_boundary",
        &["keyframes[0].boundary.shape.box.max", "> 0"],
    ),
    (
        "hole_cancels_outline",
        &["keyframes[0].boundary.shape.polygon.points", "no area"],
    ),
    (
        "degenerate_polygon_points",
        &[
            "keyframes[0].boundary.shape.polygon.points",
            "distinct point",
        ],
    ),
    // The fuzzer's polygon that trips an assertion inside spade: caught, and
    // reported on one line (the CLI's panic hook stays quiet for it).
    (
        "triangulator_panic_polygon",
        &["keyframes[0].boundary.shape.polygon.points", "triangulat"],
    ),
    ("zero_width_image", &["groups[0].emit.image.width"]),
    // Density targets larger than the source.
    (
        "density_more_than_group",
        &["keyframes[0].density.targets", "101"],
    ),
    (
        "density_more_than_source",
        &["keyframes[0].density", "source holds 0"],
    ),
    (
        "density_targets_sum_too_large",
        &["keyframes[0].density.targets", "120"],
    ),
    // Overlapping keyframes that cannot be satisfied.
    (
        "overridden_keyframe",
        &[
            "keyframes[1].boundary.end",
            "keyframes[0].position",
            "cannot arrive",
        ],
    ),
    (
        "arrival_inside_winner",
        &[
            "keyframes[0].position.end",
            "keyframes[1].boundary",
            "cannot arrive",
        ],
    ),
    // Forces the explicit step cannot integrate (the velocity would flip and grow to inf).
    (
        "drag_too_stiff_for_the_step",
        &["forces[1].drag.linear", "5.000e0 /s", "steps per second"],
    ),
    (
        "quadratic_drag_under_huge_gravity",
        &[
            "forces[1].drag.quadratic",
            "1.000e3 m/s",
            "raise fps or substeps",
        ],
    ),
    // Keyframes shorter than one step.
    (
        "rounds_to_the_same_step",
        &["keyframes[0].position.end", "integration step"],
    ),
    (
        "color_shorter_than_a_step",
        &["keyframes[0].color.end", "integration step"],
    ),
    // Messages that used to mislead (issue 22, item 6).
    (
        "fps_rounds_to_zero",
        &["fps (line 1, col", "1e-300 is too close to 0"],
    ),
    (
        "end_equals_start_in_single_precision",
        &[
            "keyframes[0].boundary.end",
            "both are 0.5 s as wisp reads times",
        ],
    ),
    (
        "keyframe_after_the_end",
        &[
            "keyframes[0].boundary.start",
            "not before the run's last frame (1.2083 s: frame 30 at 24 fps)",
        ],
    ),
    // Fields that carry particles past the largest f32 (issue 22, item 5).
    (
        "gravity_carries_past_f32",
        &[
            "forces[0].gravity.acceleration",
            "an acceleration of 2e38 m/s² carries particles about 3.8e38 m",
        ],
    ),
    (
        "velocity_carries_past_f32",
        &["groups[0].velocity", "a speed of 3.4e38 m/s", "infinite"],
    ),
    (
        "turbulence_carries_past_f32",
        &[
            "forces[0].turbulence.amplitude",
            "an amplitude of 3e38 m/s²",
        ],
    ),
    (
        "instance_mesh_missing",
        &["output.instance.mesh", "no_such_card.obj", "No such file"],
    ),
    (
        "instance_mesh_corrupt",
        &["output.instance.mesh", "corrupt.obj", "invalid mesh"],
    ),
    (
        "instance_scale_zero",
        &["output.instance.scale", "must be greater than 0"],
    ),
    (
        "instance_without_glb",
        &["output.instance", "add \"glb\" or \"usd\""],
    ),
    // A link in the folder that leads out of it (to samples/assets/torus.obj).
    (
        "mesh_link_outside_folder",
        &[
            "groups[0].emit.mesh.path",
            "link_to_outside.obj: is a link to",
            "outside the scene's folder",
        ],
    ),
];

fn run_case(dir: &Path, file: &str, subcommand: &str) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_wisp"))
        .arg(subcommand)
        .arg(dir.join(file))
        .output()
        .expect("run wisp");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn every_bad_scene_exits_2_with_a_located_one_line_message_and_no_output() {
    let mut failures = Vec::new();
    let listed: Vec<&str> = CASES.iter().map(|c| c.0).collect();
    for entry in std::fs::read_dir(corpus()).unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        if let Some(stem) = name.strip_suffix(".json") {
            assert!(
                listed.contains(&stem),
                "{name} is in the corpus but not in the table"
            );
        }
    }
    for (case, fragments) in CASES {
        // Work on a copy so that any output would land in a folder we can inspect.
        let tmp = tempfile::tempdir().unwrap();
        for entry in std::fs::read_dir(corpus()).unwrap() {
            let entry = entry.unwrap();
            let to = tmp.path().join(entry.file_name());
            if entry.file_type().unwrap().is_symlink() {
                // A link stays a link, to the same file.
                std::os::unix::fs::symlink(entry.path().canonicalize().unwrap(), &to).unwrap();
            } else {
                std::fs::copy(entry.path(), &to).unwrap();
            }
        }
        let before: Vec<_> = std::fs::read_dir(tmp.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        let file = format!("{case}.json");
        for sub in ["run", "validate"] {
            let (code, stderr) = run_case(tmp.path(), &file, sub);
            let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
            let line = lines.first().copied().unwrap_or("");
            if code != 2 {
                failures.push(format!("{case} ({sub}): exit {code}, stderr {stderr:?}"));
            } else if lines.len() != 1 {
                failures.push(format!("{case} ({sub}): {} lines: {stderr:?}", lines.len()));
            } else if stderr.contains("panicked") {
                failures.push(format!("{case} ({sub}): panic: {stderr:?}"));
            } else if !line.contains(&file)
                && !fragments
                    .iter()
                    .any(|f| f.ends_with(".glb") || f.ends_with(".ply"))
            {
                failures.push(format!(
                    "{case} ({sub}): message does not name the file: {line:?}"
                ));
            } else if let Some(missing) = fragments.iter().find(|f| !line.contains(*f)) {
                failures.push(format!(
                    "{case} ({sub}): message lacks {missing:?}: {line:?}"
                ));
            }
        }
        let after: Vec<_> = std::fs::read_dir(tmp.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        if before.len() != after.len() {
            failures.push(format!("{case}: left output behind: {after:?}"));
        }
    }
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn a_missing_scene_file_is_named() {
    let (code, stderr) = run_case(Path::new("/nonexistent"), "scene.json", "run");
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("/nonexistent/scene.json"), "{stderr}");
}
