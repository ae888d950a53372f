//! The estimator's checkpoint file: the state a restarted kestrel-estimator goes on from
//! (issue: a restarted estimator started again at the origin, "initialising", and an
//! autopilot would have seen the vehicle jump home).
//!
//! Every `[checkpoint] interval_ms` the receive loop hands the method's
//! [`Checkpoint`] to a writer thread through a one-slot channel (never waiting: a slot
//! still full is skipped); the thread writes it as JSON to a temporary file and renames it
//! over the checkpoint, so a reader sees a whole old one or a whole new one. At start-up a
//! checkpoint of this boot (`/proc/sys/kernel/random/boot_id`), at most `max_age_s` old,
//! is resumed; anything else is logged and ignored, never fatal.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::time::{Duration, Instant};

use kestrel_method::estimator::Checkpoint;
use kestrel_method::{Estimator, Input};
use kestrel_types::clock;
use serde::{Deserialize, Serialize};

use crate::config::CheckpointSection;

/// The file's content.
#[derive(Debug, Serialize, Deserialize)]
struct File {
    /// The kernel's boot id: `CLOCK_MONOTONIC` stamps of another boot mean nothing here.
    boot_id: String,
    checkpoint: Checkpoint,
}

fn boot_id() -> String {
    std::fs::read_to_string("/proc/sys/kernel/random/boot_id").map(|s| s.trim().to_string()).unwrap_or_default()
}

/// Where the checkpoint of the pipeline on `prefix` lives: `[checkpoint] dir`, else the
/// unit's state directory (`$STATE_DIRECTORY`, systemd's `StateDirectory=`), else
/// `$XDG_RUNTIME_DIR`, else the temporary directory.
pub fn path(section: &CheckpointSection, prefix: &str) -> PathBuf {
    let dir = if section.dir.is_empty() {
        let env = |k: &str| std::env::var_os(k).filter(|v| !v.is_empty());
        env("STATE_DIRECTORY")
            .map(|v| PathBuf::from(v.to_string_lossy().split(':').next().unwrap_or_default()))
            .or_else(|| env("XDG_RUNTIME_DIR").map(PathBuf::from))
            .unwrap_or_else(std::env::temp_dir)
    } else {
        PathBuf::from(&section.dir)
    };
    dir.join(format!("kestrel-estimator.{prefix}.checkpoint"))
}

/// Why a checkpoint found at start-up is not resumed.
fn refuse(path: &Path, max_age_s: f64) -> Result<Checkpoint, String> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Err("none written yet".into()),
        Err(e) => return Err(format!("unreadable: {e}")),
    };
    let file: File = serde_json::from_str(&text).map_err(|e| format!("not a checkpoint: {e}"))?;
    if file.boot_id != boot_id() {
        return Err("written before the last boot".into());
    }
    let now = clock::monotonic_ns();
    let c = file.checkpoint;
    if c.stamp_ns > now {
        return Err("stamped in the future".into());
    }
    let age_s = (now - c.stamp_ns) as f64 * 1e-9;
    if age_s > max_age_s {
        return Err(format!("{age_s:.3} s old, more than checkpoint.max_age_s = {max_age_s}"));
    }
    if !c.is_sane() {
        return Err("holds a non-finite number or a quaternion that is not a rotation".into());
    }
    Ok(c)
}

/// The checkpoint at `path` if there is a usable one (else says why not).
pub fn load(path: &Path, max_age_s: f64) -> Option<Checkpoint> {
    refuse(path, max_age_s)
        .map_err(|why| tracing::info!(file = %path.display(), "starting at the origin: checkpoint {why}"))
        .ok()
}

/// Resumes from `checkpoint` when the first IMU sample, stamped `first_ns`, continues it:
/// later than its stamp, by at most `max_age_s` (a replay of an older recording, or a
/// sensor whose clock restarted, begins afresh instead of being refused as going back in
/// time). Says which.
pub fn resume(input: &mut Input, checkpoint: &Checkpoint, first_ns: u64, max_age_s: f64) {
    let after_s = first_ns as f64 * 1e-9 - checkpoint.stamp_ns as f64 * 1e-9;
    if !(after_s > 0.0 && after_s <= max_age_s) {
        tracing::info!(after_s, "starting at the origin: the first IMU sample does not continue the checkpoint");
        return;
    }
    if input.resume(checkpoint) {
        tracing::info!(
            gap_ms = after_s * 1e3,
            position_m = ?checkpoint.position_m,
            correction_epoch = checkpoint.correction_epoch,
            "resumed from the last checkpoint; pose/live is degraded until the next standstill"
        );
    }
}

