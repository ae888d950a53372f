//! `kestrel run [--config FILE]`: starts the configured daemons as child processes,
//! restarts one that dies (with backoff, and says so), and stops them all cleanly on
//! Ctrl-C or SIGTERM: acquisition first, so that the estimator, mapper and recorder still
//! take what was already published, the recorder last.
//!
//! The run file names the daemons; each reads `<name>.toml` from the run file's directory
//! (the default files in `config/` run the whole pipeline on the simulator).
//!
//! Each daemon gets its own notify socket (`NOTIFY_SOCKET`, systemd's protocol, which the
//! daemons speak anyway): the next daemon starts only once the one before has said
//! `READY=1`, that is, has opened its ports, so a recorder or estimator is subscribed
//! before anything it consumes is published. A ready daemon that stops pinging its
//! watchdog for `watchdog_ms` is hung: it gets SIGABRT (a core dump shows where), SIGKILL
//! if that does not end it, and is restarted, as systemd does with `WatchdogSec`. When all
//! are started `kestrel run` says `READY=1` itself, so it can run as one `Type=notify`
//! unit.

use std::io::{BufRead, BufReader};
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use kestrel_runtime::config::{self, BusConfig, Invalid, Validate, check_range};
use kestrel_runtime::shutdown;
use kestrel_runtime::systemd::Systemd;
use kestrel_types::Topic;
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

/// The topic a daemon is the one publisher of (the recorder publishes nothing).
fn output_of(daemon: &str) -> Option<Topic> {
    match daemon {
        "imu" => Some(Topic::ImuRaw),
        "lidar" => Some(Topic::LidarScan),
        "estimator" => Some(Topic::PoseLive),
        "mapper" => Some(Topic::Map),
        _ => None,
    }
}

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
    /// How long a daemon may take to report ready (`READY=1`) before it is killed and
    /// restarted, ms; the next daemon starts when it is ready or this has passed.
    pub ready_timeout_ms: u64,
    /// A ready daemon that does not ping its watchdog for this long is hung: it is
    /// aborted and restarted, ms (0: no watchdog). The systemd units use 5 s.
    pub watchdog_ms: u64,
}

impl Default for RunSection {
    fn default() -> Self {
        Self {
            daemons: DAEMONS.iter().map(|d| d.to_string()).collect(),
            restart_initial_ms: 500,
            restart_max_ms: 30_000,
            stable_after_ms: 60_000,
            stop_timeout_ms: 5_000,
            ready_timeout_ms: 30_000,
            watchdog_ms: 5_000,
        }
    }
}

impl Validate for RunConfig {
    fn validate(&self) -> Result<(), Invalid> {
        self.bus.validate()?;
        let r = &self.run;
        for d in &r.daemons {
            if !DAEMONS.contains(&d.as_str()) {
                return Err(Invalid::new(
                    "run.daemons",
                    format!("`{d}` is not a kestrel daemon ({})", DAEMONS.join(", ")),
                ));
            }
        }
        check_range("run.restart_initial_ms", r.restart_initial_ms, 10, 600_000)?;
        check_range("run.restart_max_ms", r.restart_max_ms, r.restart_initial_ms, 3_600_000)?;
        check_range("run.stable_after_ms", r.stable_after_ms, 0, 86_400_000)?;
        check_range("run.stop_timeout_ms", r.stop_timeout_ms, 100, 600_000)?;
        check_range("run.ready_timeout_ms", r.ready_timeout_ms, 100, 600_000)?;
        if r.watchdog_ms != 0 {
            // The daemons ping at half the interval from loops that tick every 100 ms or so.
            check_range("run.watchdog_ms", r.watchdog_ms, 500, 600_000)?;
        }
        Ok(())
    }
}

/// The end of systemd's notify protocol that a daemon's messages arrive at: one datagram
/// socket per daemon, so who sent a message needs no credentials.
struct NotifySocket {
    socket: UnixDatagram,
    path: PathBuf,
}

/// What a daemon said since the last look.
#[derive(Debug, Default, PartialEq)]
struct Notified {
    ready: bool,
    watchdog: bool,
    stopping: bool,
    status: Option<String>,
}

impl NotifySocket {
    fn bind(path: PathBuf) -> Result<Self> {
        let _ = std::fs::remove_file(&path);
        let socket =
            UnixDatagram::bind(&path).with_context(|| format!("binding the notify socket {}", path.display()))?;
        socket.set_nonblocking(true)?;
        Ok(Self { socket, path })
    }

