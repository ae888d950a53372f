//! [`Recording`]: a recording's messages back in log-time order, raw or decoded into
//! kestrel types, with typed errors for files that are cut short or damaged.
//!
//! A finished file (with its summary) is read through the chunk index in log-time order,
//! whatever order it was written in. A file without summary (the recorder was killed, or
//! the disk filled up) is read linearly, in file order, which for the recorder is log-time
//! order; its complete chunks are all read, and the cut end is reported as
//! [`ReadError::Truncated`] after the last complete message.

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use kestrel_types::Topic;
use mcap::McapError;
use mcap::sans_io::LinearReaderOptions;
use mcap::sans_io::indexed_reader::{IndexedReadEvent, IndexedReader, IndexedReaderOptions, ReadOrder};
use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};

use crate::channels::META_TOPIC;
use crate::lossless::{self, DecodeError};
use kestrel_types::Sample;

/// A recording that cannot be read (further); every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file cannot be opened or read.
    #[error("cannot read {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The file does not start with the MCAP magic.
    #[error("{} is not an MCAP file (no MCAP magic at its start)", path.display())]
    NotMcap {
        /// The file.
        path: PathBuf,
    },
    /// The file ends in the middle of a record or without its summary and footer: the
    /// recorder was killed, the disk filled up, or the file was cut. Everything before
    /// (`messages` messages) was read.
    #[error(
        "{} is cut short after {messages} messages ({detail}): the recording was not finished (recorder killed, power loss or disk full) or the file was truncated",
        path.display()
    )]
    Truncated {
        /// The file.
        path: PathBuf,
        /// Messages read before it.
        messages: u64,
        /// What is wrong.
        detail: String,
    },
    /// A record is damaged: a checksum does not match, a chunk does not decompress, a
    /// record does not parse.
    #[error("{} is corrupt after {messages} messages: {detail}", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// Messages read before it.
        messages: u64,
        /// What is wrong.
        detail: String,
    },
    /// A lossless message does not decode as its kestrel type.
    #[error("{}: message on {} at log time {log_time_ns} ns does not decode: {source}", path.display(), topic.path())]
    Decode {
        /// The file.
        path: PathBuf,
        /// The topic of the message.
        topic: Topic,
        /// Its log time, ns.
        log_time_ns: u64,
        /// The underlying error.
        source: DecodeError,
    },
}

impl ReadError {
    /// True for [`ReadError::Truncated`]: the part before the cut is good.
    pub fn is_truncated(&self) -> bool {
        matches!(self, ReadError::Truncated { .. })
    }
}

fn classify(path: &Path, messages: u64, e: McapError) -> ReadError {
    let path = path.to_path_buf();
    match e {
        McapError::UnexpectedEof | McapError::UnexpectedEoc | McapError::BadFooter => {
            ReadError::Truncated { path, messages, detail: e.to_string() }
        }
        McapError::Io(source) if source.kind() == std::io::ErrorKind::UnexpectedEof => {
            ReadError::Truncated { path, messages, detail: source.to_string() }
        }
        McapError::Io(source) => ReadError::Io { path, source },
        other => ReadError::Corrupt { path, messages, detail: other.to_string() },
    }
}

/// One message as stored: its channel and bytes.
#[derive(Debug, Clone)]
pub struct RawMessage {
    /// The MCAP channel (topic, encodings, schema, metadata).
    pub channel: Arc<mcap::Channel<'static>>,
    /// The kestrel topic, for messages of a lossless channel.
    pub kestrel_topic: Option<Topic>,
    /// Log time, ns (the recorder: when it received the sample).
    pub log_time_ns: u64,
    /// Publish time, ns (the sample's stamp).
    pub publish_time_ns: u64,
    /// MCAP sequence (the low 32 bits of the sample's `seq`).
    pub sequence: u32,
    /// The message bytes.
    pub data: Vec<u8>,
}

/// One lossless message decoded into its kestrel type.
#[derive(Debug, Clone)]
pub struct Message {
    /// The kestrel topic.
    pub topic: Topic,
    /// Log time, ns.
    pub log_time_ns: u64,
    /// Publish time, ns.
    pub publish_time_ns: u64,
    /// The sample.
    pub sample: Sample,
}

/// The kestrel topic of a lossless channel, `None` for any other channel.
pub fn kestrel_topic(channel: &mcap::Channel<'_>) -> Option<Topic> {
    if channel.message_encoding != lossless::MESSAGE_ENCODING {
        return None;
    }
    channel.metadata.get(META_TOPIC).and_then(|path| Topic::from_name("", path))
}

