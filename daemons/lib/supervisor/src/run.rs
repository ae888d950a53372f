//! A whole run: the daemons started in order, supervised, stopped in reverse order.

use std::path::{Path, PathBuf};
use std::time::Duration;

use kestrel_runtime::config::BusConfig;
use kestrel_runtime::shutdown;
use kestrel_runtime::systemd::Systemd;

use crate::notify::SocketDir;
use crate::supervise::{Supervised, Timings};
use crate::{Daemon, Error, RunConfig};

/// Where the daemons' binaries and configuration files are.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Paths {
    /// The directory of the `kestrel-<name>` binaries.
    pub bin_dir: PathBuf,
    /// The directory of the daemons' `<name>.toml`; a daemon without its file there, or
    /// every daemon when `None`, runs on its defaults.
    pub config_dir: Option<PathBuf>,
}

impl Paths {
    /// The binaries in `bin_dir`; the daemons' files in `config_dir`, or else beside the
    /// run file `run_file`.
    pub fn new(bin_dir: PathBuf, run_file: Option<&Path>, config_dir: Option<PathBuf>) -> Self {
        let config_dir = config_dir.or_else(|| run_file.and_then(Path::parent).map(Path::to_path_buf));
        Self { bin_dir, config_dir }
    }
}

/// How often the supervisor looks at its daemons.
const LOOK_EVERY: Duration = Duration::from_millis(20);

/// Reads a daemon's file only for its `[bus] prefix`, which must match the run file's.
fn daemon_prefix(path: &Path) -> Result<String, Error> {
    let text =
        std::fs::read_to_string(path).map_err(|source| Error::ReadDaemonConfig { path: path.to_path_buf(), source })?;
    let table: toml::Table =
        toml::from_str(&text).map_err(|source| Error::DaemonConfig { path: path.to_path_buf(), source })?;
    let bus: BusConfig = match table.get("bus") {
        Some(v) => v.clone().try_into().map_err(|source| Error::DaemonBus { path: path.to_path_buf(), source })?,
        None => BusConfig::default(),
    };
    Ok(bus.prefix)
}

/// The configured daemons, in start order, each checked to exist and to share the run
/// file's prefix.
fn configured(config: &RunConfig, paths: &Paths, sockets: &SocketDir, t: &Timings) -> Result<Vec<Supervised>, Error> {
    let mut daemons = Vec::new();
    for daemon in Daemon::ALL.into_iter().filter(|d| config.run.daemons.contains(d)) {
        let name = daemon.name();
        let program = paths.bin_dir.join(daemon.binary());
        if !program.is_file() {
            return Err(Error::BinaryMissing { path: program });
        }
        let file = paths.config_dir.as_ref().map(|d| d.join(format!("{name}.toml"))).filter(|p| p.is_file());
        let prefix = match &file {
            Some(p) => daemon_prefix(p)?,
            None => BusConfig::default().prefix,
        };
        if prefix != config.bus.prefix {
            return Err(Error::PrefixMismatch { daemon, prefix, file, run_prefix: config.bus.prefix.clone() });
        }
        daemons.push(Supervised::new(daemon, program, file, sockets.socket(name)?, t));
    }
    if daemons.is_empty() {
        return Err(Error::NoDaemons);
    }
    Ok(daemons)
}

/// Refuses a second pipeline on the prefix before anything starts (each daemon checks
/// again for itself): no other live process may publish what the daemons will.
fn claim_outputs(daemons: &[Supervised], prefix: &str) -> Result<(), Error> {
    let bus = kestrel_runtime::bus::Bus::new(&format!("kestrel-run-{}", std::process::id()), prefix)?;
    for d in daemons {
        for &topic in d.daemon.outputs() {
            bus.claim(topic).map_err(|source| Error::Claimed { daemon: d.daemon, source })?;
        }
    }
    Ok(())
}

/// Runs the pipeline `config` names until SIGINT or SIGTERM (or until a daemon cannot run
/// as configured, which is the error): see the crate documentation.
pub fn run(config: &RunConfig, paths: &Paths) -> Result<(), Error> {
    let t = Timings::new(&config.run);
    let sockets = SocketDir::create()?;
    let mut daemons = configured(config, paths, &sockets, &t)?;
    claim_outputs(&daemons, &config.bus.prefix)?;

    shutdown::install();
    let mut me = Systemd::from_env();
    let mut fatal = Ok(());
    // One after the other, each once ready (or given up on: then it is supervised like one
    // that died, and the next starts anyway).
    'start: for i in 0..daemons.len() {
        if !daemons[i].start(&t) {
            continue;
        }
        loop {
            for d in &mut daemons[..=i] {
                fatal = d.supervise(&t);
                if fatal.is_err() {
                    break 'start;
                }
            }
            if shutdown::requested() {
                break 'start;
            }
            if daemons[i].settled() {
                break;
            }
            me.tick();
            std::thread::sleep(LOOK_EVERY);
        }
    }
    if fatal.is_ok() && !shutdown::requested() {
        let ready = daemons.iter().filter(|d| d.ready()).count();
        eprintln!("kestrel run: {ready} of {} daemons ready", daemons.len());
        me.ready();
        me.status(&format!("{ready} of {} daemons ready", daemons.len()));
    }

    while !shutdown::requested() && fatal.is_ok() {
        for d in &mut daemons {
            fatal = d.supervise(&t);
            if fatal.is_err() {
                break;
            }
        }
        me.tick();
        std::thread::sleep(LOOK_EVERY);
    }

    eprintln!("kestrel run: stopping");
    me.stopping();
    // Reverse start order: producers first, the recorder last.
    for d in daemons.iter_mut().rev() {
        d.stop(t.stop);
    }
    drop(daemons);
    drop(sockets);
    fatal
}
