//! Every kind of scene error: its JSON path, line and column, and its message.

use std::path::Path;
use wisp_scene::{ErrorKind, LoadedScene, SceneError};

fn load(text: &str) -> Result<LoadedScene, SceneError> {
    LoadedScene::from_bytes(text.as_bytes().to_vec(), Path::new("howdy.json"))
}

fn err(text: &str) -> SceneError {
    match load(text) {
        Ok(_) => panic!("scene should have been refused:\n{text}"),
        Err(e) => e,
    }
}

/// 1-based line and column (in characters) where `needle` starts in `text`.
fn pos(text: &str, needle: &str) -> (usize, usize) {
    assert_eq!(
        text.matches(needle).count(),
        1,
        "needle {needle:?} must be unique"
    );
    let o = text.find(needle).unwrap_or(0);
    let before = &text[..o];
    let line = before.matches('\n').count() + 1;
    let col = before[before.rfind('\n').map_or(0, |i| i + 1)..]
        .chars()
        .count()
        + 1;
    (line, col)
}

/// Assert kind, path, that the error points at `needle` (its start for
/// validation errors, inside it for serde's), and that
/// the message contains `says`.
fn check(text: &str, kind: ErrorKind, path: &str, needle: &str, says: &str) -> SceneError {
    let e = err(text);
    assert_eq!(e.kind(), Some(kind), "{e}");
    assert_eq!(e.path(), Some(path), "{e}");
    let (line, col) = pos(text, needle);
    if kind == ErrorKind::Invalid {
        // Validation errors point at the start of the offending value.
        assert_eq!(e.line_col(), Some((line, col)), "{e}");
    } else {
        // serde_json points somewhere inside the offending token (its end).
        let (l, c) = e.line_col().expect("located");
        assert!(
            l == line && (col..col + needle.chars().count()).contains(&c),
            "{e} vs {needle:?} at {line}:{col}"
        );
    }
    assert!(
        e.message().contains(says),
        "message {:?} lacks {says:?}",
        e.message()
    );
    let shown = e.to_string();
    assert!(!shown.contains('\n'), "one line: {shown}");
    assert!(shown.starts_with("howdy.json"), "{shown}");
    e
}

/// A valid scene with one group, `extra` spliced in as more top-level fields.
fn scene(extra: &str) -> String {
    format!(
        r#"{{
  "wisp": 1,
  "frames": 48,
  "groups": [
    {{ "name": "smoke", "count": 100,
      "emit": {{ "sphere": {{ "center": [0, 1, 0], "radius": 0.5 }} }} }}
  ]{extra}
}}"#
    )
}

/// A scene whose only keyframe is `kf` (the inside of a keyframe kind's object).
fn with_keyframe(kind: &str, kf: &str) -> String {
    scene(&format!(
        ",\n  \"keyframes\": [\n    {{ \"{kind}\": {{ {kf} }} }}\n  ]"
    ))
}

#[test]
fn the_valid_base_scene_loads() {
    let l = load(&scene("")).expect("base scene");
    assert_eq!(l.scene.groups[0].count, Some(100));
    assert_eq!(l.scene.fps, 24.0);
    assert_eq!(l.scene.substeps, 4);
}

#[test]
fn missing_file_names_the_file() {
    let e = wisp_scene::load(Path::new("/nonexistent/dir/howdy.json")).expect_err("must fail");
    assert!(matches!(e, SceneError::Read { .. }));
    assert_eq!(e.kind(), None);
    let shown = e.to_string();
    assert!(
        shown.starts_with("/nonexistent/dir/howdy.json: cannot read the scene file: "),
        "{shown}"
    );
}

#[test]
fn end_before_start_is_reported_like_the_contract_says() {
    let text = with_keyframe(
        "boundary",
        r#""group": "smoke", "start": 2.0, "end": 1.0, "shape": { "sphere": { "radius": 1 } }"#,
    );
    let e = err(&text);
    let (line, col) = pos(&text, "1.0, \"shape\"");
    assert_eq!(
        e.to_string(),
        format!("howdy.json: keyframes[0].boundary.end (line {line}, col {col}): end (1.0 s) must be after start (2.0 s)")
    );
    assert_eq!((line, col), (9, 60));
    assert_eq!(e.kind(), Some(ErrorKind::Invalid));
}