    /// Every message waiting, folded together (a datagram holds newline-separated
    /// `KEY=value` assignments).
    fn take(&self) -> Notified {
        let mut n = Notified::default();
        let mut buf = [0u8; 4096];
        while let Ok(len) = self.socket.recv(&mut buf) {
            for line in String::from_utf8_lossy(&buf[..len]).lines() {
                match line.split_once('=') {
                    Some(("READY", "1")) => n.ready = true,
                    Some(("WATCHDOG", "1")) => n.watchdog = true,
                    Some(("STOPPING", "1")) => n.stopping = true,
                    Some(("STATUS", text)) => n.status = Some(text.to_string()),
                    _ => {}
                }
            }
        }
        n
    }
}

impl Drop for NotifySocket {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// The private directory of the notify sockets, removed at exit.
struct SocketDir(PathBuf);

impl SocketDir {
    fn create() -> Result<Self> {
        use std::os::unix::fs::DirBuilderExt;
        let dir = std::env::var_os("RUNTIME_DIRECTORY")
            .or_else(|| std::env::var_os("XDG_RUNTIME_DIR"))
            .map_or_else(std::env::temp_dir, PathBuf::from)
            .join(format!("kestrel-run-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::DirBuilder::new().mode(0o700).create(&dir).with_context(|| format!("creating {}", dir.display()))?;
        Ok(Self(dir))
    }
}

impl Drop for SocketDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// One run of a daemon: its process and what it has said.
struct Running {
    child: Child,
    started: Instant,
    /// `READY=1` arrived.
    ready: bool,
    /// Its last watchdog ping (or `READY=1`).
    last_ping: Instant,
    /// It said `STOPPING=1`: no more watchdog.
    stopping: bool,
    /// Its last `STATUS=`, told when it is aborted.
    status: Option<String>,
    /// SIGABRT sent (hung, or not ready in time) at this instant; SIGKILL follows.
    aborted_at: Option<Instant>,
}

impl Running {
    /// Takes what was said; tells whether it has just become ready.
    fn heard(&mut self, n: Notified) -> bool {
        if n.status.is_some() {
            self.status = n.status;
        }
        self.stopping |= n.stopping;
        if n.watchdog || n.ready {
            self.last_ping = Instant::now();
        }
        let became_ready = n.ready && !self.ready;
        self.ready |= n.ready;
        became_ready
    }

    /// SIGABRT now, because of `why` (once; SIGKILL follows if it does not end).
    fn abort(&mut self, name: &str, why: &str) {
        if self.aborted_at.is_some() {
            return;
        }
        let status = self.status.as_deref().map(|s| format!(" (its last status: {s})")).unwrap_or_default();
        eprintln!("kestrel run: kestrel-{name} {why}{status}: aborting it (SIGABRT)");
        signal(&self.child, libc::SIGABRT);
        // A stopped process would hold the signal pending.
        signal(&self.child, libc::SIGCONT);
        self.aborted_at = Some(Instant::now());
    }
}

/// One supervised daemon.
struct Supervised {
    name: String,
    program: PathBuf,
    config: Option<PathBuf>,
    notify: NotifySocket,
    /// The current run; `None` while it waits to be (re)started.
    run: Option<Running>,
    restarts: u32,
    backoff: Duration,
    restart_at: Option<Instant>,
}

impl Supervised {
    /// Takes what the child said; tells whether it has just become ready.
    fn listen(&mut self) -> bool {
        let n = self.notify.take();
        self.run.as_mut().is_some_and(|r| r.heard(n))
    }

    fn ready(&self) -> bool {
        self.run.as_ref().is_some_and(|r| r.ready)
    }

    fn pid(&self) -> u32 {
        self.run.as_ref().map_or(0, |r| r.child.id())
    }

    /// The next start after the backoff, which then doubles up to `max`.
    fn restart_later(&mut self, max: Duration) {
        self.restart_at = Some(Instant::now() + self.backoff);
        self.backoff = (self.backoff * 2).min(max);
    }

    /// Starting failed with `e`: tried again after the backoff.
    fn retry_later(&mut self, e: &anyhow::Error, max: Duration) {
        eprintln!("kestrel run: {e:#}; trying again in {:.1} s", self.backoff.as_secs_f64());
        self.restart_later(max);
    }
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

fn spawn(d: &mut Supervised, watchdog: Option<Duration>) -> Result<()> {
    let mut cmd = Command::new(&d.program);
    if let Some(c) = &d.config {
        cmd.arg("--config").arg(c);
    }
    // What a previous run of this daemon said is no news about the new one.
    d.notify.take();
    cmd.env("NOTIFY_SOCKET", &d.notify.path).env_remove("WATCHDOG_PID");
    match watchdog {
        Some(w) => cmd.env("WATCHDOG_USEC", w.as_micros().to_string()),
        None => cmd.env_remove("WATCHDOG_USEC"),
    };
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
    for stream in [
        child.stdout.take().map(|s| Box::new(s) as Box<dyn std::io::Read + Send>),
        child.stderr.take().map(|s| Box::new(s) as _),
    ]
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
    let now = Instant::now();
    d.run = Some(Running {
        child,
        started: now,
        ready: false,
        last_ping: now,
        stopping: false,
        status: None,
        aborted_at: None,
    });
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
    let Some(Running { mut child, .. }) = d.run.take() else { return };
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

/// The supervisor's timings, from `[run]`.
struct Timings {
    initial: Duration,
    max: Duration,
    stable: Duration,
    ready: Duration,
    watchdog: Option<Duration>,
    /// From SIGABRT to SIGKILL.
    abort_grace: Duration,
}

impl Timings {
    fn new(r: &RunSection) -> Self {
        let ms = Duration::from_millis;
        Self {
            initial: ms(r.restart_initial_ms),
            max: ms(r.restart_max_ms),
            stable: ms(r.stable_after_ms),
            ready: ms(r.ready_timeout_ms),
            watchdog: (r.watchdog_ms > 0).then(|| ms(r.watchdog_ms)),
            abort_grace: ms(r.stop_timeout_ms),
        }
    }
}

/// One look at `d`: reaps a child that ended (and schedules its restart, or returns why
/// the whole run must end), restarts one whose delay is over, and aborts one that is not
/// ready in time or has stopped pinging its watchdog.
fn supervise(d: &mut Supervised, t: &Timings) -> Option<String> {
    if d.listen() {
        eprintln!(
            "kestrel run: kestrel-{} ready ({:.2} s)",
            d.name,
            d.run.as_ref().map_or(0.0, |r| r.started.elapsed().as_secs_f64())
        );
    }
    let Some(r) = &mut d.run else {
        if d.restart_at.is_some_and(|at| Instant::now() >= at) {
            d.restart_at = None;
            match spawn(d, t.watchdog) {
                Ok(()) => eprintln!("kestrel run: restarted kestrel-{} (pid {})", d.name, d.pid()),
                Err(e) => d.retry_later(&e, t.max),
            }
        }
        return None;
    };
    match r.child.try_wait() {
        Ok(Some(status)) => {
            let ran = r.started.elapsed();
            d.run = None;
            // Exit code 2: a configuration error, or another pipeline on the prefix;
            // restarting cannot help.
            if status.code() == Some(2) {
                return Some(format!(
                    "kestrel-{} {}: it cannot run as configured (see its message above)",
                    d.name,
                    describe(status)
                ));
            }
            if ran >= t.stable {
                d.backoff = t.initial;
            }
            d.restarts += 1;
            eprintln!(
                "kestrel run: kestrel-{} {}; restarting in {:.1} s (restart {})",
                d.name,
                describe(status),
                d.backoff.as_secs_f64(),
                d.restarts
            );
            d.restart_later(t.max);
        }
        Ok(None) => {
            if let Some(at) = r.aborted_at {
                if at.elapsed() >= t.abort_grace {
                    eprintln!("kestrel run: kestrel-{} did not end on SIGABRT: killing it", d.name);
                    let _ = r.child.kill();
                }
            } else if !r.ready && r.started.elapsed() >= t.ready {
                r.abort(&d.name, &format!("did not report ready within {:.1} s", t.ready.as_secs_f64()));
            } else if let Some(w) = t.watchdog
                && r.ready
                && !r.stopping
                && r.last_ping.elapsed() >= w
            {
                r.abort(
                    &d.name,
                    &format!("sent no watchdog ping for {:.1} s (hung?)", r.last_ping.elapsed().as_secs_f64()),
                );
            }
        }
        Err(e) => eprintln!("kestrel run: cannot wait for kestrel-{}: {e}", d.name),
    }
    None
}

/// How often the supervisor looks at its daemons.
const LOOK_EVERY: Duration = Duration::from_millis(20);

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

    let t = Timings::new(&cfg.run);
    let sockets = SocketDir::create()?;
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
            notify: NotifySocket::bind(sockets.0.join(format!("{name}.sock")))?,
            run: None,
            restarts: 0,
            backoff: t.initial,
            restart_at: None,
        });
    }
    if daemons.is_empty() {
        bail!("no daemons configured in [run] daemons");
    }
    // A second pipeline on the prefix is refused before anything starts (each daemon
    // checks again for itself).
    let bus = kestrel_runtime::bus::Bus::new(&format!("kestrel-run-{}", std::process::id()), &cfg.bus.prefix)?;
    for d in &daemons {
        if let Some(topic) = output_of(&d.name) {
            bus.claim(topic).with_context(|| format!("kestrel-{} cannot start", d.name))?;
        }
    }
    drop(bus);

