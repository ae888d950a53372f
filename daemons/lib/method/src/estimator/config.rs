//! The estimator's configuration: one TOML table with every key defaulted, unknown keys an
//! error that names them, and its [`Validate`] naming the first bad value.

use kestrel_config::{Invalid, Validate, positive};
use serde::{Deserialize, Serialize};

use crate::eskf::EskfConfig;
use crate::filter::FilterConfig;
use crate::floor::FloorConfig;
use crate::integrator::IntegratorConfig;
use crate::projection::ProjectionConfig;
use crate::rangefinder::RangeConfig;
use crate::scan_match::ScanMatchConfig;
use crate::standstill::StandstillConfig;

/// How the drift of the integrated IMU is corrected.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Correction {
    /// The paper's method: the velocity drift of each motion phase is removed at the
    /// standstill that ends it (eq. 15), retroactively.
    #[default]
    Standstill,
    /// Beyond the paper (issue 15): every revolution is matched against a submap of recent
    /// scans and fused in an error-state Kalman filter, standstills being zero-velocity
    /// updates of the same filter.
    ScanMatching,
}

/// Everything the [`crate::Estimator`] can be told.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorConfig {
    /// Local gravity removed from the world acceleration, m/s².
    pub gravity_m_s2: f64,
    /// How drift is corrected: `"standstill"` (the paper's) or `"scan-matching"`.
    pub correction: Correction,
    /// The orientation filter.
    pub filter: FilterConfig,
    /// Standstill detection.
    pub standstill: StandstillConfig,
    /// Integration and the phase buffer.
    pub integrator: IntegratorConfig,
    /// Where the LiDAR sits and which ranges count.
    pub projection: ProjectionConfig,
    /// Scan buffer of the current motion phase.
    pub scans: ScanBufferConfig,
    /// The filter of the scan-matching correction.
    pub eskf: EskfConfig,
    /// The scan matcher of the scan-matching correction.
    pub scan_match: ScanMatchConfig,
    /// The floor as a height measurement of the scan-matching correction.
    pub floor: FloorConfig,
    /// A downward rangefinder (`range/down`) as a height measurement of the scan-matching
    /// correction.
    pub range: RangeConfig,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            gravity_m_s2: 9.80665,
            correction: Correction::default(),
            filter: FilterConfig::default(),
            standstill: StandstillConfig::default(),
            integrator: IntegratorConfig::default(),
            projection: ProjectionConfig::default(),
            scans: ScanBufferConfig::default(),
            eskf: EskfConfig::default(),
            scan_match: ScanMatchConfig::default(),
            floor: FloorConfig::default(),
            range: RangeConfig::default(),
        }
    }
}

/// Room for the scans of a motion phase, which can only be projected once the phase is
/// corrected. When it is full the oldest scans are dropped (and counted).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScanBufferConfig {
    /// Most scans held.
    pub max_scans: usize,
    /// Most points (returns) held over all scans.
    pub max_points: usize,
}

impl Default for ScanBufferConfig {
    fn default() -> Self {
        // Two minutes of a 10 Hz LiDAR with 700 returns per revolution.
        Self { max_scans: 1_200, max_points: 840_000 }
    }
}

/// A configuration that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// Not TOML, or a key this version does not know (the message names it).
    #[error("estimator configuration: {0}")]
    Toml(String),
    /// A value out of range; its key is dotted, e.g. `filter.gain_acc`.
    #[error("estimator configuration key {0}")]
    Invalid(#[from] Invalid),
}

impl EstimatorConfig {
    /// Parses a TOML table (the whole document, or the contents of an `[estimator]`
    /// section) and validates it.
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        let config: Self = toml::from_str(text).map_err(|e| ConfigError::Toml(e.to_string()))?;
        config.validate()?;
        Ok(config)
    }

    /// The configuration as TOML, every key written out.
    pub fn to_toml(&self) -> Result<String, ConfigError> {
        toml::to_string(self).map_err(|e| ConfigError::Toml(e.to_string()))
    }
}

impl Validate for EstimatorConfig {
    /// Checks every value; the error names the first bad key, dotted from the table's root.
    fn validate(&self) -> Result<(), Invalid> {
        positive(&[("gravity_m_s2", self.gravity_m_s2)])?;
        self.filter.validate().map_err(|e| e.within("filter"))?;
        self.standstill.lidar.validate().map_err(|e| e.within("standstill.lidar"))?;
        self.standstill.imu.validate().map_err(|e| e.within("standstill.imu"))?;
        self.standstill.timing.validate().map_err(|e| e.within("standstill.timing"))?;
        self.integrator.validate().map_err(|e| e.within("integrator"))?;
        self.projection.validate().map_err(|e| e.within("projection"))?;
        self.eskf.validate().map_err(|e| e.within("eskf"))?;
        self.scan_match.validate().map_err(|e| e.within("scan_match"))?;
        self.floor.validate().map_err(|e| e.within("floor"))?;
        self.range.validate().map_err(|e| e.within("range"))?;
        if !(1..=1_000_000).contains(&self.scans.max_scans) {
            return Err(Invalid::new("scans.max_scans", "must be between 1 and 1000000"));
        }
        if !(kestrel_types::LIDAR_SCAN_CAPACITY..=1_000_000_000).contains(&self.scans.max_points) {
            return Err(Invalid::new("scans.max_points", "must hold at least one full scan (4096 points)"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_key_has_a_default_and_round_trips() {
        let c = EstimatorConfig::from_toml("").expect("empty is all defaults");
        assert_eq!(c, EstimatorConfig::default());
        let text = c.to_toml().expect("serialises");
        assert_eq!(EstimatorConfig::from_toml(&text).expect("parses"), c);
    }

    #[test]
    fn unknown_keys_are_named() {
        let err = EstimatorConfig::from_toml("[filter]\ngain_accc = 0.1\n").expect_err("unknown");
        assert!(err.to_string().contains("gain_accc"), "{err}");
    }

    #[test]
    fn bad_values_name_their_dotted_key() {
        let err = EstimatorConfig::from_toml("[standstill.lidar]\nthreshold = 1.5\n").expect_err("range");
        assert_eq!(err, ConfigError::Invalid(Invalid::new("standstill.lidar.threshold", "must be in [0, 1)")));
        let err = EstimatorConfig::from_toml("gravity_m_s2 = -1.0\n").expect_err("range");
        assert!(err.to_string().contains("`gravity_m_s2`"), "{err}");
        let c = EstimatorConfig::from_toml("[standstill]\nmode = \"both\"\n[filter]\ngain_scaling = \"per_sample\"\n")
            .expect("ok");
        assert_eq!(c.standstill.mode, crate::standstill::StandstillMode::Both);
        let c = EstimatorConfig::from_toml("correction = \"scan-matching\"\n").expect("ok");
        assert_eq!(c.correction, Correction::ScanMatching);
        let err = EstimatorConfig::from_toml("correction = \"slam\"\n").expect_err("unknown");
        assert!(err.to_string().contains("slam"), "{err}");
    }
}
