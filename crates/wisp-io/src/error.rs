//! The crate's error type.

use std::path::{Path, PathBuf};

/// A file that could not be read or written, or whose content is not what
/// its format requires. Every variant names the file, so the message alone
/// tells the user what to fix (`targets/logo.ply: vertex element has no \`x\`
/// property`).
#[derive(Debug, thiserror::Error)]
pub enum IoError {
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
}

impl IoError {
    /// An [`IoError::Io`] for `path`.
    pub fn io(path: impl AsRef<Path>, error: std::io::Error) -> Self {
        Self::Io {
            path: path.as_ref().to_path_buf(),
            error,
        }
    }

    /// An [`IoError::Malformed`] for `path`.
    pub fn malformed(path: impl AsRef<Path>, message: impl Into<String>) -> Self {
        Self::Malformed {
            path: path.as_ref().to_path_buf(),
            message: message.into(),
        }
    }

    /// The file the error is about.
    pub fn path(&self) -> &Path {
        match self {
            Self::Io { path, .. } | Self::Malformed { path, .. } => path,
        }
    }
}
