//! What the viewer keeps of the pipeline and sends on each channel.
//!
//! Every sample of every topic is taken from the bus as it arrives (nothing waits for a
//! client), and only what some client subscribed to is encoded: with no client a sample
//! costs its copy into the latest pose, the path or the map copy. Messages are encoded into
//! one reused buffer from reused message structs, so the hot paths (a pose per IMU sample, a
//! scan per revolution, a point chunk) allocate nothing here; the crate then copies each
//! message into the queue of every subscribed client (one allocation per client and message,
//! its queue's element).

use foxglove::messages::{FrameTransforms, LaserScan, PointCloud, PoseInFrame, PosesInFrame};
use foxglove::{ChannelId, Encode, PartialMetadata, RawChannel, SinkId};
use kestrel_types::{
    BRIDGE_HEALTH, ChunkRef, ESTIMATOR_HEALTH, Health, HealthState, IMU_HEALTH, IMU_RAW, LIDAR_HEALTH, LIDAR_SCAN,
    LinkHealth, MAP, MAPPER_HEALTH, MAVLINK_HEALTH, MOTION, POINTS, POSE_CORRECTED, POSE_LIVE, Pose, PoseChunkHeader,
    RANGE_DOWN, RANGE_HEALTH, RECORDER_HEALTH, SampleRef, Topic, WorldPoint, clock,
};

use crate::config::ViewerConfig;
use crate::convert;
use crate::map::MapCopy;
use crate::server::{Channels, ClientDrops};

/// Counters of what the viewer sent, for `/health` and the log at exit.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Sent {
    /// `/tf` messages.
    pub tf: u64,
    /// `/pose` messages.
    pub pose: u64,
    /// `/scan` messages.
    pub scan: u64,
    /// `/points` messages.
    pub points: u64,
    /// `/map` update messages (not counting whole maps).
    pub map_updates: u64,
    /// Whole maps sent to a new subscriber.
    pub map_catch_ups: u64,
    /// `/path` messages.
    pub path: u64,
    /// `/motion` messages.
    pub motion: u64,
    /// `/health` messages.
    pub health: u64,
    /// `/imu` messages.
    pub imu: u64,
    /// `/range` messages.
    pub range: u64,
}

/// The rate and totals of one topic between two health reports.
#[derive(Debug, Clone, Copy, Default)]
struct TopicRate {
    received: u64,
    at_ns: u64,
    rate_hz: f64,
}

/// What the viewer keeps of one pipeline (this prefix's own or a remote vehicle's), and its
/// reusable messages.
#[derive(Debug)]
pub struct View {
    /// The remote vehicle shown, `None` for this prefix's own pipeline.
    vehicle: Option<String>,
    channels: Channels,
    config: ViewerConfig,
    buf: Vec<u8>,
    tf: FrameTransforms,
    pose_msg: PoseInFrame,
    scan_msg: LaserScan,
    cloud: PointCloud,
    path: PosesInFrame,
    path_stamps: Vec<u64>,
    path_dirty: bool,
    map: MapCopy,
    latest_pose: Option<Pose>,
    tf_due_ns: u64,
    pose_due_ns: u64,
    imu_due_ns: u64,
    /// The newest stamp seen on `pose/live` or `lidar/scan`: the log time of every message,
    /// so that Foxglove's clock follows the data (a replay's stamps are the recording's).
    data_now_ns: u64,
    sources: [Option<Health>; 3],
    /// kestrel-mavlink's newest report.
    autopilot: Option<LinkHealth>,
    /// kestrel-bridge's newest report.
    bridge: Option<Health>,
    /// kestrel-estimator's, kestrel-mapper's and kestrel-recorder's newest reports.
    consumers: [Option<Health>; 3],
    rates: Vec<TopicRate>,
    /// What was sent.
    pub sent: Sent,
}

fn period_ns(hz: f64) -> u64 {
    if hz > 0.0 { (1e9 / hz) as u64 } else { 0 }
}