#[test]
fn malformed_json_gives_the_syntax_position() {
    // Missing comma after "frames": 48.
    let text = "{\n  \"wisp\": 1,\n  \"frames\": 48\n  \"groups\": []\n}";
    let e = err(text);
    assert_eq!(e.kind(), Some(ErrorKind::Syntax));
    assert_eq!(e.line_col(), Some((4, 3)), "{e}");
    assert!(e.message().contains("expected `,` or `}`"), "{e}");
    assert_eq!(
        e.to_string(),
        "howdy.json (line 4, col 3): expected `,` or `}`"
    );
}

#[test]
fn truncated_and_trailing_text_and_empty_files() {
    let e = err("{\n  \"wisp\": 1,\n  \"frames\": 4");
    assert_eq!(e.kind(), Some(ErrorKind::Syntax));
    assert!(e.message().contains("EOF"), "{e}");
    assert_eq!(e.line_col().map(|l| l.0), Some(3));

    let text = format!("{} x", scene(""));
    let e = err(&text);
    assert_eq!(e.kind(), Some(ErrorKind::Syntax));
    assert!(e.message().contains("trailing characters"), "{e}");
    assert_eq!(e.line_col(), Some(pos(&text, "x")));

    let e = err("  \n ");
    assert_eq!(e.message(), "the file is empty");
    let e = err("\n [1, 2]");
    assert_eq!(e.kind(), Some(ErrorKind::Schema));
    assert_eq!(e.line_col(), Some((2, 2)));
    assert!(e.message().contains("JSON object"), "{e}");
}

#[test]
fn invalid_utf8_is_located() {
    let mut bytes = b"{\n  \"wisp\": 1, \"x\": \"".to_vec();
    bytes.extend([0xff, b'"', b'}']);
    let e = LoadedScene::from_bytes(bytes, Path::new("howdy.json")).expect_err("must fail");
    assert_eq!(e.kind(), Some(ErrorKind::Syntax));
    assert_eq!(e.line_col(), Some((2, 20)));
    assert!(e.message().contains("UTF-8"));
}

#[test]
fn misspelled_top_level_field_says_what_was_expected() {
    let text = scene(",\n  \"fsp\": 30");
    let e = err(&text);
    assert_eq!(e.kind(), Some(ErrorKind::Schema));
    assert_eq!(e.path(), Some("fsp"));
    // serde_json reports the end of the key.
    let (line, col) = pos(&text, "\"fsp\"");
    assert_eq!(e.line_col(), Some((line, col + 4)), "{e}");
    assert!(
        e.message()
            .starts_with("unknown field `fsp`, expected one of"),
        "{e}"
    );
    assert!(e.message().contains("`fps`"), "{e}");
}

#[test]
fn misspelled_nested_fields_name_their_path() {
    let text = scene("").replace("\"radius\": 0.5", "\"raduis\": 0.5");
    let e = err(&text);
    assert_eq!(e.path(), Some("groups[0].emit.sphere.raduis"), "{e}");
    assert!(e.message().contains("expected `center` or `radius`"), "{e}");

    let text = scene(",\n  \"colliders\": [ { \"plane\": {}, \"bounse\": 0.5 } ]");
    let e = err(&text);
    assert_eq!(e.path(), Some("colliders[0].bounse"), "{e}");
    assert!(e.message().contains("`bounce`"), "{e}");
    let (line, col) = pos(&text, "\"bounse\"");
    assert_eq!(e.line_col(), Some((line, col + 7)), "{e}");

    let text = with_keyframe(
        "position",
        r#""group": "smoke", "start": 0, "end": 1, "target": "initial", "hold": { "duraton": 1, "spring": 4 }"#,
    );
    let e = err(&text);
    assert_eq!(e.path(), Some("keyframes[0].position.hold.duraton"), "{e}");
}

