//! `kestrel-lidar`: the LiDAR acquisition daemon. It reads one 2D LiDAR through a source,
//! publishes every revolution on `lidar/scan` (lossy: a stuck consumer never stalls
//! acquisition) with a `seq` counting revolutions, and a [`kestrel_types::Health`] about
//! once a second on `lidar/health`.
//!
//! Sources ([`SourceKind`]): `sim` (the simulator, live), `replay` (a recording), `ydlidar`
//! (X2/X4 family and 3-byte intensity models) and `ld06` (LDROBOT LD06/LD19), both serial.
//! The source is picked by `source = ...` in the configuration or `--source NAME --port
//! PATH` on the command line (which override it).
//!
//! Adding a source: a variant of [`SourceKind`] (with its config section in [`LidarConfig`]
//! if it needs one), an implementation of `kestrel_acquisition::Source<LidarScan>`, and a
//! line in [`open_source`]. The acquisition loop, sequence numbers, health and shutdown are
//! `kestrel_acquisition::acquire`, shared with kestrel-imu.
//!
//! Not for: decoding (that is `kestrel-drivers`), filtering or motion compensation (the
//! estimator), or offline captures (`kestrel decode`).

mod config;
mod source;

pub use config::{Cli, LidarConfig, SourceKind};
pub use source::open_source;

use std::time::Duration;

use kestrel_runtime::daemon::{BodyResult, Context};

/// The daemon body: applies the command line, opens the source and runs the acquisition
/// loop until SIGINT/SIGTERM.
pub fn run(ctx: &mut Context<LidarConfig>, cli: Cli) -> BodyResult {
    cli.apply(&mut ctx.config);
    let mut source = open_source(&ctx.config)?;
    let period = Duration::from_millis(ctx.config.health.period_ms);
    kestrel_acquisition::acquire(ctx, source.as_mut(), period)
}
