//! Writing cache files. A frame of millions of particles is tens of MB, and
//! a run writes thousands of them once and reads them later, if at all:
//! passing them through the page cache costs the writer thread as much CPU
//! as the copy itself (on the VMs measured, 1–3 s of kernel time per GB),
//! time it takes from the simulation on a small machine. So on Linux, files
//! of at least [`DIRECT_MIN`] bytes are written with `O_DIRECT` from an
//! aligned staging buffer, the unaligned tail after clearing the flag; file
//! systems that refuse `O_DIRECT` (or a write of it) get ordinary writes,
//! and so do all but local block file systems (ext4, XFS, btrfs, f2fs):
//! on NFS and the like a direct write can be a synchronous round trip.
//! `WISP_DIRECT_IO=0` turns it off.

use std::io::Write;
use std::path::Path;

use crate::encoder::FileInfo;
use crate::ExportError;

/// Files at least this big bypass the page cache.
const DIRECT_MIN: usize = 8 << 20;

/// Writes `bytes` to `dir/name` and reports it.
pub(crate) fn write_file(dir: &Path, name: &str, bytes: &[u8]) -> Result<FileInfo, ExportError> {
    write_file_parts(dir, name, &[bytes])
}

/// Writes the concatenation of `parts` to `dir/name` and reports it.
pub(crate) fn write_file_parts(
    dir: &Path,
    name: &str,
    parts: &[&[u8]],
) -> Result<FileInfo, ExportError> {
    let path = dir.join(name);
    let bytes: usize = parts.iter().map(|p| p.len()).sum();
    let written = if bytes >= DIRECT_MIN && direct_io_enabled() && direct::suits(dir) {
        direct::write(&path, parts)
    } else {
        write_buffered(&path, parts)
    };
    written.map_err(|e| ExportError::io(&path, e))?;
    // Readers (convert, the addon) check frames against it: a cut or
    // flipped frame is found, not read as data.
    let mut crc = crc32fast::Hasher::new();
    for p in parts {
        crc.update(p);
    }
    Ok(FileInfo {
        path,
        bytes: bytes as u64,
        crc32: Some(crc.finalize()),
    })
}

fn write_buffered(path: &Path, parts: &[&[u8]]) -> std::io::Result<()> {
    let mut f = std::fs::File::create(path)?;
    for p in parts {
        f.write_all(p)?;
    }
    Ok(())
}

/// False when `WISP_DIRECT_IO=0` (read once).
fn direct_io_enabled() -> bool {
    static ENABLED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *ENABLED.get_or_init(|| std::env::var_os("WISP_DIRECT_IO").is_none_or(|v| v != "0"))
}

#[cfg(target_os = "linux")]
mod direct {
    use std::cell::RefCell;
    use std::fs::File;
    use std::io::{ErrorKind, Write};
    use std::os::unix::fs::OpenOptionsExt;
    use std::path::Path;

    use rustix::fs::OFlags;

    /// What `O_DIRECT` needs buffer addresses, lengths and file offsets to
    /// be multiples of: the largest logical block size in use.
    const ALIGN: usize = 4096;
    /// Bytes staged per write.
    const STAGE: usize = 4 << 20;

    #[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
    #[repr(C, align(4096))]
    struct Block([u8; ALIGN]);

    thread_local! {
        /// Reused across files: a fresh 4 MiB buffer per frame would be
        /// page faults on every write.
        static STAGING: RefCell<Vec<Block>> = const { RefCell::new(Vec::new()) };
    }

    /// Local block file systems, where `O_DIRECT` goes straight to the
    /// device. Network and FUSE file systems (NFS, SMB, Lustre, Ceph, …)
    /// can make every direct write a synchronous round trip, and tmpfs has
    /// no device: they keep ordinary writes.
    pub(super) fn suits(dir: &Path) -> bool {
        const EXT: u32 = 0xEF53;
        const XFS: u32 = 0x5846_5342;
        const BTRFS: u32 = 0x9123_683E;
        const F2FS: u32 = 0xF2F5_2010;
        rustix::fs::statfs(dir).is_ok_and(|s| matches!(s.f_type as u32, EXT | XFS | BTRFS | F2FS))
    }

