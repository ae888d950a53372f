//! `kestrel-mavlink`'s configuration (`config/mavlink.toml` documents every key) and
//! command line.

use std::path::PathBuf;

use kestrel_runtime::config::{BusConfig, Invalid, Validate, check_range, positive};
use kestrel_runtime::daemon::DaemonConfig;
use serde::Deserialize;

use crate::frames::WorldFrame;

/// How the autopilot is reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LinkKind {
    /// Send datagrams to `link.udp_out` (mavlink-router's or MAVProxy's `udpin` end, or
    /// the autopilot's own UDP port); replies come back to the same socket.
    #[default]
    Udpout,
    /// Listen on `link.udp_in`; the first datagram that arrives names the peer, and
    /// everything is sent to the latest peer.
    Udpin,
    /// A serial port (`link.serial`, `link.baud`): a flight controller's TELEM port or USB.
    Serial,
}

impl LinkKind {
    /// Name as in the configuration.
    pub fn name(self) -> &'static str {
        match self {
            LinkKind::Udpout => "udpout",
            LinkKind::Udpin => "udpin",
            LinkKind::Serial => "serial",
        }
    }
}

/// `[link]`: where the autopilot is.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkConfig {
    /// `udpout`, `udpin` or `serial`.
    #[serde(rename = "type")]
    pub kind: LinkKind,
    /// `HOST:PORT` datagrams go to (type `udpout`).
    pub udp_out: String,
    /// `HOST:PORT` to listen on (type `udpin`).
    pub udp_in: String,
    /// Serial device (type `serial`); prefer a stable `/dev/serial/by-id/...` link.
    pub serial: PathBuf,
    /// Serial baud rate.
    pub baud: u32,
    /// The autopilot is gone when no heartbeat came for this long, ms.
    pub heartbeat_timeout_ms: u64,
}

impl Default for LinkConfig {
    fn default() -> Self {
        Self {
            kind: LinkKind::Udpout,
            udp_out: "127.0.0.1:14550".to_string(),
            udp_in: "0.0.0.0:14550".to_string(),
            serial: PathBuf::from("/dev/ttyACM0"),
            baud: 921_600,
            heartbeat_timeout_ms: 3000,
        }
    }
}

impl LinkConfig {
    /// The link as a short name: `udpout:127.0.0.1:14550`, `serial:/dev/ttyACM0@921600`.
    pub fn describe(&self) -> String {
        match self.kind {
            LinkKind::Udpout => format!("udpout:{}", self.udp_out),
            LinkKind::Udpin => format!("udpin:{}", self.udp_in),
            LinkKind::Serial => format!("serial:{}@{}", self.serial.display(), self.baud),
        }
    }
}

/// `[mavlink]`: who kestrel-mavlink is on the MAVLink network.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IdentityConfig {
    /// Our system id: a companion computer uses its vehicle's (the autopilot's) id.
    pub system_id: u8,
    /// Our component id; 197 is `MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY`.
    pub component_id: u8,
    /// The autopilot's system id; 0 takes the first autopilot heard.
    pub target_system: u8,
    /// Heartbeats per second.
    pub heartbeat_hz: f64,
}

impl Default for IdentityConfig {
    fn default() -> Self {
        Self { system_id: 1, component_id: 197, target_system: 0, heartbeat_hz: 1.0 }
    }
}

/// Which pose messages are sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PoseMessages {
    /// `ODOMETRY` (331): ArduPilot 4.1+ and PX4.
    #[default]
    Odometry,
    /// `VISION_POSITION_ESTIMATE` (102) and `VISION_SPEED_ESTIMATE` (103): older firmware.
    Vision,
    /// Both.
    Both,
}

impl PoseMessages {
    /// Sends `ODOMETRY`.
    pub fn odometry(self) -> bool {
        matches!(self, Self::Odometry | Self::Both)
    }
    /// Sends the two `VISION_*` messages.
    pub fn vision(self) -> bool {
        matches!(self, Self::Vision | Self::Both)
    }
}

/// What is sent while the estimator has not yet found its first standstill (its position
/// is not meaningful yet).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WhenUnusable {
    /// The pose with `quality = -1` (the autopilot's minimum quality refuses it).
    #[default]
    Failed,
    /// Nothing.
    Silent,
}

