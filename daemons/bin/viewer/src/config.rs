//! `config/viewer.toml`: where the server listens, how much it queues per client, what each
//! channel sends and where the LiDAR sits on the body.

use std::net::SocketAddr;

use kestrel_runtime::config::{BusConfig, Invalid, Validate, check_range, positive};
use kestrel_runtime::daemon::DaemonConfig;
use serde::Deserialize;

/// The address the viewer listens on unless configured otherwise: this machine only.
pub const DEFAULT_BIND: &str = "127.0.0.1:8765";

/// `config/viewer.toml`.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ViewerConfig {
    /// Service prefix and wait mode.
    pub bus: BusConfig,
    /// The WebSocket server.
    pub server: ServerSection,
    /// What the channels send.
    pub channels: ChannelSection,
    /// Frame names and the LiDAR's mounting.
    pub frames: FrameSection,
    /// Which pipelines are shown: this prefix's own, and remote vehicles'.
    pub vehicles: VehicleSection,
}

/// `[vehicles]`: the pipelines the viewer shows. This prefix's own is on the channels
/// `/tf`, `/pose`, … with frames `body` and `lidar`; a remote vehicle `V` that kestrel-bridge
/// brings in (its topics `remote/V/…` under the prefix) is on `/V/tf`, `/V/pose`, … with
/// frames `V/body` and `V/lidar`, all in the one world frame.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleSection {
    /// Show this prefix's own pipeline.
    pub local: bool,
    /// Remote vehicles to show, by their bridges' `[bridge] vehicle` names; `"*"` shows
    /// every vehicle whose topics appear under the prefix, as they appear.
    pub remote: Vec<String>,
}

impl Default for VehicleSection {
    fn default() -> Self {
        Self { local: true, remote: Vec::new() }
    }
}

impl VehicleSection {
    /// Every remote vehicle that appears is shown (`remote = ["*"]`).
    pub fn every_remote(&self) -> bool {
        self.remote.iter().any(|v| v == "*")
    }

    /// The remote vehicles named (without `"*"`).
    pub fn named_remotes(&self) -> impl Iterator<Item = &str> {
        self.remote.iter().map(String::as_str).filter(|v| *v != "*")
    }
}

impl Validate for VehicleSection {
    fn validate(&self) -> Result<(), Invalid> {
        for (i, v) in self.remote.iter().enumerate() {
            if v != "*" && !kestrel_types::valid_vehicle_name(v) {
                return Err(Invalid::new(
                    format!("remote[{i}]"),
                    format!("`{v}` is neither `*` nor a vehicle name (1 to 48 letters, digits, `_`, `-`)"),
                ));
            }
            if self.remote[..i].contains(v) {
                return Err(Invalid::new(format!("remote[{i}]"), format!("`{v}` is listed twice")));
            }
        }
        if !self.local && self.remote.is_empty() {
            return Err(Invalid::new("local", "shows nothing: set local = true or name remote vehicles"));
        }
        Ok(())
    }
}

/// `[server]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServerSection {
    /// `ADDR:PORT` to listen on (`--bind` overrides it).
    pub bind: String,
    /// Messages queued per client; beyond it the client's oldest are dropped and counted.
    pub queue_messages: usize,
    /// Name the server gives itself in `serverInfo`.
    pub name: String,
}

impl Default for ServerSection {
    fn default() -> Self {
        Self { bind: DEFAULT_BIND.to_string(), queue_messages: 1024, name: "kestrel".to_string() }
    }
}

