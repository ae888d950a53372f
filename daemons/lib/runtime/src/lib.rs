//! What every kestrel daemon shares, so that all of them behave alike: the iceoryx2 node
//! and typed ports ([`Bus`]) opened with one set of service settings ([`settings`]), the
//! receive loop over several subscribers ([`receive`]), `seq`-gap counting ([`gaps`]), the
//! estimator's and mapper's own health report ([`health`]),
//! clean exit on SIGINT/SIGTERM ([`shutdown`]), who may use the shared memory ([`access`]), systemd notify and watchdog
//! ([`systemd`]), logging ([`logging`]) and configuration loading ([`config`]).
//!
//! Not for: the method (that is `kestrel-method`), payload definitions (`kestrel-types`),
//! or anything a single daemon alone needs.
//!
//! ## Adding a daemon
//! 1. A crate under `daemons/bin/<name>` with a `lib.rs` whose `run(ctx: &mut Context<Config>)`
//!    is the body, and a `main.rs` that hands it to [`daemon::main`]; its configuration
//!    implements [`Validate`] and `daemon::DaemonConfig` (the `[bus]` section, the tick).
//! 2. Ports from the typed topic constants (`ctx.bus.publisher(kestrel_types::POSE_LIVE, …)`),
//!    after `bus.claim` of each topic it is the one publisher of; a receive loop from
//!    [`receive::run`], which pings the watchdog on every tick.
//! 3. Its default file `config/<name>.toml` (a test that it equals the defaults), a systemd
//!    unit in `config/systemd/`, and a line in the supervisor's daemon table.

pub mod access;
pub mod alarm;
pub mod anticipate;
pub mod bus;
pub mod daemon;
pub mod fast;
pub mod gaps;
pub mod health;
pub mod hung;
pub mod latency;
pub mod logging;
pub mod pace;
pub mod receive;
pub mod requests;
pub mod settings;
pub mod shutdown;
pub mod systemd;
pub mod wake;

pub use bus::{
    AnyPublisher, AnySubscriber, Bus, BusError, ChunkPublisher, ChunkSubscriber, Delivery, Publisher, Subscriber,
};
/// Configuration loading, re-exported so a daemon needs one dependency for its plumbing.
pub use kestrel_config as config;
pub use kestrel_config::{BusConfig, ConfigError, Invalid, Validate};
pub use receive::{Exit, Flow, Wake};
pub use wake::{WaitMode, WakeListener, Wakeable};

/// The iceoryx2 service flavour kestrel uses: inter-process, single-threaded ports.
pub type Ipc = iceoryx2::prelude::ipc::Service;

/// The command-line arguments every daemon binary takes.
#[derive(Debug, Clone, clap::Args)]
pub struct DaemonArgs {
    /// Configuration file (TOML); without it every key takes its default.
    #[arg(long, value_name = "FILE")]
    pub config: Option<std::path::PathBuf>,
}
