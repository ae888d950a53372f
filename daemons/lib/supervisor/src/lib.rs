//! The supervisor of a kestrel pipeline, run on the vehicle as `kestrel run` (one
//! `Type=notify` unit): it starts the daemons the run file (`config/kestrel.toml`, a
//! [`RunConfig`]) names as child processes, restarts one that dies (with backoff, and says
//! so), and stops them all cleanly on SIGINT or SIGTERM: acquisition first, so that the
//! estimator, mapper and recorder still take what was already published, the recorder last.
//!
//! Each daemon reads `<name>.toml` from the run file's directory ([`Paths`]) and must share
//! its `[bus] prefix`. Before anything starts, the topics each daemon is the one publisher
//! of ([`Daemon::outputs`]) are claimed, so a second pipeline on the prefix is refused
//! whole.
//!
//! Each daemon gets its own notify socket (`NOTIFY_SOCKET`, systemd's protocol, which the
//! daemons speak anyway): the next daemon starts only once the one before has said
//! `READY=1`, that is, has opened its ports, so a recorder or estimator is subscribed
//! before anything it consumes is published. A ready daemon that stops pinging its
//! watchdog for `watchdog_ms` is hung: it gets SIGABRT (a core dump shows where), SIGKILL
//! if that does not end it, and is restarted, as systemd does with `WatchdogSec`. A daemon
//! that exits with code 2 cannot run as configured: the run ends ([`Error::CannotRun`]).
//! When all are started the supervisor says `READY=1` itself.
//!
//! It logs to stderr, each line starting `kestrel run: `, and passes on each daemon's
//! output line by line as `[<name>] ...`.
//!
//! Not for: the command line (`kestrel run` in `tools/bin/kestrel` only turns its flags
//! into a [`RunConfig`] and [`Paths`]), the daemons' own settings (each reads its own
//! file), or a vehicle that runs each daemon as a systemd unit of its own
//! (`config/systemd/`), which needs no supervisor.
//!
//! # Adding a daemon
//! A variant of [`Daemon`], placed in [`Daemon::ALL`] after the daemons it consumes from and
//! before those it feeds, with its arms in [`Daemon::name`], [`Daemon::binary`] and
//! [`Daemon::outputs`]. Its crate has a `CLAIMS` constant of the topics it alone publishes,
//! which its own claim loop reads and `outputs` returns. The daemon starts through
//! `kestrel_runtime::daemon::main` (the notify protocol, and exit code 2 when restarting
//! cannot help) and says ready once its ports are open. It gets a `config/<name>.toml` and a
//! `config/systemd/kestrel-<name>.service`, and `config/kestrel.toml` lists it where
//! [`Daemon::ALL`] has it (a test compares the file with [`Daemon::DEFAULT`]); a daemon that
//! only runs when configured, as kestrel-mavlink, stays out of `DEFAULT` and the file says
//! how to add it.

mod config;
mod daemon;
mod error;
mod notify;
mod run;
mod supervise;

pub use config::{RunConfig, RunSection};
pub use daemon::{Daemon, UnknownDaemon};
pub use error::Error;
pub use run::{Paths, run};
