//! The payloads that kestrel's processes exchange through iceoryx2 shared memory, the names
//! of the services that carry them, and the one clock every stamp is read from.
//!
//! Every payload is `#[repr(C)]`, self-contained (no pointers, no heap) and carries an
//! explicit, versioned iceoryx2 type name such as `kestrel.ImuSample.v1`. A C, C++ or Python
//! process attaches by mirroring the struct field by field (the layout of each type is
//! written out in its documentation, and its size and alignment are asserted at compile
//! time) and by giving the same type name. A change of layout is a new version of the name.
//!
//! Conventions shared by all payloads:
//! - stamps are nanoseconds of the host's `CLOCK_MONOTONIC` ([`clock::monotonic_ns`]);
//! - every payload carries `seq`, counting up by one per publisher, so a reader can count
//!   what it missed;
//! - quaternions are Hamilton, scalar first (`[w, x, y, z]`), named by the frames they map
//!   between: `world_from_body` turns a vector in the body frame into the world frame;
//! - the world frame is z-up: gravity is `[0, 0, -g]` in it;
//! - SI units, and the unit is in each field's name (`accel_m_s2`, `range_m`).
//!
//! The topics are one table ([`topics`]): each topic's path, payload type
//! and settings class, as typed constants ([`IMU_RAW`], [`POINTS`], …) that the bus opens
//! ports with, so a wrong type on a topic does not compile.
//!
//! This crate does no I/O and knows nothing of the bus (it links only iceoryx2's two small
//! crates for the `ZeroCopySend` derive); `kestrel-runtime` moves these types.
//!
//! ## Adding a topic
//! 1. Its payload type, if it is a new one: a `#[repr(C)]` struct with `ZeroCopySend`, its
//!    fields declared once with `layout!` (offsets and C types, no padding, checked at
//!    compile time), a `versioned_name` bumped whenever the layout changes.
//! 2. One line in the `topics!` table ([`topics`]): variant, constant, path,
//!    settings class, `(sample T)` or `(chunk H, E)`.
//! 3. The C struct in `include/kestrel_types.h` and the Python mirror's `TOPICS` in
//!    `tools/clients/python/kestrel/types.py` for a new payload: `tests/foreign_layouts.rs`
//!    fails until they match the Rust layout.
//! 4. The code that publishes and the code that consumes it. The recorder, replay, `kestrel
//!    echo`/`hz`/`list`/`info`, the MCAP codec and the C client take every topic of the table
//!    without a change; the ROS 2 mirror takes a known payload type (`kestrel_recording::ros2`).

pub mod clock;
mod health;
mod imu;
mod lidar;
mod link_health;
mod motion;
pub mod payload;
mod points;
mod pose;
mod range;
mod requests;
mod stamped;
pub mod topics;

pub use health::{HEALTH_SOURCE_LEN, Health, HealthState};
pub use imu::{ImuFlags, ImuSample};
pub use lidar::{LIDAR_SCAN_CAPACITY, LidarScan};
pub use link_health::{LinkHealth, TimeBase};
pub use motion::{MotionEvent, MotionEventKind, StandstillSource};
pub use payload::{
    AlignedBytes, ChunkElement, ChunkHeader, Field, Packing, Payload, SamplePayload, ZeroCopySend, payload_ref,
    payload_slice,
};
pub use points::{Frame, PointChunkHeader, WorldPoint};
pub use pose::{MotionState, Pose, PoseChunkHeader};
pub use range::{RangeFlags, RangeSample};
pub use requests::{
    MAP_SAVE_MESSAGE_LEN, MAP_SAVE_PATH_LEN, MapSaveRequest, MapSaveResponse, RequestService, request_service_name,
};
pub use stamped::Stamped;
pub use topics::{
    BRIDGE_HEALTH, Chunk, ChunkRef, ChunkTopic, DEFAULT_PREFIX, ESTIMATOR_HEALTH, IMU_HEALTH, IMU_RAW, LIDAR_HEALTH,
    LIDAR_SCAN, MAP, MAPPER_HEALTH, MAVLINK_HEALTH, MOTION, POINTS, POSE_CORRECTED, POSE_LIVE, RANGE_DOWN,
    RANGE_HEALTH, RECORDER_HEALTH, REMOTE, Sample, SampleRef, SampleTopic, SampleVisitor, ServiceClass, Topic,
    TopicKind, TopicVisitor, WAKE_SUFFIX, remote_prefix, remote_vehicle, resolve_name, service_name,
    valid_vehicle_name, wake_service_name,
};

/// Compile-time layout check: the size and alignment that foreign mirrors must reproduce.
macro_rules! assert_layout {
    ($t:ty, size = $size:expr, align = $align:expr) => {
        const _: () = assert!(core::mem::size_of::<$t>() == $size);
        const _: () = assert!(core::mem::align_of::<$t>() == $align);
    };
}
pub(crate) use assert_layout;
