//! Errors of the command line, sorted into the user's and ours.

use std::fmt;

/// Whose fault: decides the exit code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Bad input: exit 2.
    User,
    /// A bug or an environment failure: exit 1.
    Internal,
    /// Stopped by Ctrl-C or SIGTERM: exit 130, as shells expect.
    Interrupted,
}

/// A one-line error for the terminal.
#[derive(Debug)]
pub struct CliError {
    kind: Kind,
    message: String,
}

impl CliError {
    /// Bad input.
    pub fn user(message: impl Into<String>) -> Self {
        Self {
            kind: Kind::User,
            message: message.into(),
        }
    }

    /// Our fault or the machine's.
    pub fn internal(message: impl Into<String>) -> Self {
        Self {
            kind: Kind::Internal,
            message: message.into(),
        }
    }

    /// Whether a signal stopped the run.
    pub fn is_interrupted(&self) -> bool {
        self.kind == Kind::Interrupted
    }

    /// Stopped by a signal.
    pub fn interrupted(message: impl Into<String>) -> Self {
        Self {
            kind: Kind::Interrupted,
            message: message.into(),
        }
    }

    /// 2 for user errors, 130 when interrupted, 1 otherwise.
    pub fn exit_code(&self) -> u8 {
        match self.kind {
            Kind::User => 2,
            Kind::Internal => 1,
            Kind::Interrupted => 130,
        }
    }
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // Keep it to one line whatever the source said.
        let one_line = self.message.replace('\n', " ");
        f.write_str(one_line.trim())
    }
}

impl CliError {
    /// How every library error of a cache, a frame file or a point set
    /// becomes a CLI error, in one place: what the user handed us (a missing
    /// or malformed file, an unknown format, a cache written by another
    /// version) exits 2; a broken writer contract or a dead writer thread is
    /// ours and exits 1.
    pub fn from_export(e: &wisp_export::ExportError) -> Self {
        use wisp_export::ExportError as E;
        match e {
            E::File(_) | E::UnsupportedVersion { .. } | E::UnknownFormat { .. } => {
                CliError::user(e.to_string())
            }
            E::InvalidInput(_) | E::WriterStopped(_) => CliError::internal(e.to_string()),
        }
    }
}

/// See [`CliError::from_export`].
impl From<wisp_export::ExportError> for CliError {
    fn from(e: wisp_export::ExportError) -> Self {
        Self::from_export(&e)
    }
}

/// A scene that does not load, validate or build is the user's.
impl From<wisp_scene::SceneError> for CliError {
    fn from(e: wisp_scene::SceneError) -> Self {
        CliError::user(e.to_string())
    }
}