    shutdown::install();
    let mut me = Systemd::from_env();
    let mut fatal = None;
    // One after the other, each once ready (or given up on: then it is supervised like one
    // that died, and the next starts anyway).
    'start: for i in 0..daemons.len() {
        let d = &mut daemons[i];
        match spawn(d, t.watchdog) {
            Ok(()) => eprintln!("kestrel run: started kestrel-{} (pid {})", d.name, d.pid()),
            Err(e) => {
                // As a restart that failed: tried again later, the others start now.
                d.retry_later(&e, t.max);
                continue;
            }
        }
        loop {
            for d in &mut daemons[..=i] {
                fatal = supervise(d, &t);
                if fatal.is_some() {
                    break 'start;
                }
            }
            let d = &daemons[i];
            if shutdown::requested() {
                break 'start;
            }
            // Ready, ended, or being aborted: the next one starts.
            if d.run.as_ref().is_none_or(|r| r.ready || r.aborted_at.is_some()) {
                break;
            }
            me.tick();
            std::thread::sleep(LOOK_EVERY);
        }
    }
    if fatal.is_none() && !shutdown::requested() {
        let ready = daemons.iter().filter(|d| d.ready()).count();
        eprintln!("kestrel run: {ready} of {} daemons ready", daemons.len());
        me.ready();
        me.status(&format!("{ready} of {} daemons ready", daemons.len()));
    }

