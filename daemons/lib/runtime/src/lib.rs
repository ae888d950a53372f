//! What every kestrel daemon shares, so that all of them behave alike: the iceoryx2 node
//! and typed ports ([`Bus`]) opened with one set of service settings ([`settings`]), the
//! receive loop over several subscribers ([`receive`]), `seq`-gap counting ([`gaps`]),
//! clean exit on SIGINT/SIGTERM ([`shutdown`]), systemd notify and watchdog
//! ([`systemd`]), logging ([`logging`]) and configuration loading ([`config`]).
//!
//! Not for: the method (that is `kestrel-method`), payload definitions (`kestrel-types`),
//! or anything a single daemon alone needs.

pub mod bus;
pub mod config;
pub mod daemon;
pub mod gaps;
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
pub use config::{BusConfig, ConfigError, Invalid, Validate};
pub use receive::{Exit, Flow, Wake};
pub use wake::{WaitMode, Wakeable};

/// The iceoryx2 service flavour kestrel uses: inter-process, single-threaded ports.
pub type Ipc = iceoryx2::prelude::ipc::Service;

/// The command-line arguments every daemon binary takes.
#[derive(Debug, Clone, clap::Args)]
pub struct DaemonArgs {
    /// Configuration file (TOML); without it every key takes its default.
    #[arg(long, value_name = "FILE")]
    pub config: Option<std::path::PathBuf>,
}