impl View {
    /// A view of `vehicle`'s pipeline (`None`: this prefix's own) that sends on `channels`.
    /// A remote vehicle's body and LiDAR frames are named `V/body` and `V/lidar`, in the one
    /// world frame.
    pub fn new(config: &ViewerConfig, channels: Channels, vehicle: Option<&str>) -> Self {
        let f = &config.frames;
        let (body, lidar) = match vehicle {
            Some(v) => (format!("{v}/{}", f.body), format!("{v}/{}", f.lidar)),
            None => (f.body.clone(), f.lidar.clone()),
        };
        let body_from_lidar = convert::frame_transform(&body, &lidar, f.lidar_in_body_m, f.body_from_lidar_wxyz);
        let world_from_body = convert::frame_transform(&f.world, &body, [0.0; 3], [1.0, 0.0, 0.0, 0.0]);
        Self {
            vehicle: vehicle.map(str::to_string),
            channels,
            config: config.clone(),
            buf: Vec::with_capacity(1 << 16),
            tf: FrameTransforms { transforms: vec![world_from_body, body_from_lidar] },
            pose_msg: PoseInFrame { timestamp: None, frame_id: f.world.clone(), pose: None },
            scan_msg: LaserScan {
                frame_id: lidar,
                pose: Some(convert::body_pose(&Pose::INITIAL)),
                ranges: Vec::with_capacity(config.channels.scan_bins),
                intensities: Vec::with_capacity(config.channels.scan_bins),
                ..LaserScan::default()
            },
            cloud: convert::point_cloud_header(&f.world),
            path: PosesInFrame { timestamp: None, frame_id: f.world.clone(), poses: Vec::new() },
            path_stamps: Vec::new(),
            path_dirty: false,
            map: MapCopy::new(config.channels.map_voxel_m, config.channels.map_max_voxels),
            latest_pose: None,
            tf_due_ns: 0,
            pose_due_ns: 0,
            imu_due_ns: 0,
            data_now_ns: 0,
            sources: [None, None, None],
            autopilot: None,
            bridge: None,
            consumers: [None; 3],
            rates: vec![TopicRate::default(); Topic::ALL.len()],
            sent: Sent::default(),
        }
    }

    fn meta(&self) -> PartialMetadata {
        let t = if self.data_now_ns > 0 { self.data_now_ns } else { clock::monotonic_ns() };
        PartialMetadata { log_time: Some(t) }
    }

    /// Writes `msg` as JSON into the buffer and logs it on `channel` to every subscriber;
    /// false when it could not be written (into a Vec: only a Serialize impl's own error).
    fn send_json<T: serde::Serialize>(buf: &mut Vec<u8>, channel: &RawChannel, msg: &T, meta: PartialMetadata) -> bool {
        buf.clear();
        let written = serde_json::to_writer(&mut *buf, msg).is_ok();
        if written {
            channel.log_with_meta(buf, meta);
        }
        written
    }

    /// Encodes `msg` into the buffer and logs it on `channel` (to one sink, or all).
    fn send<T: Encode>(buf: &mut Vec<u8>, channel: &RawChannel, msg: &T, meta: PartialMetadata, sink: Option<SinkId>) {
        buf.clear();
        // A Vec grows as needed: encoding into it cannot fail.
        let _ = msg.encode(buf);
        channel.log_with_meta_to_sink(buf, meta, sink);
    }

