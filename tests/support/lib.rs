//! What the end-to-end tests share: where the binaries, the data and the Python oracles
//! are, a unique service prefix per test, and child processes that are killed and reaped
//! when a test ends, whatever way it ends.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// The repository root.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ has a parent").to_path_buf()
}

/// `../shared/data` beside the checkout: the real datasets.
pub fn data_dir() -> PathBuf {
    repo_root().join("../shared/data")
}

/// A binary of the workspace, from the profile directory this test was built in
/// (`tools/test` builds them all first).
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/e2e-<hash> -> target/<profile>/<name>
    let dir = exe.parent().and_then(Path::parent).expect("target/<profile>");
    let path = dir.join(name);
    assert!(
        path.is_file(),
        "{} is missing: build the binaries first (`cargo build --workspace --release --lib --bins --examples`, as tools/test does)",
        path.display()
    );
    path
}

/// The Python with the test oracles (`tools/setup-venv` makes it).
pub fn python() -> PathBuf {
    let path = repo_root().join(".venv/bin/python");
    assert!(path.is_file(), "{} is missing: run tools/setup-venv", path.display());
    path
}

/// A service prefix no other test (or earlier run) uses: services are global on the host.
pub fn unique_prefix(test: &str) -> String {
    let nanos =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.subsec_nanos()).unwrap_or(0);
    format!("kt_{test}_{}_{nanos}", std::process::id())
}

/// A fresh, empty directory under the system's temporary directory for a test's files.
/// It is removed when the test ends well; a failing test leaves it (its path is printed)
/// so the recording, logs and configs can be looked at. Declare it before the processes
/// that write into it: locals drop in reverse order, so they are killed first.
pub fn scratch_dir(test: &str) -> ScratchDir {
    let dir = tempfile::Builder::new().prefix(&format!("kestrel-test-{test}-")).tempdir().expect("create scratch dir");
    ScratchDir(dir)
}

/// A test's scratch directory: see [`scratch_dir`]. A `tempfile::TempDir` that is kept when
/// the test panics.
#[derive(Debug)]
pub struct ScratchDir(tempfile::TempDir);

impl std::ops::Deref for ScratchDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        self.0.path()
    }
}

impl AsRef<Path> for ScratchDir {
    fn as_ref(&self) -> &Path {
        self.0.path()
    }
}

impl AsRef<std::ffi::OsStr> for ScratchDir {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.0.path().as_os_str()
    }
}

impl Drop for ScratchDir {
    fn drop(&mut self) {
        if std::thread::panicking() {
            self.0.disable_cleanup(true);
            eprintln!("test files kept in {}", self.0.path().display());
        }
    }
}

/// A config file with a `[bus]` section for `prefix` plus `extra` TOML, in `dir`.
pub fn bus_config(dir: &Path, prefix: &str, extra: &str) -> PathBuf {
    let path = dir.join("kestrel.toml");
    std::fs::write(&path, format!("[bus]\nprefix = \"{prefix}\"\n{extra}")).expect("write config");
    path
}

/// A child process whose stdout lines and stderr arrive through channels; killed and
/// reaped on drop.
pub struct Proc {
    /// The process.
    pub child: Child,
    /// The program name, for messages.
    pub name: String,
    stdout: mpsc::Receiver<String>,
    stderr: std::sync::Arc<std::sync::Mutex<String>>,
}

