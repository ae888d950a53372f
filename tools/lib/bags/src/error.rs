//! What can go wrong reading a bag; every variant names the file or the message.

use std::path::PathBuf;

/// An error reading a bag, its URDF, or choosing its topics.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// The file or directory could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// Not a ROS 1 bag, a rosbag2 MCAP or a rosbag2 directory.
    #[error("{path}: {what}")]
    NotABag {
        /// The file.
        path: PathBuf,
        /// What it is instead.
        what: String,
    },
    /// The ROS 1 container is damaged.
    #[error("{path}: ROS 1 bag: {source}")]
    Ros1 {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: rosbag::Error,
    },
    /// The sqlite3 storage cannot be read (not a rosbag2 database, or damaged).
    #[error("{path}: rosbag2 sqlite3: {source}")]
    Sqlite {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: rusqlite::Error,
    },
    /// The MCAP container is damaged.
    #[error("{path}: MCAP: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: mcap::McapError,
    },
    /// A message does not decode as its type.
    #[error("{path}: topic {topic}, message {index} ({ty}): {reason}")]
    Decode {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// The message's index on its topic, from 0.
        index: u64,
        /// The message type.
        ty: String,
        /// What did not fit.
        reason: String,
    },
    /// The topics cannot be chosen without the user's word.
    #[error("{path}: {reason}")]
    Topics {
        /// The file.
        path: PathBuf,
        /// Which choice is missing, with the topics there are and the flag to pass.
        reason: String,
    },
    /// A scan has more beams than a kestrel scan holds.
    #[error(
        "{path}: topic {topic}, message {index}: {beams} beams, and a kestrel scan holds at most {capacity}: such a sensor needs a larger LIDAR_SCAN_CAPACITY"
    )]
    TooManyBeams {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// The message's index on its topic.
        index: u64,
        /// Beams in the message.
        beams: usize,
        /// `kestrel_types::LIDAR_SCAN_CAPACITY`.
        capacity: usize,
    },
    /// The URDF does not parse.
    #[error("{path}: URDF: {source}")]
    Urdf {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: urdf_rs::UrdfError,
    },
    /// The LiDAR's mounting cannot be found in the URDF or `/tf_static`.
    #[error("{0}")]
    Mounting(String),
}
