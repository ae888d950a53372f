//! The configuration sections and command-line options both acquisition daemons have, so
//! `config/imu.toml` and `config/lidar.toml` read alike and are checked alike.

use std::path::PathBuf;

use kestrel_drivers::serial::SerialConfig;
use kestrel_runtime::config::{Invalid, check_range};
use serde::Deserialize;

use crate::{replay::ReplayConfig, sim::LiveSimConfig};

/// Health reporting (`[health]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HealthConfig {
    /// Interval of the `imu/health` or `lidar/health` reports, ms.
    pub period_ms: u64,
}

impl Default for HealthConfig {
    fn default() -> Self {
        Self { period_ms: 1000 }
    }
}

/// The sections every acquisition daemon's file has besides its sensors' own.
#[derive(Debug, Clone, Copy)]
pub struct SharedSections<'a> {
    /// `[serial]`.
    pub serial: &'a SerialConfig,
    /// `[sim]`.
    pub sim: &'a LiveSimConfig,
    /// `[replay]`.
    pub replay: &'a ReplayConfig,
    /// `[health]`.
    pub health: &'a HealthConfig,
    /// `source = "replay"`, which needs a file.
    pub replay_selected: bool,
}

impl SharedSections<'_> {
    /// Checks the shared sections, naming the first bad key.
    pub fn validate(&self) -> Result<(), Invalid> {
        if self.serial.baud != 0 {
            check_range("serial.baud", self.serial.baud, 1200, 4_000_000)?;
        }
        check_range("serial.silence_timeout_ms", self.serial.silence_timeout_ms, 100, 600_000)?;
        if let Err(e) = self.sim.scenario.parse::<kestrel_sim::ScenarioName>() {
            return Err(Invalid::new("sim.scenario", e.to_string()));
        }
        check_range("replay.rate", self.replay.rate, 0.01, 1000.0)?;
        if self.replay_selected && self.replay.file.as_os_str().is_empty() {
            return Err(Invalid::new("replay.file", "is needed with source = \"replay\""));
        }
        check_range("health.period_ms", self.health.period_ms, 50, 60_000)
    }
}

/// The command-line options of an acquisition daemon; they override its file. `K` is the
/// daemon's kind of source.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct SourceOverrides<K: clap::ValueEnum + Clone + Send + Sync + 'static> {
    /// The sensor to read (overrides `source`).
    #[arg(long, value_enum, value_name = "NAME")]
    pub source: Option<K>,
    /// Serial port (overrides `serial.port`).
    #[arg(long, value_name = "PATH")]
    pub port: Option<PathBuf>,
    /// Baud rate (overrides `serial.baud`).
    #[arg(long, value_name = "BAUD", value_parser = clap::value_parser!(u32).range(1200..=4_000_000))]
    pub baud: Option<u32>,
}

impl<K: clap::ValueEnum + Clone + Send + Sync + 'static> SourceOverrides<K> {
    /// Writes the overrides into the file's `source` and `[serial]`.
    pub fn apply(&self, source: &mut K, serial: &mut SerialConfig) {
        if let Some(s) = &self.source {
            *source = s.clone();
        }
        if let Some(p) = &self.port {
            serial.port = p.clone();
        }
        if let Some(b) = self.baud {
            serial.baud = b;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shared sections as a daemon's file holds them.
    #[derive(Default)]
    struct File {
        serial: SerialConfig,
        sim: LiveSimConfig,
        replay: ReplayConfig,
        health: HealthConfig,
        replay_selected: bool,
    }

    impl File {
        fn check(&self) -> Result<(), Invalid> {
            let File { serial, sim, replay, health, replay_selected } = self;
            SharedSections { serial, sim, replay, health, replay_selected: *replay_selected }.validate()
        }
    }

    /// The error of a default file changed by `edit`.
    fn error(edit: impl FnOnce(&mut File)) -> Invalid {
        let mut file = File::default();
        edit(&mut file);
        file.check().expect_err("invalid")
    }

    #[test]
    fn shared_sections_name_their_bad_keys() {
        assert!(File::default().check().is_ok());
        let e = error(|f| f.sim.scenario = "maze".into());
        assert!(e.key == "sim.scenario" && e.message.contains("maze"), "{e:?}");
        assert_eq!(error(|f| f.replay_selected = true).key, "replay.file");
        assert_eq!(error(|f| f.replay.rate = 0.0).key, "replay.rate");
        assert_eq!(error(|f| f.serial.baud = 300).key, "serial.baud");
        assert_eq!(error(|f| f.serial.silence_timeout_ms = 5).key, "serial.silence_timeout_ms");
        assert_eq!(error(|f| f.health.period_ms = 0).key, "health.period_ms");
    }

    #[derive(Debug, Clone, Copy, PartialEq, Default, clap::ValueEnum)]
    enum Kind {
        #[default]
        A,
        B,
    }

    #[test]
    fn the_command_line_overrides_the_file() {
        let (mut kind, mut serial) = (Kind::A, SerialConfig::default());
        SourceOverrides { source: Some(Kind::B), port: Some("/dev/ttyS9".into()), baud: None }
            .apply(&mut kind, &mut serial);
        assert_eq!(kind, Kind::B);
        assert_eq!(serial.port, PathBuf::from("/dev/ttyS9"));
        assert_eq!(serial.baud, SerialConfig::default().baud);
        SourceOverrides::<Kind> { baud: Some(921_600), ..Default::default() }.apply(&mut kind, &mut serial);
        assert_eq!((kind, serial.baud), (Kind::B, 921_600));
    }
}
