//! [`Rosbag2Writer`]: ROS 2 CDR messages into a rosbag2 directory, the shape `ros2 bag` and
//! the Python `rosbags` package open: `DIR/metadata.yaml` plus one MCAP file
//! `DIR/<DIR name>_0.mcap` with profile `ros2`, message encoding `cdr` and schema encoding
//! `ros2msg`, which a kestrel recording cannot have (its lossless channels are not ROS 2).
//!
//! The metadata is rosbag2's version 5 (what ROS 2 Humble writes): newer rosbag2 releases
//! and `rosbags` read it, Humble would not read a newer one. Each topic offers one QoS
//! profile, reliable and volatile, keep last 10, durations unset ("default"), in the
//! YAML-in-a-string form of versions 4 to 8, in `metadata.yaml` and in the channel's
//! `offered_qos_profiles` metadata as rosbag2's MCAP plugin writes it.
//!
//! Times are what the caller gives: `kestrel export` passes the recording's log times
//! (`CLOCK_MONOTONIC`, or the bag's stamps for an imported bag), so `starting_time` is not
//! necessarily since the epoch.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;

use crate::ros2::{self, RosType};

/// The metadata version written (ROS 2 Humble's).
pub const METADATA_VERSION: u32 = 5;

/// The QoS profile every topic offers, as rosbag2 serialises it (integer enums: history 1
/// keep last, reliability 1 reliable, durability 2 volatile, liveliness 1 automatic).
pub const OFFERED_QOS_PROFILES: &str = "- history: 1\n  depth: 10\n  reliability: 1\n  durability: 2\n  \
deadline:\n    sec: 0\n    nsec: 0\n  lifespan:\n    sec: 0\n    nsec: 0\n  liveliness: 1\n  \
liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n  avoid_ros_namespace_conventions: false";

/// What went wrong while writing a rosbag2; each variant names the path.
#[derive(Debug, thiserror::Error)]
pub enum Rosbag2Error {
    /// The directory exists already: a bag is never overwritten.
    #[error("{} exists already: refusing to overwrite it (remove it or choose another directory)", path.display())]
    Exists {
        /// The directory.
        path: PathBuf,
    },
    /// The directory has no name to name the MCAP file after (`..`, `/`).
    #[error("{} has no directory name to name the bag's MCAP file after", path.display())]
    NoName {
        /// The directory.
        path: PathBuf,
    },
    /// Creating or writing a file failed.
    #[error("writing {}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// Writing the MCAP file failed.
    #[error("writing {}: {source}", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: mcap::McapError,
    },
}

/// One topic of a bag and how many messages it got.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagTopic {
    /// The ROS 2 topic name (`/imu/raw`).
    pub name: String,
    /// Its message type.
    pub ros_type: RosType,
    /// Messages written.
    pub messages: u64,
}

/// What a finished bag holds, as its `metadata.yaml` says.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagSummary {
    /// The bag directory.
    pub dir: PathBuf,
    /// The MCAP file in it.
    pub mcap: PathBuf,
    /// Topics in the order they were added.
    pub topics: Vec<BagTopic>,
    /// Earliest message time, ns (0 for an empty bag).
    pub start_ns: u64,
    /// Latest minus earliest message time, ns.
    pub duration_ns: u64,
    /// Size of the MCAP file, bytes.
    pub mcap_bytes: u64,
}

impl BagSummary {
    /// Messages of every topic.
    pub fn messages(&self) -> u64 {
        self.topics.iter().map(|t| t.messages).sum()
    }
}

/// A topic of a [`Rosbag2Writer`], from [`Rosbag2Writer::add_topic`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicId(usize);

/// Writes a rosbag2 directory (see the module doc); [`finish`](Self::finish) writes the
/// MCAP summary and `metadata.yaml`, without it the directory is not a bag.
pub struct Rosbag2Writer {
    mcap: mcap::Writer<BufWriter<File>>,
    dir: PathBuf,
    file: PathBuf,
    topics: Vec<(BagTopic, u16)>,
    first_ns: Option<u64>,
    last_ns: u64,
}

