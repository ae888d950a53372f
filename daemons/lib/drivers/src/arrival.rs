//! When each byte of a serial stream arrived at the host: the stamp model of every serial
//! driver.
//!
//! A read returns a chunk of bytes at host time `t_read` (`clock::monotonic_ns()` right after
//! the read). The last byte of the chunk arrived at about `t_read`; the ones before it were
//! still buffered (in the UART FIFO, the USB-serial adapter, the kernel) and arrived one
//! byte time earlier each, a byte time being 10 bits (start, 8 data, stop) at the baud
//! rate. A byte of a chunk cannot have arrived before the previous read returned without
//! it, so the estimate is clamped there. A frame is stamped with the arrival time of its
//! first byte: the sensor sends a frame right after it measured it, so this is the closest
//! host time to the measurement the link lets us see. What the model cannot see (the
//! sensor's own processing delay, USB polling of the adapter, typically 1 ms for FTDI/CP210x
//! latency timers) is a constant offset the estimator can calibrate away; it does not jitter
//! with how late the process got to read, which is what the back-dating removes.

/// How many recent reads are remembered; a frame never spans more than a few.
const ANCHORS: usize = 16;

#[derive(Debug, Clone, Copy, Default)]
struct Anchor {
    /// Stream position one past the chunk's last byte.
    end_pos: u64,
    /// Host time the chunk's last byte arrived, ns.
    t_ns: u64,
}

/// Maps stream positions (bytes since the parser started) to host arrival times.
#[derive(Debug, Clone)]
pub struct ArrivalClock {
    byte_ns: u64,
    anchors: [Anchor; ANCHORS],
    /// Index of the newest anchor.
    head: usize,
    /// Anchors recorded so far, at most `ANCHORS`.
    count: usize,
    /// Bytes recorded so far.
    total: u64,
}

impl ArrivalClock {
    /// A clock for a serial line at `baud` 8N1.
    pub fn for_baud(baud: u32) -> Self {
        let byte_ns = if baud == 0 { 0 } else { 10_000_000_000 / u64::from(baud) };
        Self::with_byte_ns(byte_ns)
    }

    /// A clock whose byte time is `byte_ns`; 0 stamps every byte with its chunk's time.
    pub fn with_byte_ns(byte_ns: u64) -> Self {
        Self { byte_ns, anchors: [Anchor::default(); ANCHORS], head: 0, count: 0, total: 0 }
    }

    /// The time one byte takes on the line, ns.
    pub fn byte_ns(&self) -> u64 {
        self.byte_ns
    }

    /// Records a chunk of `len` bytes whose last byte arrived at `t_ns`.
    pub fn record(&mut self, len: usize, t_ns: u64) {
        if len == 0 {
            return;
        }
        self.total += len as u64;
        self.head = (self.head + 1) % ANCHORS;
        self.anchors[self.head] = Anchor { end_pos: self.total, t_ns };
        self.count = (self.count + 1).min(ANCHORS);
    }

    /// Bytes recorded so far: the stream position after the last one.
    pub fn total(&self) -> u64 {
        self.total
    }

    /// Host arrival time of the byte at stream position `pos`, ns (0 before any record).
    pub fn time_of(&self, pos: u64) -> u64 {
        if self.count == 0 {
            return 0;
        }
        // Walk from the newest chunk back to the one holding `pos`.
        let mut i = self.head;
        for k in 0..self.count {
            let a = self.anchors[i];
            let prev_i = (i + ANCHORS - 1) % ANCHORS;
            let has_prev = k + 1 < self.count;
            let prev = self.anchors[prev_i];
            let start_pos = if has_prev { prev.end_pos } else { 0 };
            if pos >= start_pos || !has_prev {
                let behind = a.end_pos.saturating_sub(pos + 1);
                let t = a.t_ns.saturating_sub(behind.saturating_mul(self.byte_ns));
                return if has_prev { t.max(prev.t_ns) } else { t };
            }
            i = prev_i;
        }
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bytes_of_a_chunk_are_back_dated_by_the_byte_time() {
        let mut c = ArrivalClock::for_baud(115_200);
        assert_eq!(c.byte_ns(), 86_805);
        c.record(10, 1_000_000_000);
        assert_eq!(c.time_of(9), 1_000_000_000);
        assert_eq!(c.time_of(0), 1_000_000_000 - 9 * 86_805);
    }

    #[test]
    fn back_dating_stops_at_the_previous_read() {
        let mut c = ArrivalClock::with_byte_ns(1000);
        c.record(4, 10_000);
        // 100 bytes read only 5 µs later: the line cannot have carried them in that time,
        // they waited in a buffer; none arrived before the first read returned.
        c.record(100, 15_000);
        assert_eq!(c.time_of(103), 15_000);
        assert_eq!(c.time_of(4), 10_000);
        assert_eq!(c.time_of(2), 9_000);
    }

    #[test]
    fn untimed_streams_stamp_zero() {
        let mut c = ArrivalClock::with_byte_ns(0);
        assert_eq!(c.time_of(5), 0);
        c.record(3, 0);
        assert_eq!(c.time_of(1), 0);
    }
}
