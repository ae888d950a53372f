//! What a parser counts: the numbers behind `Health` and the `kestrel decode` summary.

use serde::Serialize;

/// Totals since the parser was created. Every byte that reaches a parser ends up in a
/// frame, in `bytes_skipped`, or still buffered: nothing is dropped without a count.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct ParseStats {
    /// Frames (packets, reports, messages) whose checksum was right and that were used.
    pub frames_ok: u64,
    /// Well-formed frames of the protocol with a valid checksum that carry nothing this
    /// driver uses (e.g. WitMotion angle frames, MAVLink heartbeats, the YDLIDAR start-up
    /// header).
    pub frames_other: u64,
    /// Frames dropped because their checksum or CRC was wrong.
    pub checksum_errors: u64,
    /// Times the parser had to skip bytes to find the next frame start (one per run of
    /// skipped bytes, however long).
    pub resyncs: u64,
    /// Bytes skipped while resynchronising.
    pub bytes_skipped: u64,
    /// Frames with a valid checksum whose content is impossible (e.g. an unknown report
    /// layout, a sample count that does not fit), dropped.
    pub malformed: u64,
}

impl ParseStats {
    /// Adds `other` to `self` (for a daemon that replaces its parser on reconnect).
    pub fn accumulate(&mut self, other: &ParseStats) {
        self.frames_ok += other.frames_ok;
        self.frames_other += other.frames_other;
        self.checksum_errors += other.checksum_errors;
        self.resyncs += other.resyncs;
        self.bytes_skipped += other.bytes_skipped;
        self.malformed += other.malformed;
    }
}
