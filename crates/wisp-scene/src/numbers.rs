//! Numbers a scene writes that wisp's single-precision (`f32`) fields cannot
//! hold: `1e-300` would be read as 0 and `1e39` as infinity, and the error
//! about the value read ("got 0.0") would not be the number written. They are
//! refused at their JSON path, saying the number as written.

use crate::error::SceneError;
use serde_json::Value;

/// The first number of `text` (a scene that parsed) too small or too large
/// for `f32`, as an error at its JSON path (keys in document order).
pub(crate) fn check(text: &str) -> Result<(), SceneError> {
    // The scene parsed, so the text is JSON; a failure here finds nothing.
    let Ok(value) = serde_json::from_str::<Value>(text) else {
        return Ok(());
    };
    walk(&value, &mut String::new()).map_err(|(at, why)| {
        // Say the number as written: `1e-50` parses to 9.999999999999999e-51.
        let from = crate::span::offset_of_path(text, &at);
        let literal: String = text[from..]
            .chars()
            .take_while(|c| c.is_ascii_digit() || matches!(c, '-' | '+' | '.' | 'e' | 'E'))
            .collect();
        SceneError::invalid(at, format!("{literal} {why}"))
    })
}

/// Why `x` does not fit an `f32`, or `None`.
fn misfit(x: f64) -> Option<&'static str> {
    // `as` rounds to nearest: 0 only below half the smallest subnormal.
    let y = x as f32;
    if x != 0.0 && y == 0.0 {
        Some("is too close to 0 for wisp's single-precision numbers (the smallest is about 1.4e-45), which would read it as 0")
    } else if x.is_finite() && y.is_infinite() {
        Some("is too large for wisp's single-precision numbers (at most about 3.4e38)")
    } else {
        None
    }
}

/// The JSON path of the first misfit number, and why.
fn walk(v: &Value, at: &mut String) -> Result<(), (String, &'static str)> {
    match v {
        Value::Number(n) => match n.as_f64().and_then(misfit) {
            Some(why) => Err((at.clone(), why)),
            None => Ok(()),
        },
        Value::Object(map) => {
            for (k, child) in map {
                let len = at.len();
                if !at.is_empty() {
                    at.push('.');
                }
                at.push_str(k);
                walk(child, at)?;
                at.truncate(len);
            }
            Ok(())
        }
        Value::Array(items) => {
            for (i, child) in items.iter().enumerate() {
                let len = at.len();
                at.push_str(&format!("[{i}]"));
                walk(child, at)?;
                at.truncate(len);
            }
            Ok(())
        }
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn message(text: &str) -> Option<String> {
        check(text).err().map(|e| e.to_string())
    }

    #[test]
    fn numbers_f32_cannot_hold_are_named_as_written() {
        assert_eq!(
            message(r#"{ "r": 1E-50 }"#).as_deref(),
            Some("r: 1E-50 is too close to 0 for wisp's single-precision numbers (the smallest is about 1.4e-45), which would read it as 0")
        );
        assert_eq!(message(r#"{ "fps": 24, "a": [0.5, 1e-40, 0] }"#), None);
        assert_eq!(
            message(r#"{ "fps": 1e-300 }"#).as_deref(),
            Some("fps: 1e-300 is too close to 0 for wisp's single-precision numbers (the smallest is about 1.4e-45), which would read it as 0")
        );
        let big = message(r#"{ "forces": [ { "gravity": { "g": [0, -1e39, 0] } } ] }"#).unwrap();
        assert!(
            big.starts_with("forces[0].gravity.g[1]: -1e39 is too large"),
            "{big}"
        );
    }
}
