//! [`RecordingWriter`]: kestrel samples into one MCAP file, with or without the bus.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use kestrel_types::{ChunkElement, ChunkHeader, ChunkTopic, SamplePayload, SampleRef, SampleTopic, Topic};
use mcap::records::MessageHeader;
use serde::Deserialize;

use crate::channels::{self, ChannelSelection};
use crate::lossless;
use crate::ros2::{self, RosEncoder};
use crate::sink::{self, Sink};

/// How chunks are compressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Compression {
    /// Zstandard: the smallest files (default).
    #[default]
    Zstd,
    /// LZ4: less CPU, larger files.
    Lz4,
    /// Uncompressed chunks.
    None,
}

impl Compression {
    fn mcap(self) -> Option<mcap::Compression> {
        match self {
            Compression::Zstd => Some(mcap::Compression::Zstd),
            Compression::Lz4 => Some(mcap::Compression::Lz4),
            Compression::None => None,
        }
    }
}

/// How a [`RecordingWriter`] writes.
#[derive(Debug, Clone, PartialEq)]
pub struct WriterOptions {
    /// Chunk compression.
    pub compression: Compression,
    /// A chunk is closed (and written) once it holds this many uncompressed bytes; call
    /// [`RecordingWriter::flush`] to close it earlier.
    pub chunk_bytes: u64,
    /// Which channels are written.
    pub channels: ChannelSelection,
    /// The service prefix the samples came from, kept in each lossless channel's metadata.
    pub prefix: String,
    /// Write the wall-clock start time (`started_utc` metadata). Offline producers that must
    /// give the same bytes for the same input (`kestrel sim`) turn it off.
    pub wall_clock_metadata: bool,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            compression: Compression::Zstd,
            chunk_bytes: 1024 * 1024,
            channels: ChannelSelection::all(),
            prefix: kestrel_types::DEFAULT_PREFIX.to_string(),
            wall_clock_metadata: true,
        }
    }
}

/// What went wrong while writing a recording; each variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// The file could not be created.
    #[error("cannot create recording {}: {source}", path.display())]
    Create {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// Writing failed (disk full, I/O error). The writer is unusable afterwards; what was
    /// flushed before stays readable.
    #[error("writing recording {} failed: {}", .path.display(), describe(.source))]
    Write {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: mcap::McapError,
    },
    /// Syncing the file to the disk failed.
    #[error("syncing recording {} failed: {source}", path.display())]
    Sync {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// An earlier write failed; nothing more can be written to this file.
    #[error("recording {} failed earlier and takes no more samples", path.display())]
    Failed {
        /// The file.
        path: PathBuf,
    },
    /// A ROS 2 message could not be serialised.
    #[error("recording {}: {source}", path.display())]
    Encode {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: ros2::EncodeError,
    },
}

/// The MCAP error with the OS error inside it spelled out ("No space left on device").
fn describe(e: &mcap::McapError) -> String {
    match e {
        mcap::McapError::Io(io) => io.to_string(),
        other => other.to_string(),
    }
}

impl WriteError {
    /// True when the error means the file system is full: worth retrying later.
    pub fn is_no_space(&self) -> bool {
        match self {
            WriteError::Create { source, .. } | WriteError::Sync { source, .. } => sink::is_no_space(source),
            WriteError::Write { source: mcap::McapError::Io(e), .. } => sink::is_no_space(e),
            _ => false,
        }
    }
}

/// Totals of one writer.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WriterStats {
    /// kestrel samples taken (a chunk counts once).
    pub samples: u64,
    /// MCAP messages written (lossless plus ROS 2; a corrected-pose chunk gives one ROS 2
    /// message per pose).
    pub messages: u64,
    /// Bytes in the file that belong to complete records.
    pub bytes: u64,
    /// Samples taken since the last flush: lost if the process died now.
    pub unflushed_samples: u64,
}

/// Writes kestrel samples to one MCAP file: chunked, compressed, lossless channels plus ROS 2
/// channels as [`WriterOptions::channels`] selects. Works offline, without the bus.
///
/// Chunks are built in memory and written whole, so the file on disk always ends at a
/// complete record: a crash loses only the samples since the last [`flush`](Self::flush)
/// (or the last chunk that filled up). [`finish`](Self::finish) writes the summary and index
/// that make the file seekable; without it (a crash) the file is still read linearly.
pub struct RecordingWriter {
    mcap: mcap::Writer<Sink>,
    path: PathBuf,
    /// A second handle on the file, to sync it and to cut a failed write off.
    file: File,
    written: Arc<AtomicU64>,
    options: WriterOptions,
    lossless_ids: [Option<u16>; Topic::ALL.len()],
    ros2_ids: [Option<u16>; Topic::ALL.len()],
    buf: Vec<u8>,
    ros_buf: Vec<u8>,
    ros: RosEncoder,
    stats: WriterStats,
    /// File length after the last flush that succeeded: everything before is complete.
    durable_bytes: u64,
    failed: bool,
}

