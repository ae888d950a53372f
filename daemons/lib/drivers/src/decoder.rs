//! The one interface the acquisition loops drive every serial decoder through.

use kestrel_types::{ImuSample, LidarScan, RangeSample};

use crate::ld06::Ld06Decoder;
use crate::mavlink_imu::MavlinkImuDecoder;
use crate::stats::ParseStats;
use crate::tfmini::TfminiDecoder;
use crate::tlog::TlogDecoder;
use crate::witmotion::WitmotionDecoder;
use crate::ydlidar::YdlidarDecoder;

/// A streaming decoder of one serial protocol.
pub trait StreamDecoder {
    /// What it hands out: a revolution or a sample.
    type Item;
    /// Feeds bytes read at host time `t_ns`.
    fn push(&mut self, bytes: &[u8], t_ns: u64, out: &mut dyn FnMut(&Self::Item));
    /// The counters.
    fn stats(&self) -> ParseStats;
    /// The link dropped: the partial frame is discarded (counted as skipped) and what was
    /// in progress is marked or handed out as incomplete.
    fn link_lost(&mut self, out: &mut dyn FnMut(&Self::Item));
    /// The end of the input (a capture file): everything left is handed out or counted.
    fn finish(&mut self, out: &mut dyn FnMut(&Self::Item));
}

impl StreamDecoder for YdlidarDecoder {
    type Item = LidarScan;
    fn push(&mut self, bytes: &[u8], t_ns: u64, out: &mut dyn FnMut(&LidarScan)) {
        YdlidarDecoder::push(self, bytes, t_ns, out);
    }
    fn stats(&self) -> ParseStats {
        YdlidarDecoder::stats(self)
    }
    fn link_lost(&mut self, out: &mut dyn FnMut(&LidarScan)) {
        Self::link_lost(self, out);
    }
    fn finish(&mut self, out: &mut dyn FnMut(&LidarScan)) {
        YdlidarDecoder::finish(self, out);
    }
}

impl StreamDecoder for Ld06Decoder {
    type Item = LidarScan;
    fn push(&mut self, bytes: &[u8], t_ns: u64, out: &mut dyn FnMut(&LidarScan)) {
        Ld06Decoder::push(self, bytes, t_ns, out);
    }
    fn stats(&self) -> ParseStats {
        Ld06Decoder::stats(self)
    }
    fn link_lost(&mut self, out: &mut dyn FnMut(&LidarScan)) {
        Self::link_lost(self, out);
    }
    fn finish(&mut self, out: &mut dyn FnMut(&LidarScan)) {
        Ld06Decoder::finish(self, out);
    }
}

impl StreamDecoder for WitmotionDecoder {
    type Item = ImuSample;
    fn push(&mut self, bytes: &[u8], t_ns: u64, out: &mut dyn FnMut(&ImuSample)) {
        WitmotionDecoder::push(self, bytes, t_ns, out);
    }
    fn stats(&self) -> ParseStats {
        WitmotionDecoder::stats(self)
    }
    fn link_lost(&mut self, out: &mut dyn FnMut(&ImuSample)) {
        WitmotionDecoder::finish(self, out);
    }
    fn finish(&mut self, out: &mut dyn FnMut(&ImuSample)) {
        WitmotionDecoder::finish(self, out);
    }
}

impl StreamDecoder for MavlinkImuDecoder {
    type Item = ImuSample;
    fn push(&mut self, bytes: &[u8], t_ns: u64, out: &mut dyn FnMut(&ImuSample)) {
        MavlinkImuDecoder::push(self, bytes, t_ns, out);
    }
    fn stats(&self) -> ParseStats {
        MavlinkImuDecoder::stats(self)
    }
    fn link_lost(&mut self, _out: &mut dyn FnMut(&ImuSample)) {
        MavlinkImuDecoder::finish(self);
    }
    fn finish(&mut self, _out: &mut dyn FnMut(&ImuSample)) {
        MavlinkImuDecoder::finish(self);
    }
}

/// A telemetry log is a file, not a link: `t_ns` is ignored (the records carry their times)
/// and the counters are the MAVLink decoder's frames (the log's own are
/// [`TlogDecoder::stats`]).
impl StreamDecoder for TlogDecoder {
    type Item = ImuSample;
    fn push(&mut self, bytes: &[u8], _t_ns: u64, out: &mut dyn FnMut(&ImuSample)) {
        TlogDecoder::push(self, bytes, out);
    }
    fn stats(&self) -> ParseStats {
        self.frame_stats()
    }
    fn link_lost(&mut self, out: &mut dyn FnMut(&ImuSample)) {
        TlogDecoder::finish(self, out);
    }
    fn finish(&mut self, out: &mut dyn FnMut(&ImuSample)) {
        TlogDecoder::finish(self, out);
    }
}

impl StreamDecoder for TfminiDecoder {
    type Item = RangeSample;
    fn push(&mut self, bytes: &[u8], t_ns: u64, out: &mut dyn FnMut(&RangeSample)) {
        TfminiDecoder::push(self, bytes, t_ns, out);
    }
    fn stats(&self) -> ParseStats {
        TfminiDecoder::stats(self)
    }
    fn link_lost(&mut self, _out: &mut dyn FnMut(&RangeSample)) {
        TfminiDecoder::finish(self);
    }
    fn finish(&mut self, _out: &mut dyn FnMut(&RangeSample)) {
        TfminiDecoder::finish(self);
    }
}
