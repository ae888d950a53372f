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

impl SocketDir {
    pub fn create() -> Result<Self, Error> {
        use std::os::unix::fs::DirBuilderExt;
        let dir = std::env::var_os("RUNTIME_DIRECTORY")
            .or_else(|| std::env::var_os("XDG_RUNTIME_DIR"))
            .map_or_else(std::env::temp_dir, PathBuf::from)
            .join(format!("kestrel-run-{}", std::process::id()));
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

impl Drop for SocketDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