impl RecordingWriter {
    /// Creates `path` (which must not exist), locks it for as long as the writer lives (see
    /// `crate::lock`) and writes the MCAP header.
    pub fn new(path: impl AsRef<Path>, options: WriterOptions) -> Result<Self, WriteError> {
        let path = path.as_ref().to_path_buf();
        let create_err = |source| WriteError::Create { path: path.clone(), source };
        let file = OpenOptions::new().write(true).create_new(true).open(&path).map_err(create_err)?;
        // Locked before its first byte: a recovery never takes a file being written.
        match crate::lock::try_lock_exclusive(&file) {
            Ok(true) => {}
            Ok(false) => return Err(create_err(std::io::Error::from_raw_os_error(libc::EWOULDBLOCK))),
            Err(e) => return Err(create_err(e)),
        }
        let handle = file.try_clone().map_err(create_err)?;
        let written = Arc::new(AtomicU64::new(0));
        let mut mcap_options = mcap::WriteOptions::new()
            .compression(options.compression.mcap())
            .chunk_size(Some(options.chunk_bytes))
            .disable_seeking(true)
            .library(format!("kestrel-recorder/{} ({})", env!("CARGO_PKG_VERSION"), mcap::LIBRARY_IDENTIFIER));
        // One compression thread per recorder: predictable CPU on a small companion computer.
        if options.compression == Compression::Zstd {
            mcap_options = mcap_options.compression_threads(0);
        }
        let mcap = mcap_options
            .create(Sink::new(file, Arc::clone(&written)))
            .map_err(|source| WriteError::Write { path: path.clone(), source })?;
        let mut writer = Self {
            mcap,
            path,
            file: handle,
            written,
            options,
            lossless_ids: [None; Topic::ALL.len()],
            ros2_ids: [None; Topic::ALL.len()],
            buf: Vec::with_capacity(64 * 1024),
            ros_buf: Vec::with_capacity(64 * 1024),
            ros: RosEncoder::new(),
            stats: WriterStats::default(),
            durable_bytes: 0,
            failed: false,
        };
        let mut meta = BTreeMap::new();
        meta.insert("prefix".to_string(), writer.options.prefix.clone());
        meta.insert("recorder".to_string(), env!("CARGO_PKG_VERSION").to_string());
        meta.insert("clock".to_string(), "CLOCK_MONOTONIC ns".to_string());
        if writer.options.wall_clock_metadata {
            meta.insert("started_utc".to_string(), chrono::Utc::now().to_rfc3339());
        }
        writer.write_metadata("kestrel", meta)?;
        writer.flush()?;
        Ok(writer)
    }

    /// The file this writer writes.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The options it was created with.
    pub fn options(&self) -> &WriterOptions {
        &self.options
    }

    /// Totals so far.
    pub fn stats(&self) -> WriterStats {
        WriterStats { bytes: self.written.load(Ordering::Relaxed), ..self.stats }
    }

    fn io<T>(&mut self, r: Result<T, mcap::McapError>) -> Result<T, WriteError> {
        r.map_err(|source| {
            self.failed = true;
            WriteError::Write { path: self.path.clone(), source }
        })
    }

    fn lossless_channel(&mut self, topic: Topic) -> Result<u16, WriteError> {
        if let Some(id) = self.lossless_ids[topic.index()] {
            return Ok(id);
        }
        let schema = lossless::schema(topic);
        let r = self.mcap.add_schema(&lossless::schema_name(topic), lossless::SCHEMA_ENCODING, &schema);
        let schema_id = self.io(r)?;
        let meta = channels::lossless_metadata(topic, &self.options.prefix);
        let r = self.mcap.add_channel(schema_id, &channels::lossless_channel(topic), lossless::MESSAGE_ENCODING, &meta);
        let id = self.io(r)?;
        self.lossless_ids[topic.index()] = Some(id);
        Ok(id)
    }

    fn ros2_channel(&mut self, topic: Topic, ty: ros2::RosType) -> Result<u16, WriteError> {
        if let Some(id) = self.ros2_ids[topic.index()] {
            return Ok(id);
        }
        let r = self.mcap.add_schema(ty.name(), ros2::SCHEMA_ENCODING, ty.schema().as_bytes());
        let schema_id = self.io(r)?;
        let r =
            self.mcap.add_channel(schema_id, &channels::ros2_channel(topic), ros2::MESSAGE_ENCODING, &BTreeMap::new());
        let id = self.io(r)?;
        self.ros2_ids[topic.index()] = Some(id);
        Ok(id)
    }

    fn encode_err(&self, source: ros2::EncodeError) -> WriteError {
        WriteError::Encode { path: self.path.clone(), source }
    }

    fn put(
        &mut self,
        channel_id: u16,
        seq: u64,
        log_time: u64,
        publish_time: u64,
        ros: bool,
    ) -> Result<(), WriteError> {
        let header = MessageHeader { channel_id, sequence: seq as u32, log_time, publish_time };
        let data = if ros { &self.ros_buf } else { &self.buf };
        let r = self.mcap.write_to_known_channel(&header, data);
        self.io(r)?;
        // The call returned, so whatever it wrote (a chunk that filled up) is complete.
        self.durable_bytes = self.written.load(Ordering::Relaxed);
        self.stats.messages += 1;
        Ok(())
    }