#[test]
fn wrong_types_and_unknown_names() {
    let text = scene(",\n  \"fps\": \"fast\"");
    check(
        &text,
        ErrorKind::Schema,
        "fps",
        "\"fast\"",
        "expected a number",
    );
    check_paths(vec![
        (
            scene(",\n  \"output\": { \"formats\": [\"glb\", \"obj\"] }"),
            "output.formats[1]",
            "unknown variant `obj`, expected one of `glb`, `ply`, `vdb`, `pov`, `pov-blob`, `pov-smoke`, `pc2`",
        ),
        (
            scene(",\n  \"forces\": [ { \"gravty\": {} } ]"),
            "forces[0]",
            "unknown variant `gravty`",
        ),
        (
            with_keyframe(
                "position",
                r#""group": "smoke", "start": 0, "end": 1, "target": "initail""#,
            ),
            "keyframes[0].position.target",
            "expected one of `initial`, `image`, `points`",
        ),
        (
            scene("").replace("\"count\": 100", "\"count\": -3"),
            "groups[0].count",
            "expected a whole number ≥ 0",
        ),
    ]);
}

/// Each case's error is at the JSON path and its message contains the text.
fn check_paths(cases: Vec<(String, &str, &str)>) {
    for (text, path, says) in cases {
        let e = err(&text);
        assert_eq!(e.path(), Some(path), "{e}");
        assert!(e.message().contains(says), "{e}");
    }
}

#[test]
fn colours_hold_and_arrival_velocity_forms() {
    check_paths(vec![
        (
            group_with(", \"color\": [1, 0.5]"),
            "groups[0].color",
            "3 or 4 numbers",
        ),
        (
            group_with(", \"color\": [1, 0.5, 0.2, 1, 0]"),
            "groups[0].color",
            "invalid length 5",
        ),
        (
            group_with(", \"color\": { \"img\": {} }"),
            "groups[0].color.img",
            "expected `image`",
        ),
        (
            position_with(", \"arrival_velocity\": \"slow\""),
            "keyframes[0].position.arrival_velocity",
            "expected `zero`",
        ),
        (
            position_with(", \"hold\": \"long\""),
            "keyframes[0].position.hold",
            "seconds (a number)",
        ),
    ]);
}

#[test]
fn an_object_naming_two_kinds_is_explained() {
    let text = scene("").replace(
        "\"emit\": { \"sphere\": { \"center\": [0, 1, 0], \"radius\": 0.5 } }",
        "\"emit\": { \"sphere\": { \"radius\": 0.5 }, \"box\": { \"min\": [0, 0, 0], \"max\": [1, 1, 1] } }",
    );
    let e = err(&text);
    assert_eq!(e.kind(), Some(ErrorKind::Schema));
    assert_eq!(e.path(), Some("groups[0].emit"));
    assert!(e.message().starts_with("this object names one kind"), "{e}");

    let text = scene(",\n  \"colliders\": [ { \"plane\": {}, \"box\": { \"min\": [0, 0, 0], \"max\": [1, 1, 1] } } ]");
    let e = err(&text);
    assert_eq!(e.path(), Some("colliders[0]"));
    assert!(e.message().contains("found both `plane` and `box`"), "{e}");
}

/// An invalid scene: its text, the JSON path and the text its error points
/// at, and what the message says (every string).
type Invalid = (String, &'static str, &'static str, &'static [&'static str]);

/// [`check`] each case as a validation error.
fn check_invalid(cases: Vec<Invalid>) {
    for (text, path, needle, says) in cases {
        let e = check(&text, ErrorKind::Invalid, path, needle, says[0]);
        for s in &says[1..] {
            assert!(e.message().contains(s), "{e}");
        }
    }
}

/// The base scene with `extra` fields after the group's count.
fn group_with(extra: &str) -> String {
    scene("").replace("\"count\": 100", &format!("\"count\": 100{extra}"))
}

