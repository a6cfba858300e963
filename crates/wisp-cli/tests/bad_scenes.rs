//! Every bad scene of `tests/bad_scenes/` exits 2 with one line that names the
//! problem, never panics, and leaves no output behind.

use std::path::{Path, PathBuf};
use std::process::Command;

fn corpus() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/bad_scenes")
}

/// (case, fragments the one-line message must contain)
const CASES: &[(&str, &[&str])] = &[
    ("malformed_json", &["malformed_json.json", "line"]),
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
    ("negative_radius", &["groups[0].radius"]),
    ("huge_number", &["fps"]),
    ("negative_start", &["keyframes[0].position.start"]),
    ("no_groups", &["groups"]),
    (
        "open_mesh_volume",
        &[
            "keyframes[0].boundary.shape.mesh.path",
            "open_box.obj",
            "not closed",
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
        "open_mesh_collider",
        &["colliders[0].mesh.path", "open_box.obj", "not closed"],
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
            std::fs::copy(entry.path(), tmp.path().join(entry.file_name())).unwrap();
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
