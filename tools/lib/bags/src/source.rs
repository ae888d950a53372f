//! One pass over a bag of either ROS version: every message of a type kestrel reads is
//! decoded and kept by topic; then the IMU and scan topics are chosen.

use std::path::Path;

use crate::BagError;
use crate::msg::{self, Msg, MsgType};

/// How a message's bytes are serialized.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// ROS 1 serialization.
    Ros1,
    /// ROS 2 CDR with its encapsulation header.
    Cdr,
}

/// One message as the container holds it.
pub struct Raw<'a> {
    /// The topic.
    pub topic: &'a str,
    /// The type's name in the container (`sensor_msgs/Imu`, `sensor_msgs/msg/Imu`).
    pub type_name: &'a str,
    /// When the recorder received it (ROS 1 record time, MCAP log time), ns.
    pub receive_ns: u64,
    /// The serialized message.
    pub data: &'a [u8],
    /// Its serialization.
    pub encoding: Encoding,
}

/// A topic of a type kestrel reads.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicInfo {
    /// The topic's name as the bag spells it.
    pub name: String,
    /// The type as the bag names it.
    pub type_name: String,
    /// Messages on it.
    pub messages: u64,
}

impl std::fmt::Display for TopicInfo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} ({}, {} messages)", self.name, self.type_name, self.messages)
    }
}

/// A topic's decoded messages with their receive times.
pub struct Decoded {
    /// The topic.
    pub info: TopicInfo,
    /// Its type.
    pub ty: MsgType,
    /// `(receive_ns, message)`, in the container's order.
    pub messages: Vec<(u64, Msg)>,
    /// The first message that did not decode: its index on the topic and why (the topic
    /// is only an error when it is chosen).
    pub error: Option<(u64, String)>,
}

/// Decodes every message of a type kestrel reads, by topic, in order of first appearance.
pub fn collect(visit: impl FnOnce(&mut dyn FnMut(Raw<'_>)) -> Result<(), BagError>) -> Result<Vec<Decoded>, BagError> {
    let mut topics: Vec<Decoded> = Vec::new();
    visit(&mut |raw: Raw<'_>| {
        let Some(ty) = MsgType::from_name(raw.type_name) else { return };
        let at = match topics.iter().position(|t| t.info.name == raw.topic && t.ty == ty) {
            Some(i) => i,
            None => {
                topics.push(Decoded {
                    info: TopicInfo { name: raw.topic.to_string(), type_name: raw.type_name.to_string(), messages: 0 },
                    ty,
                    messages: Vec::new(),
                    error: None,
                });
                topics.len() - 1
            }
        };
        let t = &mut topics[at];
        let index = t.info.messages;
        t.info.messages += 1;
        if t.error.is_some() {
            return;
        }
        let decoded = match raw.encoding {
            Encoding::Ros1 => msg::decode_ros1(ty, raw.data),
            Encoding::Cdr => msg::decode_cdr(ty, raw.data),
        };
        match decoded {
            Ok(m) => t.messages.push((raw.receive_ns, m)),
            Err(e) => t.error = Some((index, e)),
        }
    })?;
    Ok(topics)
}

/// The same topic name with or without its leading `/` (rosbag2 files spell both).
pub fn same_topic(a: &str, b: &str) -> bool {
    a.trim_start_matches('/') == b.trim_start_matches('/')
}

/// The one topic of `kind` (by `want`), or the one named `chosen`; an error lists the
/// candidates and names `flag`. A cloud topic ([`MsgType::PointCloud2`]) is chosen without
/// its name only when its messages are 2D scans (its decoding met no error); named, it is
/// taken, and the caller reports why it is not a scan.
pub fn choose<'t>(
    path: &Path,
    topics: &'t [Decoded],
    want: impl Fn(MsgType) -> bool,
    chosen: Option<&str>,
    kind: &str,
    flag: &str,
) -> Result<Option<&'t Decoded>, BagError> {
    let candidates: Vec<&Decoded> = topics.iter().filter(|t| want(t.ty)).collect();
    let usable: Vec<&Decoded> = candidates
        .iter()
        .copied()
        .filter(|t| t.ty != MsgType::PointCloud2 || (t.error.is_none() && !t.messages.is_empty()))
        .collect();
    let list = |of: &[&Decoded]| {
        if of.is_empty() {
            "none".to_string()
        } else {
            of.iter().map(|t| t.info.to_string()).collect::<Vec<_>>().join(", ")
        }
    };
    let err = |reason: String| BagError::Topics { path: path.to_path_buf(), reason };
    match chosen {
        Some(name) => match candidates.iter().find(|t| same_topic(&t.info.name, name)) {
            Some(t) => Ok(Some(t)),
            None => Err(err(format!(
                "{flag} {name}: no {kind} topic of that name; the {kind} topics are: {}",
                list(&candidates)
            ))),
        },
        None => match usable.as_slice() {
            [] => Ok(None),
            [one] => Ok(Some(one)),
            _ => Err(err(format!("several {kind} topics: {}; choose one with {flag} TOPIC", list(&usable)))),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud_topic(name: &str, error: Option<&str>) -> Decoded {
        Decoded {
            info: TopicInfo { name: name.into(), type_name: "sensor_msgs/msg/PointCloud2".into(), messages: 1 },
            ty: MsgType::PointCloud2,
            messages: Vec::new(),
            error: error.map(|e| (0, e.to_string())),
        }
    }

    #[test]
    fn a_cloud_topic_that_is_not_a_scan_is_chosen_only_when_named() {
        let mut scans = cloud_topic("/lidar/scan", None);
        let header = msg::Header { stamp_ns: Some(1), frame_id: "lidar".into() };
        let scan = msg::ScanMsg::per_beam(header, vec![1.0], vec![], vec![0.5], vec![]);
        scans.messages.push((1, Msg::Scan(scan)));
        let topics = [scans, cloud_topic("/points", Some("a cloud in the fixed frame world …"))];
        let path = Path::new("bag");
        let chosen = |name: Option<&str>| choose(path, &topics, MsgType::is_scan, name, "scan", "--scan-topic");
        assert_eq!(chosen(None).expect("one scan topic").map(|t| t.info.name.as_str()), Some("/lidar/scan"));
        let named = chosen(Some("points")).expect("named").expect("found");
        assert!(named.error.is_some(), "taken, for the caller to say why it is not a scan");
        let none = [cloud_topic("/velodyne_points", Some("3D"))];
        assert!(choose(path, &none, MsgType::is_scan, None, "scan", "--scan-topic").expect("no error").is_none());
    }
}
