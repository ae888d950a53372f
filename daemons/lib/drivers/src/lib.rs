//! kestrel's sensor drivers: streaming parsers for the LiDARs and IMUs kestrel users own,
//! test encoders for their byte streams, and the device I/O (serial ports, USB) that feeds
//! the parsers in `kestrel-imu`, `kestrel-lidar` and `kestrel-range`.
//!
//! The parsers are pure: bytes (and the host time they were read at) go in, revolutions
//! ([`kestrel_types::LidarScan`]) or samples ([`kestrel_types::ImuSample`]) come out in SI
//! units with factory scaling only — no calibration, so a recording can be reprocessed.
//! They allocate their buffers once, at creation, and nothing per frame; they
//! resynchronise after garbage and count what they skipped ([`ParseStats`]); no input can
//! make them panic (each has a cargo-fuzz target under `fuzz/`). Stamps follow the model
//! of [`arrival`].
//!
//! | protocol | parser | link |
//! | --- | --- | --- |
//! | YDLIDAR X2/X4 family, 2- and 3-byte samples | [`ydlidar::YdlidarDecoder`] | serial 115200 |
//! | LDROBOT LD06/LD19 | [`ld06::Ld06Decoder`] | serial 230400 |
//! | WitMotion WT901 family | [`witmotion::WitmotionDecoder`] | serial 9600/115200 |
//! | MAVLink HIGHRES_IMU, SCALED_IMU(2,3), RAW_IMU | [`mavlink_imu::MavlinkImuDecoder`] | serial 57600–921600, or UDP from a router |
//! | Phidgets Spatial 1044 HID reports | [`phidgets::PhidgetsDecoder`] | USB |
//! | MAVLink telemetry logs (`.tlog`) | [`tlog::TlogDecoder`] | file (ground station) |
//! | Benewake TFmini / TFmini Plus / TFmini-S / TF-Luna rangefinders | [`tfmini::TfminiDecoder`] | serial 115200 |
//!
//! Device I/O ([`serial`], [`udp`], [`usb`], feature `devices`, on by default) opens, reads,
//! reopens with backoff and tracks link health; it never decodes.
//!
//! Not for: publishing (the daemons do that), calibration (`kestrel-method`), or
//! configuring sensors (the drivers only listen, except where a protocol needs a request
//! to start streaming).
//!
//! ## Adding a sensor protocol
//! A module with a decoder that takes bytes as they come (`push(&[u8], emit)`, `finish`),
//! resynchronises after garbage and counts what it skipped (`stats`); allocation-free per
//! sample (`tests/no_alloc.rs`); protocol vectors from the vendor's documentation or a real
//! capture in the parser tests; a fuzz target in `tools/fuzz`. Then a source in kestrel-imu or
//! kestrel-lidar that reads a [`serial`] or [`usb`] link into it.

pub mod arrival;
mod decoder;
pub mod deframe;
pub mod encode;
pub mod ld06;
pub mod mavlink_imu;
pub mod phidgets;
pub mod revolution;
mod stats;
pub mod tfmini;
pub mod tlog;
pub mod witmotion;
pub mod ydlidar;

pub use arrival::ArrivalClock;
pub use decoder::StreamDecoder;
pub use revolution::Rotation;
pub use stats::ParseStats;

#[cfg(feature = "devices")]
pub mod link;
#[cfg(feature = "devices")]
pub mod serial;
#[cfg(feature = "devices")]
pub mod udp;
#[cfg(feature = "devices")]
pub mod usb;
