//! The supervisor's end of systemd's notify protocol: one datagram socket per daemon, so
//! who sent a message needs no credentials.

use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};

use crate::Error;

/// The socket a daemon's `NOTIFY_SOCKET` names.
pub(crate) struct NotifySocket {
    socket: UnixDatagram,
    path: PathBuf,
}

/// What a daemon said since the last look.
#[derive(Debug, Default, PartialEq)]
pub(crate) struct Notified {
    pub ready: bool,
    pub watchdog: bool,
    pub stopping: bool,
    pub status: Option<String>,
}

impl NotifySocket {
    pub fn bind(path: PathBuf) -> Result<Self, Error> {
        let _ = std::fs::remove_file(&path);
        let socket = UnixDatagram::bind(&path)
            .and_then(|s| s.set_nonblocking(true).map(|()| s))
            .map_err(|source| Error::NotifySocket { path: path.clone(), source })?;
        Ok(Self { socket, path })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Every message waiting, folded together (a datagram holds newline-separated
    /// `KEY=value` assignments).
    pub fn take(&self) -> Notified {
        let mut n = Notified::default();
        let mut buf = [0u8; 4096];
        while let Ok(len) = self.socket.recv(&mut buf) {
            for line in String::from_utf8_lossy(&buf[..len]).lines() {
                match line.split_once('=') {
                    Some(("READY", "1")) => n.ready = true,
                    Some(("WATCHDOG", "1")) => n.watchdog = true,
                    Some(("STOPPING", "1")) => n.stopping = true,
                    Some(("STATUS", text)) => n.status = Some(text.to_string()),
                    _ => {}
                }
            }
        }
        n
    }
}

impl Drop for NotifySocket {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// The private directory of the notify sockets, removed at exit.
pub(crate) struct SocketDir(PathBuf);

/// The socket directory of the `kestrel run` with process id PID is named this + PID.
const DIR_PREFIX: &str = "kestrel-run-";

impl SocketDir {
    pub fn create() -> Result<Self, Error> {
        use std::os::unix::fs::DirBuilderExt;
        let parent = std::env::var_os("RUNTIME_DIRECTORY")
            .or_else(|| std::env::var_os("XDG_RUNTIME_DIR"))
            .map_or_else(std::env::temp_dir, PathBuf::from);
        let stale = remove_stale(&parent);
        if stale > 0 {
            eprintln!(
                "kestrel run: removed {stale} socket directories of earlier runs that were killed ({}/{DIR_PREFIX}PID)",
                parent.display()
            );
        }
        let dir = parent.join(format!("{DIR_PREFIX}{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        match std::fs::DirBuilder::new().mode(0o700).create(&dir) {
            Ok(()) => Ok(Self(dir)),
            Err(source) => Err(Error::SocketDir { path: dir, source }),
        }
    }

    /// The socket of a daemon called `name`.
    pub fn socket(&self, name: &str) -> Result<NotifySocket, Error> {
        NotifySocket::bind(self.0.join(format!("{name}.sock")))
    }
}

/// Removes the socket directories in `parent` that `kestrel run`s left when they were
/// killed (SIGKILL skips [`SocketDir`]'s drop): those named for a process that no longer
/// runs. A directory of a live process (another `kestrel run`, or a process that reused a
/// dead one's id) is kept, as is one this user may not remove. How many were removed.
fn remove_stale(parent: &Path) -> usize {
    let Ok(entries) = std::fs::read_dir(parent) else { return 0 };
    let mut removed = 0;
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(pid) = name.to_str().and_then(|n| n.strip_prefix(DIR_PREFIX)).and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        let dead = !Path::new("/proc").join(pid.to_string()).exists();
        if dead && entry.file_type().is_ok_and(|t| t.is_dir()) && std::fs::remove_dir_all(entry.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

impl Drop for SocketDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn socket_directories_of_killed_runs_are_removed_and_those_of_live_ones_kept() {
        let parent = tempfile::tempdir().expect("tempdir");
        // A process id that no longer runs: a child that has been waited for.
        let mut child = std::process::Command::new("true").spawn().expect("spawn true");
        let dead = child.id();
        child.wait().expect("wait");
        let live = std::process::id();
        for name in [format!("{DIR_PREFIX}{dead}"), format!("{DIR_PREFIX}{live}"), format!("{DIR_PREFIX}x1")] {
            std::fs::create_dir(parent.path().join(&name)).expect("mkdir");
            std::fs::write(parent.path().join(name).join("estimator.sock"), b"").expect("file");
        }
        // A file of that name is not ours to remove.
        let file = format!("{DIR_PREFIX}{}", dead + 1_000_000);
        std::fs::write(parent.path().join(&file), b"").expect("file");
        assert_eq!(remove_stale(parent.path()), 1);
        let mut left: Vec<String> = std::fs::read_dir(parent.path())
            .expect("read")
            .map(|e| e.expect("entry").file_name().into_string().expect("utf-8"))
            .collect();
        left.sort();
        let mut want = vec![file, format!("{DIR_PREFIX}{live}"), format!("{DIR_PREFIX}x1")];
        want.sort();
        assert_eq!(left, want);
        assert_eq!(remove_stale(parent.path()), 0);
        assert_eq!(remove_stale(&parent.path().join("missing")), 0);
    }

    #[test]
    fn notify_messages_are_folded_together() {
        let dir = SocketDir::create().expect("dir");
        let n = dir.socket("t").expect("bind");
        let to = UnixDatagram::unbound().expect("socket");
        assert_eq!(n.take(), Notified::default());
        for m in ["READY=1\nSTATUS=starting", "WATCHDOG=1", "STATUS=fine=yes\nX=1", "WATCHDOG=trigger"] {
            to.send_to(m.as_bytes(), n.path()).expect("send");
        }
        assert_eq!(
            n.take(),
            Notified { ready: true, watchdog: true, stopping: false, status: Some("fine=yes".into()) }
        );
        assert_eq!(n.take(), Notified::default());
    }
}
