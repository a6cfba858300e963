//! The crate's error type.

use std::path::{Path, PathBuf};

/// Everything that can go wrong while writing or reading a cache or a point set.
///
/// Every variant that concerns a file names it, so the message alone tells the
/// user what to fix (`targets/logo.ply: vertex element has no \`x\` property`).
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The operating system refused a read, write, rename or delete.
    #[error("{}: {error}", path.display())]
    Io {
        /// The file or folder concerned.
        path: PathBuf,
        /// What the operating system said.
        error: std::io::Error,
    },
    /// A file's content is not what its format requires.
    #[error("{}: {message}", path.display())]
    Malformed {
        /// The file concerned.
        path: PathBuf,
        /// What is wrong, in words.
        message: String,
    },
    /// A cache directory's manifest says a `format_version` this build cannot read.
    #[error("{}: cache format_version {found} is not supported (this wisp reads version {supported})", path.display())]
    UnsupportedVersion {
        /// The manifest file.
        path: PathBuf,
        /// The version it declares.
        found: u64,
        /// The version this build reads.
        supported: u32,
    },
    /// An output format name that no encoder is registered for.
    #[error("unknown output format \"{name}\" (known: {known})")]
    UnknownFormat {
        /// The name asked for.
        name: String,
        /// The known names, comma-separated.
        known: String,
    },
    /// A frame or a writer configuration that breaks the sink's contract
    /// (slices of different lengths, frames out of order, no formats, ...).
    #[error("{0}")]
    InvalidInput(String),
    /// The background writer thread stopped without reporting an error
    /// (it panicked): the cache is incomplete.
    #[error("the background frame writer stopped unexpectedly: {0}")]
    WriterStopped(String),
}

impl ExportError {
    /// An [`ExportError::Io`] for `path`.
    pub fn io(path: impl AsRef<Path>, error: std::io::Error) -> Self {
        Self::Io {
            path: path.as_ref().to_path_buf(),
            error,
        }
    }

    /// An [`ExportError::Malformed`] for `path`.
    pub fn malformed(path: impl AsRef<Path>, message: impl Into<String>) -> Self {
        Self::Malformed {
            path: path.as_ref().to_path_buf(),
            message: message.into(),
        }
    }
}

/// The same file and words: a container error reads exactly as before it moved.
impl From<wisp_io::IoError> for ExportError {
    fn from(e: wisp_io::IoError) -> Self {
        match e {
            wisp_io::IoError::Io { path, error } => Self::Io { path, error },
            wisp_io::IoError::Malformed { path, message } => Self::Malformed { path, message },
        }
    }
}
