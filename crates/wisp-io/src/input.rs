//! Reading the files a scene references (and the scene itself): regular
//! files only, with a size cap. A FIFO would block the read until someone
//! writes to it, a device such as `/dev/zero` never ends, a socket cannot
//! be read; all are refused from their metadata before they are opened.

use std::io::Read;
use std::path::Path;

/// The cap for files that hold geometry or pictures (meshes, point sets,
/// images, fonts, glTF buffers): 2 GiB, past any input wisp could hold the
/// particles of.
pub const MAX_INPUT_BYTES: u64 = 2 << 30;

/// The cap for scene files: 256 MiB of JSON.
pub const MAX_SCENE_BYTES: u64 = 256 << 20;

/// The bytes of `path` (symlinks followed), which must be a regular file
/// of at most `cap` bytes.
///
/// # Errors
/// The operating system's error, or `InvalidInput` naming what the path is
/// (a FIFO, a device, a socket, a folder) or how large it is.
pub fn read_regular(path: &Path, cap: u64) -> std::io::Result<Vec<u8>> {
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(invalid(format!(
            "{}, not a regular file",
            kind(&meta.file_type())
        )));
    }
    if meta.len() > cap {
        return Err(too_large(meta.len(), cap));
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    // The file may grow after the check: read at most one byte past the cap.
    std::fs::File::open(path)?
        .take(cap + 1)
        .read_to_end(&mut bytes)?;
    if bytes.len() as u64 > cap {
        return Err(too_large(bytes.len() as u64, cap));
    }
    Ok(bytes)
}

/// Whether `path` (symlinks followed) is a regular file, for readers that
/// open a path themselves (the image crate's header read).
pub fn is_regular(path: &Path) -> bool {
    std::fs::metadata(path).is_ok_and(|m| m.is_file())
}

fn invalid(message: String) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidInput, message)
}

fn too_large(len: u64, cap: u64) -> std::io::Error {
    invalid(format!("{len} bytes, more than the {cap} wisp reads"))
}

fn kind(t: &std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    if t.is_dir() {
        "a folder"
    } else if t.is_fifo() {
        "a FIFO (named pipe)"
    } else if t.is_socket() {
        "a socket"
    } else if t.is_char_device() || t.is_block_device() {
        "a device"
    } else {
        "not a file"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fifos_devices_and_large_files_are_refused_without_blocking() {
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("pipe.obj");
        assert!(std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success());
        let e = read_regular(&fifo, 10).unwrap_err().to_string();
        assert_eq!(e, "a FIFO (named pipe), not a regular file");
        let link = dir.path().join("zero.png");
        std::os::unix::fs::symlink("/dev/zero", &link).unwrap();
        let e = read_regular(&link, 10).unwrap_err().to_string();
        assert_eq!(e, "a device, not a regular file");
        let big = dir.path().join("big.ply");
        std::fs::write(&big, [0u8; 11]).unwrap();
        let e = read_regular(&big, 10).unwrap_err().to_string();
        assert_eq!(e, "11 bytes, more than the 10 wisp reads");
        assert_eq!(read_regular(&big, 11).unwrap().len(), 11);
        assert!(!is_regular(&fifo) && is_regular(&big));
    }
}