    pub(super) fn write(path: &Path, parts: &[&[u8]]) -> std::io::Result<()> {
        let opened = std::fs::OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .custom_flags(OFlags::DIRECT.bits() as i32)
            .open(path);
        let mut file = match opened {
            Ok(f) => Direct {
                file: f,
                direct: true,
            },
            Err(e) if e.kind() == ErrorKind::InvalidInput => {
                return super::write_buffered(path, parts)
            }
            Err(e) => return Err(e),
        };
        STAGING.with_borrow_mut(|stage| {
            if stage.is_empty() {
                stage.resize(STAGE / ALIGN, Block([0; ALIGN]));
            }
            let buf: &mut [u8] = bytemuck::cast_slice_mut(stage.as_mut_slice());
            let mut fill = 0;
            for part in parts {
                let mut part = *part;
                while !part.is_empty() {
                    let take = (buf.len() - fill).min(part.len());
                    buf[fill..fill + take].copy_from_slice(&part[..take]);
                    fill += take;
                    part = &part[take..];
                    if fill == buf.len() {
                        file.write(&buf[..fill])?;
                        fill = 0;
                    }
                }
            }
            let aligned = fill / ALIGN * ALIGN;
            file.write(&buf[..aligned])?;
            if fill > aligned {
                file.buffered()?;
                file.write(&buf[aligned..fill])?;
            }
            Ok(())
        })
    }

    /// A file written with `O_DIRECT` until a write of it is refused.
    struct Direct {
        file: File,
        direct: bool,
    }

    impl Direct {
        /// Clears `O_DIRECT`: the next writes go through the page cache.
        fn buffered(&mut self) -> std::io::Result<()> {
            if self.direct {
                let flags = rustix::fs::fcntl_getfl(&self.file)?;
                rustix::fs::fcntl_setfl(&self.file, flags - OFlags::DIRECT)?;
                self.direct = false;
            }
            Ok(())
        }

        /// Writes all of `bytes`; a short write leaves the rest unaligned, and
        /// a refusal (`EINVAL`) means this file system takes only ordinary
        /// writes: both continue buffered where the last write ended.
        fn write(&mut self, mut bytes: &[u8]) -> std::io::Result<()> {
            while !bytes.is_empty() {
                match self.file.write(bytes) {
                    Ok(0) => return Err(ErrorKind::WriteZero.into()),
                    Ok(k) => {
                        if k < bytes.len() {
                            self.buffered()?;
                        }
                        bytes = &bytes[k..];
                    }
                    Err(e) if e.kind() == ErrorKind::Interrupted => {}
                    Err(e) if self.direct && e.kind() == ErrorKind::InvalidInput => {
                        self.buffered()?
                    }
                    Err(e) => return Err(e),
                }
            }
            Ok(())
        }
    }
}

#[cfg(not(target_os = "linux"))]
mod direct {
    pub(super) fn suits(_: &std::path::Path) -> bool {
        false
    }

    pub(super) fn write(path: &std::path::Path, parts: &[&[u8]]) -> std::io::Result<()> {
        super::write_buffered(path, parts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Memory file systems keep ordinary writes (and get whole files).
    #[cfg(target_os = "linux")]
    #[test]
    fn tmpfs_is_written_through_the_page_cache() {
        let shm = Path::new("/dev/shm");
        let is_tmpfs = rustix::fs::statfs(shm).is_ok_and(|s| s.f_type as u32 == 0x0102_1994);
        if !is_tmpfs {
            eprintln!("no tmpfs at /dev/shm: nothing to check");
            return;
        }
        assert!(!direct::suits(shm));
        let dir = tempfile::tempdir_in(shm).expect("tempdir");
        let bytes: Vec<u8> = (0..DIRECT_MIN + 5).map(|i| (i % 251) as u8).collect();
        write_file(dir.path(), "f.bin", &bytes).expect("write");
        assert!(std::fs::read(dir.path().join("f.bin")).expect("read") == bytes);
    }

    /// Every split of the bytes into parts, around the staging size and
    /// the alignment, gives the same file.
    #[test]
    fn big_files_are_written_whole() {
        let tmp = tempfile::tempdir().expect("tempdir");
        for (len, cut) in [
            (DIRECT_MIN, 7),
            (DIRECT_MIN + 1, 4096),
            (DIRECT_MIN + 4095, 12),
            (3 * DIRECT_MIN / 2 + 333, DIRECT_MIN),
            (100, 10),
        ] {
            let bytes: Vec<u8> = (0..len).map(|i| (i * 7 + i / 4096) as u8).collect();
            let (a, b) = bytes.split_at(cut.min(len));
            let info = write_file_parts(tmp.path(), "f.bin", &[a, b]).expect("write");
            assert_eq!(info.bytes, len as u64);
            let back = std::fs::read(tmp.path().join("f.bin")).expect("read");
            assert!(back == bytes, "{len} bytes cut at {cut}");
        }
    }
}
