//! The recorder's files: one [`RecordingWriter`] at a time, flushed and synced on a cadence,
//! rotated by size and time, and stopped (not crashed) when the disk is full.
//!
//! Crash safety: the open chunk is written at least every `flush_ms`, so a kill -9 loses at
//! most that much; `fdatasync` every `sync_ms` bounds a power loss. The sync runs on its
//! own thread, so a slow SD card never stalls the receive loop (whose subscriber buffers
//! hold about two seconds). A file cut short has no summary; readers read it linearly up
//! to its last complete chunk, and the next start recovers it ([`kestrel_recording::recover`]).
//!
//! Full disk: below `min_free_mib` the current file is finished cleanly (the reserve leaves
//! room for its summary); a write that fails anyway (ENOSPC: no reserve, or another process
//! filled the disk between two checks) abandons the file, cut back to its last complete
//! record. Either way every sample from then on is counted as dropped, the state is logged
//! (once, then every 10 s), and every `retry_ms` the recorder checks for space and resumes
//! in a new file. After ENOSPC, space has returned only once there is room for two chunks
//! above the reserve, so a disk that is still full does not get a new, empty file at every
//! retry; the abandoned file then gets its summary back ([`kestrel_recording::recover`]) in the
//! background, so the stop leaves one finished, readable file as the reserve stop does.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use kestrel_types::SampleRef;

use crate::config::RecorderConfig;
use kestrel_recording::free_bytes;
use kestrel_recording::recover::spawn_recovery;
use kestrel_recording::writer::{RecordingWriter, WriteError, WriterOptions};

/// Free bytes needed to (re)start writing: the reserve, and after the disk ran full room
/// for two chunks on top.
fn needed_to_write(min_free: u64, chunk_bytes: u64, after_no_space: bool) -> u64 {
    if after_no_space { min_free + 2 * chunk_bytes } else { min_free }
}

/// File indexes are four digits; past them a name collision is an error.
const MAX_INDEX: u32 = 10_000;

/// Totals over all files of a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SegmentStats {
    /// Samples that reached a file and were flushed or are in the open chunk.
    pub recorded: u64,
    /// Samples lost: received while no file could be written, or in the open chunk of a
    /// file whose write failed.
    pub dropped: u64,
    /// Files started.
    pub files: u64,
    /// Writes that failed (each abandons a file).
    pub write_errors: u64,
}

struct Open {
    writer: RecordingWriter,
    opened: Instant,
    last_flush: Instant,
    last_sync: Instant,
}

struct Waiting {
    reason: String,
    /// Free bytes needed to resume: the reserve, plus room for two chunks after ENOSPC.
    resume_at: u64,
    next_try: Instant,
    last_log: Instant,
    dropped_at_start: u64,
}

/// Syncs files on a thread of its own; at most one sync waits, a busier disk skips rounds.
struct Syncer {
    tx: Option<mpsc::SyncSender<(PathBuf, File)>>,
}

impl Syncer {
    fn new() -> Self {
        let (tx, rx) = mpsc::sync_channel::<(PathBuf, File)>(1);
        let spawned = std::thread::Builder::new().name("recorder-sync".into()).spawn(move || {
            for (path, file) in rx {
                if let Err(e) = file.sync_data() {
                    tracing::warn!(file = %path.display(), "fdatasync failed: {e}");
                }
            }
        });
        match spawned {
            Ok(_) => Self { tx: Some(tx) },
            Err(e) => {
                tracing::warn!("no sync thread ({e}): syncing on the receive loop");
                Self { tx: None }
            }
        }
    }

    /// Flushes `writer` and has its file synced; without the thread, syncs right here.
    fn sync(&self, writer: &mut RecordingWriter) -> Result<(), WriteError> {
        let Some(tx) = &self.tx else { return writer.sync() };
        writer.flush()?;
        if let Ok(file) = writer.file_handle() {
            // A sync still running means the disk is busy: this round is skipped.
            let _ = tx.try_send((writer.path().to_path_buf(), file));
        }
        Ok(())
    }
}

