//! `kestrel-imu`: the IMU acquisition daemon. It reads one IMU through a source,
//! publishes every sample on `imu/raw` (lossy: a stuck consumer never stalls acquisition)
//! with a `seq` counting samples, and a [`kestrel_types::Health`] about once a second on
//! `imu/health`.
//!
//! Sources ([`SourceKind`]): `sim` (the simulator, live), `replay` (a recording),
//! `witmotion` (WT901 family, serial), `mavlink` (a flight controller's HIGHRES_IMU /
//! SCALED_IMU / RAW_IMU, serial) and `phidgets` (Spatial 1044, USB). The source is picked by
//! `source = ...` in the configuration or `--source NAME --port PATH` on the command line
//! (which override it).
//!
//! Adding a source: a variant of [`SourceKind`] (with its config section in [`ImuConfig`]
//! if it needs one), an implementation of `kestrel_acquisition::Source<ImuSample>`, and a
//! line in [`open_source`]. The acquisition loop, sequence numbers, health and shutdown are
//! `kestrel_acquisition::acquire`, shared with kestrel-lidar.
//!
//! Not for: decoding (that is `kestrel-drivers`), calibration or filtering (the
//! estimator), or offline captures (`kestrel decode`).

mod config;
mod source;

pub use config::{Cli, ImuConfig, SourceKind};
pub use source::open_source;

use std::time::Duration;

use kestrel_runtime::daemon::{BodyResult, Context};

/// The daemon body: applies the command line, opens the source and runs the acquisition
/// loop until SIGINT/SIGTERM.
pub fn run(ctx: &mut Context<ImuConfig>, cli: Cli) -> BodyResult {
    cli.apply(&mut ctx.config);
    let mut source = open_source(&ctx.config)?;
    let period = Duration::from_millis(ctx.config.health.period_ms);
    kestrel_acquisition::acquire(ctx, source.as_mut(), period)
}
