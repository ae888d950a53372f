//! Frame boundaries in a byte stream: the resynchronising loop every serial parser shares.
//!
//! A protocol says, for the bytes at a candidate position, whether a frame starts there
//! ([`Examine`]); the [`Deframer`] buffers partial frames across pushes, skips bytes that
//! start no frame (counting one resync per run of skipped bytes) and retries one byte after
//! a frame whose checksum failed, so a sync pattern inside a corrupt frame is not lost. Its
//! buffer is allocated once, at creation.

use crate::arrival::ArrivalClock;
use crate::stats::ParseStats;

/// What a protocol sees at the start of a buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Examine {
    /// Could be a frame; more bytes are needed to tell.
    NeedMore,
    /// No frame starts here.
    NotAFrame,
    /// A frame of the protocol starts here but its checksum is wrong.
    BadChecksum,
    /// A valid frame of this many bytes starts here.
    Frame(usize),
}

/// What the frame handler made of a valid frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Decoded and used.
    Used,
    /// Valid, but carries nothing this driver uses.
    Other,
    /// Valid checksum, impossible content: dropped.
    Malformed,
}

/// What the frame handler learns besides the bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameInfo {
    /// Host arrival time of the frame's first byte, ns.
    pub t_ns: u64,
    /// Bytes were skipped or a frame failed its checksum since the previous valid frame:
    /// something between the two was lost.
    pub after_fault: bool,
}

/// A resynchronising frame splitter with a fixed-size buffer.
#[derive(Debug)]
pub struct Deframer {
    buf: Box<[u8]>,
    len: usize,
    /// Stream position of `buf[0]`.
    base_pos: u64,
    clock: ArrivalClock,
    stats: ParseStats,
    skipping: bool,
    fault_pending: bool,
}

impl Deframer {
    /// A deframer whose buffer holds `capacity` bytes (at least twice the largest frame),
    /// stamping with `clock`.
    pub fn new(capacity: usize, clock: ArrivalClock) -> Self {
        Self {
            buf: vec![0u8; capacity.max(64)].into_boxed_slice(),
            len: 0,
            base_pos: 0,
            clock,
            stats: ParseStats::default(),
            skipping: false,
            fault_pending: false,
        }
    }

    /// The counters.
    pub fn stats(&self) -> &ParseStats {
        &self.stats
    }

    /// Bytes waiting for the rest of their frame.
    pub fn buffered(&self) -> usize {
        self.len
    }

    /// Host arrival time of the byte at stream position `pos`.
    pub fn time_of(&self, pos: u64) -> u64 {
        self.clock.time_of(pos)
    }

    /// The byte time of the stamp model, ns.
    pub fn byte_ns(&self) -> u64 {
        self.clock.byte_ns()
    }

    /// Feeds `input`, read at host time `t_ns`. `examine` recognises frames; `on_frame`
    /// gets each valid frame with its [`FrameInfo`].
    pub fn push(
        &mut self,
        mut input: &[u8],
        t_ns: u64,
        examine: impl Fn(&[u8]) -> Examine,
        mut on_frame: impl FnMut(&[u8], FrameInfo) -> Verdict,
    ) {
        self.clock.record(input.len(), t_ns);
        while !input.is_empty() {
            let room = self.buf.len() - self.len;
            let n = room.min(input.len());
            self.buf[self.len..self.len + n].copy_from_slice(&input[..n]);
            self.len += n;
            input = &input[n..];
            self.process(&examine, &mut on_frame);
        }
    }

    /// Declares the end of the stream: what is left can never complete and is counted as
    /// skipped.
    pub fn finish(&mut self) {
        if self.len > 0 {
            self.skip(self.len);
            self.compact(self.len);
        }
    }

    fn skip(&mut self, n: usize) {
        if !self.skipping {
            self.stats.resyncs += 1;
            self.skipping = true;
        }
        self.stats.bytes_skipped += n as u64;
        self.fault_pending = true;
    }

