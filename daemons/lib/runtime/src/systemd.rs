//! systemd's notify protocol: READY, WATCHDOG, STOPPING and STATUS, when `NOTIFY_SOCKET`
//! is set (a unit with `Type=notify`, or `kestrel run`); nothing otherwise.
//!
//! The datagrams go out without blocking: a listener that stops reading (a `kestrel run`
//! suspended with Ctrl-Z: the kernel queues only `net.unix.max_dgram_qlen` datagrams, 10
//! here) costs a lost notification, never a stalled daemon. (The `sd-notify` crate sends
//! blocking, which is why this is written out.)

use std::os::unix::net::{SocketAddr, UnixDatagram};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};

/// `WATCHDOG_USEC`, as libsystemd's `sd_watchdog_enabled` reads it: the watchdog is ours
/// unless `WATCHDOG_PID` names another process.
fn watchdog_from_env() -> Option<Duration> {
    let usec: u64 = std::env::var("WATCHDOG_USEC").ok()?.trim().parse().ok()?;
    let for_us = match std::env::var("WATCHDOG_PID") {
        Ok(pid) => pid.trim().parse::<u32>().is_ok_and(|p| p == std::process::id()),
        Err(_) => true,
    };
    (for_us && usec > 0).then(|| Duration::from_micros(usec))
}

/// Where `NOTIFY_SOCKET` points: a path, or an abstract name after `@`.
fn notify_target(value: &std::ffi::OsStr) -> Option<(UnixDatagram, SocketAddr)> {
    use std::os::unix::ffi::OsStrExt;
    let addr = match value.as_bytes().strip_prefix(b"@") {
        Some(name) => <SocketAddr as std::os::linux::net::SocketAddrExt>::from_abstract_name(name),
        None => SocketAddr::from_pathname(value),
    };
    let target = addr.and_then(|addr| {
        let socket = UnixDatagram::unbound()?;
        socket.set_nonblocking(true)?;
        Ok((socket, addr))
    });
    match target {
        Ok(t) => Some(t),
        Err(e) => {
            tracing::warn!(socket = ?value, error = %e, "NOTIFY_SOCKET is unusable: no systemd notifications");
            None
        }
    }
}

/// One message of the protocol.
enum NotifyState<'a> {
    Ready,
    Watchdog,
    Stopping,
    Status(&'a str),
}

/// The notify socket and the watchdog's state, shared by a daemon's [`Systemd`] and
/// [`keepalive`].
#[derive(Debug)]
struct Link {
    socket: UnixDatagram,
    addr: SocketAddr,
    watchdog: Option<Duration>,
    /// When the watchdog was last pinged, ns after `epoch`.
    epoch: Instant,
    last_ping_ns: AtomicU64,
}

impl Link {
    /// A link to the notify socket `value` (a path, or `@name`) with the watchdog `watchdog`.
    fn open(value: &std::ffi::OsStr, watchdog: Option<Duration>) -> Option<Arc<Self>> {
        let (socket, addr) = notify_target(value)?;
        Some(Arc::new(Link { socket, addr, watchdog, epoch: Instant::now(), last_ping_ns: AtomicU64::new(0) }))
    }

    fn send(&self, state: &[NotifyState]) {
        let mut msg = String::new();
        for s in state {
            match s {
                NotifyState::Ready => msg.push_str("READY=1\n"),
                NotifyState::Watchdog => msg.push_str("WATCHDOG=1\n"),
                NotifyState::Stopping => msg.push_str("STOPPING=1\n"),
                // One line: a newline would end the assignment.
                NotifyState::Status(text) => {
                    msg.push_str("STATUS=");
                    msg.extend(text.chars().map(|c| if c == '\n' { ' ' } else { c }));
                    msg.push('\n');
                }
            }
        }
        // Notify errors only mean nobody listens (or reads) now; the daemon works regardless.
        if let Err(e) = self.socket.send_to_addr(msg.as_bytes(), &self.addr) {
            tracing::debug!(error = %e, "systemd notify failed");
        }
    }

    /// Pings the watchdog when half its interval has passed since the last ping.
    fn tick(&self) {
        let Some(w) = self.watchdog else { return };
        let now = self.epoch.elapsed().as_nanos() as u64;
        let last = self.last_ping_ns.load(Ordering::Relaxed);
        if now.saturating_sub(last) >= (w / 2).as_nanos() as u64
            && self.last_ping_ns.compare_exchange(last, now, Ordering::Relaxed, Ordering::Relaxed).is_ok()
        {
            self.send(&[NotifyState::Watchdog]);
        }
    }
}