    /// Takes one sample from the bus.
    pub fn on_sample(&mut self, sample: SampleRef<'_>) {
        match sample.topic() {
            Topic::PoseLive => {
                if let Some(p) = POSE_LIVE.get(sample) {
                    self.on_pose(p);
                }
            }
            Topic::LidarScan => {
                if let Some(scan) = LIDAR_SCAN.get(sample) {
                    self.data_now_ns = self.data_now_ns.max(scan.stamp_ns);
                    if self.channels.scan.has_sinks() {
                        convert::bin_scan(&mut self.scan_msg, scan, self.config.channels.scan_bins);
                        let meta = self.meta();
                        Self::send(&mut self.buf, &self.channels.scan, &self.scan_msg, meta, None);
                        self.sent.scan += 1;
                    }
                }
            }
            Topic::PoseCorrected => {
                if let Some(c) = POSE_CORRECTED.get(sample) {
                    self.on_corrected(c);
                }
            }
            Topic::Points => {
                if let Some(c) = POINTS.get(sample)
                    && self.channels.points.has_sinks()
                {
                    self.cloud.timestamp = Some(convert::timestamp(c.header.last_stamp_ns));
                    convert::encode_point_cloud(&mut self.buf, &self.cloud, c.elements);
                    self.channels.points.log_with_meta(&self.buf, self.meta());
                    self.sent.points += 1;
                }
            }
            Topic::Map => {
                if let Some(c) = MAP.get(sample) {
                    if let Some(edge) = c.header.voxel_m() {
                        let configured = self.map.voxel_m();
                        if self.map.set_voxel_m(edge) {
                            tracing::info!(
                                voxel_m = edge,
                                configured,
                                "/map: filing voxels by the mapper's voxel edge"
                            );
                        }
                    }
                    self.map.update(c.elements);
                    if self.channels.map.has_sinks() {
                        self.cloud.timestamp = Some(convert::timestamp(c.header.last_stamp_ns));
                        convert::encode_point_cloud(&mut self.buf, &self.cloud, c.elements);
                        self.channels.map.log_with_meta(&self.buf, self.meta());
                        self.sent.map_updates += 1;
                    }
                }
            }
            Topic::Motion => {
                if let Some(e) = MOTION.get(sample)
                    && self.channels.motion.has_sinks()
                {
                    let log = convert::motion_log(e);
                    let meta = self.meta();
                    Self::send(&mut self.buf, &self.channels.motion, &log, meta, None);
                    self.sent.motion += 1;
                }
            }
            Topic::ImuHealth => self.sources[0] = IMU_HEALTH.get(sample).copied(),
            Topic::LidarHealth => self.sources[1] = LIDAR_HEALTH.get(sample).copied(),
            Topic::RangeHealth => self.sources[2] = RANGE_HEALTH.get(sample).copied(),
            Topic::MavlinkHealth => self.autopilot = MAVLINK_HEALTH.get(sample).copied(),
            Topic::BridgeHealth => self.bridge = BRIDGE_HEALTH.get(sample).copied(),
            Topic::EstimatorHealth => self.consumers[0] = ESTIMATOR_HEALTH.get(sample).copied(),
            Topic::MapperHealth => self.consumers[1] = MAPPER_HEALTH.get(sample).copied(),
            Topic::RecorderHealth => self.consumers[2] = RECORDER_HEALTH.get(sample).copied(),
            Topic::ImuRaw => {
                if let Some(s) = IMU_RAW.get(sample)
                    && self.channels.imu.has_sinks()
                {
                    let now = clock::monotonic_ns();
                    if now >= self.imu_due_ns {
                        self.imu_due_ns = now + period_ns(self.config.channels.imu_hz);
                        let meta = self.meta();
                        Self::send_json(&mut self.buf, &self.channels.imu, &convert::imu_json(s), meta);
                        self.sent.imu += 1;
                    }
                }
            }
            Topic::RangeDown => {
                if let Some(r) = RANGE_DOWN.get(sample)
                    && self.channels.range.has_sinks()
                {
                    let meta = self.meta();
                    Self::send_json(&mut self.buf, &self.channels.range, &convert::range_json(r), meta);
                    self.sent.range += 1;
                }
            }
        }
    }

    fn on_pose(&mut self, pose: &Pose) {
        self.latest_pose = Some(*pose);
        self.data_now_ns = self.data_now_ns.max(pose.stamp_ns);
        let tf = self.channels.tf.has_sinks();
        let live = self.channels.pose.has_sinks();
        if !(tf || live) {
            return;
        }
        let now = clock::monotonic_ns();
        let meta = self.meta();
        if tf && now >= self.tf_due_ns {
            self.tf_due_ns = now + period_ns(self.config.channels.tf_hz);
            let stamp = Some(convert::timestamp(pose.stamp_ns));
            convert::set_world_from_body(&mut self.tf.transforms[0], pose);
            self.tf.transforms[1].timestamp = stamp;
            Self::send(&mut self.buf, &self.channels.tf, &self.tf, meta, None);
            self.sent.tf += 1;
        }
        if live && now >= self.pose_due_ns {
            self.pose_due_ns = now + period_ns(self.config.channels.pose_hz);
            convert::set_pose_in_frame(&mut self.pose_msg, pose);
            Self::send(&mut self.buf, &self.channels.pose, &self.pose_msg, meta, None);
            self.sent.pose += 1;
        }
    }