    fn process(&mut self, examine: &impl Fn(&[u8]) -> Examine, on_frame: &mut impl FnMut(&[u8], FrameInfo) -> Verdict) {
        let mut pos = 0;
        while pos < self.len {
            match examine(&self.buf[pos..self.len]) {
                Examine::NeedMore => {
                    // A frame can never be larger than the buffer; if a candidate claims to
                    // be, it is no frame.
                    if pos == 0 && self.len == self.buf.len() {
                        self.skip(1);
                        pos += 1;
                        continue;
                    }
                    break;
                }
                Examine::NotAFrame => {
                    self.skip(1);
                    pos += 1;
                }
                Examine::BadChecksum => {
                    self.stats.checksum_errors += 1;
                    self.skip(1);
                    pos += 1;
                }
                Examine::Frame(n) => {
                    let n = n.clamp(1, self.len - pos);
                    self.skipping = false;
                    let info = FrameInfo {
                        t_ns: self.clock.time_of(self.base_pos + pos as u64),
                        after_fault: self.fault_pending,
                    };
                    self.fault_pending = false;
                    match on_frame(&self.buf[pos..pos + n], info) {
                        Verdict::Used => self.stats.frames_ok += 1,
                        Verdict::Other => self.stats.frames_other += 1,
                        Verdict::Malformed => self.stats.malformed += 1,
                    }
                    pos += n;
                }
            }
        }
        self.compact(pos);
    }

    fn compact(&mut self, consumed: usize) {
        if consumed == 0 {
            return;
        }
        self.buf.copy_within(consumed..self.len, 0);
        self.len -= consumed;
        self.base_pos += consumed as u64;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A toy protocol: `0x7E len payload[len] sum`.
    fn toy(buf: &[u8]) -> Examine {
        if buf[0] != 0x7E {
            return Examine::NotAFrame;
        }
        if buf.len() < 2 {
            return Examine::NeedMore;
        }
        let n = 3 + buf[1] as usize;
        if buf.len() < n {
            return Examine::NeedMore;
        }
        let sum = buf[2..n - 1].iter().fold(0u8, |a, b| a.wrapping_add(*b));
        if sum == buf[n - 1] { Examine::Frame(n) } else { Examine::BadChecksum }
    }

    #[test]
    fn frames_split_across_pushes_are_reassembled_and_garbage_is_counted() {
        let mut d = Deframer::new(64, ArrivalClock::with_byte_ns(0));
        let mut got = Vec::new();
        let stream = [1u8, 2, 0x7E, 2, 5, 6, 11, 9, 0x7E, 1, 4, 5, 0x7E, 1, 4, 4];
        for chunk in stream.chunks(3) {
            d.push(chunk, 0, toy, |f, _| {
                got.push(f.to_vec());
                Verdict::Used
            });
        }
        assert_eq!(got, vec![vec![0x7E, 2, 5, 6, 11], vec![0x7E, 1, 4, 4]]);
        let s = d.stats();
        assert_eq!(s.frames_ok, 2);
        assert_eq!(s.checksum_errors, 1);
        // [1, 2], then [9] and the bad frame [7E, 1, 4, 5] as one run.
        assert_eq!(s.resyncs, 2);
        assert_eq!(s.bytes_skipped, 2 + 1 + 4);
    }

    #[test]
    fn a_length_larger_than_the_buffer_cannot_stall_the_parser() {
        let mut d = Deframer::new(64, ArrivalClock::with_byte_ns(0));
        let huge = |buf: &[u8]| if buf[0] == 0x7E { Examine::NeedMore } else { Examine::NotAFrame };
        d.push(&[0x7E; 200], 0, huge, |_, _| Verdict::Used);
        assert!(d.buffered() <= 64);
        assert!(d.stats().bytes_skipped > 0);
    }

    #[test]
    fn frames_are_stamped_with_their_first_byte() {
        let mut d = Deframer::new(64, ArrivalClock::with_byte_ns(10));
        let mut stamps = Vec::new();
        d.push(&[0x7E, 1, 4, 4, 9, 0x7E, 1, 4, 4], 1000, toy, |_, info| {
            stamps.push((info.t_ns, info.after_fault));
            Verdict::Used
        });
        assert_eq!(stamps, vec![(1000 - 80, false), (1000 - 30, true)]);
    }
}
