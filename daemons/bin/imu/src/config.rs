//! `kestrel-imu`'s configuration (`config/imu.toml`) and command line.

use kestrel_acquisition::{HealthConfig, SharedSections, SourceOverrides};
use kestrel_drivers::mavlink_imu::MavlinkConfig;
use kestrel_drivers::serial::SerialConfig;
use kestrel_drivers::witmotion::WitmotionConfig;
use kestrel_runtime::config::{BusConfig, Invalid, Validate, check_range, positive};
use kestrel_runtime::daemon::DaemonConfig;
use serde::Deserialize;

/// Which IMU the daemon reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum SourceKind {
    /// The simulator, live, in real time (`[sim]`): no hardware needed.
    #[default]
    Sim,
    /// A recording played at its recorded pace (`[replay]`).
    Replay,
    /// WitMotion WT901 family over serial (9600 baud by default).
    Witmotion,
    /// A MAVLink flight controller over serial (115200 baud by default).
    Mavlink,
    /// Phidgets Spatial 1044 over USB (`--port` is ignored).
    Phidgets,
}

impl SourceKind {
    /// The protocol's usual baud rate (0 for USB).
    pub fn default_baud(self) -> u32 {
        match self {
            SourceKind::Sim | SourceKind::Replay => 0,
            SourceKind::Witmotion => 9600,
            SourceKind::Mavlink => 115_200,
            SourceKind::Phidgets => 0,
        }
    }

    /// Name as in the configuration.
    pub fn name(self) -> &'static str {
        match self {
            SourceKind::Sim => "sim",
            SourceKind::Replay => "replay",
            SourceKind::Witmotion => "witmotion",
            SourceKind::Mavlink => "mavlink",
            SourceKind::Phidgets => "phidgets",
        }
    }
}

/// The Phidgets Spatial 1044.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhidgetsConfig {
    /// The serial number (as printed on the board) of the device to open; empty takes the
    /// first one found.
    pub serial_number: String,
    /// Interval of the raw samples in a report, ms (firmware 4xx: 4).
    pub sample_period_ms: f64,
    /// Reopen the device after this long without a report, ms.
    pub silence_timeout_ms: u64,
}

impl Default for PhidgetsConfig {
    fn default() -> Self {
        Self { serial_number: String::new(), sample_period_ms: 4.0, silence_timeout_ms: 2000 }
    }
}

/// MAVLink over UDP from a router, instead of the serial port (`source = "mavlink"` only).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UdpConfig {
    /// Address to receive on (`HOST:PORT`); empty: read `[serial]`.
    pub listen: String,
    /// Report the link lost after this long without a datagram, ms.
    pub silence_timeout_ms: u64,
}

impl Default for UdpConfig {
    fn default() -> Self {
        Self { listen: String::new(), silence_timeout_ms: 2000 }
    }
}

impl UdpConfig {
    /// The address to receive on, when UDP is chosen and the address is valid.
    pub fn listen_addr(&self) -> Option<std::net::SocketAddr> {
        self.listen.parse().ok()
    }
}

/// The whole configuration file; every key has a default.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImuConfig {
    /// The IMU to read.
    pub source: SourceKind,
    /// Service prefix and wait mode.
    pub bus: BusConfig,
    /// Port, baud rate, silence timeout (serial sources).
    pub serial: SerialConfig,
    /// MAVLink over UDP instead of `[serial]`.
    pub udp: UdpConfig,
    /// WitMotion full-scale ranges.
    pub witmotion: WitmotionConfig,
    /// MAVLink message selection and RAW_IMU scale.
    pub mavlink: MavlinkConfig,
    /// Phidgets device selection.
    pub phidgets: PhidgetsConfig,
    /// The live simulator (`source = "sim"`).
    pub sim: kestrel_acquisition::sim::LiveSimConfig,
    /// The recording to play (`source = "replay"`).
    pub replay: kestrel_acquisition::replay::ReplayConfig,
    /// Health reports.
    pub health: HealthConfig,
}

impl ImuConfig {
    /// The baud rate in effect.
    pub fn baud(&self) -> u32 {
        self.serial.baud_or(self.source.default_baud())
    }
}