/// `[channels]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ChannelSection {
    /// How often the viewer takes what arrived on the bus, ms. Its subscribers are never
    /// woken (a publish costs the pipeline nothing more for the viewer), so each topic's
    /// buffer must hold this long at its rate: `pose/live` holds 2048 samples, 2 s at 1 kHz.
    pub poll_ms: u64,
    /// `/tf` (world → body from `pose/live`, body → lidar) at most this often, Hz.
    pub tf_hz: f64,
    /// `/pose` at most this often, Hz; 0 sends every `pose/live` sample.
    pub pose_hz: f64,
    /// `/imu` at most this often, Hz; 0 sends every `imu/raw` sample. (`/range` sends every
    /// `range/down` sample.)
    pub imu_hz: f64,
    /// `/scan`: a revolution's returns put into this many even angular bins over the full
    /// circle (Foxglove's `LaserScan` has evenly spaced beams; kestrel's scans need not).
    pub scan_bins: usize,
    /// `/path`: a corrected pose is kept when it lies this far from the last kept one, m.
    pub path_spacing_m: f64,
    /// `/path`: poses kept at most; beyond, every second one is thinned out.
    pub path_max_poses: usize,
    /// `/map`: the voxel edge, m, the viewer's copy of the map files voxels by until the
    /// mapper's first update says its own (`voxel_um` in the header; mappers before that
    /// field say nothing, and then this must equal `mapper.voxel_m`).
    pub map_voxel_m: f64,
    /// `/map`: voxels kept at most in the viewer's copy; at the bound the least recently
    /// updated tenth is dropped, as the mapper does at its `max_voxels` (keep them equal).
    pub map_max_voxels: usize,
    /// `/map`: points per message when the whole map is sent to a new subscriber.
    pub map_chunk_points: usize,
}

impl Default for ChannelSection {
    fn default() -> Self {
        Self {
            poll_ms: 20,
            tf_hz: 50.0,
            pose_hz: 50.0,
            imu_hz: 100.0,
            scan_bins: 720,
            path_spacing_m: 0.02,
            path_max_poses: 20_000,
            map_voxel_m: 0.05,
            map_max_voxels: 2_000_000,
            map_chunk_points: 65_536,
        }
    }
}

/// `[frames]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FrameSection {
    /// kestrel's z-up world frame.
    pub world: String,
    /// The body (IMU) frame.
    pub body: String,
    /// The LiDAR's frame, which `/scan` is in.
    pub lidar: String,
    /// Where the LiDAR sits on the body: its origin in the body frame, m (the estimator's
    /// `estimator.projection.lidar_in_body_m`).
    pub lidar_in_body_m: [f64; 3],
    /// Its rotation body_from_lidar, Hamilton w, x, y, z (the estimator's
    /// `estimator.projection.body_from_lidar_wxyz`).
    pub body_from_lidar_wxyz: [f64; 4],
}

impl Default for FrameSection {
    fn default() -> Self {
        Self {
            world: "world".to_string(),
            body: "body".to_string(),
            lidar: "lidar".to_string(),
            lidar_in_body_m: [0.0; 3],
            body_from_lidar_wxyz: [1.0, 0.0, 0.0, 0.0],
        }
    }
}

impl ServerSection {
    /// The bind address, parsed.
    pub fn bind_addr(&self) -> Result<SocketAddr, Invalid> {
        parse_bind(&self.bind).map_err(|m| Invalid::new("bind", m))
    }
}

/// `ADDR:PORT` (IPv6 in brackets) as a socket address.
pub fn parse_bind(text: &str) -> Result<SocketAddr, String> {
    text.parse().map_err(|_| format!("must be ADDR:PORT, e.g. {DEFAULT_BIND} or [::1]:8765, got {text:?}"))
}

impl Validate for ServerSection {
    fn validate(&self) -> Result<(), Invalid> {
        self.bind_addr()?;
        check_range("queue_messages", self.queue_messages, 8, 1 << 20)?;
        if self.name.is_empty() || self.name.len() > 64 {
            return Err(Invalid::new("name", format!("must be 1 to 64 bytes, got {:?}", self.name)));
        }
        Ok(())
    }
}

