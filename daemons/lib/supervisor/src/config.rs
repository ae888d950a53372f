//! The run file (`config/kestrel.toml`).

use kestrel_runtime::config::{BusConfig, Invalid, Validate, check_range};
use serde::{Deserialize, Deserializer};

use crate::Daemon;

/// The run file (`config/kestrel.toml`).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// Must name the prefix every daemon's own file uses.
    pub bus: BusConfig,
    /// The supervisor.
    pub run: RunSection,
}

/// `[run]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunSection {
    /// Daemons to start, among `viewer`, `bridge`, `recorder`, `mapper`, `mavlink`,
    /// `estimator`, `lidar`, `imu` (by default all but the optional viewer, bridge and
    /// mavlink). They start in
    /// the order of [`Daemon::ALL`], whatever the order here.
    #[serde(deserialize_with = "daemons")]
    pub daemons: Vec<Daemon>,
    /// First restart delay after a daemon died, ms; doubles up to `restart_max_ms`.
    pub restart_initial_ms: u64,
    /// Longest restart delay, ms.
    pub restart_max_ms: u64,
    /// A daemon that ran this long is healthy again: its next restart waits the initial
    /// delay, ms.
    pub stable_after_ms: u64,
    /// How long a daemon may take to stop after SIGTERM before it is killed, ms.
    pub stop_timeout_ms: u64,
    /// How long a daemon may take to report ready (`READY=1`) before it is killed and
    /// restarted, ms; the next daemon starts when it is ready or this has passed.
    pub ready_timeout_ms: u64,
    /// A ready daemon that does not ping its watchdog for this long is hung: it is
    /// aborted and restarted, ms (0: no watchdog). The systemd units use 5 s.
    pub watchdog_ms: u64,
}

impl Default for RunSection {
    fn default() -> Self {
        Self {
            daemons: Daemon::DEFAULT.to_vec(),
            restart_initial_ms: 500,
            restart_max_ms: 30_000,
            stable_after_ms: 60_000,
            stop_timeout_ms: 5_000,
            ready_timeout_ms: 30_000,
            watchdog_ms: 5_000,
        }
    }
}

/// `run.daemons`: each name a [`Daemon`]; one that is none is refused naming the key and
/// the daemons there are, as an out-of-range value names its key.
fn daemons<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Vec<Daemon>, D::Error> {
    Vec::<String>::deserialize(deserializer)?
        .iter()
        .map(|name| name.parse().map_err(|e| serde::de::Error::custom(format!("`run.daemons` {e}"))))
        .collect()
}

impl Validate for RunConfig {
    fn validate(&self) -> Result<(), Invalid> {
        self.bus.validate()?;
        let r = &self.run;
        check_range("run.restart_initial_ms", r.restart_initial_ms, 10, 600_000)?;
        check_range("run.restart_max_ms", r.restart_max_ms, r.restart_initial_ms, 3_600_000)?;
        check_range("run.stable_after_ms", r.stable_after_ms, 0, 86_400_000)?;
        check_range("run.stop_timeout_ms", r.stop_timeout_ms, 100, 600_000)?;
        check_range("run.ready_timeout_ms", r.ready_timeout_ms, 100, 600_000)?;
        if r.watchdog_ms != 0 {
            // The daemons ping at half the interval from loops that tick every 100 ms or so.
            check_range("run.watchdog_ms", r.watchdog_ms, 500, 600_000)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use kestrel_runtime::config;

    use super::*;

    #[test]
    fn the_shipped_run_file_is_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../config/kestrel.toml");
        let text = std::fs::read_to_string(&path).expect("config/kestrel.toml");
        let c: RunConfig = config::parse(&text, &path).expect("parses");
        let d = RunSection::default();
        assert_eq!(c.run.daemons, d.daemons);
        let timings = |r: &RunSection| {
            (
                r.restart_initial_ms,
                r.restart_max_ms,
                r.stable_after_ms,
                r.stop_timeout_ms,
                r.ready_timeout_ms,
                r.watchdog_ms,
            )
        };
        assert_eq!(timings(&c.run), timings(&d));
    }

    #[test]
    fn a_watchdog_shorter_than_the_daemons_can_ping_is_refused() {
        let e = config::parse::<RunConfig>("[run]\nwatchdog_ms = 100\n", Path::new("k.toml"))
            .expect_err("too short")
            .to_string();
        assert!(e.contains("run.watchdog_ms"), "{e}");
        assert!(config::parse::<RunConfig>("[run]\nwatchdog_ms = 0\n", Path::new("k.toml")).is_ok());
    }

    #[test]
    fn an_unknown_daemon_is_named() {
        let e = config::parse::<RunConfig>("[run]\ndaemons = [\"imu\", \"gps\"]\n", Path::new("k.toml"))
            .expect_err("unknown")
            .to_string();
        assert!(e.contains("gps") && e.contains("run.daemons"), "{e}");
    }
}