/// The files of one recorder run.
pub struct Segments {
    dir: PathBuf,
    name: String,
    session: String,
    options: WriterOptions,
    flush_every: Duration,
    sync_every: Option<Duration>,
    rotate_bytes: Option<u64>,
    rotate_after: Option<Duration>,
    min_free: u64,
    retry_every: Duration,
    chunk_bytes: u64,
    /// Files given up after ENOSPC, to be given their summary once space returns.
    abandoned: Vec<PathBuf>,
    next_index: u32,
    current: Option<Open>,
    waiting: Option<Waiting>,
    stats: SegmentStats,
    finished_files: Vec<PathBuf>,
    syncer: Syncer,
}

/// Why the recorder cannot start.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    /// The output directory cannot be created.
    #[error("cannot create the recording directory {}: {source}", dir.display())]
    Dir {
        /// The directory.
        dir: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The first file cannot be created for a reason other than a full disk.
    #[error(transparent)]
    Create(WriteError),
}

fn nonzero_ms(ms: u64) -> Option<Duration> {
    (ms > 0).then(|| Duration::from_millis(ms))
}

impl Segments {
    /// Prepares the output directory and opens the first file. A full disk is not an error
    /// (the recorder waits for space); an unwritable directory is.
    pub fn start(config: &RecorderConfig) -> Result<Self, StartError> {
        let o = &config.output;
        std::fs::create_dir_all(&o.dir).map_err(|source| StartError::Dir { dir: o.dir.clone(), source })?;
        let mut segments = Self {
            dir: o.dir.clone(),
            name: o.name.clone(),
            session: chrono::Utc::now().format("%Y%m%dT%H%M%SZ").to_string(),
            options: config.writer_options(),
            flush_every: config.flush_every(),
            sync_every: nonzero_ms(o.sync_ms),
            rotate_bytes: (o.rotate_mib > 0).then(|| o.rotate_mib * 1024 * 1024),
            rotate_after: (o.rotate_s > 0).then(|| Duration::from_secs(o.rotate_s)),
            min_free: o.min_free_mib * 1024 * 1024,
            retry_every: Duration::from_millis(o.retry_ms),
            chunk_bytes: o.chunk_kib * 1024,
            abandoned: Vec::new(),
            next_index: 0,
            current: None,
            waiting: None,
            stats: SegmentStats::default(),
            finished_files: Vec::new(),
            syncer: Syncer::new(),
        };
        match segments.open_next(Instant::now()) {
            Ok(()) => Ok(segments),
            Err(e) if e.is_no_space() => {
                segments.wait(Instant::now(), format!("{e}"), true);
                Ok(segments)
            }
            Err(e) => Err(StartError::Create(e)),
        }
    }

    /// Totals so far.
    pub fn stats(&self) -> SegmentStats {
        self.stats
    }

    /// The file being written, if any.
    pub fn current_path(&self) -> Option<&Path> {
        self.current.as_ref().map(|o| o.writer.path())
    }

    /// Files finished (or abandoned) so far, oldest first.
    pub fn finished_files(&self) -> &[PathBuf] {
        &self.finished_files
    }

    fn needed(&self, after_no_space: bool) -> u64 {
        needed_to_write(self.min_free, self.chunk_bytes, after_no_space)
    }

    fn has_space(&self) -> Result<(), String> {
        self.has(self.min_free)
    }

    fn has(&self, needed: u64) -> Result<(), String> {
        match free_bytes(&self.dir) {
            Ok(free) if free < needed && needed > self.min_free => Err(format!(
                "{} has {} KiB free, less than two chunks above output.min_free_mib = {}",
                self.dir.display(),
                free / 1024,
                self.min_free / (1024 * 1024)
            )),
            Ok(free) if free < needed => Err(format!(
                "{} has {} MiB free, below output.min_free_mib = {}",
                self.dir.display(),
                free / (1024 * 1024),
                self.min_free / (1024 * 1024)
            )),
            // Without statvfs the writes themselves tell when the disk is full.
            _ => Ok(()),
        }
    }

