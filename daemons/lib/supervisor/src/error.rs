//! Why a run could not start, or had to end.

use std::path::PathBuf;
use std::process::ExitStatus;

use kestrel_runtime::BusError;

use crate::Daemon;
use crate::supervise::describe;

/// Why [`run`](crate::run) could not start the pipeline, or ended it. Each message says
/// what was being done; the cause, if any, is its [`source`](std::error::Error::source).
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The directory of the notify sockets could not be made.
    #[error("creating {}", path.display())]
    SocketDir {
        /// The directory.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A daemon's notify socket could not be opened.
    #[error("binding the notify socket {}", path.display())]
    NotifySocket {
        /// The socket's path.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A configured daemon's binary is not where it was looked for.
    #[error("{} not found (build it with `cargo build --release`, or give --bin-dir)", path.display())]
    BinaryMissing {
        /// Where it was looked for.
        path: PathBuf,
    },
    /// A daemon's configuration file could not be read.
    #[error("reading {}", path.display())]
    ReadDaemonConfig {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A daemon's configuration file is not TOML.
    #[error("configuration file {}", path.display())]
    DaemonConfig {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        #[source]
        source: toml::de::Error,
    },
    /// A daemon's `[bus]` section is not one.
    #[error("configuration file {}, [bus]", path.display())]
    DaemonBus {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        #[source]
        source: toml::de::Error,
    },
    /// A daemon's file names another bus prefix than the run file: it would run in
    /// another pipeline.
    #[error(
        "{} would use prefix `{prefix}` ({}), the run file `{run_prefix}`: they must agree",
        daemon.binary(),
        file.as_ref().map_or("its default".into(), |p| p.display().to_string())
    )]
    PrefixMismatch {
        /// The daemon.
        daemon: Daemon,
        /// The prefix it would use.
        prefix: String,
        /// Its configuration file; `None`: it has none, and uses the default prefix.
        file: Option<PathBuf>,
        /// The run file's prefix.
        run_prefix: String,
    },
    /// `[run] daemons` is empty.
    #[error("no daemons configured in [run] daemons")]
    NoDaemons,
    /// The supervisor's own look at the bus failed.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// A topic a daemon is the one publisher of is published already: another pipeline
    /// runs on the prefix.
    #[error("{} cannot start", daemon.binary())]
    Claimed {
        /// The daemon.
        daemon: Daemon,
        /// The refused claim.
        #[source]
        source: BusError,
    },
    /// A daemon exited with code 2: a configuration error, or another pipeline on the
    /// prefix, which restarting cannot help.
    #[error("{} {}: it cannot run as configured (see its message above)", daemon.binary(), describe(*status))]
    CannotRun {
        /// The daemon.
        daemon: Daemon,
        /// How it ended.
        status: ExitStatus,
    },
}
