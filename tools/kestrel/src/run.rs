//! `kestrel run [--config FILE]`: starts the configured daemons as child processes,
//! restarts one that dies (with backoff, and says so), and stops them all cleanly on
//! Ctrl-C or SIGTERM: acquisition first, so that the estimator, mapper and recorder still
//! take what was already published, the recorder last.
//!
//! The run file names the daemons; each reads `<name>.toml` from the run file's directory
//! (the default files in `config/` run the whole pipeline on the simulator).

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use kestrel_runtime::config::{self, BusConfig, Invalid, Validate, check_range};
use kestrel_runtime::shutdown;
use serde::Deserialize;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Directory of the daemons' configuration files when `--config` is not given.
    #[arg(long, value_name = "DIR")]
    config_dir: Option<PathBuf>,
    /// Where the `kestrel-<daemon>` binaries are (default: beside this `kestrel`).
    #[arg(long, value_name = "DIR")]
    bin_dir: Option<PathBuf>,
}

/// The daemons kestrel knows, in start order: consumers before producers, so nothing
/// published is missed.
pub const DAEMONS: [&str; 5] = ["recorder", "mapper", "estimator", "lidar", "imu"];

/// The run file (`config/kestrel.toml`).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// Must name the prefix every daemon's own file uses.
    pub bus: BusConfig,
    /// The supervisor.
    pub run: RunSection,
}

/// `[run]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunSection {
    /// Daemons to start, among `recorder`, `mapper`, `estimator`, `lidar`, `imu`.
    pub daemons: Vec<String>,
    /// First restart delay after a daemon died, ms; doubles up to `restart_max_ms`.
    pub restart_initial_ms: u64,
    /// Longest restart delay, ms.
    pub restart_max_ms: u64,
    /// A daemon that ran this long is healthy again: its next restart waits the initial
    /// delay, ms.
    pub stable_after_ms: u64,
    /// How long a daemon may take to stop after SIGTERM before it is killed, ms.
    pub stop_timeout_ms: u64,
}

impl Default for RunSection {
    fn default() -> Self {
        Self {
            daemons: DAEMONS.iter().map(|d| d.to_string()).collect(),
            restart_initial_ms: 500,
            restart_max_ms: 30_000,
            stable_after_ms: 60_000,
            stop_timeout_ms: 5_000,
        }
    }
}

impl Validate for RunConfig {
    fn validate(&self) -> Result<(), Invalid> {
        self.bus.validate()?;
        let r = &self.run;
        for d in &r.daemons {
            if !DAEMONS.contains(&d.as_str()) {
                return Err(Invalid::new("run.daemons", format!("`{d}` is not a kestrel daemon ({})", DAEMONS.join(", "))));
            }
        }
        check_range("run.restart_initial_ms", r.restart_initial_ms, 10, 600_000)?;
        check_range("run.restart_max_ms", r.restart_max_ms, r.restart_initial_ms, 3_600_000)?;
        check_range("run.stable_after_ms", r.stable_after_ms, 0, 86_400_000)?;
        check_range("run.stop_timeout_ms", r.stop_timeout_ms, 100, 600_000)
    }
}

/// One supervised daemon.
struct Supervised {
    name: String,
    program: PathBuf,
    config: Option<PathBuf>,
    child: Option<Child>,
    started: Instant,
    restarts: u32,
    backoff: Duration,
    restart_at: Option<Instant>,
}

/// Reads a daemon's file only for its `[bus] prefix`, which must match the run file's.
fn daemon_prefix(path: &Path) -> Result<String> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let table: toml::Table = toml::from_str(&text).with_context(|| format!("configuration file {}", path.display()))?;
    let bus: BusConfig = match table.get("bus") {
        Some(v) => v.clone().try_into().with_context(|| format!("configuration file {}, [bus]", path.display()))?,
        None => BusConfig::default(),
    };
    Ok(bus.prefix)
}

fn spawn(d: &mut Supervised) -> Result<()> {
    let mut cmd = Command::new(&d.program);
    if let Some(c) = &d.config {
        cmd.arg("--config").arg(c);
    }
    // Own process group: a Ctrl-C on the terminal reaches the supervisor only, which then
    // stops the daemons in order.
    std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
    // And if the supervisor itself is killed (SIGKILL, a crash), the kernel sends each
    // daemon SIGTERM: no orphaned pipeline keeps running unsupervised.
    // SAFETY: prctl is async-signal-safe and touches nothing of the parent's memory.
    unsafe {
        std::os::unix::process::CommandExt::pre_exec(&mut cmd, || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    cmd.stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped());
    let mut child = cmd.spawn().with_context(|| format!("starting {}", d.program.display()))?;
    for stream in [child.stdout.take().map(|s| Box::new(s) as Box<dyn std::io::Read + Send>), child.stderr.take().map(|s| Box::new(s) as _)]
        .into_iter()
        .flatten()
    {
        let name = d.name.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stream).lines() {
                let Ok(line) = line else { break };
                eprintln!("[{name}] {line}");
            }
        });
    }
    d.child = Some(child);
    d.started = Instant::now();
    Ok(())
}

fn describe(status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(code), _) => format!("exited with code {code}"),
        (None, Some(sig)) => format!("was killed by signal {sig}"),
        _ => "ended".to_string(),
    }
}

fn signal(child: &Child, sig: i32) {
    // SAFETY: kill(2) on the pid of our own child.
    unsafe { libc::kill(child.id() as i32, sig) };
}