    while !shutdown::requested() && fatal.is_none() {
        for d in &mut daemons {
            fatal = supervise(d, &t);
            if fatal.is_some() {
                break;
            }
        }
        me.tick();
        std::thread::sleep(LOOK_EVERY);
    }

    eprintln!("kestrel run: stopping");
    me.stopping();
    let timeout = Duration::from_millis(cfg.run.stop_timeout_ms);
    // Reverse start order: producers first, the recorder last.
    for d in daemons.iter_mut().rev() {
        stop(d, timeout);
    }
    drop(daemons);
    drop(sockets);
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
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../config/kestrel.toml");
        let text = std::fs::read_to_string(&path).expect("config/kestrel.toml");
        let c: RunConfig = config::parse(&text, &path).expect("parses");
        let d = RunSection::default();
        assert_eq!(c.run.daemons, d.daemons);
        let timings = |r: &RunSection| {
            (
                r.restart_initial_ms,
                r.restart_max_ms,
                r.stable_after_ms,
                r.stop_timeout_ms,
                r.ready_timeout_ms,
                r.watchdog_ms,
            )
        };
        assert_eq!(timings(&c.run), timings(&d));
    }

    #[test]
    fn notify_messages_are_folded_together() {
        let dir = SocketDir::create().expect("dir");
        let n = NotifySocket::bind(dir.0.join("t.sock")).expect("bind");
        let to = UnixDatagram::unbound().expect("socket");
        assert_eq!(n.take(), Notified::default());
        for m in ["READY=1\nSTATUS=starting", "WATCHDOG=1", "STATUS=fine=yes\nX=1", "WATCHDOG=trigger"] {
            to.send_to(m.as_bytes(), &n.path).expect("send");
        }
        assert_eq!(
            n.take(),
            Notified { ready: true, watchdog: true, stopping: false, status: Some("fine=yes".into()) }
        );
        assert_eq!(n.take(), Notified::default());
    }

    #[test]
    fn a_watchdog_shorter_than_the_daemons_can_ping_is_refused() {
        let e = config::parse::<RunConfig>("[run]\nwatchdog_ms = 100\n", Path::new("k.toml"))
            .expect_err("too short")
            .to_string();
        assert!(e.contains("run.watchdog_ms"), "{e}");
        assert!(config::parse::<RunConfig>("[run]\nwatchdog_ms = 0\n", Path::new("k.toml")).is_ok());
    }

    #[test]
    fn an_unknown_daemon_is_named() {
        let e = config::parse::<RunConfig>("[run]\ndaemons = [\"imu\", \"gps\"]\n", Path::new("k.toml"))
            .expect_err("unknown")
            .to_string();
        assert!(e.contains("gps") && e.contains("run.daemons"), "{e}");
    }
}
