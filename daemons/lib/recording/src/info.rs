//! What a recording holds: channels, message counts, time span and `seq` gaps, from one pass
//! over every message.

use std::collections::BTreeMap;

use kestrel_types::Topic;

use crate::lossless;
use crate::reader::{ReadError, Recording};

/// `seq` continuity of one lossless channel.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SeqGaps {
    /// Samples missing between recorded ones (sum of the gap sizes).
    pub missed: u64,
    /// Places where samples were missing.
    pub gaps: u64,
    /// Times `seq` went back or repeated: a publisher restarted (or two publishers share
    /// the topic); not counted as gaps.
    pub restarts: u64,
}

/// Counts gaps in a stream of `seq` values of one topic.
#[derive(Debug, Clone, Default)]
pub struct GapCounter {
    last: Option<u64>,
    gaps: SeqGaps,
}

impl GapCounter {
    /// Records the next `seq`.
    pub fn record(&mut self, seq: u64) {
        if let Some(last) = self.last {
            if seq > last + 1 {
                self.gaps.missed += seq - last - 1;
                self.gaps.gaps += 1;
            } else if seq <= last {
                self.gaps.restarts += 1;
            }
        }
        self.last = Some(seq);
    }

    /// The totals.
    pub fn gaps(&self) -> SeqGaps {
        self.gaps
    }
}

/// One channel of a recording.
#[derive(Debug, Clone)]
pub struct ChannelInfo {
    /// MCAP topic, e.g. `/kestrel/imu/raw` or `/imu/raw`.
    pub topic: String,
    /// Message encoding (`kestrel-repr-c`, `cdr`).
    pub message_encoding: String,
    /// Schema name (`kestrel.ImuSample.v1`, `sensor_msgs/msg/Imu`), empty without schema.
    pub schema: String,
    /// The kestrel topic of a lossless channel.
    pub kestrel_topic: Option<Topic>,
    /// Messages on the channel.
    pub messages: u64,
    /// Bytes of message data.
    pub bytes: u64,
    /// First and last log time, ns.
    pub first_log_ns: u64,
    /// Last log time, ns.
    pub last_log_ns: u64,
    /// `seq` gaps (lossless channels only).
    pub seq_gaps: Option<SeqGaps>,
}

/// The contents of a recording.
#[derive(Debug)]
pub struct RecordingInfo {
    /// File size, bytes.
    pub file_bytes: u64,
    /// True when the file has its summary.
    pub finished: bool,
    /// Channels by MCAP topic.
    pub channels: BTreeMap<String, ChannelInfo>,
    /// Messages on all channels.
    pub messages: u64,
    /// First log time, ns (0 without messages).
    pub start_ns: u64,
    /// Last log time, ns.
    pub end_ns: u64,
    /// How reading ended early, if it did (a truncated file: everything before is counted).
    pub error: Option<ReadError>,
}

impl RecordingInfo {
    /// Log-time span, s.
    pub fn duration_s(&self) -> f64 {
        (self.end_ns.saturating_sub(self.start_ns)) as f64 * 1e-9
    }

    /// Reads every message of `recording`. Errors opening the message stream are returned;
    /// an error part-way (a cut end, a damaged chunk) is kept in [`Self::error`] with the
    /// counts up to it.
    pub fn scan(recording: &Recording) -> Result<Self, ReadError> {
        Self::scan_with_progress(recording, |_| {})
    }

    /// As [`Self::scan`], calling `progress(messages_so_far)` every 4096 messages.
    pub fn scan_with_progress(recording: &Recording, mut progress: impl FnMut(u64)) -> Result<Self, ReadError> {
        let mut channels: BTreeMap<String, ChannelInfo> = BTreeMap::new();
        let mut counters: BTreeMap<String, GapCounter> = BTreeMap::new();
        let mut info = RecordingInfo {
            file_bytes: recording.len_bytes(),
            finished: recording.is_finished(),
            channels: BTreeMap::new(),
            messages: 0,
            start_ns: u64::MAX,
            end_ns: 0,
            error: None,
        };
        for item in recording.raw_messages()? {
            let m = match item {
                Ok(m) => m,
                Err(e) => {
                    info.error = Some(e);
                    break;
                }
            };
            let entry = channels.entry(m.channel.topic.clone()).or_insert_with(|| ChannelInfo {
                topic: m.channel.topic.clone(),
                message_encoding: m.channel.message_encoding.clone(),
                schema: m.channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default(),
                kestrel_topic: m.kestrel_topic,
                messages: 0,
                bytes: 0,
                first_log_ns: m.log_time_ns,
                last_log_ns: m.log_time_ns,
                seq_gaps: m.kestrel_topic.map(|_| SeqGaps::default()),
            });
            entry.messages += 1;
            entry.bytes += m.data.len() as u64;
            entry.first_log_ns = entry.first_log_ns.min(m.log_time_ns);
            entry.last_log_ns = entry.last_log_ns.max(m.log_time_ns);
            if let Some(topic) = m.kestrel_topic
                && let Some(seq) = lossless::peek_seq(topic, &m.data)
            {
                let counter = counters.entry(m.channel.topic.clone()).or_default();
                counter.record(seq);
                entry.seq_gaps = Some(counter.gaps());
            }
            info.messages += 1;
            info.start_ns = info.start_ns.min(m.log_time_ns);
            info.end_ns = info.end_ns.max(m.log_time_ns);
            if info.messages.is_multiple_of(4096) {
                progress(info.messages);
            }
        }
        if info.messages == 0 {
            info.start_ns = 0;
        }
        info.channels = channels;
        Ok(info)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_are_counted_and_restarts_are_not_gaps() {
        let mut c = GapCounter::default();
        for seq in [0, 1, 2, 5, 6, 0, 1, 3] {
            c.record(seq);
        }
        assert_eq!(c.gaps(), SeqGaps { missed: 3, gaps: 2, restarts: 1 });
    }
}