/// `[odometry]`: the pose messages.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OdometryConfig {
    /// Messages per second, each from the newest `pose/live` (ArduPilot wants 4 or more,
    /// PX4 30–50).
    pub rate_hz: f64,
    /// `odometry`, `vision` or `both`.
    pub messages: PoseMessages,
    /// While the estimator initialises, or after it diverged: `failed` or `silent`.
    pub when_unusable: WhenUnusable,
    /// A speed above this is divergence, m/s.
    pub max_speed_m_s: f64,
    /// The angular rates are the orientation's change over about this long, ms.
    pub rate_window_ms: f64,
}

impl Default for OdometryConfig {
    fn default() -> Self {
        Self {
            rate_hz: 30.0,
            messages: PoseMessages::Odometry,
            when_unusable: WhenUnusable::Failed,
            max_speed_m_s: 30.0,
            rate_window_ms: 20.0,
        }
    }
}

/// `[frames]`: how kestrel's frames sit on the vehicle.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FramesConfig {
    /// kestrel's world frame: `nwu` (x north with a magnetometer, else the heading at
    /// start; y left; z up: what kestrel's filter gives) or `enu`.
    pub world: WorldFrame,
    /// Rotation from the IMU frame (kestrel's body) to the vehicle's FRD body frame, Hamilton
    /// `[w, x, y, z]`. `[0, 1, 0, 0]`: an IMU with x forward and z up (it reads +g on z at
    /// rest, as kestrel's sensors do when mounted upright); `[1, 0, 0, 0]`: an IMU already
    /// FRD (a flight controller's own, `source = "mavlink"`).
    pub vehicle_from_imu_wxyz: [f64; 4],
    /// The IMU's position in the vehicle's FRD frame, m: the pose sent is the vehicle
    /// origin's. Leave zero and set the autopilot's `VISO_POS_*` / `EKF2_EV_POS_*` instead,
    /// never both.
    pub imu_in_vehicle_m: [f64; 3],
}

impl Default for FramesConfig {
    fn default() -> Self {
        Self { world: WorldFrame::Nwu, vehicle_from_imu_wxyz: [0.0, 1.0, 0.0, 0.0], imu_in_vehicle_m: [0.0; 3] }
    }
}

/// `[uncertainty]`: the covariance sent, and the quality made of it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UncertaintyConfig {
    /// Position standard deviation right after a correction (standstill), m.
    pub position_sigma_m: f64,
    /// Velocity standard deviation at a standstill, m/s.
    pub velocity_sigma_m_s: f64,
    /// Roll and pitch standard deviation (the accelerometer bounds them), rad.
    pub tilt_sigma_rad: f64,
    /// Yaw standard deviation after a correction, rad.
    pub yaw_sigma_rad: f64,
    /// Angular-rate standard deviation, rad/s.
    pub rate_sigma_rad_s: f64,
    /// Quality falls linearly from 100 at `position_sigma_m` to 1 at this; beyond it the
    /// estimate counts as diverged (quality −1), m.
    pub max_position_sigma_m: f64,
    /// The IMU calibration whose `[noise]` section (from `kestrel calibrate --noise`) gives
    /// the figures below; empty: the figures below as configured.
    pub calibration: String,
}

impl Default for UncertaintyConfig {
    fn default() -> Self {
        Self {
            position_sigma_m: 0.05,
            velocity_sigma_m_s: 0.02,
            tilt_sigma_rad: 0.02,
            yaw_sigma_rad: 0.05,
            rate_sigma_rad_s: 0.01,
            max_position_sigma_m: 5.0,
            calibration: String::new(),
        }
    }
}

/// `[noise]`: the IMU noise figures the uncertainty grows with between corrections, each
/// one number for the three axes (the calibration's, when given, are the RMS of its axes).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseConfig {
    /// Gyro white noise (angle random walk), rad/s/√Hz.
    pub gyro_white_rad_s_sqrt_hz: f64,
    /// Gyro bias instability, rad/s.
    pub gyro_bias_instability_rad_s: f64,
    /// Accelerometer white noise (velocity random walk), m/s²/√Hz.
    pub accel_white_m_s2_sqrt_hz: f64,
    /// Accelerometer bias instability, m/s².
    pub accel_bias_instability_m_s2: f64,
}

