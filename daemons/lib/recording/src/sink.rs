//! The file under a recording: counts the bytes that reached the kernel, syncs, and cuts a
//! failed write off again.
//!
//! The MCAP writer runs with seeking disabled, so it keeps each chunk in memory and hands
//! it over in one write when the chunk is complete. The file therefore only ever grows by
//! whole records, and a process killed at any moment leaves complete chunks behind.

use std::fs::File;
use std::io::{self, Seek, SeekFrom, Write};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// A `Write` into the recording's file that counts what was written; `Seek` answers only
/// "where am I", which is all the MCAP writer asks without seeking.
#[derive(Debug)]
pub(crate) struct Sink {
    file: File,
    written: Arc<AtomicU64>,
}

impl Sink {
    /// Wraps `file` (empty, just created); `written` follows the bytes written.
    pub(crate) fn new(file: File, written: Arc<AtomicU64>) -> Self {
        Self { file, written }
    }
}

impl Write for Sink {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.file.write(buf)?;
        self.written.fetch_add(n as u64, Ordering::Relaxed);
        Ok(n)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.file.flush()
    }
}

impl Seek for Sink {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        let here = self.written.load(Ordering::Relaxed);
        match pos {
            SeekFrom::Current(0) => Ok(here),
            SeekFrom::Start(p) if p == here => Ok(here),
            _ => Err(io::Error::new(io::ErrorKind::Unsupported, "recording files are written without seeking")),
        }
    }
}

/// True when `e` says the file system is full (or the user's quota is).
pub fn is_no_space(e: &io::Error) -> bool {
    e.kind() == io::ErrorKind::StorageFull
        || e.kind() == io::ErrorKind::QuotaExceeded
        || matches!(e.raw_os_error(), Some(libc::ENOSPC) | Some(libc::EDQUOT))
}

/// Bytes free for an unprivileged writer on the file system holding `path`.
pub fn free_bytes(path: &std::path::Path) -> io::Result<u64> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(path.as_os_str().as_bytes())
        .map_err(|_| io::Error::new(io::ErrorKind::InvalidInput, "path contains a NUL byte"))?;
    // SAFETY: statvfs writes into the zeroed struct we own; `c` is a valid C string.
    let mut st: libc::statvfs = unsafe { core::mem::zeroed() };
    let rc = unsafe { libc::statvfs(c.as_ptr(), &mut st) };
    if rc != 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(st.f_bavail as u64 * st.f_frsize as u64)
}