/// A position keyframe on the whole group from 0 to 1 s, with `extra` fields.
fn position_with(extra: &str) -> String {
    with_keyframe(
        "position",
        &format!(r#""group": "smoke", "start": 0, "end": 1, "target": "initial"{extra}"#),
    )
}

#[test]
fn version_and_timing() {
    check_invalid(vec![
        (
            scene("").replace("\"wisp\": 1", "\"wisp\": 2"),
            "wisp",
            "2,\n  \"frames\"",
            &["version 1, the file says 2"],
        ),
        (scene(",\n  \"fps\": 0"), "fps", "0\n", &["greater than 0"]),
        (
            scene(",\n  \"forces\": [ { \"gravity\": { \"acceleration\": [0, -3e38, 0] } } ]"),
            "forces[0].gravity.acceleration",
            "[0, -3e38",
            &[
                "an acceleration of 3e38 m/s² carries particles about 5.8e38 m",
                "past the largest single-precision number",
            ],
        ),
        (
            scene(",\n  \"fps\": 1e39"),
            "fps",
            "1e39",
            &["1e39 is too large for wisp's single-precision numbers"],
        ),
        (
            scene(",\n  \"fps\": 1e-300"),
            "fps",
            "1e-300",
            &["1e-300 is too close to 0", "would read it as 0"],
        ),
        (
            scene(",\n  \"substeps\": 0"),
            "substeps",
            "0\n",
            &["between 1 and 1000"],
        ),
        (
            scene(",\n  \"substeps\": 1001"),
            "substeps",
            "1001",
            &["got 1001"],
        ),
        (
            scene("").replace("\"frames\": 48", "\"frames\": 0"),
            "frames",
            "0,\n  \"groups\"",
            &["at least 1"],
        ),
    ]);
}

#[test]
fn missing_required_fields() {
    let text = scene("").replace("  \"frames\": 48,\n", "");
    let e = err(&text);
    assert_eq!(e.kind(), Some(ErrorKind::Schema));
    assert_eq!(e.path(), Some(""));
    assert_eq!(e.message(), "missing field `frames`");
    assert_eq!(
        e.to_string(),
        "howdy.json (line 7, col 1): missing field `frames`"
    );
}

#[test]
fn group_checks() {
    let no_groups = scene(",\n  \"groups\": []").replace(
        "  \"groups\": [\n    { \"name\": \"smoke\", \"count\": 100,\n      \"emit\": { \"sphere\": { \"center\": [0, 1, 0], \"radius\": 0.5 } } }\n  ],\n",
        "",
    );
    check_invalid(vec![
        (
            scene("").replace("\"count\": 100", "\"count\": 0"),
            "groups[0].count",
            "0,\n",
            &["at least 1"],
        ),
        (
            scene("").replace("\"count\": 100,", ""),
            "groups[0].count",
            "{ \"name\"",
            &["`count` is required", "image emitter"],
        ),
        (
            scene("").replace("\"count\": 100", "\"count\": 3000000000"),
            "groups[0].count",
            "3000000000",
            &["limit of 2147483648", "about 198 GB"],
        ),
        (
            group_with(", \"radius\": -0.01"),
            "groups[0].radius",
            "-0.01",
            &["greater than 0"],
        ),
        (
            group_with(", \"velocity\": [0, 1e40, 0]"),
            "groups[0].velocity[1]",
            "1e40",
            &["1e40 is too large"],
        ),
        (
            group_with(", \"color\": [1, 1, 1, 1.5]"),
            "groups[0].color[3]",
            "1.5",
            &["between 0 and 1"],
        ),
        (
            scene("").replace("\"radius\": 0.5", "\"radius\": 0"),
            "groups[0].emit.sphere.radius",
            "0 }",
            &["greater than 0"],
        ),
        (
            scene("").replace(
                "\"sphere\": { \"center\": [0, 1, 0], \"radius\": 0.5 }",
                "\"box\": { \"min\": [0, 2, 0], \"max\": [1, 1, 1] }",
            ),
            "groups[0].emit.box.max[1]",
            "1, 1]",
            &["must not be below min"],
        ),
        (no_groups, "groups", "[]", &["at least one group"]),
        (
            scene("").replace(
                "  ]",
                "    ,{ \"name\": \"smoke\", \"count\": 5, \"emit\": { \"box\": { \"min\": [0, 0, 0], \"max\": [1, 1, 1] } } }\n  ]",
            ),
            "groups[1].name",
            "\"smoke\", \"count\": 5",
            &["duplicate group name", "also groups[0]"],
        ),
    ]);
}

#[test]
fn keyframe_timing_checks() {
    let position = |start: &str, end: &str| {
        with_keyframe(
            "position",
            &format!(r#""group": "smoke", "start": {start}, "end": {end}, "target": "initial""#),
        )
    };
    check_invalid(vec![
        (
            position("-1", "1"),
            "keyframes[0].position.start",
            "-1",
            &["must not be negative"],
        ),
        // One step is 1/96 s; 1.004 rounds to the same step as 1.0.
        (
            position("1.0", "1.004"),
            "keyframes[0].position.end",
            "1.004",
            &["at least one integration step", "(0.0104 s"],
        ),
        (
            position("1", "1"),
            "keyframes[0].position.end",
            "1, \"target\"",
            &["must be after start"],
        ),
        // Different as written, the same as f32.
        (
            position("0.5", "0.500000001"),
            "keyframes[0].position.end",
            "0.500000001",
            &["must be after start: both are 0.5 s", "single precision"],
        ),
        // The run's last frame (48) is at 47/24 s.
        (
            position("2", "3"),
            "keyframes[0].position.start",
            "2, \"end\"",
            &[
                "starts at 2.0 s, not before the run's last frame (1.9583 s: frame 48 at 24 fps)",
                "never act",
            ],
        ),
        (
            with_keyframe(
                "alpha",
                r#""group": "smoke", "start": 1.9583333, "end": 3, "to": 0"#,
            ),
            "keyframes[0].alpha.start",
            "1.9583333",
            &["not before the run's last frame"],
        ),
    ]);
}

#[test]
fn keyframe_field_checks() {
    let attribute = |kind: &str, rest: &str| {
        with_keyframe(
            kind,
            &format!(r#""group": "smoke", "start": 0, "end": 1, {rest}"#),
        )
    };
    check_invalid(vec![
        (
            position_with(", \"randomness\": 1.5"),
            "keyframes[0].position.randomness",
            "1.5",
            &["between 0 and 1"],
        ),
        (
            position_with(", \"select\": { \"fraction\": 0 }"),
            "keyframes[0].position.select.fraction",
            "0 }",
            &["(0, 1]"],
        ),
        (
            position_with(", \"select\": { \"count\": 101 }"),
            "keyframes[0].position.select.count",
            "101",
            &["selects 101", "has 100"],
        ),
        (
            position_with(", \"hold\": -1"),
            "keyframes[0].position.hold",
            "-1",
            &["must not be negative"],
        ),
        (
            position_with(", \"hold\": { \"duration\": 1, \"spring\": 0 }"),
            "keyframes[0].position.hold.spring",
            "0 }",
            &["greater than 0"],
        ),
        (
            position_with(", \"plausibility\": { \"sigma_d\": 0 }"),
            "keyframes[0].position.plausibility.sigma_d",
            "0 }",
            &["greater than 0"],
        ),
        (
            position_with(", \"plausibility\": { \"attempts\": 0 }"),
            "keyframes[0].position.plausibility.attempts",
            "0 }",
            &["must be 1 to 1000, got 0"],
        ),
        (
            position_with(", \"plausibility\": { \"attempts\": 1000000000 }"),
            "keyframes[0].position.plausibility.attempts",
            "1000000000 }",
            &["must be 1 to 1000, got 1000000000"],
        ),
        (
            position_with(", \"plausibility\": { \"lookahead\": 2000000 }"),
            "keyframes[0].position.plausibility.lookahead",
            "2000000 }",
            &["must be 1 to 1000000, got 2000000"],
        ),
        (
            attribute("color", r#""to": [1, 0, 0], "hold": 2"#),
            "keyframes[0].color.hold",
            "2 }",
            &["does not apply to color keyframes"],
        ),
        (
            attribute("alpha", r#""to": 2"#),
            "keyframes[0].alpha.to",
            "2 }",
            &["between 0 and 1"],
        ),
        (
            attribute("radius", r#""to": 0"#),
            "keyframes[0].radius.to",
            "0 }",
            &["greater than 0"],
        ),
    ]);
}

#[test]
fn unknown_groups_and_density_counts() {
    check_invalid(vec![
        (
            with_keyframe(
                "position",
                r#""group": "smok", "start": 0, "end": 1, "target": "initial""#,
            ),
            "keyframes[0].position.group",
            "\"smok\"",
            &["unknown group \"smok\"", "(the scene's groups: \"smoke\")"],
        ),
        (
            with_keyframe(
                "density",
                r#""group": "smoke", "start": 0, "end": 1,
        "source": { "sphere": { "radius": 1 } },
        "targets": [ { "region": { "sphere": { "radius": 0.2 } }, "count": 60 },
                     { "region": { "box": { "min": [0, 0, 0], "max": [1, 1, 1] } }, "count": 50 } ]"#,
            ),
            "keyframes[0].density.targets",
            "[ { \"region\"",
            &["ask for 110", "acts on 100"],
        ),
    ]);
}

#[test]
fn output_forces_and_colliders_checks() {
    check_invalid(vec![
        (
            scene(",\n  \"output\": { \"formats\": [\"glb\", \"ply\", \"glb\"] }"),
            "output.formats[2]",
            "\"glb\"] }",
            &["listed twice"],
        ),
        (
            scene(",\n  \"output\": { \"formats\": [] }"),
            "output.formats",
            "[] }",
            &["at least one format"],
        ),
        (
            scene(",\n  \"forces\": [ { \"drag\": { \"linear\": -1 } } ]"),
            "forces[0].drag.linear",
            "-1",
            &["must not be negative"],
        ),
        (
            scene(",\n  \"forces\": [ { \"gravity\": {} }, { \"vortex\": { \"axis\": [0, 0, 0], \"strength\": 1 } } ]"),
            "forces[1].vortex.axis",
            "[0, 0, 0]",
            &["zero vector"],
        ),
        (
            scene(",\n  \"colliders\": [ { \"plane\": {}, \"bounce\": 1.5 } ]"),
            "colliders[0].bounce",
            "1.5",
            &["between 0 and 1"],
        ),
    ]);
    let text = scene(",\n  \"output\": { \"attributes\": [\"age\", \"weight\"] }");
    let e = err(&text);
    assert_eq!(e.path(), Some("output.attributes[1]"));
    assert!(
        e.message()
            .contains("expected one of `velocity`, `id`, `age`, `radius`, `density`"),
        "{e}"
    );
    let text = scene(",\n  \"colliders\": [ { \"bounce\": 0.5 } ]");
    let e = err(&text);
    assert_eq!(e.path(), Some("colliders[0]"));
    assert!(e.message().contains("needs a geometry"), "{e}");
}

#[test]
fn messages_with_line_breaks_still_display_on_one_line() {
    let e = SceneError::at("fps", ErrorKind::Reference, "first\nsecond")
        .locate(Path::new("howdy.json"), &scene(""));
    assert_eq!(
        e.to_string(),
        "howdy.json: fps (line 1, col 1): first second"
    );
}

#[test]
fn validate_alone_gives_paths_and_locate_adds_the_rest() {
    let text = scene(",\n  \"fps\": -2");
    let parsed = wisp_scene::parse(&text, Path::new("howdy.json")).expect("parses");
    let e = wisp_scene::validate(&parsed).expect_err("invalid");
    assert_eq!(e.path(), Some("fps"));
    assert_eq!(e.line_col(), None);
    let e = e.locate(Path::new("howdy.json"), &text);
    assert_eq!(e.line_col(), Some(pos(&text, "-2")));
    assert_eq!(
        e.to_string(),
        format!("howdy.json: fps (line 8, col 10): `fps` must be greater than 0, got -2.0")
    );
}