    /// Appends a corrected chunk to the path, thinned to `path_spacing_m`; a chunk that
    /// starts at or before the path's end replaces the path from there (a later correction
    /// of the same stretch).
    fn on_corrected(&mut self, chunk: ChunkRef<'_, PoseChunkHeader, Pose>) {
        let Some(first) = chunk.elements.first() else { return };
        let keep = self.path_stamps.partition_point(|&s| s < first.stamp_ns);
        self.path_stamps.truncate(keep);
        self.path.poses.truncate(keep);
        let spacing2 = self.config.channels.path_spacing_m.powi(2);
        for p in chunk.elements {
            let far = self.path.poses.last().and_then(|last| last.position.as_ref()).is_none_or(|last| {
                let d = [p.position_m[0] - last.x, p.position_m[1] - last.y, p.position_m[2] - last.z];
                d[0] * d[0] + d[1] * d[1] + d[2] * d[2] >= spacing2
            });
            if far {
                self.path.poses.push(convert::body_pose(p));
                self.path_stamps.push(p.stamp_ns);
            }
        }
        if self.path.poses.len() > self.config.channels.path_max_poses {
            let mut i = 0;
            self.path.poses.retain(|_| {
                i += 1;
                i % 2 == 1
            });
            let mut i = 0;
            self.path_stamps.retain(|_| {
                i += 1;
                i % 2 == 1
            });
        }
        if let Some(&last) = self.path_stamps.last() {
            self.path.timestamp = Some(convert::timestamp(last));
        }
        // The whole path once the correction is complete.
        if chunk.header.chunk_index + 1 >= chunk.header.chunk_count {
            self.path_dirty = true;
        }
    }

    /// The remote vehicle shown, `None` for this prefix's own pipeline.
    pub fn vehicle(&self) -> Option<&str> {
        self.vehicle.as_deref()
    }

    /// After the samples of a wake-up: the path if it changed, and the catch-ups of new
    /// subscribers to this view's channels (taken out of `catch_up`; others' are left).
    pub fn flush(&mut self, catch_up: &mut Vec<(ChannelId, SinkId)>) {
        if self.path_dirty {
            self.path_dirty = false;
            if self.channels.path.has_sinks() {
                let meta = self.meta();
                Self::send(&mut self.buf, &self.channels.path, &self.path, meta, None);
                self.sent.path += 1;
            }
        }
        if catch_up.is_empty() {
            return;
        }
        let meta = self.meta();
        let mut mine = Vec::new();
        catch_up.retain(|&(channel, sink)| {
            let owned = self.channels.owns(channel);
            if owned {
                mine.push((channel, sink));
            }
            !owned
        });
        for (channel, sink) in mine {
            if channel == self.channels.map.id() {
                self.cloud.timestamp = Some(convert::timestamp(self.data_now_ns));
                let chunk = self.config.channels.map_chunk_points;
                for points in self.map.points().chunks(chunk) {
                    convert::encode_point_cloud(&mut self.buf, &self.cloud, points);
                    self.channels.map.log_with_meta_to_sink(&self.buf, meta, Some(sink));
                }
                self.sent.map_catch_ups += 1;
                tracing::info!(
                    voxels = self.map.len(),
                    channel = self.channels.map.topic(),
                    "sent the whole map to a new subscriber"
                );
            } else if channel == self.channels.path.id() && !self.path.poses.is_empty() {
                Self::send(&mut self.buf, &self.channels.path, &self.path, meta, Some(sink));
                self.sent.path += 1;
            }
        }
    }

