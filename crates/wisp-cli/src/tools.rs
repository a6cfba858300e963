//! Finding the external programs the CLI runs (povray, blender, sbatch,
//! squeue, scancel), and writing files whole.

use std::path::{Path, PathBuf};

use crate::error::CliError;

/// The first file called `name` in a folder of `PATH`.
pub(crate) fn find_on_path(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join(name))
        .find(|p| p.is_file())
}

/// Writes `bytes` to `path` through the hidden sibling `tmp`, renamed into
/// place, so a failed write never leaves a half-written `path`; `fail` words
/// the error (with the path that failed).
pub(crate) fn write_then_rename(
    path: &Path,
    tmp: &Path,
    bytes: &[u8],
    fail: impl Fn(&Path, std::io::Error) -> CliError,
) -> Result<(), CliError> {
    std::fs::write(tmp, bytes).map_err(|e| {
        let _ = std::fs::remove_file(tmp);
        fail(tmp, e)
    })?;
    std::fs::rename(tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(tmp);
        fail(path, e)
    })
}