impl Rosbag2Writer {
    /// Creates `dir` (which must not exist; its parent is created if missing) and its MCAP
    /// file.
    pub fn create(dir: impl AsRef<Path>) -> Result<Self, Rosbag2Error> {
        let dir = dir.as_ref().to_path_buf();
        let name =
            dir.file_name().and_then(|n| n.to_str()).ok_or_else(|| Rosbag2Error::NoName { path: dir.clone() })?;
        let file = dir.join(format!("{name}_0.mcap"));
        if let Some(parent) = dir.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent)
                .map_err(|source| Rosbag2Error::Io { path: parent.to_path_buf(), source })?;
        }
        match std::fs::create_dir(&dir) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => return Err(Rosbag2Error::Exists { path: dir }),
            Err(source) => return Err(Rosbag2Error::Io { path: dir, source }),
        }
        let out = File::create_new(&file).map_err(|source| Rosbag2Error::Io { path: file.clone(), source })?;
        let mcap = mcap::WriteOptions::new()
            .profile("ros2")
            .compression(Some(mcap::Compression::Zstd))
            .library(format!("kestrel-export/{} ({})", env!("CARGO_PKG_VERSION"), mcap::LIBRARY_IDENTIFIER))
            .create(BufWriter::new(out))
            .map_err(|source| Rosbag2Error::Mcap { path: file.clone(), source })?;
        Ok(Self { mcap, dir, file, topics: Vec::new(), first_ns: None, last_ns: 0 })
    }

    fn mcap_err(&self) -> impl Fn(mcap::McapError) -> Rosbag2Error + '_ {
        |source| Rosbag2Error::Mcap { path: self.file.clone(), source }
    }

    /// Adds the topic `name` of `ros_type` (schema and channel).
    pub fn add_topic(&mut self, name: &str, ros_type: RosType) -> Result<TopicId, Rosbag2Error> {
        let r = self.mcap.add_schema(ros_type.name(), ros2::SCHEMA_ENCODING, ros_type.schema().as_bytes());
        let schema = r.map_err(self.mcap_err())?;
        let meta = BTreeMap::from([("offered_qos_profiles".to_string(), OFFERED_QOS_PROFILES.to_string())]);
        let r = self.mcap.add_channel(schema, name, ros2::MESSAGE_ENCODING, &meta);
        let channel = r.map_err(self.mcap_err())?;
        self.topics.push((BagTopic { name: name.to_string(), ros_type, messages: 0 }, channel));
        Ok(TopicId(self.topics.len() - 1))
    }

    /// Writes one CDR message of `topic`, received at `log_time_ns` and published at
    /// `publish_time_ns`.
    pub fn write(
        &mut self,
        topic: TopicId,
        sequence: u32,
        log_time_ns: u64,
        publish_time_ns: u64,
        cdr: &[u8],
    ) -> Result<(), Rosbag2Error> {
        let (entry, channel_id) = &mut self.topics[topic.0];
        let header =
            MessageHeader { channel_id: *channel_id, sequence, log_time: log_time_ns, publish_time: publish_time_ns };
        entry.messages += 1;
        self.first_ns = Some(self.first_ns.map_or(log_time_ns, |t| t.min(log_time_ns)));
        self.last_ns = self.last_ns.max(log_time_ns);
        let r = self.mcap.write_to_known_channel(&header, cdr);
        r.map_err(self.mcap_err())
    }

    /// Finishes the MCAP file and writes `metadata.yaml`.
    pub fn finish(mut self) -> Result<BagSummary, Rosbag2Error> {
        let r = self.mcap.finish();
        r.map_err(self.mcap_err())?;
        let start_ns = self.first_ns.unwrap_or(0);
        let summary = BagSummary {
            mcap_bytes: std::fs::metadata(&self.file).map(|m| m.len()).unwrap_or(0),
            dir: self.dir.clone(),
            mcap: self.file.clone(),
            topics: self.topics.iter().map(|(t, _)| t.clone()).collect(),
            start_ns,
            duration_ns: self.last_ns.saturating_sub(start_ns),
        };
        let yaml = metadata_yaml(&summary);
        let path = self.dir.join("metadata.yaml");
        std::fs::write(&path, yaml).map_err(|source| Rosbag2Error::Io { path, source })?;
        Ok(summary)
    }
}