    /// Opens the next free `<name>_<session>_<index>.mcap`. An index taken already (another
    /// recorder started in the same second into the same directory, or this one restarted
    /// within it) is skipped: files are created exclusively, never reused.
    fn open_next(&mut self, now: Instant) -> Result<(), WriteError> {
        let (path, writer) = loop {
            let path = self.dir.join(format!("{}_{}_{:04}.mcap", self.name, self.session, self.next_index));
            self.next_index += 1;
            match RecordingWriter::new(&path, self.options.clone()) {
                Ok(writer) => break (path, writer),
                Err(WriteError::Create { source, .. })
                    if source.kind() == std::io::ErrorKind::AlreadyExists && self.next_index < MAX_INDEX => {}
                Err(e) => return Err(e),
            }
        };
        self.stats.files += 1;
        tracing::info!(file = %path.display(), "recording");
        self.current = Some(Open { writer, opened: now, last_flush: now, last_sync: now });
        Ok(())
    }

    fn wait(&mut self, now: Instant, reason: String, no_space: bool) {
        tracing::error!(dir = %self.dir.display(), "recording stopped, samples are dropped until space returns: {reason}");
        self.waiting = Some(Waiting {
            reason,
            resume_at: self.needed(no_space),
            next_try: now + self.retry_every,
            last_log: now,
            dropped_at_start: self.stats.dropped,
        });
    }

    /// A write failed: give the file up, count what it lost, and wait for space.
    fn fail(&mut self, now: Instant, e: WriteError) {
        self.stats.write_errors += 1;
        let no_space = e.is_no_space();
        if let Some(open) = self.current.take() {
            let path = open.writer.path().to_path_buf();
            let taken = open.writer.stats().samples;
            let lost = open.writer.abandon();
            self.stats.recorded = self.stats.recorded.saturating_sub(lost);
            self.stats.dropped += lost;
            if taken > lost {
                if no_space {
                    self.abandoned.push(path.clone());
                }
                self.finished_files.push(path);
            } else if let Err(e) = std::fs::remove_file(&path) {
                // Nothing of the run is in it: a file of just a header would be clutter.
                tracing::warn!(file = %path.display(), "cannot remove an empty recording: {e}");
            }
        }
        self.wait(now, e.to_string(), no_space);
    }

    fn close_current(&mut self, now: Instant) {
        if let Some(open) = self.current.take() {
            let path = open.writer.path().to_path_buf();
            let unflushed = open.writer.stats().unflushed_samples;
            match open.writer.finish() {
                Ok(stats) => {
                    tracing::info!(file = %path.display(), samples = stats.samples, bytes = stats.bytes, "file finished");
                    self.finished_files.push(path);
                }
                Err(e) => {
                    // finish() only fails writing, and then the open chunk is lost.
                    self.stats.recorded = self.stats.recorded.saturating_sub(unflushed);
                    self.stats.dropped += unflushed;
                    self.stats.write_errors += 1;
                    self.finished_files.push(path);
                    let no_space = e.is_no_space();
                    self.wait(now, e.to_string(), no_space);
                }
            }
        }
    }

    /// Writes one sample, or counts it as dropped while no file can be written.
    pub fn write(&mut self, log_time_ns: u64, sample: SampleRef<'_>) {
        let Some(open) = self.current.as_mut() else {
            self.stats.dropped += 1;
            return;
        };
        match open.writer.write(log_time_ns, sample) {
            Ok(()) => {
                self.stats.recorded += 1;
                if self.rotate_bytes.is_some_and(|limit| open.writer.stats().bytes >= limit) {
                    let now = Instant::now();
                    self.rotate(now);
                }
            }
            Err(e) => {
                self.stats.dropped += 1;
                self.fail(Instant::now(), e);
            }
        }
    }

    fn rotate(&mut self, now: Instant) {
        self.close_current(now);
        if self.waiting.is_none() {
            self.try_open(now);
        }
    }

