//! `kestrel-range`: the rangefinder acquisition daemon. It reads one downward single-beam
//! rangefinder through a source, publishes every distance on `range/down` (lossy: a stuck
//! consumer never stalls acquisition) with a `seq` counting distances, and a
//! [`kestrel_types::Health`] about once a second on `range/health`. The estimator takes the
//! distances as heights above the floor (`[estimator.range]`: where the sensor sits and
//! points).
//!
//! Sources ([`SourceKind`]): `sim` (the simulator's rangefinder, live), `replay` (a
//! recording's `range/down`) and `tfmini` (Benewake TFmini, TFmini Plus, TFmini-S, TF-Luna in
//! their serial frame mode). The source is picked by `source = ...` in the configuration or
//! `--source NAME --port PATH` on the command line (which override it).
//!
//! Not for: decoding (that is `kestrel-drivers`), the sensor's mounting (the estimator's
//! configuration), or filtering.

mod config;

pub use config::{Cli, RangeConfig, SourceKind};

use std::time::Duration;

use kestrel_acquisition::Source;
use kestrel_acquisition::replay::ReplaySource;
use kestrel_acquisition::sim::SimSource;
use kestrel_drivers::ArrivalClock;
use kestrel_drivers::serial::{SerialLink, SerialSource};
use kestrel_drivers::tfmini::TfminiDecoder;
use kestrel_runtime::daemon::{BodyResult, Context};
use kestrel_sim::looping::LiveRange;
use kestrel_types::RangeSample;

/// The source `config` asks for. A configuration that passed validation always opens (the
/// device itself may still be absent: that is reported, and retried, by the source).
pub fn open_source(config: &RangeConfig) -> Result<Box<dyn Source<RangeSample>>, String> {
    let baud = config.baud();
    let name = format!("{}:{}", config.source.name(), config.serial.port.display());
    Ok(match config.source {
        SourceKind::Sim => {
            Box::new(SimSource::<LiveRange>::new(&config.sim).map_err(|e| format!("sim.scenario: {e}"))?)
        }
        SourceKind::Replay => Box::new(ReplaySource::new::<RangeSample>(&config.replay)),
        SourceKind::Tfmini => Box::new(SerialSource::new(
            name,
            SerialLink::new(config.serial.clone(), baud),
            TfminiDecoder::new(config.tfmini, ArrivalClock::for_baud(baud)),
        )),
    })
}

/// The daemon body: applies the command line, opens the source and runs the acquisition
/// loop until SIGINT/SIGTERM.
pub fn run(ctx: &mut Context<RangeConfig>, cli: Cli) -> BodyResult {
    cli.apply(&mut ctx.config);
    let mut source = open_source(&ctx.config)?;
    let period = Duration::from_millis(ctx.config.health.period_ms);
    kestrel_acquisition::acquire(ctx, source.as_mut(), period)
}