/// `s` as a YAML double-quoted scalar (JSON's escapes are YAML's).
fn quoted(s: &str) -> String {
    serde_json::Value::String(s.to_string()).to_string()
}

/// The `metadata.yaml` of `bag`, rosbag2 version [`METADATA_VERSION`].
pub fn metadata_yaml(bag: &BagSummary) -> String {
    let file = bag.mcap.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let (start, duration, count) = (bag.start_ns, bag.duration_ns, bag.messages());
    let mut y = String::new();
    let mut line = |text: &str| {
        y.push_str(text);
        y.push('\n');
    };
    line("rosbag2_bagfile_information:");
    line(&format!("  version: {METADATA_VERSION}"));
    line("  storage_identifier: mcap");
    line(&format!("  duration:\n    nanoseconds: {duration}"));
    line(&format!("  starting_time:\n    nanoseconds_since_epoch: {start}"));
    line(&format!("  message_count: {count}"));
    line(if bag.topics.is_empty() { "  topics_with_message_count: []" } else { "  topics_with_message_count:" });
    for t in &bag.topics {
        line("    - topic_metadata:");
        line(&format!("        name: {}", quoted(&t.name)));
        line(&format!("        type: {}", t.ros_type.name()));
        line(&format!("        serialization_format: {}", ros2::MESSAGE_ENCODING));
        line(&format!("        offered_qos_profiles: {}", quoted(OFFERED_QOS_PROFILES)));
        line(&format!("      message_count: {}", t.messages));
    }
    line("  compression_format: \"\"");
    line("  compression_mode: \"\"");
    line(&format!("  relative_file_paths:\n    - {}", quoted(&file)));
    line("  files:");
    line(&format!("    - path: {}", quoted(&file)));
    line(&format!("      starting_time:\n        nanoseconds_since_epoch: {start}"));
    line(&format!("      duration:\n        nanoseconds: {duration}"));
    line(&format!("      message_count: {count}"));
    y
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bag_is_never_written_over_an_existing_directory() {
        let dir = tempfile::tempdir().expect("scratch dir");
        match Rosbag2Writer::create(dir.path()) {
            Err(Rosbag2Error::Exists { .. }) => {}
            Err(e) => panic!("wrong error: {e}"),
            Ok(_) => panic!("wrote over an existing directory"),
        }
    }

    #[test]
    fn metadata_names_the_file_topics_and_counts() {
        let scratch = tempfile::tempdir().expect("scratch dir");
        let dir = scratch.path().join("run");
        let mut bag = Rosbag2Writer::create(&dir).expect("creates");
        let imu = bag.add_topic("/imu/raw", RosType::Imu).expect("topic");
        bag.write(imu, 0, 2_000, 2_000, &[0, 1, 0, 0]).expect("writes");
        bag.write(imu, 1, 5_000, 5_000, &[0, 1, 0, 0]).expect("writes");
        let summary = bag.finish().expect("finishes");
        let yaml = std::fs::read_to_string(dir.join("metadata.yaml")).expect("metadata.yaml");
        assert!(dir.join("run_0.mcap").is_file());
        assert!(yaml.contains("  version: 5\n  storage_identifier: mcap\n"), "{yaml}");
        assert!(yaml.contains("  duration:\n    nanoseconds: 3000\n"), "{yaml}");
        assert!(yaml.contains("        name: \"/imu/raw\"\n        type: sensor_msgs/msg/Imu\n"), "{yaml}");
        assert!(yaml.contains("      message_count: 2\n  compression_format"), "{yaml}");
        assert!(yaml.contains("  relative_file_paths:\n    - \"run_0.mcap\"\n"), "{yaml}");
        assert_eq!(summary.messages(), 2);
    }
}