impl Validate for ImuConfig {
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
        check_range("witmotion.accel_range_g", self.witmotion.accel_range_g, 0.5, 64.0)?;
        check_range("witmotion.gyro_range_dps", self.witmotion.gyro_range_dps, 10.0, 10_000.0)?;
        positive(&[
            ("mavlink.raw.accel_m_s2_per_count", self.mavlink.raw.accel_m_s2_per_count),
            ("mavlink.raw.gyro_rad_s_per_count", self.mavlink.raw.gyro_rad_s_per_count),
            ("mavlink.raw.mag_ut_per_count", self.mavlink.raw.mag_ut_per_count),
        ])?;
        if !self.udp.listen.is_empty() {
            if self.udp.listen_addr().is_none() {
                return Err(Invalid::new(
                    "udp.listen",
                    format!("`{}` is no HOST:PORT address (e.g. \"127.0.0.1:14561\")", self.udp.listen),
                ));
            }
            if self.source != SourceKind::Mavlink {
                return Err(Invalid::new(
                    "udp.listen",
                    format!("only the mavlink source reads UDP, not `{}`; leave it empty", self.source.name()),
                ));
            }
        }
        check_range("udp.silence_timeout_ms", self.udp.silence_timeout_ms, 100, 600_000)?;
        check_range("phidgets.sample_period_ms", self.phidgets.sample_period_ms, 0.5, 1000.0)?;
        check_range("phidgets.silence_timeout_ms", self.phidgets.silence_timeout_ms, 100, 600_000)?;
        Ok(())
    }
}

impl DaemonConfig for ImuConfig {
    fn bus(&self) -> &BusConfig {
        &self.bus
    }
}

/// kestrel-imu: reads one IMU, publishes its raw samples on imu/raw and its health on
/// imu/health. The options below override the configuration file.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct Cli {
    /// `--source`, `--port` and the other options every acquisition daemon takes.
    #[command(flatten)]
    pub overrides: SourceOverrides<SourceKind>,
    /// Receive MAVLink over UDP on HOST:PORT instead of the serial port (overrides
    /// `udp.listen`; `--source mavlink`).
    #[arg(long, value_name = "HOST:PORT")]
    pub udp_in: Option<String>,
}

impl Cli {
    /// Writes the overrides into `config`.
    pub fn apply(&self, config: &mut ImuConfig) {
        self.overrides.apply(&mut config.source, &mut config.serial);
        if let Some(a) = &self.udp_in {
            config.udp.listen = a.clone();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn the_shipped_config_file_parses_to_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../config/imu.toml");
        let text = std::fs::read_to_string(&path).expect("config/imu.toml");
        let c: ImuConfig = kestrel_runtime::config::parse(&text, &path).expect("valid");
        assert_eq!(c, ImuConfig::default());
    }

    #[test]
    fn bad_values_are_named() {
        let p = Path::new("x.toml");
        let e = kestrel_runtime::config::parse::<ImuConfig>("[mavlink]\nmessage = \"attitude\"\n", p)
            .expect_err("msg")
            .to_string();
        assert!(e.contains("attitude"), "{e}");
        let e = kestrel_runtime::config::parse::<ImuConfig>("[mavlink.raw]\ngyro_rad_s_per_count = -1.0\n", p)
            .expect_err("scale")
            .to_string();
        assert!(e.contains("mavlink.raw.gyro_rad_s_per_count"), "{e}");
        let e = kestrel_runtime::config::parse::<ImuConfig>("source = \"mavlink\"\n[udp]\nlisten = \"14561\"\n", p)
            .expect_err("address")
            .to_string();
        assert!(e.contains("udp.listen") && e.contains("HOST:PORT"), "{e}");
        let e = kestrel_runtime::config::parse::<ImuConfig>(
            "source = \"witmotion\"\n[udp]\nlisten = \"127.0.0.1:14561\"\n",
            p,
        )
        .expect_err("source")
        .to_string();
        assert!(e.contains("udp.listen") && e.contains("witmotion"), "{e}");
    }

    #[test]
    fn the_command_line_overrides_the_file() {
        let mut c = ImuConfig::default();
        Cli {
            overrides: SourceOverrides {
                source: Some(SourceKind::Mavlink),
                port: Some("/dev/ttyACM0".into()),
                baud: Some(921_600),
            },
            udp_in: Some("127.0.0.1:14561".into()),
        }
        .apply(&mut c);
        assert_eq!(c.source, SourceKind::Mavlink);
        assert_eq!(c.baud(), 921_600);
        assert_eq!(c.udp.listen_addr(), Some("127.0.0.1:14561".parse().expect("address")));
    }
}