/// Stops `d`: SIGTERM, then SIGKILL after `timeout`.
fn stop(d: &mut Supervised, timeout: Duration) {
    let Some(mut child) = d.child.take() else { return };
    signal(&child, libc::SIGTERM);
    let deadline = Instant::now() + timeout;
    loop {
        match child.try_wait() {
            Ok(Some(status)) => {
                if !status.success() {
                    eprintln!("kestrel run: kestrel-{} {} while stopping", d.name, describe(status));
                }
                return;
            }
            Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(10)),
            _ => {
                eprintln!("kestrel run: kestrel-{} did not stop within {timeout:?}: killing it", d.name);
                let _ = child.kill();
                let _ = child.wait();
                return;
            }
        }
    }
}

pub fn run(args: Args, config_path: Option<&Path>) -> Result<()> {
    let cfg: RunConfig = config::load(config_path)?;
    let config_dir = match (config_path, &args.config_dir) {
        (_, Some(dir)) => Some(dir.clone()),
        (Some(file), None) => file.parent().map(Path::to_path_buf),
        (None, None) => None,
    };
    let bin_dir = match args.bin_dir {
        Some(d) => d,
        None => std::env::current_exe()?.parent().context("the kestrel binary has no directory")?.to_path_buf(),
    };

    let mut daemons = Vec::new();
    for name in DAEMONS.iter().filter(|d| cfg.run.daemons.iter().any(|c| c == *d)) {
        let program = bin_dir.join(format!("kestrel-{name}"));
        if !program.is_file() {
            bail!("{} not found (build it with `cargo build --release`, or give --bin-dir)", program.display());
        }
        let config = config_dir.as_ref().map(|d| d.join(format!("{name}.toml"))).filter(|p| p.is_file());
        let prefix = match &config {
            Some(p) => daemon_prefix(p)?,
            None => BusConfig::default().prefix,
        };
        if prefix != cfg.bus.prefix {
            bail!(
                "kestrel-{name} would use prefix `{prefix}` ({}), the run file `{}`: they must agree",
                config.as_ref().map_or("its default".into(), |p| p.display().to_string()),
                cfg.bus.prefix
            );
        }
        daemons.push(Supervised {
            name: name.to_string(),
            program,
            config,
            child: None,
            started: Instant::now(),
            restarts: 0,
            backoff: Duration::from_millis(cfg.run.restart_initial_ms),
            restart_at: None,
        });
    }
    if daemons.is_empty() {
        bail!("no daemons configured in [run] daemons");
    }

    shutdown::install();
    for d in &mut daemons {
        spawn(d)?;
        eprintln!("kestrel run: started kestrel-{} (pid {})", d.name, d.child.as_ref().map_or(0, Child::id));
    }

    let initial = Duration::from_millis(cfg.run.restart_initial_ms);
    let max = Duration::from_millis(cfg.run.restart_max_ms);
    let stable = Duration::from_millis(cfg.run.stable_after_ms);
    let mut fatal = None;
    while !shutdown::requested() && fatal.is_none() {
        for d in &mut daemons {
            if let Some(child) = &mut d.child {
                let Ok(Some(status)) = child.try_wait() else { continue };
                d.child = None;
                // Exit code 2 is a configuration error: restarting cannot help.
                if status.code() == Some(2) {
                    fatal = Some(format!("kestrel-{} {}: its configuration is wrong (see its message above)", d.name, describe(status)));
                    break;
                }
                if d.started.elapsed() >= stable {
                    d.backoff = initial;
                }
                d.restarts += 1;
                eprintln!(
                    "kestrel run: kestrel-{} {}; restarting in {:.1} s (restart {})",
                    d.name,
                    describe(status),
                    d.backoff.as_secs_f64(),
                    d.restarts
                );
                d.restart_at = Some(Instant::now() + d.backoff);
                d.backoff = (d.backoff * 2).min(max);
            } else if d.restart_at.is_some_and(|t| Instant::now() >= t) {
                d.restart_at = None;
                match spawn(d) {
                    Ok(()) => eprintln!("kestrel run: restarted kestrel-{} (pid {})", d.name, d.child.as_ref().map_or(0, Child::id)),
                    Err(e) => {
                        eprintln!("kestrel run: {e:#}; trying again in {:.1} s", d.backoff.as_secs_f64());
                        d.restart_at = Some(Instant::now() + d.backoff);
                        d.backoff = (d.backoff * 2).min(max);
                    }
                }
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }

    eprintln!("kestrel run: stopping");
    let timeout = Duration::from_millis(cfg.run.stop_timeout_ms);
    // Reverse start order: producers first, the recorder last.
    for d in daemons.iter_mut().rev() {
        stop(d, timeout);
    }
    match fatal {
        Some(reason) => bail!(reason),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_run_file_is_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/kestrel.toml");
        let text = std::fs::read_to_string(&path).expect("config/kestrel.toml");
        let c: RunConfig = config::parse(&text, &path).expect("parses");
        let d = RunSection::default();
        assert_eq!(c.run.daemons, d.daemons);
        assert_eq!((c.run.restart_initial_ms, c.run.restart_max_ms, c.run.stop_timeout_ms), (d.restart_initial_ms, d.restart_max_ms, d.stop_timeout_ms));
    }

    #[test]
    fn an_unknown_daemon_is_named() {
        let e = config::parse::<RunConfig>("[run]\ndaemons = [\"imu\", \"gps\"]\n", Path::new("k.toml")).expect_err("unknown").to_string();
        assert!(e.contains("gps") && e.contains("run.daemons"), "{e}");
    }
}