/// The process's link, for [`keepalive`]: set by the first [`Systemd::from_env`].
static PROCESS_LINK: OnceLock<Arc<Link>> = OnceLock::new();

/// Pings the process's watchdog if it is due, from code that waits on purpose and may
/// wait longer than a loop tick (a blocked publish waiting for a slow subscriber): that
/// daemon is alive, not hung. Nothing without a watchdog.
pub fn keepalive() {
    if let Some(link) = PROCESS_LINK.get() {
        link.tick();
    }
}

/// The link to systemd of one daemon.
#[derive(Debug)]
pub struct Systemd {
    link: Option<Arc<Link>>,
}

impl Systemd {
    /// Reads `NOTIFY_SOCKET` and `WATCHDOG_USEC` from the environment.
    pub fn from_env() -> Self {
        let link = std::env::var_os("NOTIFY_SOCKET").and_then(|v| Link::open(&v, watchdog_from_env()));
        if let Some(l) = &link {
            let _ = PROCESS_LINK.set(Arc::clone(l));
        }
        Self { link }
    }

    fn watchdog(&self) -> Option<Duration> {
        self.link.as_ref().and_then(|l| l.watchdog)
    }

    /// The tick a loop should run at at most, so the watchdog is pinged twice per interval.
    pub fn suggested_tick(&self, wanted: Duration) -> Duration {
        match self.watchdog() {
            Some(w) => wanted.min(w / 2),
            None => wanted,
        }
    }

    fn send(&self, state: &[NotifyState]) {
        if let Some(link) = &self.link {
            link.send(state);
        }
    }

    /// Start-up is complete: ports are open and the first loop is about to run.
    pub fn ready(&self) {
        self.send(&[NotifyState::Ready]);
    }

    /// A one-line status for `systemctl status`.
    pub fn status(&self, text: &str) {
        self.send(&[NotifyState::Status(text)]);
    }

    /// Pings the watchdog when half its interval has passed; call from every loop tick.
    pub fn tick(&mut self) {
        if let Some(link) = &self.link {
            link.tick();
        }
    }

    /// Shutdown has begun.
    pub fn stopping(&self) {
        self.send(&[NotifyState::Stopping]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn to(value: &str) -> Systemd {
        Systemd { link: Link::open(std::ffi::OsStr::new(value), None) }
    }

    fn received(socket: &UnixDatagram) -> String {
        let mut buf = [0u8; 512];
        let n = socket.recv(&mut buf).expect("a notification");
        String::from_utf8_lossy(&buf[..n]).into_owned()
    }

    #[test]
    fn notifications_reach_a_path_and_an_abstract_socket() {
        let path = std::env::temp_dir().join(format!("kestrel-notify-test-{}.sock", std::process::id()));
        let _ = std::fs::remove_file(&path);
        let by_path = UnixDatagram::bind(&path).expect("bind");
        let name = format!("kestrel-notify-test-{}", std::process::id());
        let addr =
            <SocketAddr as std::os::linux::net::SocketAddrExt>::from_abstract_name(name.as_bytes()).expect("name");
        let abstract_ = UnixDatagram::bind_addr(&addr).expect("bind abstract");
        for s in [&by_path, &abstract_] {
            s.set_read_timeout(Some(Duration::from_secs(5))).expect("timeout");
        }

        let sd = to(path.to_str().expect("utf-8"));
        sd.ready();
        assert_eq!(received(&by_path), "READY=1\n");
        // A status is one assignment: its newlines must not start another.
        sd.status("line one\nWATCHDOG=1");
        assert_eq!(received(&by_path), "STATUS=line one WATCHDOG=1\n");
        let sd = to(&format!("@{name}"));
        sd.stopping();
        assert_eq!(received(&abstract_), "STOPPING=1\n");
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn a_listener_that_does_not_read_never_blocks_the_daemon() {
        let path = std::env::temp_dir().join(format!("kestrel-notify-full-{}.sock", std::process::id()));
        let _ = std::fs::remove_file(&path);
        let _listener = UnixDatagram::bind(&path).expect("bind");
        let sd = to(path.to_str().expect("utf-8"));
        // Far more than the kernel queues for an unread datagram socket (max_dgram_qlen).
        let (done, finished) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for _ in 0..10_000 {
                sd.status("still here");
            }
            let _ = done.send(());
        });
        assert!(
            finished.recv_timeout(Duration::from_secs(30)).is_ok(),
            "notifying blocked on a listener that does not read"
        );
        let _ = std::fs::remove_file(&path);
    }
}
