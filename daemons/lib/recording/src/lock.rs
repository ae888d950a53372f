//! Who is writing a recording: a [`RecordingWriter`](crate::RecordingWriter) holds an
//! exclusive `flock` on its file from creation until the file is finished or given up, and
//! [`recover`](crate::recover) only touches a file whose lock it can take. A file without
//! summary is therefore either left by a dead writer (its lock went with its process) or
//! being written right now (by another recorder on another prefix, `kestrel sim`, …).
//!
//! The lock is advisory and per open file description, so clones of the writer's handle (the
//! sync thread's) share it, and it is released by the kernel when the last one is closed,
//! whatever way the process ends.

use std::fs::File;
use std::io;
use std::os::fd::AsRawFd;

/// Takes the exclusive lock on `file` without waiting: `Ok(false)` when another open file
/// description holds it.
pub fn try_lock_exclusive(file: &File) -> io::Result<bool> {
    // SAFETY: flock on a descriptor we own; it does not touch memory.
    let rc = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
    if rc == 0 {
        return Ok(true);
    }
    let e = io::Error::last_os_error();
    if e.raw_os_error() == Some(libc::EWOULDBLOCK) { Ok(false) } else { Err(e) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_open_of_a_locked_file_cannot_lock_it_until_the_first_is_closed() {
        let file = tempfile::NamedTempFile::new().expect("temp file");
        let path = file.path();
        let first = File::create(path).expect("create");
        assert!(try_lock_exclusive(&first).expect("lock"));
        // A clone shares the lock; a new open does not.
        let clone = first.try_clone().expect("clone");
        let second = File::open(path).expect("open");
        assert!(!try_lock_exclusive(&second).expect("try"));
        drop(first);
        assert!(!try_lock_exclusive(&second).expect("the clone still holds it"));
        drop(clone);
        assert!(try_lock_exclusive(&second).expect("free now"));
    }
}
