//! Giving a recording that was cut short (recorder killed, power loss, full disk) its
//! summary back: every complete message is copied into a new, finished file that replaces
//! the old one, so tools that need the index (seeking readers, `make_reader` in Python)
//! open it too. The recorder does this in the background for the files a crash left.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;

use crate::reader::{ReadError, Recording};

/// Why a recording could not be recovered; the original file is left untouched.
#[derive(Debug, thiserror::Error)]
pub enum RecoverError {
    /// The recording cannot be read at all.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// The recovered copy cannot be written.
    #[error("writing the recovered copy {}: {detail}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        detail: String,
    },
    /// The copy does not read back with every message.
    #[error("the recovered copy {} reads back {got} messages, not {expected}", path.display())]
    Verify {
        /// The file.
        path: PathBuf,
        /// Messages the file should hold.
        expected: u64,
        /// Messages it holds.
        got: u64,
    },
    /// A live process holds the file's lock: it is being written (or recovered) right now.
    #[error("{} is being written by a live process; it is left alone", path.display())]
    InUse {
        /// The file.
        path: PathBuf,
    },
}

/// Opens `path` and takes its lock, or says who holds it.
fn lock(path: &Path) -> Result<File, RecoverError> {
    let file = File::open(path).map_err(|source| ReadError::Io { path: path.to_path_buf(), source })?;
    match crate::lock::try_lock_exclusive(&file) {
        Ok(true) => Ok(file),
        Ok(false) => Err(RecoverError::InUse { path: path.to_path_buf() }),
        Err(source) => Err(ReadError::Io { path: path.to_path_buf(), source }.into()),
    }
}

/// True when no live process holds `path`'s lock (a file that cannot be opened is not free).
fn is_free(path: &Path) -> bool {
    lock(path).is_ok()
}

/// What [`recover`] did.
#[derive(Debug)]
pub struct Recovered {
    /// Messages kept.
    pub messages: u64,
    /// How the old file ended (the cut), `None` if it was already finished.
    pub cut: Option<ReadError>,
}

/// Rewrites `path` as a finished recording if it has no summary; a finished file is left
/// as it is, and so is a file that a live process is writing ([`RecoverError::InUse`]).
/// The copy is written beside it, read back, and only then renamed over it; the file's
/// lock is held throughout, so two recorders starting together never recover it twice.
pub fn recover(path: &Path) -> Result<Recovered, RecoverError> {
    let _lock = lock(path)?;
    let rec = Recording::open(path)?;
    if rec.is_finished() {
        return Ok(Recovered { messages: 0, cut: None });
    }
    let tmp = path.with_extension("mcap.recovering");
    let write_err = |detail: String| RecoverError::Write { path: tmp.clone(), detail };
    let file = File::create(&tmp).map_err(|e| write_err(e.to_string()))?;
    let mut out = mcap::WriteOptions::new()
        .library(format!("kestrel-recorder/{} recover", env!("CARGO_PKG_VERSION")))
        .create(BufWriter::new(file))
        .map_err(|e| write_err(e.to_string()))?;
    let mut channels: HashMap<u16, u16> = HashMap::new();
    let mut messages = 0u64;
    let mut cut = None;
    for item in rec.raw_messages()? {
        let m = match item {
            Ok(m) => m,
            Err(e) => {
                cut = Some(e);
                break;
            }
        };
        let id = match channels.get(&m.channel.id) {
            Some(&id) => id,
            None => {
                let schema_id = match &m.channel.schema {
                    Some(s) => out.add_schema(&s.name, &s.encoding, &s.data).map_err(|e| write_err(e.to_string()))?,
                    None => 0,
                };
                let id = out
                    .add_channel(schema_id, &m.channel.topic, &m.channel.message_encoding, &m.channel.metadata)
                    .map_err(|e| write_err(e.to_string()))?;
                channels.insert(m.channel.id, id);
                id
            }
        };
        let header = MessageHeader {
            channel_id: id,
            sequence: m.sequence,
            log_time: m.log_time_ns,
            publish_time: m.publish_time_ns,
        };
        out.write_to_known_channel(&header, &m.data).map_err(|e| write_err(e.to_string()))?;
        messages += 1;
    }
    let mut meta = BTreeMap::new();
    meta.insert("recovered_from".to_string(), path.display().to_string());
    meta.insert("cut".to_string(), cut.as_ref().map(|e| e.to_string()).unwrap_or_default());
    out.write_metadata(&mcap::records::Metadata { name: "kestrel.recovered".to_string(), metadata: meta })
        .map_err(|e| write_err(e.to_string()))?;
    out.finish().map_err(|e| write_err(e.to_string()))?;
    let file = out.into_inner().into_inner().map_err(|e| write_err(e.to_string()))?;
    file.sync_all().map_err(|e| write_err(e.to_string()))?;
    drop(file);

    let copy = Recording::open(&tmp)?;
    let got = copy.raw_messages()?.filter(|m| m.is_ok()).count() as u64;
    if !copy.is_finished() || got != messages {
        let _ = std::fs::remove_file(&tmp);
        return Err(RecoverError::Verify { path: tmp, expected: messages, got });
    }
    std::fs::rename(&tmp, path).map_err(|e| write_err(e.to_string()))?;
    Ok(Recovered { messages, cut })
}

/// The `.mcap` files in `dir` that have no summary, oldest name first: left by a crash, or
/// being written by a live process, which [`recover`] finds out under the file's lock. Copies a recovery was interrupted in
/// (`.mcap.recovering`) are removed when nobody is recovering their original, which is
/// still there.
pub fn unfinished_in(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Vec::new() };
    let paths: Vec<PathBuf> = entries.flatten().map(|e| e.path()).collect();
    for p in paths.iter().filter(|p| p.extension().is_some_and(|x| x == "recovering")) {
        if is_free(&p.with_extension("")) {
            let _ = std::fs::remove_file(p);
        }
    }
    let mut files: Vec<PathBuf> = paths
        .into_iter()
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .filter(|p| Recording::open(p).is_ok_and(|r| !r.is_finished()))
        .collect();
    files.sort();
    files
}

/// Recovers `files` on a thread of its own, logging what happened to each: the recorder
/// goes on recording meanwhile.
pub fn spawn_recovery(files: Vec<PathBuf>) {
    let spawned = std::thread::Builder::new().name("recorder-recover".into()).spawn(move || {
        for file in files {
            match recover(&file) {
                // Finished meanwhile (by another recorder's recovery).
                Ok(r) if r.cut.is_none() && r.messages == 0 => {}
                Err(e @ RecoverError::InUse { .. }) => tracing::info!("{e}"),
                Ok(r) => tracing::info!(
                    file = %file.display(),
                    messages = r.messages,
                    cut = %r.cut.map(|e| e.to_string()).unwrap_or_default(),
                    "recovered a recording left unfinished"
                ),
                Err(e) => tracing::warn!(file = %file.display(), "cannot recover an unfinished recording: {e}"),
            }
        }
    });
    if let Err(e) = spawned {
        tracing::warn!("no recovery thread ({e}): unfinished recordings are left for the next start");
    }
}