/// Hands checkpoints to the writer thread, at most one per interval.
pub struct Writer {
    slot: Option<SyncSender<Checkpoint>>,
    interval: Duration,
    last: Option<Instant>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Writer {
    /// Starts the writer thread for `path`; with `interval_ms = 0` nothing is written.
    pub fn start(path: PathBuf, interval_ms: u64) -> Self {
        if interval_ms == 0 {
            return Self { slot: None, interval: Duration::ZERO, last: None, thread: None };
        }
        let (tx, rx) = sync_channel(1);
        let thread = std::thread::Builder::new()
            .name("checkpoint".into())
            .spawn(move || write_loop(&path, &rx))
            .map_err(|e| tracing::warn!("no checkpoint writer thread: {e}"))
            .ok();
        Self { slot: thread.as_ref().map(|_| tx), interval: Duration::from_millis(interval_ms), last: None, thread }
    }

    /// Offers the estimator's state if an interval has passed. Never waits.
    pub fn offer(&mut self, estimator: &Estimator) {
        let Some(slot) = &self.slot else { return };
        if self.last.is_some_and(|t| t.elapsed() < self.interval) {
            return;
        }
        let Some(c) = estimator.checkpoint() else { return };
        self.last = Some(Instant::now());
        if let Err(TrySendError::Disconnected(_)) = slot.try_send(c) {
            self.slot = None;
        }
    }

    /// The last state (at the stop), written before returning.
    pub fn finish(mut self, estimator: &Estimator) {
        if let (Some(slot), Some(c)) = (self.slot.take(), estimator.checkpoint()) {
            let _ = slot.send(c);
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn write_loop(path: &Path, rx: &Receiver<Checkpoint>) {
    let boot_id = boot_id();
    let tmp = path.with_extension("checkpoint.tmp");
    let mut failures = 0u64;
    while let Ok(checkpoint) = rx.recv() {
        let file = File { boot_id: boot_id.clone(), checkpoint };
        let written = serde_json::to_vec(&file)
            .map_err(std::io::Error::other)
            .and_then(|bytes| std::fs::write(&tmp, bytes))
            .and_then(|()| std::fs::rename(&tmp, path));
        if let Err(e) = written {
            failures += 1;
            if failures.is_power_of_two() {
                tracing::warn!(file = %path.display(), failures, "cannot write the checkpoint: {e}");
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn checkpoint(stamp_ns: u64) -> Checkpoint {
        Checkpoint {
            stamp_ns,
            world_from_body: [1.0, 0.0, 0.0, 0.0],
            position_m: [1.0, 2.0, 0.0],
            velocity_m_s: [0.5, 0.0, 0.0],
            gyro_bias_rad_s: [0.0; 3],
            accel_bias_up_m_s2: 0.0,
            accel_bias_m_s2: [0.0; 3],
            interval_s: 0.004,
            correction_epoch: 3,
        }
    }

    fn write(path: &Path, boot_id: &str, c: Checkpoint) {
        std::fs::write(path, serde_json::to_vec(&File { boot_id: boot_id.into(), checkpoint: c }).expect("JSON"))
            .expect("write");
    }

    #[test]
    fn only_a_recent_whole_checkpoint_of_this_boot_is_resumed() {
        let dir = tempfile::tempdir().expect("dir");
        let path = dir.path().join("c.checkpoint");
        assert!(refuse(&path, 3.0).expect_err("missing").contains("none written"));
        std::fs::write(&path, b"{\"boot_id\": \"x\", \"checkpo").expect("write");
        assert!(refuse(&path, 3.0).expect_err("torn").contains("not a checkpoint"));
        let now = clock::monotonic_ns();
        write(&path, "another boot", checkpoint(now));
        assert!(refuse(&path, 3.0).expect_err("other boot").contains("before the last boot"));
        write(&path, &boot_id(), checkpoint(now.saturating_sub(5_000_000_000)));
        assert!(refuse(&path, 3.0).expect_err("old").contains("max_age_s"));
        write(&path, &boot_id(), checkpoint(now + 60_000_000_000));
        assert!(refuse(&path, 3.0).expect_err("future").contains("future"));
        write(&path, &boot_id(), Checkpoint { velocity_m_s: [f64::INFINITY, 0.0, 0.0], ..checkpoint(now) });
        assert!(refuse(&path, 3.0).is_err());
        // What the writer thread writes (replacing the file whole) is resumed.
        std::fs::write(&path, b"garbage").expect("write");
        let (tx, rx) = sync_channel(1);
        tx.send(checkpoint(clock::monotonic_ns())).expect("slot");
        drop(tx);
        write_loop(&path, &rx);
        assert_eq!(refuse(&path, 3.0).expect("recent").correction_epoch, 3);
        assert!(!path.with_extension("checkpoint.tmp").exists());
    }
}
