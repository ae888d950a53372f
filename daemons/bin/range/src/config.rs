//! `kestrel-range`'s configuration (`config/range.toml`) and command line.

use kestrel_acquisition::{HealthConfig, SharedSections, SourceOverrides};
use kestrel_drivers::serial::SerialConfig;
use kestrel_drivers::tfmini::TfminiConfig;
use kestrel_runtime::config::{BusConfig, Invalid, Validate, check_range};
use kestrel_runtime::daemon::DaemonConfig;
use serde::Deserialize;

/// Which rangefinder the daemon reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum SourceKind {
    /// The simulator's rangefinder, live, in real time (`[sim]`): no hardware needed.
    #[default]
    Sim,
    /// A recording's `range/down` played at its recorded pace (`[replay]`).
    Replay,
    /// Benewake TFmini / TFmini Plus / TFmini-S / TF-Luna over serial (115200 baud).
    Tfmini,
}

impl SourceKind {
    /// The protocol's usual baud rate.
    pub fn default_baud(self) -> u32 {
        match self {
            SourceKind::Sim | SourceKind::Replay => 0,
            SourceKind::Tfmini => 115_200,
        }
    }

    /// Name as in the configuration.
    pub fn name(self) -> &'static str {
        match self {
            SourceKind::Sim => "sim",
            SourceKind::Replay => "replay",
            SourceKind::Tfmini => "tfmini",
        }
    }
}

/// The whole configuration file; every key has a default.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RangeConfig {
    /// The rangefinder to read.
    pub source: SourceKind,
    /// Service prefix and wait mode.
    pub bus: BusConfig,
    /// Port, baud rate, silence timeout.
    pub serial: SerialConfig,
    /// The TFmini family's range and beam.
    pub tfmini: TfminiConfig,
    /// Health reports.
    pub health: HealthConfig,
    /// The live simulator (`source = "sim"`).
    pub sim: kestrel_acquisition::sim::LiveSimConfig,
    /// The recording to play (`source = "replay"`).
    pub replay: kestrel_acquisition::replay::ReplayConfig,
}

impl RangeConfig {
    /// The baud rate in effect.
    pub fn baud(&self) -> u32 {
        self.serial.baud_or(self.source.default_baud())
    }
}

impl Validate for RangeConfig {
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
        let t = &self.tfmini;
        check_range("tfmini.max_m", f64::from(t.max_m), 0.1, 1000.0)?;
        check_range("tfmini.min_m", f64::from(t.min_m), 0.0, f64::from(t.max_m))?;
        check_range("tfmini.field_of_view_rad", f64::from(t.field_of_view_rad), 0.0, 1.0)?;
        Ok(())
    }
}

impl DaemonConfig for RangeConfig {
    fn bus(&self) -> &BusConfig {
        &self.bus
    }
}

/// kestrel-range: reads one downward rangefinder, publishes its distances on range/down and
/// its health on range/health. The options below override the configuration file.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct Cli {
    /// `--source`, `--port` and the other options every acquisition daemon takes.
    #[command(flatten)]
    pub overrides: SourceOverrides<SourceKind>,
}

impl Cli {
    /// Writes the overrides into `config`.
    pub fn apply(&self, config: &mut RangeConfig) {
        self.overrides.apply(&mut config.source, &mut config.serial);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::{Path, PathBuf};

    #[test]
    fn the_shipped_config_file_parses_to_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../config/range.toml");
        let text = std::fs::read_to_string(&path).expect("config/range.toml");
        let c: RangeConfig = kestrel_runtime::config::parse(&text, &path).expect("valid");
        assert_eq!(c, RangeConfig::default());
    }

    #[test]
    fn unknown_keys_and_bad_ranges_are_named() {
        let p = Path::new("x.toml");
        let e =
            kestrel_runtime::config::parse::<RangeConfig>("[tfmini]\nmax = 4.0\n", p).expect_err("typo").to_string();
        assert!(e.contains("max"), "{e}");
        let e = kestrel_runtime::config::parse::<RangeConfig>("source = \"sonar\"\n", p).expect_err("kind").to_string();
        assert!(e.contains("sonar"), "{e}");
        let e = kestrel_runtime::config::parse::<RangeConfig>("[tfmini]\nmin_m = 20.0\n", p)
            .expect_err("min above max")
            .to_string();
        assert!(e.contains("tfmini.min_m"), "{e}");
    }

    #[test]
    fn the_command_line_overrides_the_file() {
        let mut c = RangeConfig::default();
        Cli {
            overrides: SourceOverrides {
                source: Some(SourceKind::Tfmini),
                port: Some("/dev/ttyS9".into()),
                baud: None,
            },
        }
        .apply(&mut c);
        assert_eq!(c.source, SourceKind::Tfmini);
        assert_eq!(c.serial.port, PathBuf::from("/dev/ttyS9"));
        assert_eq!(c.baud(), 115_200);
    }
}
