//! One supervised daemon: its child process, what it says, its restarts and its watchdog.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use crate::notify::{Notified, NotifySocket};
use crate::{Daemon, Error, RunSection};

/// The supervisor's timings, from `[run]`.
pub(crate) struct Timings {
    pub initial: Duration,
    pub max: Duration,
    pub stable: Duration,
    pub ready: Duration,
    pub watchdog: Option<Duration>,
    /// From SIGABRT to SIGKILL.
    pub abort_grace: Duration,
    /// From SIGTERM to SIGKILL.
    pub stop: Duration,
}

impl Timings {
    pub fn new(r: &RunSection) -> Self {
        let ms = Duration::from_millis;
        Self {
            initial: ms(r.restart_initial_ms),
            max: ms(r.restart_max_ms),
            stable: ms(r.stable_after_ms),
            ready: ms(r.ready_timeout_ms),
            watchdog: (r.watchdog_ms > 0).then(|| ms(r.watchdog_ms)),
            abort_grace: ms(r.stop_timeout_ms),
            stop: ms(r.stop_timeout_ms),
        }
    }
}

/// One run of a daemon: its process and what it has said.
pub(crate) struct Running {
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
    fn abort(&mut self, daemon: Daemon, why: &str) {
        if self.aborted_at.is_some() {
            return;
        }
        let status = self.status.as_deref().map(|s| format!(" (its last status: {s})")).unwrap_or_default();
        eprintln!("kestrel run: {} {why}{status}: aborting it (SIGABRT)", daemon.binary());
        signal(&self.child, libc::SIGABRT);
        // A stopped process would hold the signal pending.
        signal(&self.child, libc::SIGCONT);
        self.aborted_at = Some(Instant::now());
    }
}

/// One supervised daemon.
pub(crate) struct Supervised {
    pub daemon: Daemon,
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
    /// `daemon`, to be started from `program` with `--config config` (without: on its
    /// defaults), listening on `notify`.
    pub fn new(daemon: Daemon, program: PathBuf, config: Option<PathBuf>, notify: NotifySocket, t: &Timings) -> Self {
        Self { daemon, program, config, notify, run: None, restarts: 0, backoff: t.initial, restart_at: None }
    }

    /// Takes what the child said; tells whether it has just become ready.
    fn listen(&mut self) -> bool {
        let n = self.notify.take();
        self.run.as_mut().is_some_and(|r| r.heard(n))
    }

    /// It said `READY=1`.
    pub fn ready(&self) -> bool {
        self.run.as_ref().is_some_and(|r| r.ready)
    }

    /// Whether the next daemon may start: this one is ready, has ended, or is being aborted.
    pub fn settled(&self) -> bool {
        self.run.as_ref().is_none_or(|r| r.ready || r.aborted_at.is_some())
    }

    fn pid(&self) -> u32 {
        self.run.as_ref().map_or(0, |r| r.child.id())
    }

    /// The next start after the backoff, which then doubles up to `max`.
    fn restart_later(&mut self, max: Duration) {
        self.restart_at = Some(Instant::now() + self.backoff);
        self.backoff = (self.backoff * 2).min(max);
    }

    /// The first start; false when it failed: it is then tried again after the backoff,
    /// as a restart that failed, and the daemons after it start meanwhile.
    pub fn start(&mut self, t: &Timings) -> bool {
        match self.spawn(t.watchdog) {
            Ok(()) => {
                eprintln!("kestrel run: started {} (pid {})", self.daemon.binary(), self.pid());
                true
            }
            Err(e) => {
                self.retry_later(&e, t.max);
                false
            }
        }
    }

    /// Starting failed with `e`: tried again after the backoff.
    fn retry_later(&mut self, e: &std::io::Error, max: Duration) {
        eprintln!(
            "kestrel run: starting {}: {e}; trying again in {:.1} s",
            self.program.display(),
            self.backoff.as_secs_f64()
        );
        self.restart_later(max);
    }