impl Validate for ChannelSection {
    fn validate(&self) -> Result<(), Invalid> {
        positive(&[("tf_hz", self.tf_hz), ("map_voxel_m", self.map_voxel_m)])?;
        check_range("poll_ms", self.poll_ms, 1, 500)?;
        check_range("tf_hz", self.tf_hz, 0.1, 1000.0)?;
        check_range("pose_hz", self.pose_hz, 0.0, 10_000.0)?;
        check_range("imu_hz", self.imu_hz, 0.0, 100_000.0)?;
        check_range("scan_bins", self.scan_bins, 16, 65_536)?;
        check_range("path_spacing_m", self.path_spacing_m, 0.0, 100.0)?;
        check_range("path_max_poses", self.path_max_poses, 2, 10_000_000)?;
        check_range("map_voxel_m", self.map_voxel_m, 0.001, 10.0)?;
        check_range("map_max_voxels", self.map_max_voxels, 10, 500_000_000)?;
        check_range("map_chunk_points", self.map_chunk_points, 1, 1 << 22)
    }
}

impl Validate for FrameSection {
    fn validate(&self) -> Result<(), Invalid> {
        for (key, name) in [("world", &self.world), ("body", &self.body), ("lidar", &self.lidar)] {
            if name.is_empty() || name.len() > 128 {
                return Err(Invalid::new(key, format!("must be 1 to 128 bytes, got {name:?}")));
            }
        }
        if self.world == self.body || self.body == self.lidar || self.world == self.lidar {
            return Err(Invalid::new("world", "world, body and lidar must be three different frames"));
        }
        if !self.lidar_in_body_m.iter().all(|v| v.is_finite()) {
            return Err(Invalid::new("lidar_in_body_m", "must be finite"));
        }
        let q = self.body_from_lidar_wxyz;
        let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(n.is_finite() && n > 1e-9) {
            return Err(Invalid::new("body_from_lidar_wxyz", "must be a finite, non-zero quaternion"));
        }
        Ok(())
    }
}

impl Validate for ViewerConfig {
    fn validate(&self) -> Result<(), Invalid> {
        self.bus.validate()?;
        self.server.validate().map_err(|e| e.within("server"))?;
        self.channels.validate().map_err(|e| e.within("channels"))?;
        self.frames.validate().map_err(|e| e.within("frames"))?;
        self.vehicles.validate().map_err(|e| e.within("vehicles"))
    }
}

impl DaemonConfig for ViewerConfig {
    fn bus(&self) -> &BusConfig {
        &self.bus
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;

    #[test]
    fn the_shipped_config_file_is_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../config/viewer.toml");
        let text = std::fs::read_to_string(&path).expect("config/viewer.toml");
        let c: ViewerConfig = kestrel_runtime::config::parse(&text, &path).expect("parses");
        assert_eq!(c, ViewerConfig::default());
    }

    #[test]
    fn the_default_binds_this_machine_only() {
        let addr = ServerSection::default().bind_addr().expect("parses");
        assert!(addr.ip().is_loopback() && addr.port() == 8765, "{addr}");
    }

    #[test]
    fn bad_values_name_their_key() {
        for (text, key) in [
            ("[server]\nbind = \"localhost\"\n", "server.bind"),
            ("[server]\nqueue_messages = 0\n", "server.queue_messages"),
            ("[channels]\ntf_hz = 0\n", "channels.tf_hz"),
            ("[channels]\nmap_voxel_m = -1\n", "channels.map_voxel_m"),
            ("[frames]\nbody_from_lidar_wxyz = [0, 0, 0, 0]\n", "frames.body_from_lidar_wxyz"),
            ("[frames]\nlidar = \"body\"\n", "frames.world"),
            ("[vehicles]\nremote = [\"v1\", \"a/b\"]\n", "vehicles.remote[1]"),
            ("[vehicles]\nremote = [\"v1\", \"v1\"]\n", "vehicles.remote[1]"),
            ("[vehicles]\nlocal = false\n", "vehicles.local"),
        ] {
            let e =
                kestrel_runtime::config::parse::<ViewerConfig>(text, Path::new("v.toml")).expect_err(text).to_string();
            assert!(e.contains(key) && e.contains("v.toml"), "{text}: {e}");
        }
        let e = kestrel_runtime::config::parse::<ViewerConfig>("[server]\nport = 1\n", Path::new("v.toml"))
            .expect_err("unknown")
            .to_string();
        assert!(e.contains("port"), "{e}");
    }
}
