//! The `[sim]` section of a kestrel configuration file: every model and scenario knob,
//! each defaulted (the Phidgets 1044 and the YDLIDAR X2, the walks of the scenarios), unknown
//! keys an error that names them. Read with `kestrel_config`.
//!
//! ```toml
//! [sim.imu]
//! rate_hz = 500.0
//! [sim.imu.gyro]
//! noise = [0.002, 0.002, 0.002]     # rad/s per sample; the other gyro keys keep their defaults
//! [sim.lidar]
//! model = "ld06"                    # x2 (the default) or ld06; the keys below change its figures
//! rotation_hz = 8.0
//! [sim.rangefinder]
//! enabled = true                    # a downward rangefinder (unset: the drone carries one)
//! [sim.device_errors]
//! accel_scale = 0.05                # σ of the relative scale error among devices
//! [sim.scenario]
//! stop_s = 6.0
//! [sim.scenario.walk]
//! speed_m_s = 0.9
//! ```

use kestrel_config::{Invalid, Validate};
use serde::{Deserialize, Serialize};

use crate::imu::{DeviceErrorParams, ImuParams};
use crate::lidar::LidarParams;
use crate::rangefinder::RangefinderParams;
use crate::scenario::ScenarioOptions;

/// Everything `kestrel sim` can be told besides the scenario, seed and device.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimSettings {
    /// The IMU's sampling and noise.
    pub imu: ImuParams,
    /// The spread of systematic IMU errors among devices.
    pub device_errors: DeviceErrorParams,
    /// The LiDAR.
    pub lidar: LidarParams,
    /// The downward rangefinder (the drone's, by default).
    pub rangefinder: RangefinderParams,
    /// The scenarios' shape.
    pub scenario: ScenarioOptions,
}

impl Validate for SimSettings {
    fn validate(&self) -> Result<(), Invalid> {
        self.imu.validate()?;
        self.device_errors.validate()?;
        self.lidar.validate()?;
        self.rangefinder.validate()?;
        self.scenario.validate()
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use kestrel_config::parse;

    use super::*;
    use crate::imu::PHIDGETS_1044_GYRO;
    use crate::lidar::LidarModel;

    #[test]
    fn defaults_validate_and_partial_tables_keep_the_other_defaults() {
        assert_eq!(SimSettings::default().validate(), Ok(()));
        let s: SimSettings =
            parse("[imu.gyro]\nnoise = [0.002, 0.002, 0.002]\n[lidar]\nrotation_hz = 10.0\n", Path::new("t.toml"))
                .expect("parses");
        assert_eq!(s.imu.gyro.noise, [0.002; 3]);
        assert_eq!(s.imu.gyro.range, PHIDGETS_1044_GYRO.range);
        assert_eq!(s.lidar.rotation_hz, 10.0);
        assert_eq!(s.lidar.sample_rate_hz, 3000.0);
        let s: SimSettings =
            parse("[lidar]\nmodel = \"ld06\"\nrotation_hz = 8.0\n", Path::new("t.toml")).expect("parses");
        assert_eq!(s.lidar.model, LidarModel::Ld06);
        assert_eq!((s.lidar.sample_rate_hz, s.lidar.rotation_hz, s.lidar.range_max_m), (4500.0, 8.0, 12.0));
        assert_eq!(s.validate(), Ok(()));
        // What is written reads back as the same figures.
        let text = toml::to_string(&s).expect("serialises");
        assert_eq!(parse::<SimSettings>(&text, Path::new("t.toml")).expect("reads back"), s);
    }

    #[test]
    fn unknown_keys_and_bad_values_are_named() {
        let e =
            parse::<SimSettings>("[lidar]\nrotaton_hz = 10.0\n", Path::new("t.toml")).expect_err("typo").to_string();
        assert!(e.contains("rotaton_hz"), "{e}");
        let e =
            parse::<SimSettings>("[lidar]\nmodel = \"x4\"\n", Path::new("t.toml")).expect_err("no such").to_string();
        assert!(e.contains("x4") && e.contains("ld06"), "{e}");
        let e = parse::<SimSettings>("[imu.accel]\nnoise = [-1.0, 0.0, 0.0]\n", Path::new("t.toml"))
            .expect_err("negative")
            .to_string();
        assert!(e.contains("sim.imu.accel.noise"), "{e}");
        let e = parse::<SimSettings>("[scenario.walk]\nspeed_m_s = 50.0\n", Path::new("t.toml"))
            .expect_err("fast")
            .to_string();
        assert!(e.contains("sim.scenario.walk.speed_m_s"), "{e}");
    }
}