impl Proc {
    /// Starts `cmd` with piped stdout and stderr.
    pub fn spawn(name: &str, cmd: &mut Command) -> Proc {
        cmd.stdout(Stdio::piped()).stderr(Stdio::piped()).stdin(Stdio::null());
        let mut child = cmd.spawn().unwrap_or_else(|e| panic!("cannot start {name}: {e}"));
        let (tx, rx) = mpsc::channel();
        let out = child.stdout.take().expect("piped stdout");
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let stderr = std::sync::Arc::new(std::sync::Mutex::new(String::new()));
        let sink = std::sync::Arc::clone(&stderr);
        let mut err = child.stderr.take().expect("piped stderr");
        std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            while let Ok(n) = err.read(&mut buf) {
                if n == 0 {
                    break;
                }
                if let Ok(mut s) = sink.lock() {
                    s.push_str(&String::from_utf8_lossy(&buf[..n]));
                }
            }
        });
        Proc { child, name: name.to_string(), stdout: rx, stderr }
    }

    /// The next stdout line, waiting at most `timeout`.
    pub fn line(&self, timeout: Duration) -> Option<String> {
        self.stdout.recv_timeout(timeout).ok()
    }

    /// All stdout lines until the process closes stdout or `timeout` passes.
    pub fn lines_until_eof(&self, timeout: Duration) -> Vec<String> {
        let deadline = Instant::now() + timeout;
        let mut lines = Vec::new();
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.stdout.recv_timeout(left) {
                Ok(l) => lines.push(l),
                Err(_) => return lines,
            }
        }
    }

    /// Everything written to stderr so far.
    pub fn stderr(&self) -> String {
        self.stderr.lock().map(|s| s.clone()).unwrap_or_default()
    }

    /// Waits for the exit, at most `timeout`; `None` if still running.
    pub fn wait_timeout(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Ok(Some(status)) = self.child.try_wait() {
                return Some(status);
            }
            if Instant::now() >= deadline {
                return None;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Sends `signal` (e.g. `libc::SIGTERM`).
    pub fn signal(&self, signal: i32) {
        // SAFETY: kill(2) on our own child's pid.
        unsafe { libc::kill(self.child.id() as i32, signal) };
    }

    /// SIGKILL, then reap.
    pub fn kill9(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
        }
        let _ = self.child.wait();
    }
}

/// The two cores, for tests that need them: tests that measure a rate, and tests that keep
/// both cores busy (a replay at full speed, the demo), take turns. On the 2-core CI machine
/// one of the latter beside one of the former starved the former's pipeline for about a
/// second (pose/live windows at 88 and 60 Hz in two tests at once), which says nothing
/// about either. Hold the guard for as long as the test measures or floods.
pub fn cores() -> std::sync::MutexGuard<'static, ()> {
    static CORES: std::sync::Mutex<()> = std::sync::Mutex::new(());
    // A test that failed while holding it leaves it poisoned; the next may still run.
    CORES.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Polls `f` every 10 ms until it returns `Some`, at most `timeout`.
pub fn wait_for<T>(timeout: Duration, mut f: impl FnMut() -> Option<T>) -> Option<T> {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(v) = f() {
            return Some(v);
        }
        if Instant::now() >= deadline {
            return None;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Runs `cmd` to completion, returning (status, stdout, stderr).
pub fn run(cmd: &mut Command) -> (ExitStatus, String, String) {
    let out = cmd.output().expect("run command");
    (out.status, String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

/// The subscribers of `service` (a full name, `<prefix>/<topic>`) in the output of
/// `kestrel list --json`; 0 when the service is not listed.
pub fn listed_subscribers(list_json: &str, service: &str) -> u64 {
    list_json
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .find(|v| v["service"] == service)
        .and_then(|v| v["subscribers"].as_u64())
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scratch_dir_is_removed_when_its_test_passes_and_kept_when_it_panics() {
        let passed = scratch_dir("passes");
        let path = passed.to_path_buf();
        std::fs::write(passed.join("f"), b"x").expect("write");
        drop(passed);
        assert!(!path.exists(), "{} left after a passing test", path.display());

        let kept = std::thread::spawn(|| {
            let dir = scratch_dir("panics");
            std::fs::write(dir.join("f"), b"x").expect("write");
            std::panic::panic_any(dir.to_path_buf());
        })
        .join()
        .expect_err("the thread panicked");
        let kept = kept.downcast::<PathBuf>().expect("the path");
        assert!(kept.join("f").is_file(), "{} removed although its test failed", kept.display());
        std::fs::remove_dir_all(*kept).expect("clean up");
    }
}