impl Default for NoiseConfig {
    fn default() -> Self {
        // The x-io IMU's white noise (README, `kestrel calibrate --noise`), and bias
        // instabilities of a consumer MEMS IMU whose biases are re-estimated at every stop.
        Self {
            gyro_white_rad_s_sqrt_hz: 2.5e-4,
            gyro_bias_instability_rad_s: 1e-4,
            accel_white_m_s2_sqrt_hz: 4e-3,
            accel_bias_instability_m_s2: 5e-3,
        }
    }
}

/// Which clock `time_usec` is read from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TimeBaseChoice {
    /// The autopilot's, once our `TIMESYNC` requests are answered, for every autopilot but
    /// PX4; else the companion's boot time. PX4 converts the companion's time itself (it
    /// syncs against our `TIMESYNC` answers), so its own time would be converted twice.
    #[default]
    Auto,
    /// Always the companion's `CLOCK_MONOTONIC`.
    Companion,
    /// The autopilot's once synced (the companion's until then).
    Autopilot,
}

/// `[time]`: `TIMESYNC` and the time base.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TimeConfig {
    /// `auto`, `companion` or `autopilot`.
    pub base: TimeBaseChoice,
    /// `TIMESYNC` requests per second to the autopilot; 0 sends none (requests from the
    /// autopilot are always answered).
    pub timesync_hz: f64,
    /// Weight of each new offset in the smoothed one (1: no smoothing).
    pub smoothing: f64,
    /// Exchanges with a longer round trip are not used, ms.
    pub max_rtt_ms: f64,
}

impl Default for TimeConfig {
    fn default() -> Self {
        Self { base: TimeBaseChoice::Auto, timesync_hz: 1.0, smoothing: 0.2, max_rtt_ms: 50.0 }
    }
}

/// `[origin]`: the EKF origin sent with `SET_GPS_GLOBAL_ORIGIN` (ArduPilot needs one to
/// fly without GPS).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OriginConfig {
    /// Send it.
    pub enabled: bool,
    /// Latitude, degrees (WGS84).
    pub latitude_deg: f64,
    /// Longitude, degrees.
    pub longitude_deg: f64,
    /// Altitude above mean sea level, m.
    pub altitude_m: f64,
    /// Sent again this often until the autopilot reports `GPS_GLOBAL_ORIGIN`, s.
    pub repeat_s: f64,
}

impl Default for OriginConfig {
    fn default() -> Self {
        Self { enabled: true, latitude_deg: 0.0, longitude_deg: 0.0, altitude_m: 0.0, repeat_s: 5.0 }
    }
}

/// `[health]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HealthSection {
    /// Interval of the `mavlink/health` reports, ms.
    pub period_ms: u64,
}

impl Default for HealthSection {
    fn default() -> Self {
        Self { period_ms: 1000 }
    }
}

/// The whole configuration file; every key has a default.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MavlinkDaemonConfig {
    /// Service prefix and wait mode.
    pub bus: BusConfig,
    /// Where the autopilot is.
    pub link: LinkConfig,
    /// Our MAVLink identity.
    pub mavlink: IdentityConfig,
    /// The pose messages.
    pub odometry: OdometryConfig,
    /// Frames.
    pub frames: FramesConfig,
    /// Covariance and quality.
    pub uncertainty: UncertaintyConfig,
    /// IMU noise figures.
    pub noise: NoiseConfig,
    /// Time base and `TIMESYNC`.
    pub time: TimeConfig,
    /// EKF origin.
    pub origin: OriginConfig,
    /// Health reports.
    pub health: HealthSection,
}

