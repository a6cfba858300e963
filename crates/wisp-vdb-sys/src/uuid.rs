//! Replaces the random UUID OpenVDB writes into every file header with one
//! derived from the file's contents, so the same frame gives the same bytes.
//!
//! Header layout (OpenVDB file format ≥ 221): i64 magic, u32 file version,
//! u32 library major, u32 library minor, u8 has-grid-offsets, then the UUID
//! as 36 ASCII characters.

use std::fs::OpenOptions;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::Path;

use sha2::{Digest, Sha256};

use crate::VdbError;

const MAGIC: [u8; 8] = [0x20, 0x42, 0x44, 0x56, 0, 0, 0, 0];
const UUID_OFFSET: usize = 8 + 4 + 4 + 4 + 1;
const UUID_LEN: usize = 36;

fn io_err(path: &Path, e: std::io::Error) -> VdbError {
    VdbError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// The UUID text for `bytes` (the whole file, with the UUID field blanked).
fn content_uuid(bytes: &[u8]) -> [u8; UUID_LEN] {
    let digest = Sha256::digest(bytes);
    let mut raw = [0u8; 16];
    raw.copy_from_slice(&digest[..16]);
    // RFC 9562 version 8 (custom) and variant bits keep it a well-formed UUID.
    raw[6] = (raw[6] & 0x0f) | 0x80;
    raw[8] = (raw[8] & 0x3f) | 0x80;
    let hex = b"0123456789abcdef";
    let mut out = [b'-'; UUID_LEN];
    let mut pos = 0;
    for (i, b) in raw.iter().enumerate() {
        if matches!(i, 4 | 6 | 8 | 10) {
            pos += 1;
        }
        out[pos] = hex[usize::from(b >> 4)];
        out[pos + 1] = hex[usize::from(b & 0xf)];
        pos += 2;
    }
    out
}

pub(crate) fn make_deterministic(path: &Path) -> Result<(), VdbError> {
    let mut file = OpenOptions::new()
        .read(true)
        .write(true)
        .open(path)
        .map_err(|e| io_err(path, e))?;
    let mut bytes = Vec::new();
    file.read_to_end(&mut bytes).map_err(|e| io_err(path, e))?;
    if bytes.len() < UUID_OFFSET + UUID_LEN || bytes[..8] != MAGIC {
        return Err(VdbError::OpenVdb {
            path: path.to_path_buf(),
            message: "written file does not start with an OpenVDB header".into(),
        });
    }
    bytes[UUID_OFFSET..UUID_OFFSET + UUID_LEN].fill(b'0');
    let uuid = content_uuid(&bytes);
    file.seek(SeekFrom::Start(UUID_OFFSET as u64))
        .and_then(|_| file.write_all(&uuid))
        .map_err(|e| io_err(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uuid_is_well_formed_and_content_dependent() {
        let a = content_uuid(b"one");
        let b = content_uuid(b"two");
        assert_ne!(a, b);
        let text = std::str::from_utf8(&a).unwrap_or_default();
        let groups: Vec<usize> = text.split('-').map(str::len).collect();
        assert_eq!(groups, [8, 4, 4, 4, 12]);
        assert_eq!(text.as_bytes()[14], b'8');
        assert!(text.bytes().all(|c| c == b'-' || c.is_ascii_hexdigit()));
    }
}