/// An MCAP recording opened for reading.
#[derive(Debug)]
pub struct Recording {
    path: PathBuf,
    len: u64,
    summary: Option<mcap::Summary>,
}

impl Recording {
    /// Opens `path`: checks the magic and reads the summary if the file has one.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, ReadError> {
        let path = path.as_ref().to_path_buf();
        let io_err = |source| ReadError::Io { path: path.clone(), source };
        let mut file = File::open(&path).map_err(io_err)?;
        let len = file.metadata().map_err(io_err)?.len();
        let mut magic = [0u8; 8];
        if len < magic.len() as u64 {
            return Err(ReadError::NotMcap { path });
        }
        file.read_exact(&mut magic).map_err(io_err)?;
        if magic != mcap::MAGIC {
            return Err(ReadError::NotMcap { path });
        }
        // A missing or damaged summary is not an error here: the file is read linearly then.
        let summary = read_summary(&mut file, len).ok().flatten();
        Ok(Self { path, len, summary })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Size of the file in bytes.
    pub fn len_bytes(&self) -> u64 {
        self.len
    }

    /// True when the file has its summary (it was finished cleanly).
    pub fn is_finished(&self) -> bool {
        self.summary.is_some()
    }

    /// The summary, for finished files.
    pub fn summary(&self) -> Option<&mcap::Summary> {
        self.summary.as_ref()
    }

    /// Number of messages by the summary's statistics (all channels), when known.
    pub fn message_count_hint(&self) -> Option<u64> {
        self.summary.as_ref().and_then(|s| s.stats.as_ref()).map(|s| s.message_count)
    }

    /// Every message of every channel, in log-time order (file order for an unfinished file).
    pub fn raw_messages(&self) -> Result<RawMessages, ReadError> {
        let io_err = |source| ReadError::Io { path: self.path.clone(), source };
        let file = File::open(&self.path).map_err(io_err)?;
        let limit = record_limit(self.len);
        let backend = match &self.summary {
            Some(summary) if !summary.chunk_indexes.is_empty() => {
                let options =
                    IndexedReaderOptions::new().with_order(ReadOrder::LogTime).with_record_length_limit(limit);
                let reader =
                    IndexedReader::new_with_options(summary, options).map_err(|e| classify(&self.path, 0, e))?;
                Backend::Indexed { file, reader: Box::new(reader), channels: summary.channels.clone(), buf: Vec::new() }
            }
            _ => {
                let options =
                    LinearReaderOptions::default().with_validate_chunk_crcs(true).with_record_length_limit(limit);
                Backend::Linear(Box::new(mcap::io::MessageReader::new_with_options(BufReader::new(file), options)))
            }
        };
        Ok(RawMessages { path: self.path.clone(), backend, topics: HashMap::new(), count: 0, done: false })
    }

    /// The key-value pairs of the first metadata record named `name`, by the summary's
    /// index (a file without summary has none to find).
    pub fn metadata(&self, name: &str) -> Result<Option<std::collections::BTreeMap<String, String>>, ReadError> {
        let Some(index) = self.summary.as_ref().and_then(|s| s.metadata_indexes.iter().find(|m| m.name == name)) else {
            return Ok(None);
        };
        let io_err = |source| ReadError::Io { path: self.path.clone(), source };
        let mut file = File::open(&self.path).map_err(io_err)?;
        file.seek(SeekFrom::Start(index.offset)).map_err(io_err)?;
        let len = usize::try_from(index.length).unwrap_or(usize::MAX).min(record_limit(self.len));
        let mut record = vec![0u8; len];
        file.read_exact(&mut record).map_err(io_err)?;
        let at_start = mcap::records::MetadataIndex { offset: 0, length: len as u64, name: index.name.clone() };
        let metadata = mcap::read::metadata(&record, &at_start).map_err(|e| classify(&self.path, 0, e))?;
        Ok(Some(metadata.metadata))
    }

    /// The lossless messages decoded into kestrel types, in log-time order; other channels
    /// (ROS 2) are skipped.
    pub fn messages(&self) -> Result<Messages, ReadError> {
        Ok(Messages { raw: self.raw_messages()? })
    }
}

/// Largest record (or decompressed chunk) the readers accept: a damaged length field must
/// not make them allocate without bound. Chunks are at most 64 MiB uncompressed
/// (`output.chunk_kib`); a stored record can also not be longer than the file.
fn record_limit(file_len: u64) -> usize {
    const MAX_CHUNK: u64 = 256 * 1024 * 1024;
    usize::try_from(file_len.max(MAX_CHUNK)).unwrap_or(usize::MAX)
}

