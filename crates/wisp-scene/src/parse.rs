//! JSON text → [`Scene`], with errors located by JSON path, line and column.

use crate::error::{ErrorKind, Location, SceneError};
use crate::span::line_col;
use crate::types::Scene;
use std::path::Path;

/// Parse a scene from its text. `file` is only used in error messages (and
/// may be empty). Does not validate: see [`crate::validate`] and [`crate::load`].
///
/// A malformed document gives the line and column of the syntax error; a
/// misspelled or mistyped field gives its JSON path and what was expected.
pub fn parse(text: &str, file: &Path) -> Result<Scene, SceneError> {
    let at = |kind, line, column, message: String| SceneError::At {
        file: file.to_path_buf(),
        at: Location {
            path: String::new(),
            line: Some(line),
            column: Some(column),
        },
        kind,
        message,
    };
    // serde would accept a struct as an array and say "expected struct Scene
    // with 10 elements"; say what a scene is instead.
    match text.char_indices().find(|(_, c)| !c.is_whitespace()) {
        None => return Err(at(ErrorKind::Syntax, 1, 1, "the file is empty".into())),
        Some((i, c)) if c != '{' => {
            let (line, column) = line_col(text, i);
            let message = "a scene file is a JSON object: { \"wisp\": 1, ... }".into();
            return Err(at(ErrorKind::Schema, line, column, message));
        }
        Some(_) => {}
    }

    let mut de = serde_json::Deserializer::from_str(text);
    let result = serde_path_to_error::deserialize::<_, Scene>(&mut de)
        .map_err(|e| (e.path().to_string(), e.into_inner()))
        // Trailing characters after the document.
        .and_then(|scene| de.end().map(|()| scene).map_err(|e| (String::new(), e)));
    let scene = result.map_err(|(path, inner)| {
        let kind = match inner.classify() {
            serde_json::error::Category::Data => ErrorKind::Schema,
            _ => ErrorKind::Syntax,
        };
        let (line, byte_column) = (inner.line(), inner.column());
        let mut message = inner.to_string();
        // serde_json appends the position; we print it in our own form.
        let suffix = format!(" at line {line} column {byte_column}");
        if let Some(stripped) = message.strip_suffix(&suffix) {
            message = stripped.to_string();
        }
        let path = if path == "." || path == "?" {
            String::new()
        } else {
            path
        };
        let offset = byte_offset(text, line, byte_column);
        let message = reword(&message, text, offset);
        let kind = if message.starts_with(ONE_KIND) {
            ErrorKind::Schema
        } else {
            kind
        };
        let path = field_path(path, &message);
        let (line, column) = match offset {
            Some(o) => line_col(text, o),
            None => (line.max(1), byte_column.max(1)),
        };
        SceneError::At {
            file: file.to_path_buf(),
            at: Location {
                path,
                line: Some(line),
                column: Some(column),
            },
            kind,
            message,
        }
    })?;
    crate::numbers::check(text).map_err(|e| e.locate(file, text))?;
    Ok(scene)
}

/// Byte offset of serde_json's (line, column): columns there count bytes and
/// point at the offending byte (1-based), or just past the end.
fn byte_offset(text: &str, line: usize, column: usize) -> Option<usize> {
    if line == 0 {
        return None;
    }
    let line_start = if line == 1 {
        0
    } else {
        text.match_indices('\n').nth(line - 2).map(|(i, _)| i + 1)?
    };
    let o = line_start + column.saturating_sub(1);
    // Land on a character boundary (the offending byte may be inside one).
    (0..=o.min(text.len()))
        .rev()
        .find(|&i| text.is_char_boundary(i))
}

const ONE_KIND: &str = "this object names one kind";

/// Make serde's wording speak the scene's language.
fn reword(message: &str, text: &str, offset: Option<usize>) -> String {
    // An object standing for one kind (`{ "sphere": {...} }`) with a second
    // key: serde_json expected the closing brace and says "expected value".
    if message == "expected value" {
        // serde_json's column here is the last byte it consumed, or the
        // comma itself: look at both.
        let comma = offset.and_then(|o| {
            let at = |i: usize| text.get(i..).filter(|r| r.starts_with(','));
            at(o).map(|_| o).or_else(|| {
                let next = o + text.get(o..)?.chars().next()?.len_utf8();
                let skipped = text.get(next..)?.len() - text.get(next..)?.trim_start().len();
                at(next + skipped).map(|_| next + skipped)
            })
        });
        if let Some(o) = comma {
            let before = text[..o].trim_end();
            if !before.ends_with([',', '[', '{', ':']) {
                let next = text[o + 1..].trim_start();
                if ["\"motion\"", "\"interpolation\"", "\"pivot\""]
                    .iter()
                    .any(|k| next.starts_with(k))
                {
                    return "a `motion` can move a group's `emit`, a boundary keyframe's `shape` \
                            and a collider; this shape cannot move (yet)"
                        .to_string();
                }
                return format!(
                    "{ONE_KIND}, e.g. {{ \"sphere\": {{ ... }} }}, and can hold no other key \
                     (a second kind, or a field that belongs inside)"
                );
            }
        }
    }
    message
        .replace("expected f32", "expected a number")
        .replace("expected u32", "expected a whole number ≥ 0")
        .replace("expected u64", "expected a whole number ≥ 0")
        .replace("expected i32", "expected a whole number")
}

/// For an unknown field, make sure the path ends with the field the user
/// typed (derived structs already include it; hand-written visitors do not).
fn field_path(path: String, message: &str) -> String {
    if let Some(rest) = message.strip_prefix("unknown field `") {
        if let Some(field) = rest.split('`').next() {
            if path.is_empty() {
                return field.to_string();
            }
            if !(path == field || path.ends_with(&format!(".{field}"))) {
                return format!("{path}.{field}");
            }
        }
    }
    path
}
