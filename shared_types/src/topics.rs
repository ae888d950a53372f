//! The services of kestrel and the one function that names them.

/// Service-name prefix when none is configured.
pub const DEFAULT_PREFIX: &str = "kestrel";

/// How a topic's samples are shaped on the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TopicKind {
    /// One fixed-size payload per sample.
    Sample,
    /// A user header plus a variable-length slice of elements per sample.
    Chunk,
}

/// Every publish-subscribe service kestrel offers. Each is paired with an event service of
/// the same name that is notified after every publish.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    /// Raw IMU samples: [`crate::ImuSample`].
    ImuRaw,
    /// Raw LiDAR revolutions: [`crate::LidarScan`].
    LidarScan,
    /// Live pose, one per IMU sample: [`crate::Pose`].
    PoseLive,
    /// Corrected trajectory after each standstill: [`crate::PoseChunkHeader`] + `[Pose]`.
    PoseCorrected,
    /// Standstill events: [`crate::MotionEvent`].
    Motion,
    /// World-frame points of corrected scans: [`crate::PointChunkHeader`] + `[WorldPoint]`.
    Points,
    /// Voxel-map updates: [`crate::PointChunkHeader`] + `[WorldPoint]`.
    Map,
    /// Status of the IMU source: [`crate::Health`].
    ImuHealth,
    /// Status of the LiDAR source: [`crate::Health`].
    LidarHealth,
}

impl Topic {
    /// All topics, in a stable order.
    pub const ALL: [Topic; 9] = [
        Topic::ImuRaw,
        Topic::LidarScan,
        Topic::PoseLive,
        Topic::PoseCorrected,
        Topic::Motion,
        Topic::Points,
        Topic::Map,
        Topic::ImuHealth,
        Topic::LidarHealth,
    ];

    /// The part of the service name after the prefix, e.g. `imu/raw`.
    pub fn path(self) -> &'static str {
        match self {
            Topic::ImuRaw => "imu/raw",
            Topic::LidarScan => "lidar/scan",
            Topic::PoseLive => "pose/live",
            Topic::PoseCorrected => "pose/corrected",
            Topic::Motion => "motion",
            Topic::Points => "points",
            Topic::Map => "map",
            Topic::ImuHealth => "imu/health",
            Topic::LidarHealth => "lidar/health",
        }
    }

    /// The topic whose path is `path` (`imu/raw`), or whose full service name under
    /// `prefix` is `path` (`kestrel/imu/raw`).
    pub fn from_name(prefix: &str, path: &str) -> Option<Topic> {
        let rel = path.strip_prefix(prefix).and_then(|rest| rest.strip_prefix('/')).unwrap_or(path);
        Topic::ALL.into_iter().find(|t| t.path() == rel)
    }

    /// Whether samples are fixed-size or header plus slice.
    pub fn kind(self) -> TopicKind {
        match self {
            Topic::PoseCorrected | Topic::Points | Topic::Map => TopicKind::Chunk,
            _ => TopicKind::Sample,
        }
    }

    /// The iceoryx2 type name of the payload (of the slice element for chunk topics).
    pub fn payload_type_name(self) -> &'static str {
        match self {
            Topic::ImuRaw => "kestrel.ImuSample.v1",
            Topic::LidarScan => "kestrel.LidarScan.v1",
            Topic::PoseLive | Topic::PoseCorrected => "kestrel.Pose.v1",
            Topic::Motion => "kestrel.MotionEvent.v1",
            Topic::Points | Topic::Map => "kestrel.WorldPoint.v1",
            Topic::ImuHealth | Topic::LidarHealth => "kestrel.Health.v1",
        }
    }

    /// The iceoryx2 type name of the user header, for chunk topics.
    pub fn header_type_name(self) -> Option<&'static str> {
        match self {
            Topic::PoseCorrected => Some("kestrel.PoseChunkHeader.v1"),
            Topic::Points | Topic::Map => Some("kestrel.PointChunkHeader.v1"),
            _ => None,
        }
    }
}

/// The iceoryx2 service name of `topic` under `prefix`: `kestrel/imu/raw` for the default.
///
/// This is the only place service names are made; every process and tool calls it.
pub fn service_name(prefix: &str, topic: Topic) -> String {
    let prefix = prefix.trim_end_matches('/');
    if prefix.is_empty() { topic.path().to_string() } else { format!("{prefix}/{}", topic.path()) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_the_promised_scheme() {
        assert_eq!(service_name(DEFAULT_PREFIX, Topic::ImuRaw), "kestrel/imu/raw");
        assert_eq!(service_name("kestrel", Topic::LidarScan), "kestrel/lidar/scan");
        assert_eq!(service_name("kestrel", Topic::PoseLive), "kestrel/pose/live");
        assert_eq!(service_name("kestrel", Topic::PoseCorrected), "kestrel/pose/corrected");
        assert_eq!(service_name("kestrel", Topic::Motion), "kestrel/motion");
        assert_eq!(service_name("kestrel", Topic::Points), "kestrel/points");
        assert_eq!(service_name("kestrel", Topic::Map), "kestrel/map");
        assert_eq!(service_name("veh1/kestrel/", Topic::Map), "veh1/kestrel/map");
    }

    #[test]
    fn from_name_accepts_paths_and_full_names() {
        for t in Topic::ALL {
            assert_eq!(Topic::from_name("kestrel", t.path()), Some(t));
            assert_eq!(Topic::from_name("kestrel", &service_name("kestrel", t)), Some(t));
            assert_eq!(Topic::from_name("a/b", &service_name("a/b", t)), Some(t));
        }
        assert_eq!(Topic::from_name("kestrel", "kestrel/nope"), None);
    }

    #[test]
    fn type_names_match_the_payload_types() {
        use crate::*;
        use iceoryx2::prelude::ZeroCopySend;
        // SAFETY: type_name only returns a static string.
        unsafe {
            assert_eq!(Topic::ImuRaw.payload_type_name(), ImuSample::type_name());
            assert_eq!(Topic::LidarScan.payload_type_name(), LidarScan::type_name());
            assert_eq!(Topic::PoseLive.payload_type_name(), Pose::type_name());
            assert_eq!(Topic::Motion.payload_type_name(), MotionEvent::type_name());
            assert_eq!(Topic::Points.payload_type_name(), WorldPoint::type_name());
            assert_eq!(Topic::ImuHealth.payload_type_name(), Health::type_name());
            assert_eq!(Topic::Points.header_type_name(), Some(PointChunkHeader::type_name()));
            assert_eq!(Topic::PoseCorrected.header_type_name(), Some(PoseChunkHeader::type_name()));
        }
    }
}