fn read_summary(file: &mut File, len: u64) -> Result<Option<mcap::Summary>, McapError> {
    let limit = record_limit(len);
    let mut reader = SummaryReader::new_with_options(
        SummaryReaderOptions::default().with_file_size(len).with_record_length_limit(limit),
    );
    while let Some(event) = reader.next_event() {
        match event? {
            SummaryReadEvent::ReadRequest(need) => {
                let n = file.read(reader.insert(need))?;
                reader.notify_read(n);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to)?;
                reader.notify_seeked(pos);
            }
        }
    }
    Ok(reader.finish())
}

enum Backend {
    Indexed {
        file: File,
        reader: Box<IndexedReader>,
        channels: HashMap<u16, Arc<mcap::Channel<'static>>>,
        buf: Vec<u8>,
    },
    Linear(Box<mcap::io::MessageReader<BufReader<File>>>),
}

/// Iterator over [`RawMessage`]s; ends after the first error.
pub struct RawMessages {
    path: PathBuf,
    backend: Backend,
    topics: HashMap<u16, Option<Topic>>,
    count: u64,
    done: bool,
}

impl RawMessages {
    /// Messages yielded so far.
    pub fn read_count(&self) -> u64 {
        self.count
    }

    fn topic_of(&mut self, channel: &mcap::Channel<'_>) -> Option<Topic> {
        *self.topics.entry(channel.id).or_insert_with(|| kestrel_topic(channel))
    }

    fn next_inner(&mut self) -> Option<Result<RawMessage, ReadError>> {
        match &mut self.backend {
            Backend::Indexed { file, reader, channels, buf } => loop {
                let event = match reader.next_event()? {
                    Ok(e) => e,
                    Err(e) => return Some(Err(classify(&self.path, self.count, e))),
                };
                match event {
                    IndexedReadEvent::ReadChunkRequest { offset, length } => {
                        buf.resize(length, 0);
                        let read = file.seek(SeekFrom::Start(offset)).and_then(|_| file.read_exact(buf));
                        if let Err(e) = read {
                            return Some(Err(classify(&self.path, self.count, McapError::Io(e))));
                        }
                        if let Err(e) = reader.insert_chunk_record_data(offset, buf) {
                            return Some(Err(classify(&self.path, self.count, e)));
                        }
                    }
                    IndexedReadEvent::Message { header, data } => {
                        let Some(channel) = channels.get(&header.channel_id).cloned() else {
                            let e = McapError::UnknownChannel(header.sequence, header.channel_id);
                            return Some(Err(classify(&self.path, self.count, e)));
                        };
                        let data = data.to_vec();
                        let kestrel_topic = *self.topics.entry(channel.id).or_insert_with(|| kestrel_topic(&channel));
                        return Some(Ok(RawMessage {
                            channel,
                            kestrel_topic,
                            log_time_ns: header.log_time,
                            publish_time_ns: header.publish_time,
                            sequence: header.sequence,
                            data,
                        }));
                    }
                }
            },
            Backend::Linear(reader) => match reader.next()? {
                Ok(m) => {
                    let kestrel_topic = self.topic_of(&m.channel);
                    Some(Ok(RawMessage {
                        channel: m.channel,
                        kestrel_topic,
                        log_time_ns: m.log_time,
                        publish_time_ns: m.publish_time,
                        sequence: m.sequence,
                        data: m.data.into_owned(),
                    }))
                }
                Err(e) => Some(Err(classify(&self.path, self.count, e))),
            },
        }
    }
}

impl Iterator for RawMessages {
    type Item = Result<RawMessage, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let item = self.next_inner();
        match &item {
            Some(Ok(_)) => self.count += 1,
            _ => self.done = true,
        }
        item
    }
}

/// Iterator over decoded lossless [`Message`]s; ends after the first error.
pub struct Messages {
    raw: RawMessages,
}

impl Messages {
    /// Messages of any channel read so far (for progress).
    pub fn raw_count(&self) -> u64 {
        self.raw.read_count()
    }
}

impl Iterator for Messages {
    type Item = Result<Message, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            let raw = match self.raw.next()? {
                Ok(r) => r,
                Err(e) => return Some(Err(e)),
            };
            let Some(topic) = raw.kestrel_topic else { continue };
            return Some(match lossless::decode(topic, &raw.data) {
                Ok(sample) => {
                    Ok(Message { topic, log_time_ns: raw.log_time_ns, publish_time_ns: raw.publish_time_ns, sample })
                }
                Err(source) => {
                    self.raw.done = true;
                    Err(ReadError::Decode { path: self.raw.path.clone(), topic, log_time_ns: raw.log_time_ns, source })
                }
            });
        }
    }
}
