//! The recorder daemon's configuration (`config/recorder.toml` documents every key).

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::time::Duration;

use kestrel_runtime::config::{BusConfig, Invalid, Validate, check_range};
use kestrel_runtime::daemon::DaemonConfig;
use kestrel_types::Topic;
use serde::Deserialize;

use kestrel_recording::channels::ChannelSelection;
use kestrel_recording::writer::{Compression, WriterOptions};

/// A kestrel topic named in the configuration (`imu/raw`), parsed at load time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Deserialize)]
#[serde(try_from = "String")]
pub struct TopicName(pub Topic);

impl TryFrom<String> for TopicName {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        Topic::ALL.into_iter().find(|t| t.path() == s).map(TopicName).ok_or_else(|| {
            let known: Vec<_> = Topic::ALL.iter().map(|t| t.path()).collect();
            format!("unknown topic `{s}`; known: {}", known.join(", "))
        })
    }
}

/// Every topic but the recorder's own `recorder/health`: its figures are in the file's
/// summary and the log already, and a recording holds what the pipeline published, sample
/// for sample (list it to record it anyway).
fn all_topics() -> Vec<TopicName> {
    Topic::ALL.into_iter().filter(|&t| t != Topic::RecorderHealth).map(TopicName).collect()
}

/// `[record]`: what is recorded.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordConfig {
    /// Topics subscribed to; default every kestrel topic but `recorder/health`.
    pub topics: Vec<TopicName>,
    /// Write the lossless kestrel channels (what replay and `kestrel process` read).
    pub lossless: bool,
    /// Topics also written as ROS 2 channels; default all that have a ROS 2 type.
    pub ros2: Vec<TopicName>,
}

impl Default for RecordConfig {
    fn default() -> Self {
        Self { topics: all_topics(), lossless: true, ros2: all_topics() }
    }
}

/// `[output]`: where and how files are written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputConfig {
    /// Directory of the recordings (created if missing).
    pub dir: PathBuf,
    /// File name start: `<name>_<UTC start>_<index>.mcap`.
    pub name: String,
    /// `zstd`, `lz4` or `none`.
    pub compression: Compression,
    /// A chunk is written once it holds this many KiB (uncompressed).
    pub chunk_kib: u64,
    /// The open chunk is written at least this often, ms: the most a kill -9 loses.
    pub flush_ms: u64,
    /// The file is synced to the disk at most this often, ms: the most a power loss loses
    /// on top of `flush_ms`; 0 never syncs (the kernel writes back within ~30 s).
    pub sync_ms: u64,
    /// Start a new file after this many MiB; 0 = no size limit.
    pub rotate_mib: u64,
    /// Start a new file after this many seconds; 0 = no time limit.
    pub rotate_s: u64,
    /// Stop writing (and count every sample as dropped) while the file system has less
    /// free space than this, MiB, so the vehicle's disk never fills to the last byte.
    pub min_free_mib: u64,
    /// While stopped for lack of space, check this often whether space returned, ms.
    pub retry_ms: u64,
    /// At start-up, rewrite the files in `dir` that a crash left without summary, in the
    /// background, so that every tool opens them.
    pub recover: bool,
}

impl Default for OutputConfig {
    fn default() -> Self {
        Self {
            dir: PathBuf::from("recordings"),
            name: "kestrel".to_string(),
            compression: Compression::Zstd,
            chunk_kib: 1024,
            flush_ms: 1000,
            sync_ms: 1000,
            rotate_mib: 1024,
            rotate_s: 3600,
            min_free_mib: 64,
            retry_ms: 1000,
            recover: true,
        }
    }
}

/// The whole recorder configuration.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecorderConfig {
    /// `[bus]`.
    pub bus: BusConfig,
    /// `[record]`.
    pub record: RecordConfig,
    /// `[output]`.
    pub output: OutputConfig,
}

impl DaemonConfig for RecorderConfig {
    fn bus(&self) -> &BusConfig {
        &self.bus
    }
}

