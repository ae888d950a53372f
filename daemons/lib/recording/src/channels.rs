//! Which channels a recording has, and what they are called.
//!
//! Every kestrel topic can have two channels: the lossless one (`/kestrel/imu/raw`,
//! [`crate::lossless`]) that replay and `kestrel process` read, and a ROS 2 one (`/imu/raw`,
//! [`crate::ros2`]) for tools that do not know kestrel. Motion events and health reports
//! have no standard ROS 2 type and are recorded losslessly only.

use std::collections::{BTreeMap, BTreeSet};

use kestrel_types::Topic;

use crate::ros2::RosType;

/// Channel metadata key holding the kestrel topic path (`imu/raw`) of a lossless channel.
pub const META_TOPIC: &str = "kestrel.topic";
/// Channel metadata key holding the service prefix the samples were recorded under.
pub const META_PREFIX: &str = "kestrel.prefix";
/// Channel metadata key holding the payload (slice element) type name.
pub const META_PAYLOAD: &str = "kestrel.payload";
/// Channel metadata key holding the chunk header type name (chunk topics only).
pub const META_HEADER: &str = "kestrel.header";

/// The MCAP topic of `topic`'s lossless channel: `/kestrel/imu/raw`.
pub fn lossless_channel(topic: Topic) -> String {
    format!("/kestrel/{}", topic.path())
}

/// The MCAP topic of `topic`'s ROS 2 channel: `/imu/raw`.
pub fn ros2_channel(topic: Topic) -> String {
    format!("/{}", topic.path())
}

/// The ROS 2 type `topic` is mirrored as, if it has one (by its payload type, see
/// [`crate::ros2`]).
pub fn ros2_type(topic: Topic) -> Option<RosType> {
    crate::ros2::mirror_type(topic)
}

/// The metadata of `topic`'s lossless channel.
pub fn lossless_metadata(topic: Topic, prefix: &str) -> BTreeMap<String, String> {
    let mut meta = BTreeMap::new();
    meta.insert(META_TOPIC.to_string(), topic.path().to_string());
    meta.insert(META_PREFIX.to_string(), prefix.to_string());
    meta.insert(META_PAYLOAD.to_string(), topic.payload_type_name().to_string());
    if let Some(h) = topic.header_type_name() {
        meta.insert(META_HEADER.to_string(), h.to_string());
    }
    meta
}

/// Which channels a writer writes: lossless and ROS 2 ones, per topic.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelSelection {
    /// Topics written to their lossless channel.
    pub lossless: BTreeSet<Topic>,
    /// Topics also written as ROS 2 messages (topics without a ROS 2 type are ignored).
    pub ros2: BTreeSet<Topic>,
}

impl Default for ChannelSelection {
    /// Everything: every topic losslessly, and as ROS 2 where it has a type.
    fn default() -> Self {
        Self::all()
    }
}

impl ChannelSelection {
    /// Every topic losslessly, and as ROS 2 where it has a type.
    pub fn all() -> Self {
        Self { lossless: Topic::ALL.into_iter().collect(), ros2: Topic::ALL.into_iter().collect() }
    }

    /// Lossless channels only: the smallest file that still replays exactly.
    pub fn lossless_only() -> Self {
        Self { lossless: Topic::ALL.into_iter().collect(), ros2: BTreeSet::new() }
    }

    /// True when anything of `topic` is written.
    pub fn records(&self, topic: Topic) -> bool {
        self.lossless.contains(&topic) || (self.ros2.contains(&topic) && ros2_type(topic).is_some())
    }

    /// The topics anything is written for.
    pub fn topics(&self) -> Vec<Topic> {
        Topic::ALL.into_iter().filter(|&t| self.records(t)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_distinct_per_kind() {
        assert_eq!(lossless_channel(Topic::ImuRaw), "/kestrel/imu/raw");
        assert_eq!(ros2_channel(Topic::ImuRaw), "/imu/raw");
        let mut all = BTreeSet::new();
        for t in Topic::ALL {
            assert!(all.insert(lossless_channel(t)));
            assert!(all.insert(ros2_channel(t)));
        }
    }

    #[test]
    fn ros2_mirrors_follow_the_payload_types() {
        use RosType::*;
        let mirrors = Topic::ALL.map(ros2_type);
        let expected = [
            Some(Imu),
            Some(PointCloud2),
            Some(PoseStamped),
            Some(PoseStamped),
            None,
            Some(PointCloud2),
            Some(PointCloud2),
            None,
            None,
            None,
            None,
            None,
            None,
            None,
            Some(Range),
            None,
        ];
        assert_eq!(mirrors, expected);
    }

    #[test]
    fn health_is_lossless_only() {
        let mut sel = ChannelSelection::all();
        sel.lossless.clear();
        assert!(!sel.records(Topic::ImuHealth));
        assert!(sel.records(Topic::ImuRaw));
        assert_eq!(sel.topics().len(), 7, "the topics with a ROS 2 mirror");
    }
}
