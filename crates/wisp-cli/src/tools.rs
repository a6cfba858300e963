//! Finding the external programs the CLI runs (povray, blender, sbatch,
//! squeue, scancel), and the operating system's reason in a
//! [`wisp_io::IoError`].

use std::path::PathBuf;

/// The first file called `name` in a folder of `PATH`.
pub(crate) fn find_on_path(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join(name))
        .find(|p| p.is_file())
}

/// What the operating system said, without the path a
/// [`wisp_io::IoError`] names (for messages that name the file themselves).
pub(crate) fn os_reason(e: &wisp_io::IoError) -> String {
    match e {
        wisp_io::IoError::Io { error, .. } => error.to_string(),
        other => other.to_string(),
    }
}
