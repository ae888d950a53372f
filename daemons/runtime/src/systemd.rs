//! systemd's notify protocol: READY, WATCHDOG, STOPPING and STATUS, when `NOTIFY_SOCKET`
//! is set (a unit with `Type=notify`); nothing otherwise.

use std::time::{Duration, Instant};

use sd_notify::NotifyState;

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
        let watchdog = enabled.then(watchdog_from_env).flatten();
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
        if let Some(w) = self.watchdog
            && self.last_ping.elapsed() >= w / 2
        {
            self.send(&[NotifyState::Watchdog]);
            self.last_ping = Instant::now();
        }
    }

    /// Shutdown has begun.
    pub fn stopping(&self) {
        self.send(&[NotifyState::Stopping]);
    }
}
