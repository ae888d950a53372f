//! kestrel's recording format: samples to MCAP and back, without the bus.
//!
//! For: writing recordings (the `kestrel-recorder` daemon, `kestrel sim`, any offline
//! producer) with [`RecordingWriter`], and reading them (`kestrel replay`, `info`,
//! `process`, tests) with [`Recording`]. Not for: talking to the bus (the daemon crate
//! `kestrel-recorder` does that with `kestrel-runtime`), or deciding what to do with the
//! samples.
//!
//! # File layout
//! One MCAP file, chunked and compressed (zstd by default, or lz4), with two kinds of
//! channels (see [`channels`]):
//! - **lossless** `/kestrel/<topic>` channels, message encoding `kestrel-repr-c`, schema
//!   encoding `kestrel-layout-json`: each payload's own `#[repr(C)]` bytes (scans packed to
//!   their `point_count`), with the field table as the schema ([`lossless`]). Replay and
//!   `process` read these, bit-exact.
//! - **ROS 2** `/<topic>` channels, encoding `cdr`, schemas `ros2msg`:
//!   `sensor_msgs/msg/Imu`, `sensor_msgs/msg/PointCloud2` (scans and world points),
//!   `geometry_msgs/msg/PoseStamped` ([`ros2`]), for Foxglove and ROS 2 tools.
//!
//! `kestrel export --rosbag2` converts the lossless channels into a rosbag2 directory
//! ([`rosbag2`]) for tools that want a bag of only ROS 2 messages (`rosbags`, `ros2 bag`).
//!
//! Log time is when the recorder received a sample (offline writers: its stamp); publish
//! time is the sample's stamp; the MCAP sequence is the low 32 bits of its `seq`.
//!
//! # Writing, offline
//! ```no_run
//! use kestrel_recording::{RecordingWriter, WriterOptions};
//! use kestrel_types::{IMU_RAW, ImuSample, LIDAR_SCAN, LidarScan};
//! # fn main() -> Result<(), kestrel_recording::WriteError> {
//! let mut rec = RecordingWriter::new("run.mcap", WriterOptions::default())?;
//! rec.write_sample(IMU_RAW, &ImuSample::new(1_000_000, 0, [0.0; 3], [0.0, 0.0, 9.81]))?;
//! let scan = LidarScan::boxed();
//! rec.write_sample(LIDAR_SCAN, &scan)?; // write_chunk(POINTS, &header, &points) for chunks,
//! rec.flush()?;                         // write(log_time_ns, SampleRef) at another time
//! rec.finish()?;
//! # Ok(()) }
//! ```
//! [`RecordingWriter::flush`] closes the open chunk, so a crash after it loses nothing
//! written before; [`RecordingWriter::finish`] writes the summary and index. Without
//! `finish` the file is still readable linearly up to its last complete chunk, and
//! [`recover::recover`] rewrites it with its summary (the daemon does so at start-up for
//! the files a crash left).
//!
//! # Reading
//! ```no_run
//! use kestrel_recording::{Recording, Sample};
//! # fn main() -> Result<(), kestrel_recording::ReadError> {
//! let rec = Recording::open("run.mcap")?;
//! for message in rec.messages()? {
//!     let message = message?;        // a cut or damaged file ends in a ReadError
//!     match message.sample {
//!         Sample::ImuRaw(imu) => println!("{} {:?}", message.log_time_ns, imu.gyro_rad_s),
//!         Sample::LidarScan(scan) => println!("scan of {} points", scan.len()),
//!         _ => {}
//!     }
//! }
//! let info = kestrel_recording::RecordingInfo::scan(&rec)?; // channels, counts, seq gaps
//! # let _ = info; Ok(()) }
//! ```
//!
//! ## Adding a topic to recordings
//! Nothing here: the writer, the reader, the lossless codec and recovery take every topic of
//! `kestrel_types`' topic table through its visitors. A new payload *type* that should also
//! appear as a ROS 2 message needs its mapping in [`ros2`]; a changed layout needs a new
//! versioned schema name, so old files still read as what they are.

pub mod channels;
pub mod info;
mod lock;
pub mod lossless;
pub mod player;
pub mod reader;
pub mod recover;
pub mod ros2;
pub mod rosbag2;
mod sink;
pub mod writer;

pub use channels::ChannelSelection;
pub use info::{ChannelInfo, RecordingInfo, SeqGaps};
pub use kestrel_types::{Sample, SampleRef};
pub use player::{Next, Player};
pub use reader::{Message, RawMessage, ReadError, Recording};
pub use sink::free_bytes;
pub use writer::{Compression, RecordingWriter, WriteError, WriterOptions, WriterStats};