    /// Writes `sample`, logged at `log_time_ns` (the daemon passes the time it received the
    /// sample; offline writers usually pass the sample's stamp, see
    /// [`write_sample`](Self::write_sample)). Messages are read back in log-time order.
    pub fn write(&mut self, log_time_ns: u64, sample: SampleRef<'_>) -> Result<(), WriteError> {
        if self.failed {
            return Err(WriteError::Failed { path: self.path.clone() });
        }
        let topic = sample.topic();
        let (seq, stamp) = (sample.seq(), sample.stamp_ns());
        if self.options.channels.lossless.contains(&topic) {
            let id = self.lossless_channel(topic)?;
            lossless::encode(sample, &mut self.buf);
            self.put(id, seq, log_time_ns, stamp, false)?;
        }
        if self.options.channels.ros2.contains(&topic)
            && let Some(ty) = channels::ros2_type(topic)
        {
            let id = self.ros2_channel(topic, ty)?;
            let mut index = 0;
            while let Some((seq, stamp)) =
                self.ros.encode(sample, index, &mut self.ros_buf).map_err(|source| self.encode_err(source))?
            {
                self.put(id, seq, log_time_ns, stamp, true)?;
                index += 1;
            }
        }
        self.stats.samples += 1;
        self.stats.unflushed_samples += 1;
        Ok(())
    }

    /// A sample of `topic`, logged at its stamp.
    pub fn write_sample<T: SamplePayload>(&mut self, topic: SampleTopic<T>, value: &T) -> Result<(), WriteError> {
        self.write(value.stamp_ns(), topic.wrap(value))
    }

    /// A chunk of `topic`, logged at its header's (last) stamp.
    pub fn write_chunk<H: ChunkHeader, E: ChunkElement>(
        &mut self,
        topic: ChunkTopic<H, E>,
        header: &H,
        elements: &[E],
    ) -> Result<(), WriteError> {
        self.write(header.stamp_ns(), topic.wrap(header, elements))
    }

    /// An MCAP metadata record (closes the current chunk first).
    pub fn write_metadata(&mut self, name: &str, metadata: BTreeMap<String, String>) -> Result<(), WriteError> {
        if self.failed {
            return Err(WriteError::Failed { path: self.path.clone() });
        }
        let r = self.mcap.write_metadata(&mcap::records::Metadata { name: name.to_string(), metadata });
        self.io(r)
    }

    /// Closes the current chunk and hands it to the kernel: everything written so far
    /// survives the process being killed (not yet a power loss: see [`sync`](Self::sync)).
    pub fn flush(&mut self) -> Result<(), WriteError> {
        if self.failed {
            return Err(WriteError::Failed { path: self.path.clone() });
        }
        let r = self.mcap.flush();
        self.io(r)?;
        self.durable_bytes = self.written.load(Ordering::Relaxed);
        self.stats.unflushed_samples = 0;
        Ok(())
    }

    /// [`flush`](Self::flush), then `fdatasync`: everything written so far survives a
    /// power loss.
    pub fn sync(&mut self) -> Result<(), WriteError> {
        self.flush()?;
        self.file.sync_data().map_err(|source| WriteError::Sync { path: self.path.clone(), source })
    }

    /// A second handle on the file, for syncing it from another thread (`fdatasync` on a
    /// slow card can take longer than the subscribers' buffers last).
    pub fn file_handle(&self) -> std::io::Result<File> {
        self.file.try_clone()
    }

    /// Writes the last chunk, the summary (schemas, channels, statistics, chunk indexes)
    /// and the footer, and syncs the file. Returns the final totals.
    pub fn finish(mut self) -> Result<WriterStats, WriteError> {
        if self.failed {
            return Err(WriteError::Failed { path: self.path.clone() });
        }
        let r = self.mcap.finish();
        self.io(r)?;
        self.file.sync_all().map_err(|source| WriteError::Sync { path: self.path.clone(), source })?;
        self.stats.unflushed_samples = 0;
        Ok(self.stats())
    }

    /// Gives up on the file after a failed write: cuts it back to the end of the last
    /// complete flush (so it ends at a record boundary and the failed bytes free their
    /// space) and returns how many samples were lost with the unflushed chunk.
    pub fn abandon(self) -> u64 {
        let lost = self.stats.unflushed_samples;
        let keep = self.durable_bytes;
        let file = self.file.try_clone();
        let failed = self.failed;
        // Dropping the MCAP writer of a healthy file writes its summary; of a failed one, nothing.
        drop(self);
        if failed && let Ok(f) = file {
            // A failure here leaves a torn record at the end, which readers report as such.
            let _ = f.set_len(keep);
        }
        lost
    }
}
