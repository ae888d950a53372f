//! The start and end every daemon binary shares: logging, `--config`, the node, systemd
//! READY/STOPPING, and one error report on failure.

use std::process::ExitCode;

use clap::Parser;
use serde::de::DeserializeOwned;

use crate::bus::Bus;
use crate::config::{self, BusConfig, Validate};
use crate::systemd::Systemd;
use crate::{DaemonArgs, shutdown};

/// A daemon configuration: it has a `[bus]` section.
pub trait DaemonConfig: DeserializeOwned + Default + Validate {
    /// The `[bus]` section.
    fn bus(&self) -> &BusConfig;
}

/// What a daemon's body gets: its validated configuration, its node and its link to
/// systemd; the body calls `systemd.ready()` once its ports are open.
pub struct Context<C> {
    /// The configuration, from `--config FILE` or the defaults.
    pub config: C,
    /// The node, named after the daemon.
    pub bus: Bus,
    /// READY / WATCHDOG / STOPPING.
    pub systemd: Systemd,
}

#[derive(Debug, Parser)]
struct Cli {
    #[command(flatten)]
    daemon: DaemonArgs,
}

/// Runs a daemon: parses `--config`, sets up logging, loads and validates the
/// configuration, creates the node `name`, calls `body`, and reports STOPPING. Errors are
/// reported once, here, and give exit code 1; a configuration error gives exit code 2.
pub fn main<C: DaemonConfig>(
    name: &str,
    body: impl FnOnce(&mut Context<C>) -> Result<(), Box<dyn std::error::Error + Send + Sync>>,
) -> ExitCode {
    let cli = Cli::parse_from(std::env::args_os());
    crate::logging::init("info");
    shutdown::install();
    let config: C = match config::load(cli.daemon.config.as_deref()) {
        Ok(c) => c,
        Err(e) => {
            tracing::error!("{e}");
            eprintln!("{name}: {e}");
            return ExitCode::from(2);
        }
    };
    let bus = match Bus::new(&format!("{name}-{}", std::process::id()), &config.bus().prefix) {
        Ok(b) => b,
        Err(e) => {
            tracing::error!("{e}");
            return ExitCode::FAILURE;
        }
    };
    let mut ctx = Context { config, bus, systemd: Systemd::from_env() };
    tracing::info!(daemon = name, prefix = %ctx.bus.prefix(), "starting");
    let result = body(&mut ctx);
    ctx.systemd.stopping();
    match result {
        Ok(()) => {
            tracing::info!(daemon = name, "stopped");
            ExitCode::SUCCESS
        }
        Err(e) => {
            tracing::error!(daemon = name, "{e}");
            ExitCode::FAILURE
        }
    }
}
