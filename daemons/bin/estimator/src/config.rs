//! `config/estimator.toml`.

use kestrel_method::EstimatorConfig;
use kestrel_runtime::Delivery;
use kestrel_runtime::config::{BusConfig, Invalid, Validate, check_range};
use kestrel_runtime::daemon::DaemonConfig;
use serde::Deserialize;

/// The estimator daemon's configuration file.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorDaemonConfig {
    /// Service prefix and wait mode.
    pub bus: BusConfig,
    /// The method's settings: the same table `kestrel process` reads.
    pub estimator: EstimatorConfig,
    /// The IMU calibration.
    pub calibration: CalibrationSection,
    /// How results are published.
    pub outputs: OutputSection,
    /// The state a restarted estimator goes on from.
    pub checkpoint: CheckpointSection,
}

/// `[checkpoint]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CheckpointSection {
    /// Directory of the checkpoint file; empty: the unit's state directory, else
    /// `$XDG_RUNTIME_DIR`, else the temporary directory.
    pub dir: String,
    /// How often the state is written, ms; 0: never (a restart starts at the origin).
    pub interval_ms: u64,
    /// A checkpoint older than this is not resumed, s.
    pub max_age_s: f64,
}

impl Default for CheckpointSection {
    fn default() -> Self {
        Self { dir: String::new(), interval_ms: 20, max_age_s: 3.0 }
    }
}

/// `[calibration]`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CalibrationSection {
    /// Calibration TOML written by `kestrel calibrate`; empty: none (raw readings used).
    pub file: String,
}

/// How a publish behaves when a subscriber is full.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DeliveryMode {
    /// Skip a full subscriber and count it (live: a stuck consumer never stalls the pose).
    #[default]
    Lossy,
    /// Wait for a full subscriber (offline replays where nothing may be lost).
    Blocking,
}

/// `[outputs]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSection {
    /// `lossy` (default) or `blocking`.
    pub delivery: DeliveryMode,
    /// With `blocking`: how long one subscriber may hold up a publish, ms.
    pub blocking_timeout_ms: u64,
    /// Scans held while waiting for the IMU to pass their end.
    pub scan_queue: usize,
}

impl Default for OutputSection {
    fn default() -> Self {
        Self {
            delivery: DeliveryMode::Lossy,
            blocking_timeout_ms: 2_000,
            scan_queue: kestrel_method::estimator::DEFAULT_SCAN_QUEUE,
        }
    }
}

impl OutputSection {
    /// The runtime's delivery for these settings.
    pub fn delivery(&self) -> Delivery {
        match self.delivery {
            DeliveryMode::Lossy => Delivery::Lossy,
            DeliveryMode::Blocking => {
                Delivery::Blocking { give_up_after: std::time::Duration::from_millis(self.blocking_timeout_ms) }
            }
        }
    }
}

impl Validate for EstimatorDaemonConfig {
    fn validate(&self) -> Result<(), Invalid> {
        self.bus.validate()?;
        self.estimator.validate().map_err(|e| e.within("estimator"))?;
        check_range("outputs.blocking_timeout_ms", self.outputs.blocking_timeout_ms, 1, 600_000)?;
        check_range("outputs.scan_queue", self.outputs.scan_queue, 1, 1024)?;
        check_range("checkpoint.interval_ms", self.checkpoint.interval_ms, 0, 60_000)?;
        kestrel_runtime::config::positive(&[("checkpoint.max_age_s", self.checkpoint.max_age_s)])
    }
}

impl DaemonConfig for EstimatorDaemonConfig {
    fn bus(&self) -> &BusConfig {
        &self.bus
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn the_shipped_config_file_is_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../config/estimator.toml");
        let text = std::fs::read_to_string(&path).expect("config/estimator.toml");
        let c: EstimatorDaemonConfig = kestrel_runtime::config::parse(&text, &path).expect("parses");
        assert_eq!(c.estimator, EstimatorConfig::default());
        assert_eq!(c.bus, BusConfig::default());
        assert_eq!(c.calibration.file, "");
        assert_eq!(c.outputs.delivery, DeliveryMode::Lossy);
        assert_eq!(c.checkpoint, CheckpointSection::default());
    }

    #[test]
    fn a_bad_estimator_value_names_its_key() {
        let e = kestrel_runtime::config::parse::<EstimatorDaemonConfig>(
            "[estimator.standstill.lidar]\nthreshold = 7\n",
            Path::new("e.toml"),
        )
        .expect_err("out of range")
        .to_string();
        assert!(e.contains("estimator.standstill.lidar.threshold") && e.contains("e.toml"), "{e}");
        let e = kestrel_runtime::config::parse::<EstimatorDaemonConfig>(
            "[outputs]\ndelivry = \"lossy\"\n",
            Path::new("e.toml"),
        )
        .expect_err("unknown key")
        .to_string();
        assert!(e.contains("delivry"), "{e}");
    }
}
