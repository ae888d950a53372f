//! systemd's notify protocol: READY, WATCHDOG, STOPPING and STATUS, when `NOTIFY_SOCKET`
//! is set (a unit with `Type=notify`); nothing otherwise.

use std::time::{Duration, Instant};

use sd_notify::NotifyState;

/// The link to systemd of one daemon.
#[derive(Debug)]
pub struct Systemd {
    enabled: bool,
    watchdog: Option<Duration>,
    last_ping: Instant,
}

impl Systemd {
    /// Reads `NOTIFY_SOCKET` and `WATCHDOG_USEC` from the environment.
    pub fn from_env() -> Self {
        let enabled = std::env::var_os("NOTIFY_SOCKET").is_some();
        let mut usec = 0u64;
        let watchdog = (enabled && sd_notify::watchdog_enabled(false, &mut usec))
            .then(|| Duration::from_micros(usec));
        Self { enabled, watchdog, last_ping: Instant::now() }
    }

    /// The tick a loop should run at at most, so the watchdog is pinged twice per interval.
    pub fn suggested_tick(&self, wanted: Duration) -> Duration {
        match self.watchdog {
            Some(w) => wanted.min(w / 2),
            None => wanted,
        }
    }

    fn send(&self, state: &[NotifyState]) {
        if self.enabled {
            // Notify errors only mean systemd does not listen; the daemon works regardless.
            if let Err(e) = sd_notify::notify(false, state) {
                tracing::debug!(error = %e, "systemd notify failed");
            }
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
        if let Some(w) = self.watchdog {
            if self.last_ping.elapsed() >= w / 2 {
                self.send(&[NotifyState::Watchdog]);
                self.last_ping = Instant::now();
            }
        }
    }

    /// Shutdown has begun.
    pub fn stopping(&self) {
        self.send(&[NotifyState::Stopping]);
    }
}
