//! The crate's error type.

use std::path::{Path, PathBuf};

pub use wisp_io::IoError;

/// Everything that can go wrong while writing or reading a cache or a point set.
///
/// Every variant that concerns a file names it, so the message alone tells the
/// user what to fix (`targets/logo.ply: vertex element has no \`x\` property`).
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// A file could not be read or written, or its content is not what its
    /// format requires ([`IoError::Io`], [`IoError::Malformed`]): the same
    /// type, and so the same messages, as wisp-io's readers and writers.
    #[error(transparent)]
    File(#[from] IoError),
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
    /// An [`IoError::Io`] for `path`.
    pub fn io(path: impl AsRef<Path>, error: std::io::Error) -> Self {
        Self::File(IoError::io(path, error))
    }

    /// An [`IoError::Malformed`] for `path`.
    pub fn malformed(path: impl AsRef<Path>, message: impl Into<String>) -> Self {
        Self::File(IoError::malformed(path, message))
    }
}
