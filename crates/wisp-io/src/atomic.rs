//! Write-then-rename: a file appears whole under its name or not at all.
//!
//! The bytes go to a hidden temporary sibling (`.NAME.partial-PID`, in the
//! same folder so the rename cannot cross file systems), which is renamed
//! over the target once complete. Dropping an [`AtomicFile`] before
//! [`AtomicFile::commit`], or any error on the way, removes the temporary
//! file. Whether the data reaches the disk before the rename is the caller's
//! choice ([`Durability`]): a rename alone makes the file whole for every
//! reader on a running system; [`Durability::Fsync`] also makes it survive a
//! power loss.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::IoError;

/// What [`AtomicFile::commit`] does before renaming.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Durability {
    /// Flush and rename: whole for every reader, not power-loss safe.
    Rename,
    /// Flush, `fsync` the temporary file, then rename.
    Fsync,
}

/// A file being written under a temporary name (see the module docs).
///
/// Errors name the temporary file while it is created or written and the
/// target when the rename fails, as the operating system reported them
/// ([`IoError::Io`]); callers that word messages differently can take the
/// `path` and `error` apart.
#[derive(Debug)]
pub struct AtomicFile {
    target: PathBuf,
    temp: PathBuf,
    file: Option<BufWriter<File>>,
}

/// The default temporary sibling of `target`: `.NAME.partial-PID` beside it.
///
/// # Errors
/// [`IoError::Io`] (`InvalidInput`, "not a file name") when `target` has no
/// file name (`/`, `..`).
pub fn temp_sibling(target: &Path) -> Result<PathBuf, IoError> {
    let name = target.file_name().ok_or_else(|| {
        IoError::io(
            target,
            std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a file name"),
        )
    })?;
    let folder = match target.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    Ok(folder.join(format!(
        ".{}.partial-{}",
        name.to_string_lossy(),
        std::process::id()
    )))
}

impl AtomicFile {
    /// Starts writing `target` through its [`temp_sibling`].
    ///
    /// # Errors
    /// See [`temp_sibling`]; [`IoError::Io`] naming the temporary file when
    /// it cannot be created.
    pub fn create(target: &Path) -> Result<Self, IoError> {
        Self::with_temp(target, temp_sibling(target)?)
    }

    /// Starts writing `target` through the temporary file `temp` (which
    /// should be in the same folder, so that the rename is atomic).
    ///
    /// # Errors
    /// [`IoError::Io`] naming `temp` when it cannot be created.
    pub fn with_temp(target: &Path, temp: PathBuf) -> Result<Self, IoError> {
        let file = File::create(&temp).map_err(|e| IoError::io(&temp, e))?;
        Ok(Self {
            target: target.to_path_buf(),
            temp,
            file: Some(BufWriter::new(file)),
        })
    }

    /// The file written on commit.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// The temporary file written until then.
    pub fn temp(&self) -> &Path {
        &self.temp
    }

    /// Writes all of `bytes`.
    ///
    /// # Errors
    /// [`IoError::Io`] naming the temporary file.
    pub fn write_all(&mut self, bytes: &[u8]) -> Result<(), IoError> {
        match self.open() {
            Ok(f) => f.write_all(bytes),
            Err(e) => Err(e),
        }
        .map_err(|e| IoError::io(&self.temp, e))
    }

    /// Flushes, syncs as asked and renames the temporary file over the target.
    ///
    /// # Errors
    /// [`IoError::Io`] naming the temporary file (flush, sync) or the target
    /// (rename); the temporary file is removed either way.
    pub fn commit(mut self, durability: Durability) -> Result<(), IoError> {
        let Some(writer) = self.file.take() else {
            return Err(IoError::io(
                &self.temp,
                std::io::ErrorKind::BrokenPipe.into(),
            ));
        };
        let file = writer
            .into_inner()
            .map_err(|e| IoError::io(&self.temp, e.into_error()))?;
        if durability == Durability::Fsync {
            file.sync_all().map_err(|e| IoError::io(&self.temp, e))?;
        }
        drop(file);
        std::fs::rename(&self.temp, &self.target).map_err(|e| IoError::io(&self.target, e))?;
        // Renamed: nothing left to remove.
        self.temp = PathBuf::new();
        Ok(())
    }
}

/// The temporary file's buffered writer, for encoders that take a
/// [`std::io::Write`]; its errors carry no path ([`AtomicFile::temp`] names
/// the file).
impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.open()?.write(buf)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.open()?.flush()
    }
}

impl AtomicFile {
    /// The writer: present from creation until `commit` consumes `self`.
    fn open(&mut self) -> std::io::Result<&mut BufWriter<File>> {
        self.file
            .as_mut()
            .ok_or_else(|| std::io::ErrorKind::BrokenPipe.into())
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if !self.temp.as_os_str().is_empty() {
            drop(self.file.take());
            let _ = std::fs::remove_file(&self.temp);
        }
    }
}

/// Writes `bytes` to `target` through its [`temp_sibling`] (see
/// [`AtomicFile`]).
///
/// # Errors
/// As [`AtomicFile::create`], [`AtomicFile::write_all`] and
/// [`AtomicFile::commit`]; no temporary file is left behind.
pub fn write_atomic(target: &Path, bytes: &[u8], durability: Durability) -> Result<(), IoError> {
    let mut f = AtomicFile::create(target)?;
    f.write_all(bytes)?;
    f.commit(durability)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn leftovers(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    #[test]
    fn a_committed_file_replaces_the_target_and_leaves_no_temp() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("plan.json");
        std::fs::write(&target, b"old").unwrap();
        write_atomic(&target, b"new", Durability::Rename).unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"new");
        let mut f = AtomicFile::create(&target).unwrap();
        assert!(f.temp().exists() && f.temp().parent() == Some(dir.path()));
        f.write_all(b"stream").unwrap();
        write!(f, "ed").unwrap();
        f.commit(Durability::Fsync).unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"streamed");
        assert_eq!(leftovers(dir.path()), ["plan.json"]);
    }

    #[test]
    fn errors_and_drops_leave_no_temp_behind() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("frame.png");
        // Dropped before commit: the target is untouched, the temp gone.
        let mut f = AtomicFile::create(&target).unwrap();
        f.write_all(b"half").unwrap();
        drop(f);
        assert!(leftovers(dir.path()).is_empty());
        // The rename fails (the target is a non-empty folder): an error
        // naming the target, and no temp left.
        std::fs::create_dir(&target).unwrap();
        std::fs::write(target.join("x"), b"x").unwrap();
        let e = write_atomic(&target, b"bytes", Durability::Rename).unwrap_err();
        assert_eq!(e.path(), target);
        assert!(e.to_string().starts_with(&target.display().to_string()));
        assert_eq!(leftovers(dir.path()), ["frame.png"]);
        // No folder to create the temp in: an error naming the temp.
        let e = write_atomic(&dir.path().join("no/such"), b"", Durability::Rename).unwrap_err();
        assert!(e.to_string().contains(".such.partial-"), "{e}");
        // No file name at all.
        let e = write_atomic(Path::new("/"), b"", Durability::Rename).unwrap_err();
        assert_eq!(e.to_string(), "/: not a file name");
    }

    #[test]
    fn temp_siblings_are_hidden_beside_the_target() {
        let pid = std::process::id();
        assert_eq!(
            temp_sibling(Path::new("a.glb")).unwrap(),
            Path::new(".").join(format!(".a.glb.partial-{pid}"))
        );
        assert_eq!(
            temp_sibling(Path::new("out/x.png")).unwrap(),
            Path::new("out").join(format!(".x.png.partial-{pid}"))
        );
    }
}