impl Validate for MavlinkDaemonConfig {
    fn validate(&self) -> Result<(), Invalid> {
        self.bus.validate()?;
        let l = &self.link;
        check_range("link.baud", l.baud, 1200, 12_000_000)?;
        check_range("link.heartbeat_timeout_ms", l.heartbeat_timeout_ms, 100, 600_000)?;
        match l.kind {
            LinkKind::Udpout if l.udp_out.trim().is_empty() => {
                return Err(Invalid::new("link.udp_out", "is empty: HOST:PORT to send to"));
            }
            LinkKind::Udpin if l.udp_in.trim().is_empty() => {
                return Err(Invalid::new("link.udp_in", "is empty: HOST:PORT to listen on"));
            }
            LinkKind::Serial if l.serial.as_os_str().is_empty() => {
                return Err(Invalid::new("link.serial", "is empty: the serial device"));
            }
            _ => {}
        }
        for (key, addr) in [("link.udp_out", &l.udp_out), ("link.udp_in", &l.udp_in)] {
            if !addr.is_empty() && addr.rsplit_once(':').is_none_or(|(_, p)| p.parse::<u16>().is_err()) {
                return Err(Invalid::new(key, format!("must be HOST:PORT, got {addr:?}")));
            }
        }
        if self.mavlink.system_id == 0 {
            return Err(Invalid::new("mavlink.system_id", "must be 1–255 (0 is the broadcast id)"));
        }
        if self.mavlink.component_id == 0 {
            return Err(Invalid::new("mavlink.component_id", "must be 1–255 (0 is the broadcast id)"));
        }
        check_range("mavlink.heartbeat_hz", self.mavlink.heartbeat_hz, 0.1, 50.0)?;
        let o = &self.odometry;
        check_range("odometry.rate_hz", o.rate_hz, 0.5, 500.0)?;
        check_range("odometry.rate_window_ms", o.rate_window_ms, 1.0, 1000.0)?;
        positive(&[("odometry.max_speed_m_s", o.max_speed_m_s)])?;
        let f = &self.frames;
        let q = f.vehicle_from_imu_wxyz;
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !q.iter().all(|v| v.is_finite()) || norm < 1e-9 {
            return Err(Invalid::new("frames.vehicle_from_imu_wxyz", "must be a finite, non-zero quaternion"));
        }
        if !f.imu_in_vehicle_m.iter().all(|v| v.is_finite()) {
            return Err(Invalid::new("frames.imu_in_vehicle_m", "must be finite"));
        }
        let u = &self.uncertainty;
        positive(&[
            ("uncertainty.position_sigma_m", u.position_sigma_m),
            ("uncertainty.velocity_sigma_m_s", u.velocity_sigma_m_s),
            ("uncertainty.tilt_sigma_rad", u.tilt_sigma_rad),
            ("uncertainty.yaw_sigma_rad", u.yaw_sigma_rad),
            ("uncertainty.rate_sigma_rad_s", u.rate_sigma_rad_s),
        ])?;
        if !(u.max_position_sigma_m > u.position_sigma_m && u.max_position_sigma_m.is_finite()) {
            return Err(Invalid::new(
                "uncertainty.max_position_sigma_m",
                format!("must be finite and above uncertainty.position_sigma_m, got {}", u.max_position_sigma_m),
            ));
        }
        let n = &self.noise;
        positive(&[
            ("noise.gyro_white_rad_s_sqrt_hz", n.gyro_white_rad_s_sqrt_hz),
            ("noise.gyro_bias_instability_rad_s", n.gyro_bias_instability_rad_s),
            ("noise.accel_white_m_s2_sqrt_hz", n.accel_white_m_s2_sqrt_hz),
            ("noise.accel_bias_instability_m_s2", n.accel_bias_instability_m_s2),
        ])?;
        let t = &self.time;
        check_range("time.timesync_hz", t.timesync_hz, 0.0, 50.0)?;
        check_range("time.smoothing", t.smoothing, 0.001, 1.0)?;
        check_range("time.max_rtt_ms", t.max_rtt_ms, 0.1, 10_000.0)?;
        let g = &self.origin;
        check_range("origin.latitude_deg", g.latitude_deg, -90.0, 90.0)?;
        check_range("origin.longitude_deg", g.longitude_deg, -180.0, 180.0)?;
        check_range("origin.altitude_m", g.altitude_m, -1000.0, 20_000.0)?;
        check_range("origin.repeat_s", g.repeat_s, 0.1, 3600.0)?;
        check_range("health.period_ms", self.health.period_ms, 100, 60_000)
    }
}