impl Validate for RecorderConfig {
    fn validate(&self) -> Result<(), Invalid> {
        self.bus.validate()?;
        if self.record.topics.is_empty() {
            return Err(Invalid::new("record.topics", "names no topic: nothing would be recorded"));
        }
        let r = &self.record;
        if !r.lossless && !r.ros2.iter().any(|t| r.topics.iter().any(|u| u.0 == t.0)) {
            return Err(Invalid::new(
                "record.lossless",
                "is false and record.ros2 names none of the recorded topics: nothing would be written",
            ));
        }
        let o = &self.output;
        let name_ok = !o.name.is_empty() && o.name.chars().all(|c| c.is_ascii_alphanumeric() || "_-.".contains(c));
        if !name_ok {
            return Err(Invalid::new("output.name", format!("must be letters, digits, `_-.`, got {:?}", o.name)));
        }
        if o.dir.as_os_str().is_empty() {
            return Err(Invalid::new("output.dir", "is empty"));
        }
        check_range("output.chunk_kib", o.chunk_kib, 4, 64 * 1024)?;
        check_range("output.flush_ms", o.flush_ms, 10, 60_000)?;
        check_range("output.sync_ms", o.sync_ms, 0, 3_600_000)?;
        check_range("output.rotate_mib", o.rotate_mib, 0, 1024 * 1024)?;
        check_range("output.rotate_s", o.rotate_s, 0, 7 * 24 * 3600)?;
        check_range("output.min_free_mib", o.min_free_mib, 0, 1024 * 1024)?;
        check_range("output.retry_ms", o.retry_ms, 10, 600_000)
    }
}

impl RecorderConfig {
    /// The topics subscribed to, without repeats.
    pub fn topics(&self) -> Vec<Topic> {
        let set: BTreeSet<Topic> = self.record.topics.iter().map(|t| t.0).collect();
        set.into_iter().collect()
    }

    /// The writer options every file of this recorder gets.
    pub fn writer_options(&self) -> WriterOptions {
        let topics: BTreeSet<Topic> = self.topics().into_iter().collect();
        let lossless = if self.record.lossless { topics.clone() } else { BTreeSet::new() };
        let ros2 = self.record.ros2.iter().map(|t| t.0).filter(|t| topics.contains(t)).collect();
        WriterOptions {
            compression: self.output.compression,
            chunk_bytes: self.output.chunk_kib * 1024,
            channels: ChannelSelection { lossless, ros2 },
            prefix: self.bus.prefix.clone(),
            wall_clock_metadata: true,
        }
    }

    /// `flush_ms` as a duration.
    pub fn flush_every(&self) -> Duration {
        Duration::from_millis(self.output.flush_ms)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kestrel_runtime::config::parse;
    use std::path::Path;

    fn load(text: &str) -> Result<RecorderConfig, String> {
        parse::<RecorderConfig>(text, Path::new("recorder.toml")).map_err(|e| e.to_string())
    }

    #[test]
    fn the_shipped_file_is_the_defaults() {
        let text = include_str!("../../../../config/recorder.toml");
        assert_eq!(load(text).expect("parses"), RecorderConfig::default());
    }

    #[test]
    fn unknown_topics_keys_and_ranges_are_named() {
        let e = load("[record]\ntopics = [\"imu/rawr\"]\n").expect_err("topic");
        assert!(e.contains("imu/rawr") && e.contains("recorder.toml"), "{e}");
        let e = load("[output]\nflush_msec = 5\n").expect_err("key");
        assert!(e.contains("flush_msec"), "{e}");
        let e = load("[output]\nflush_ms = 0\n").expect_err("range");
        assert!(e.contains("output.flush_ms"), "{e}");
        let e = load("[record]\ntopics = []\n").expect_err("empty");
        assert!(e.contains("record.topics"), "{e}");
    }

    #[test]
    fn a_recording_without_any_channel_is_refused() {
        let e = load("[record]\nlossless = false\nros2 = []\n").expect_err("nothing to write");
        assert!(e.contains("record.lossless"), "{e}");
    }

    #[test]
    fn ros2_channels_follow_the_recorded_topics() {
        let c = load("[record]\ntopics = [\"imu/raw\"]\nlossless = false\n").expect("parses");
        let o = c.writer_options();
        assert!(o.channels.lossless.is_empty());
        assert_eq!(o.channels.ros2.into_iter().collect::<Vec<_>>(), vec![Topic::ImuRaw]);
    }
}
