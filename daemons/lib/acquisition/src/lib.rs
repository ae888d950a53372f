//! What kestrel's acquisition daemons share, so that `kestrel-imu`, `kestrel-lidar` and
//! `kestrel-range` differ only in their sensors:
//! - [`Source`]: anything that yields samples of one kind (`ImuSample`, `LidarScan`), from a
//!   serial or USB device, the live simulator, or a recording; it never fails, it reports;
//! - [`acquire`]: the loop that publishes what a source yields on the topics its kind names
//!   ([`Acquired`]: `ImuSample` on `imu/raw`, `LidarScan` on `lidar/scan`, `RangeSample` on
//!   `range/down`) with
//!   per-publisher `seq` (lossy: a stuck consumer never stalls acquisition), a `Health`
//!   about once a second, the systemd watchdog, until SIGINT/SIGTERM;
//! - [`sim::SimSource`] and [`replay::ReplaySource`]: the two sources that are not devices;
//! - [`config`]: the configuration sections and command-line options both daemons have.
//!
//! Not for: parsing or device links (`kestrel-drivers`), a sensor's own settings.
//!
//! ## Adding a source
//! An implementation of [`Source`] for the sample type (poll what the device has without
//! blocking for long, report the link state and counters in its status, reopen on its own),
//! then a variant and a line in kestrel-imu's or kestrel-lidar's `open_source`. Publishing,
//! `seq`, health and shutdown stay in [`acquire`].

mod acquire;
pub mod config;
pub mod replay;
pub mod sim;
mod source;

pub use acquire::{Acquired, acquire};
pub use config::{HealthConfig, SharedSections, SourceOverrides};
pub use source::{Source, SourceStatus};
