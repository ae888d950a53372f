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
    /// The file the configuration came from (`None`: the defaults).
    pub config_file: Option<std::path::PathBuf>,
}

impl<C> Context<C> {
    /// A value of the configuration that is well formed but cannot be used (a file it
    /// names is missing or unreadable): a configuration error, which the daemon's exit
    /// code 2 tells systemd and `kestrel run` restarting cannot mend.
    pub fn invalid(&self, key: &str, message: impl Into<String>) -> config::ConfigError {
        config::ConfigError::Invalid {
            path: self.config_file.clone().unwrap_or_else(|| "(defaults)".into()),
            key: key.to_string(),
            message: message.into(),
        }
    }
}

#[derive(Parser)]
struct Cli<A: clap::Args> {
    #[command(flatten)]
    daemon: DaemonArgs,
    #[command(flatten)]
    extra: A,
}

/// The extra arguments of a daemon that takes none besides `--config`.
#[derive(Debug, Clone, Copy, Default, clap::Args)]
// Without this, clap takes the doc comment above for the daemon's `--help` text.
#[command(about = None, long_about = None)]
pub struct NoArgs {}

/// What a daemon body returns.
pub type BodyResult = Result<(), Box<dyn std::error::Error + Send + Sync>>;

/// Runs a daemon: parses `--config`, sets up logging, loads and validates the
/// configuration, creates the node `name`, calls `body`, and reports STOPPING. Errors are
/// reported once, here, and give exit code 1; an error a restart cannot mend gives exit
/// code 2: a configuration error (also one the body finds, [`Context::invalid`]), or
/// another live process already publishing this daemon's output (a second pipeline on the
/// prefix).
pub fn main<C: DaemonConfig>(name: &str, body: impl FnOnce(&mut Context<C>) -> BodyResult) -> ExitCode {
    main_with_args::<C, NoArgs>(name, |ctx, _| body(ctx))
}

/// [`main`] for a daemon with command-line arguments of its own: `A` (a `clap::Args`) is
/// parsed together with `--config` in one pass and handed to `body`, which applies it
/// (e.g. `--port` overriding the configured port) before it opens anything.
pub fn main_with_args<C: DaemonConfig, A: clap::Args>(
    name: &str,
    body: impl FnOnce(&mut Context<C>, A) -> BodyResult,
) -> ExitCode {
    let cli = Cli::<A>::parse_from(std::env::args_os());
    crate::logging::init("info");
    shutdown::install();
    let config: C = match config::load(cli.daemon.config.as_deref()) {
        Ok(c) => c,
        Err(e) => {
            // The log is stderr: one line, not a log line and a print of the same error.
            tracing::error!(daemon = name, "{e}");
            return ExitCode::from(2);
        }
    };
    // Held until the daemon returns; the kernel drops it with the process.
    let _latency = config.bus().cpu_dma_latency_us.and_then(|us| match crate::latency::hold(us) {
        Ok(limit) => {
            tracing::info!(daemon = name, "CPU wake-up latency held at {us} µs ({})", crate::latency::PM_QOS_FILE);
            Some(limit)
        }
        Err(e) => {
            tracing::warn!(
                daemon = name,
                "[bus] cpu_dma_latency_us = {us}: {}: {e}; going on without it",
                crate::latency::PM_QOS_FILE
            );
            None
        }
    });
    let bus = match Bus::new(&format!("{name}-{}", std::process::id()), &config.bus().prefix)
        .map(|b| b.with_wait_mode(config.bus().wait).with_spin_budget(config.bus().spin_budget))
    {
        Ok(b) => b,
        Err(e) => {
            tracing::error!("{e}");
            return ExitCode::FAILURE;
        }
    };
    let mut ctx = Context { config, bus, systemd: Systemd::from_env(), config_file: cli.daemon.config.clone() };
    tracing::info!(daemon = name, prefix = %ctx.bus.prefix(), "starting");
    let result = body(&mut ctx, cli.extra);
    ctx.systemd.stopping();
    match result {
        Ok(()) => {
            tracing::info!(daemon = name, "stopped");
            ExitCode::SUCCESS
        }
        Err(e) => {
            tracing::error!(daemon = name, "{e}");
            let already_published =
                matches!(e.downcast_ref::<crate::bus::BusError>(), Some(crate::bus::BusError::AlreadyPublished { .. }));
            if already_published || e.downcast_ref::<config::ConfigError>().is_some() {
                ExitCode::from(2)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}