    fn try_open(&mut self, now: Instant) {
        let needed = self.waiting.as_ref().map_or(self.min_free, |w| w.resume_at);
        if let Err(reason) = self.has(needed) {
            match self.waiting.as_mut() {
                Some(w) => w.next_try = now + self.retry_every,
                None => self.wait(now, reason, false),
            }
            return;
        }
        match self.open_next(now) {
            Ok(()) => {
                if let Some(w) = self.waiting.take() {
                    tracing::warn!(
                        dropped = self.stats.dropped - w.dropped_at_start,
                        after = %w.reason,
                        "recording resumed"
                    );
                }
                let abandoned = std::mem::take(&mut self.abandoned);
                if !abandoned.is_empty() {
                    spawn_recovery(abandoned);
                }
            }
            Err(e) => match self.waiting.as_mut() {
                Some(w) => {
                    w.next_try = now + self.retry_every;
                    w.resume_at = w.resume_at.max(needed_to_write(self.min_free, self.chunk_bytes, e.is_no_space()));
                }
                None => {
                    let no_space = e.is_no_space();
                    self.wait(now, e.to_string(), no_space);
                }
            },
        }
    }

    /// Housekeeping, called on every loop tick: retry after a full disk, stop before the
    /// disk fills, flush and sync on their cadence, rotate by time.
    pub fn tick(&mut self, now: Instant) {
        if let Some(w) = self.waiting.as_mut() {
            if now.duration_since(w.last_log) >= Duration::from_secs(10) {
                w.last_log = now;
                tracing::warn!(dropped = self.stats.dropped - w.dropped_at_start, reason = %w.reason, "still not recording");
            }
            if now >= w.next_try {
                self.try_open(now);
            }
            return;
        }
        let Some(open) = self.current.as_mut() else { return };
        let flush_due = now.duration_since(open.last_flush) >= self.flush_every;
        if flush_due {
            open.last_flush = now;
            if let Err(reason) = self.has_space() {
                self.close_current(now);
                if self.waiting.is_none() {
                    self.wait(now, reason, false);
                }
                return;
            }
        }
        let Some(open) = self.current.as_mut() else { return };
        let sync_due = self.sync_every.is_some_and(|every| now.duration_since(open.last_sync) >= every);
        let result = if sync_due {
            open.last_sync = now;
            self.syncer.sync(&mut open.writer)
        } else if flush_due && open.writer.stats().unflushed_samples > 0 {
            open.writer.flush()
        } else {
            Ok(())
        };
        if let Err(e) = result {
            self.fail(now, e);
            return;
        }
        if self.rotate_after.is_some_and(|after| now.duration_since(open.opened) >= after) {
            self.rotate(now);
        }
    }

    /// Finishes the current file (at shutdown).
    pub fn finish(&mut self) {
        self.close_current(Instant::now());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_name_taken_in_the_same_second_is_skipped_not_an_error() {
        // Regression: two recorders started in the same second into one directory, or a
        // restart within a second, failed with `File exists (os error 17)`.
        let scratch = tempfile::tempdir().expect("dir");
        let dir = scratch.path();
        let mut config = RecorderConfig::default();
        config.output.dir = dir.to_path_buf();
        // The names of this second and the next are taken already.
        let now = chrono::Utc::now();
        for t in [now, now + chrono::Duration::seconds(1)] {
            let name = format!("kestrel_{}_0000.mcap", t.format("%Y%m%dT%H%M%SZ"));
            std::fs::write(dir.join(name), b"someone else's").expect("taken");
        }
        let mut a = Segments::start(&config).expect("first");
        let mut b = Segments::start(&config).expect("second, same second");
        let (pa, pb) = (a.current_path().expect("a").to_path_buf(), b.current_path().expect("b").to_path_buf());
        assert_ne!(pa, pb);
        for p in [&pa, &pb] {
            assert!(!p.to_string_lossy().ends_with("_0000.mcap"), "{}", p.display());
        }
        a.finish();
        b.finish();
    }
}