    /// Once a second: `/health` of this view's pipeline, with the server's `clients` and
    /// their queues' `drops` (every view's report carries the same).
    pub fn report(
        &mut self,
        clients: usize,
        drops: &[ClientDrops],
        subscribers: &[Box<dyn kestrel_runtime::AnySubscriber>],
    ) {
        let dropped: u64 = drops.iter().map(|c| c.dropped).sum();
        let now = clock::monotonic_ns();
        for s in subscribers {
            let received = s.gap_stats().received;
            let r = &mut self.rates[s.topic().index()];
            if r.at_ns > 0 && now > r.at_ns {
                r.rate_hz = received.saturating_sub(r.received) as f64 / ((now - r.at_ns) as f64 * 1e-9);
            }
            r.received = received;
            r.at_ns = now;
        }
        if !self.channels.health.has_sinks() {
            return;
        }
        let mut topics = serde_json::Map::new();
        for s in subscribers {
            let t = s.topic();
            let g = s.gap_stats();
            topics.insert(
                t.path().replace('/', "_"),
                serde_json::json!({
                    "topic": t.path(),
                    "rate_hz": (self.rates[t.index()].rate_hz * 10.0).round() / 10.0,
                    "received": g.received,
                    "missed": g.missed,
                    "gaps": g.gaps,
                }),
            );
        }
        let mut sources = serde_json::Map::new();
        for (name, h) in ["imu", "lidar", "range"].iter().zip(&self.sources) {
            if let Some(h) = h {
                sources.insert(
                    name.to_string(),
                    serde_json::json!({
                        "source": h.source_name(),
                        "state": h.health_state().map_or("unknown", HealthState::name),
                        "frames_ok": h.frames_ok,
                        "checksum_errors": h.checksum_errors,
                        "resyncs": h.resyncs,
                        "reconnects": h.reconnects,
                        "dropped": h.dropped,
                    }),
                );
            }
        }
        if let Some(l) = &self.autopilot {
            sources.insert(
                "mavlink".to_string(),
                serde_json::json!({
                    "link": l.link_name(),
                    "state": l.health_state().map_or("unknown", HealthState::name),
                    "sent": l.sent,
                    "odometry_sent": l.odometry_sent,
                    "dropped": l.dropped,
                    "write_errors": l.write_errors,
                    "checksum_errors": l.checksum_errors,
                    "autopilot_losses": l.autopilot_losses,
                    "poses_refused": l.poses_refused,
                    "quality": l.quality,
                    "reset_counter": l.reset_counter,
                }),
            );
        }
        if let Some(b) = &self.bridge {
            // The bridge's meaning of the fields of `Health` (its crate documents them).
            sources.insert(
                "bridge".to_string(),
                serde_json::json!({
                    "source": b.source_name(),
                    "state": b.health_state().map_or("unknown", HealthState::name),
                    "carried": b.frames_ok,
                    "refused": b.checksum_errors,
                    "lost_in_transit": b.resyncs,
                    "reconnects": b.reconnects,
                    "dropped": b.dropped,
                }),
            );
        }
        let [estimator, mapper, recorder] = &self.consumers;
        for (name, h) in [("estimator", estimator), ("mapper", mapper)] {
            if let Some(h) = h {
                // The fields as kestrel_runtime::health documents them.
                sources.insert(
                    name.to_string(),
                    serde_json::json!({
                        "state": h.health_state().map_or("unknown", HealthState::name),
                        "taken": h.frames_ok,
                        "refused": h.checksum_errors,
                        "time_gaps": h.resyncs,
                        "restarts": h.reconnects,
                        "lost": h.dropped,
                    }),
                );
            }
        }
        if let Some(r) = recorder {
            // The recorder's meaning of the fields (kestrel-recorder's `counts`).
            sources.insert(
                "recorder".to_string(),
                serde_json::json!({
                    "state": r.health_state().map_or("unknown", HealthState::name),
                    "received": r.frames_ok,
                    "write_errors": r.checksum_errors,
                    "restarts": r.reconnects,
                    "lost": r.dropped,
                }),
            );
        }
        let per_client: Vec<serde_json::Value> = drops
            .iter()
            .map(|c| serde_json::json!({"id": c.id, "dropped": c.dropped, "queued": c.queued, "connected": !c.gone}))
            .collect();
        let report = serde_json::json!({
            "stamp_ns": now,
            "vehicle": self.vehicle,
            "topics": topics,
            "sources": sources,
            "viewer": {
                "clients": clients,
                "dropped": dropped,
                "per_client": per_client,
                "map_voxels": self.map.len(),
                "map_voxel_m": self.map.voxel_m(),
                "map_evicted": self.map.evicted(),
            },
        });
        let meta = self.meta();
        if Self::send_json(&mut self.buf, &self.channels.health, &report, meta) {
            self.sent.health += 1;
        }
    }

    /// The mapper's map from before the viewer started: fills the cells no update filled.
    pub fn fill_map(&mut self, voxels: &[WorldPoint]) {
        let added = self.map.fill(voxels);
        tracing::info!(added, voxels = self.map.len(), "took the map the mapper had before the viewer started");
    }

    /// Voxels in the map copy.
    pub fn map_voxels(&self) -> usize {
        self.map.len()
    }
}