impl DaemonConfig for MavlinkDaemonConfig {
    fn bus(&self) -> &BusConfig {
        &self.bus
    }
}

/// kestrel-mavlink: sends the newest live pose to an ArduPilot or PX4 autopilot as MAVLink
/// ODOMETRY. The options below override the configuration file.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct Cli {
    /// Send to this HOST:PORT over UDP (link type `udpout`).
    #[arg(long, value_name = "HOST:PORT", conflicts_with_all = ["udp_in", "serial"])]
    pub udp_out: Option<String>,
    /// Listen on this HOST:PORT over UDP and answer the peer (link type `udpin`).
    #[arg(long, value_name = "HOST:PORT", conflicts_with = "serial")]
    pub udp_in: Option<String>,
    /// Talk over this serial device (link type `serial`).
    #[arg(long, value_name = "PATH")]
    pub serial: Option<PathBuf>,
    /// Serial baud rate.
    #[arg(long, value_name = "N")]
    pub baud: Option<u32>,
    /// Pose messages per second.
    #[arg(long, value_name = "HZ")]
    pub rate: Option<f64>,
}

impl Cli {
    /// Writes the overrides into `config` (validated again by the caller).
    pub fn apply(&self, config: &mut MavlinkDaemonConfig) {
        let l = &mut config.link;
        if let Some(a) = &self.udp_out {
            l.kind = LinkKind::Udpout;
            l.udp_out = a.clone();
        }
        if let Some(a) = &self.udp_in {
            l.kind = LinkKind::Udpin;
            l.udp_in = a.clone();
        }
        if let Some(p) = &self.serial {
            l.kind = LinkKind::Serial;
            l.serial = p.clone();
        }
        if let Some(b) = self.baud {
            l.baud = b;
        }
        if let Some(r) = self.rate {
            config.odometry.rate_hz = r;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn the_shipped_config_file_parses_to_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../config/mavlink.toml");
        let text = std::fs::read_to_string(&path).expect("config/mavlink.toml");
        let c: MavlinkDaemonConfig = kestrel_runtime::config::parse(&text, &path).expect("valid");
        assert_eq!(c, MavlinkDaemonConfig::default());
    }

    #[test]
    fn bad_values_are_named() {
        let p = Path::new("m.toml");
        let parse = |t: &str| kestrel_runtime::config::parse::<MavlinkDaemonConfig>(t, p).map_err(|e| e.to_string());
        let e = parse("[link]\nudp_out = \"localhost\"\n").expect_err("no port");
        assert!(e.contains("link.udp_out"), "{e}");
        let e = parse("[odometry]\nrate_hz = 0\n").expect_err("rate");
        assert!(e.contains("odometry.rate_hz"), "{e}");
        let e = parse("[frames]\nvehicle_from_imu_wxyz = [0, 0, 0, 0]\n").expect_err("zero quaternion");
        assert!(e.contains("frames.vehicle_from_imu_wxyz"), "{e}");
        let e = parse("[mavlink]\nsystem_id = 0\n").expect_err("broadcast id");
        assert!(e.contains("mavlink.system_id"), "{e}");
        let e = parse("[link]\ntype = \"tcp\"\n").expect_err("kind");
        assert!(e.contains("tcp"), "{e}");
        let e = parse("[odometry]\nratehz = 3\n").expect_err("unknown key");
        assert!(e.contains("ratehz"), "{e}");
    }

    #[test]
    fn the_command_line_overrides_the_file() {
        let mut c = MavlinkDaemonConfig::default();
        Cli { serial: Some("/dev/ttyS1".into()), baud: Some(57_600), rate: Some(10.0), ..Cli::default() }.apply(&mut c);
        assert_eq!((c.link.kind, c.link.baud, c.odometry.rate_hz), (LinkKind::Serial, 57_600, 10.0));
        assert_eq!(c.link.describe(), "serial:/dev/ttyS1@57600");
        Cli { udp_in: Some("0.0.0.0:14551".into()), ..Cli::default() }.apply(&mut c);
        assert_eq!(c.link.describe(), "udpin:0.0.0.0:14551");
    }
}
