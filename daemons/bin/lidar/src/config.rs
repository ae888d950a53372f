//! `kestrel-lidar`'s configuration (`config/lidar.toml`) and command line.

use kestrel_acquisition::{HealthConfig, SharedSections, SourceOverrides};
use kestrel_drivers::ld06::Ld06Config;
use kestrel_drivers::serial::SerialConfig;
use kestrel_drivers::ydlidar::YdlidarConfig;
use kestrel_runtime::config::{BusConfig, Invalid, Validate, check_range};
use kestrel_runtime::daemon::DaemonConfig;
use serde::Deserialize;

/// Which LiDAR the daemon reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum SourceKind {
    /// The simulator, live, in real time (`[sim]`): no hardware needed.
    #[default]
    Sim,
    /// A recording played at its recorded pace (`[replay]`).
    Replay,
    /// YDLIDAR X2/X4 family over serial (115200 baud by default).
    Ydlidar,
    /// LDROBOT LD06/LD19 over serial (230400 baud by default).
    Ld06,
}

impl SourceKind {
    /// The protocol's usual baud rate.
    pub fn default_baud(self) -> u32 {
        match self {
            SourceKind::Sim | SourceKind::Replay => 0,
            SourceKind::Ydlidar => 115_200,
            SourceKind::Ld06 => 230_400,
        }
    }

    /// Name as in the configuration.
    pub fn name(self) -> &'static str {
        match self {
            SourceKind::Sim => "sim",
            SourceKind::Replay => "replay",
            SourceKind::Ydlidar => "ydlidar",
            SourceKind::Ld06 => "ld06",
        }
    }
}

/// The whole configuration file; every key has a default.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LidarConfig {
    /// The LiDAR to read.
    pub source: SourceKind,
    /// Service prefix and wait mode.
    pub bus: BusConfig,
    /// Port, baud rate, silence timeout.
    pub serial: SerialConfig,
    /// YDLIDAR model settings.
    pub ydlidar: YdlidarConfig,
    /// LD06/LD19 settings.
    pub ld06: Ld06Config,
    /// Health reports.
    pub health: HealthConfig,
    /// The live simulator (`source = "sim"`).
    pub sim: kestrel_acquisition::sim::LiveSimConfig,
    /// The recording to play (`source = "replay"`).
    pub replay: kestrel_acquisition::replay::ReplayConfig,
}

impl LidarConfig {
    /// The baud rate in effect.
    pub fn baud(&self) -> u32 {
        self.serial.baud_or(self.source.default_baud())
    }
}

impl Validate for LidarConfig {
    fn validate(&self) -> Result<(), Invalid> {
        self.bus.validate()?;
        SharedSections {
            serial: &self.serial,
            sim: &self.sim,
            replay: &self.replay,
            health: &self.health,
            replay_selected: self.source == SourceKind::Replay,
        }
        .validate()?;
        check_range("ydlidar.sample_rate_hz", self.ydlidar.sample_rate_hz, 100.0, 100_000.0)?;
        check_range("ld06.sample_rate_hz", self.ld06.sample_rate_hz, 100.0, 100_000.0)?;
        Ok(())
    }
}

impl DaemonConfig for LidarConfig {
    fn bus(&self) -> &BusConfig {
        &self.bus
    }
}

/// kestrel-lidar: reads one 2D LiDAR, publishes its revolutions on lidar/scan and its
/// health on lidar/health. The options below override the configuration file.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct Cli {
    /// `--source`, `--port` and the other options every acquisition daemon takes.
    #[command(flatten)]
    pub overrides: SourceOverrides<SourceKind>,
}

impl Cli {
    /// Writes the overrides into `config`.
    pub fn apply(&self, config: &mut LidarConfig) {
        self.overrides.apply(&mut config.source, &mut config.serial);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::{Path, PathBuf};

    #[test]
    fn the_shipped_config_file_parses_to_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../config/lidar.toml");
        let text = std::fs::read_to_string(&path).expect("config/lidar.toml");
        let c: LidarConfig = kestrel_runtime::config::parse(&text, &path).expect("valid");
        assert_eq!(c, LidarConfig::default());
    }

    #[test]
    fn unknown_keys_and_bad_sample_sizes_are_named() {
        let p = Path::new("x.toml");
        let e = kestrel_runtime::config::parse::<LidarConfig>("[ydlidar]\nsample_bytes = 4\n", p)
            .expect_err("4")
            .to_string();
        assert!(e.contains("sample_bytes"), "{e}");
        let e = kestrel_runtime::config::parse::<LidarConfig>("[serial]\nprot = \"/dev/x\"\n", p)
            .expect_err("typo")
            .to_string();
        assert!(e.contains("prot"), "{e}");
        let e = kestrel_runtime::config::parse::<LidarConfig>("source = \"sick\"\n", p).expect_err("kind").to_string();
        assert!(e.contains("sick"), "{e}");
    }

    #[test]
    fn the_command_line_overrides_the_file() {
        let mut c = LidarConfig::default();
        Cli {
            overrides: SourceOverrides { source: Some(SourceKind::Ld06), port: Some("/dev/ttyS9".into()), baud: None },
        }
        .apply(&mut c);
        assert_eq!(c.source, SourceKind::Ld06);
        assert_eq!(c.serial.port, PathBuf::from("/dev/ttyS9"));
        assert_eq!(c.baud(), 230_400);
    }
}
