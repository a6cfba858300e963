//! Errors that name the file, the JSON path, the line and the column.

use std::fmt;
use std::path::{Path, PathBuf};

/// Where in a scene file an error is: the JSON path of the offending value
/// (`keyframes[0].boundary.end`; empty for the whole document) and, when
/// known, its 1-based line and column (columns count characters).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Location {
    /// JSON path, e.g. `groups[1].emit.sphere.radius`.
    pub path: String,
    /// 1-based line, when known.
    pub line: Option<usize>,
    /// 1-based column, when known.
    pub column: Option<usize>,
}

impl Location {
    /// A location known only by its path.
    pub fn path(path: impl Into<String>) -> Self {
        Location {
            path: path.into(),
            line: None,
            column: None,
        }
    }
}

/// What kind of problem a [`SceneError::At`] is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// The text is not JSON (or ends early).
    Syntax,
    /// JSON, but not a scene: an unknown or missing field, a wrong type, an unknown name.
    Schema,
    /// A value out of range or inconsistent with another (validation).
    Invalid,
    /// A file the scene refers to is missing or unreadable.
    Reference,
}

/// Why a scene cannot be loaded, validated or built. Displays as one line:
/// `howdy.json: keyframes[0].boundary.end (line 31, col 14): end (1.0 s) must be after start (2.0 s)`.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The scene file itself cannot be read.
    #[error("{}: cannot read the scene file: {source}", file.display())]
    Read {
        /// The scene file.
        file: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// A problem at a place in the scene file.
    #[error("{}", AtDisplay { file, at, message })]
    At {
        /// The scene file (empty when the scene did not come from a file).
        file: PathBuf,
        /// Where.
        at: Location,
        /// What kind of problem.
        kind: ErrorKind,
        /// What is wrong, in words.
        message: String,
    },
}

struct AtDisplay<'a> {
    file: &'a Path,
    at: &'a Location,
    message: &'a str,
}

impl fmt::Display for AtDisplay<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let file = self.file.display().to_string();
        let mut head = String::new();
        if !file.is_empty() {
            head.push_str(&file);
        }
        if !self.at.path.is_empty() {
            if !head.is_empty() {
                head.push_str(": ");
            }
            head.push_str(&shorten(&self.at.path, MAX_PATH_CHARS));
        }
        if let (Some(l), Some(c)) = (self.at.line, self.at.column) {
            if !head.is_empty() {
                head.push(' ');
            }
            head.push_str(&format!("(line {l}, col {c})"));
        }
        // One line, whatever a nested error (a points file's, say) put in it.
        let message = shorten(self.message, MAX_MESSAGE_CHARS).replace(['\r', '\n'], " ");
        if head.is_empty() {
            f.write_str(&message)
        } else {
            write!(f, "{head}: {message}")
        }
    }
}

/// The longest JSON path and message an error line shows: a 50 MB key
/// must not make a 100 MB error line.
const MAX_PATH_CHARS: usize = 240;
const MAX_MESSAGE_CHARS: usize = 1000;

/// `s`, or when longer than `max` characters its start and end around
/// `…(N characters)…`.
fn shorten(s: &str, max: usize) -> std::borrow::Cow<'_, str> {
    let count = s.chars().count();
    if count <= max {
        return s.into();
    }
    let head: String = s.chars().take(max * 3 / 4).collect();
    let tail: String = s.chars().skip(count - max / 8).collect();
    let cut = count - head.chars().count() - tail.chars().count();
    format!("{head}…({cut} characters)…{tail}").into()
}

impl SceneError {
    /// An error at `path` (located later by [`SceneError::locate`]).
    pub fn at(path: impl Into<String>, kind: ErrorKind, message: impl Into<String>) -> Self {
        SceneError::At {
            file: PathBuf::new(),
            at: Location::path(path),
            kind,
            message: message.into(),
        }
    }

    /// A validation error at `path`.
    pub(crate) fn invalid(path: impl Into<String>, message: impl Into<String>) -> Self {
        Self::at(path, ErrorKind::Invalid, message)
    }

    /// Attach the scene file's name and fill in the line and column of the
    /// error's path from the scene's text (when they are not known yet).
    pub fn locate(self, file: &Path, text: &str) -> Self {
        match self {
            SceneError::At {
                at, kind, message, ..
            } => {
                let mut at = at;
                if at.line.is_none() {
                    if let Some((l, c)) = crate::span::line_col_of_path(text, &at.path) {
                        at.line = Some(l);
                        at.column = Some(c);
                    }
                }
                SceneError::At {
                    file: file.to_path_buf(),
                    at,
                    kind,
                    message,
                }
            }
            other => other,
        }
    }

    /// The scene file named by the error.
    pub fn file(&self) -> &Path {
        match self {
            SceneError::Read { file, .. } | SceneError::At { file, .. } => file,
        }
    }

    /// Where in the file, for errors at a place.
    pub fn location(&self) -> Option<&Location> {
        match self {
            SceneError::At { at, .. } => Some(at),
            SceneError::Read { .. } => None,
        }
    }

    /// The JSON path, for errors at a place.
    pub fn path(&self) -> Option<&str> {
        self.location().map(|l| l.path.as_str())
    }

    /// `(line, column)`, 1-based, when known.
    pub fn line_col(&self) -> Option<(usize, usize)> {
        self.location().and_then(|l| Some((l.line?, l.column?)))
    }

    /// The kind of problem; `None` for an unreadable scene file.
    pub fn kind(&self) -> Option<ErrorKind> {
        match self {
            SceneError::At { kind, .. } => Some(*kind),
            SceneError::Read { .. } => None,
        }
    }

    /// The message without file and location.
    pub fn message(&self) -> String {
        match self {
            SceneError::At { message, .. } => message.clone(),
            SceneError::Read { source, .. } => format!("cannot read the scene file: {source}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_keys_and_messages_are_shortened() {
        let key = "k".repeat(1_000_000);
        let e = SceneError::invalid(key.clone(), format!("unknown field `{key}`"));
        let line = e.to_string();
        assert!(line.len() < 2000, "{}", line.len());
        assert!(line.contains("…(999790 characters)…"), "{line}");
        assert!(line.contains("…(999141 characters)…"), "{line}");
        let short = SceneError::invalid("fps", "`fps` must be greater than 0, got 0.0");
        assert_eq!(
            short.to_string(),
            "fps: `fps` must be greater than 0, got 0.0"
        );
    }
}