    fn spawn(&mut self, watchdog: Option<Duration>) -> std::io::Result<()> {
        let mut cmd = Command::new(&self.program);
        if let Some(c) = &self.config {
            cmd.arg("--config").arg(c);
        }
        // What a previous run of this daemon said is no news about the new one.
        self.notify.take();
        cmd.env("NOTIFY_SOCKET", self.notify.path()).env_remove("WATCHDOG_PID");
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
        let mut child = cmd.spawn()?;
        for stream in [
            child.stdout.take().map(|s| Box::new(s) as Box<dyn std::io::Read + Send>),
            child.stderr.take().map(|s| Box::new(s) as _),
        ]
        .into_iter()
        .flatten()
        {
            let name = self.daemon.name();
            std::thread::spawn(move || {
                for line in BufReader::new(stream).lines() {
                    let Ok(line) = line else { break };
                    eprintln!("[{name}] {line}");
                }
            });
        }
        let now = Instant::now();
        self.run = Some(Running {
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

    /// One look: reaps a child that ended (and schedules its restart, or returns why the
    /// whole run must end), restarts one whose delay is over, and aborts one that is not
    /// ready in time or has stopped pinging its watchdog.
    pub fn supervise(&mut self, t: &Timings) -> Result<(), Error> {
        let binary = self.daemon.binary();
        if self.listen() {
            eprintln!(
                "kestrel run: {binary} ready ({:.2} s)",
                self.run.as_ref().map_or(0.0, |r| r.started.elapsed().as_secs_f64())
            );
        }
        let Some(r) = &mut self.run else {
            if self.restart_at.is_some_and(|at| Instant::now() >= at) {
                self.restart_at = None;
                match self.spawn(t.watchdog) {
                    Ok(()) => eprintln!("kestrel run: restarted {binary} (pid {})", self.pid()),
                    Err(e) => self.retry_later(&e, t.max),
                }
            }
            return Ok(());
        };
        match r.child.try_wait() {
            Ok(Some(status)) => {
                let ran = r.started.elapsed();
                self.run = None;
                // Exit code 2: a configuration error, or another pipeline on the prefix;
                // restarting cannot help.
                if status.code() == Some(2) {
                    return Err(Error::CannotRun { daemon: self.daemon, status });
                }
                if ran >= t.stable {
                    self.backoff = t.initial;
                }
                self.restarts += 1;
                eprintln!(
                    "kestrel run: {binary} {}; restarting in {:.1} s (restart {})",
                    describe(status),
                    self.backoff.as_secs_f64(),
                    self.restarts
                );
                self.restart_later(t.max);
            }
            Ok(None) => {
                if let Some(at) = r.aborted_at {
                    if at.elapsed() >= t.abort_grace {
                        eprintln!("kestrel run: {binary} did not end on SIGABRT: killing it");
                        let _ = r.child.kill();
                    }
                } else if !r.ready && r.started.elapsed() >= t.ready {
                    r.abort(self.daemon, &format!("did not report ready within {:.1} s", t.ready.as_secs_f64()));
                } else if let Some(w) = t.watchdog
                    && r.ready
                    && !r.stopping
                    && r.last_ping.elapsed() >= w
                {
                    r.abort(
                        self.daemon,
                        &format!("sent no watchdog ping for {:.1} s (hung?)", r.last_ping.elapsed().as_secs_f64()),
                    );
                }
            }
            Err(e) => eprintln!("kestrel run: cannot wait for {binary}: {e}"),
        }
        Ok(())
    }

    /// Stops it: SIGTERM, then SIGKILL after `timeout`.
    pub fn stop(&mut self, timeout: Duration) {
        let Some(Running { mut child, .. }) = self.run.take() else { return };
        let binary = self.daemon.binary();
        signal(&child, libc::SIGTERM);
        let deadline = Instant::now() + timeout;
        loop {
            match child.try_wait() {
                Ok(Some(status)) => {
                    if !status.success() {
                        eprintln!("kestrel run: {binary} {} while stopping", describe(status));
                    }
                    return;
                }
                Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(10)),
                _ => {
                    eprintln!("kestrel run: {binary} did not stop within {timeout:?}: killing it");
                    let _ = child.kill();
                    let _ = child.wait();
                    return;
                }
            }
        }
    }
}

/// How a child ended, as the log says it.
pub(crate) fn describe(status: ExitStatus) -> String {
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
