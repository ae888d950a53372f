//! The autopilot's clock, from `TIMESYNC` exchanges.
//!
//! kestrel-mavlink sends a request with `tc1 = 0` and `ts1` = its own time (ns); the
//! autopilot answers with `tc1` = its time and the same `ts1`. With the answer arriving at
//! `t`, the autopilot's clock read `tc1` at about the exchange's midpoint, so
//! `offset = tc1 − (ts1 + t) / 2`, within half the round trip. Exchanges slower than
//! `max_rtt` are dropped (a queued link says nothing of the clock); the others are smoothed
//! exponentially. An offset far from the smoothed one (the autopilot rebooted, its clock
//! restarted) replaces it after three such exchanges in a row.

/// How far a new offset may be from the smoothed one before it counts as a jump, ns.
const JUMP_NS: f64 = 100e6;
/// Exchanges in a row beyond [`JUMP_NS`] that replace the offset.
const JUMPS_TO_RESET: u32 = 3;

/// The smoothed offset of the autopilot's clock.
#[derive(Debug, Clone, PartialEq)]
pub struct TimeSync {
    smoothing: f64,
    max_rtt_ns: u64,
    offset_ns: Option<f64>,
    last_rtt_ns: u64,
    jumps: u32,
    accepted: u64,
    refused: u64,
}

/// What an answer did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Update {
    /// Used: the smoothed offset now, ns.
    Used(i64),
    /// Its round trip was too long (or negative).
    TooSlow,
    /// Far from the smoothed offset; not (yet) used.
    Jump,
    /// The offset was replaced after repeated jumps (the autopilot's clock restarted).
    Reset(i64),
}

impl TimeSync {
    /// A new estimator: `smoothing` is the weight of each new offset, `max_rtt_ns` the
    /// slowest exchange used.
    pub fn new(smoothing: f64, max_rtt_ns: u64) -> Self {
        Self {
            smoothing: smoothing.clamp(1e-3, 1.0),
            max_rtt_ns,
            offset_ns: None,
            last_rtt_ns: 0,
            jumps: 0,
            accepted: 0,
            refused: 0,
        }
    }

    /// An answer to our request sent at `ts1_ns` (our clock), carrying the autopilot's
    /// `tc1_ns`, received at `now_ns`.
    pub fn answer(&mut self, ts1_ns: i64, tc1_ns: i64, now_ns: i64) -> Update {
        let rtt = now_ns - ts1_ns;
        if rtt < 0 || rtt as u64 > self.max_rtt_ns {
            self.refused += 1;
            return Update::TooSlow;
        }
        let sample = tc1_ns as f64 - (ts1_ns as f64 + now_ns as f64) / 2.0;
        self.last_rtt_ns = rtt as u64;
        let Some(current) = self.offset_ns else {
            self.offset_ns = Some(sample);
            self.accepted += 1;
            return Update::Used(sample.round() as i64);
        };
        if (sample - current).abs() > JUMP_NS {
            self.jumps += 1;
            if self.jumps >= JUMPS_TO_RESET {
                self.jumps = 0;
                self.offset_ns = Some(sample);
                self.accepted += 1;
                return Update::Reset(sample.round() as i64);
            }
            return Update::Jump;
        }
        self.jumps = 0;
        let next = current + self.smoothing * (sample - current);
        self.offset_ns = Some(next);
        self.accepted += 1;
        Update::Used(next.round() as i64)
    }

    /// Autopilot time minus our time, ns, once an answer came.
    pub fn offset_ns(&self) -> Option<i64> {
        self.offset_ns.map(|o| o.round() as i64)
    }

    /// Round trip of the last exchange used, ns.
    pub fn last_rtt_ns(&self) -> u64 {
        self.last_rtt_ns
    }

    /// Forgets the offset (the autopilot is gone; the next one may be another).
    pub fn forget(&mut self) {
        self.offset_ns = None;
        self.jumps = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: i64 = 1_000_000;

    #[test]
    fn a_symmetric_exchange_gives_the_offset_exactly() {
        let mut s = TimeSync::new(0.2, 50 * MS as u64);
        // The autopilot's clock is 7 s behind ours; 4 ms each way.
        let offset = -7_000 * MS;
        assert_eq!(s.answer(100 * MS, 104 * MS + offset, 108 * MS), Update::Used(offset));
        assert_eq!(s.last_rtt_ns(), 8 * MS as u64);
    }

    #[test]
    fn noisy_exchanges_are_smoothed_and_slow_ones_dropped() {
        let mut s = TimeSync::new(0.2, 50 * MS as u64);
        let offset = 1_234 * MS;
        s.answer(0, 2 * MS + offset, 4 * MS);
        // Asymmetric: 1 ms out, 5 ms back, so this sample is 2 ms off.
        let Update::Used(o) = s.answer(1000 * MS, 1001 * MS + offset, 1006 * MS) else { panic!("used") };
        assert!((o - offset).abs() <= (0.2 * 2.0 * MS as f64) as i64 + 1, "{o}");
        assert_eq!(s.answer(2000 * MS, 2000 * MS + offset, 2100 * MS), Update::TooSlow);
        assert_eq!(s.answer(2000 * MS, 2000 * MS, 1999 * MS), Update::TooSlow, "answer before request");
    }

    #[test]
    fn a_restarted_autopilot_clock_replaces_the_offset_after_three_answers() {
        let mut s = TimeSync::new(0.2, 50 * MS as u64);
        s.answer(0, 1000 * MS, 2 * MS);
        let rebooted = -500 * MS;
        assert_eq!(s.answer(10_000 * MS, 10_001 * MS + rebooted, 10_002 * MS), Update::Jump);
        assert_eq!(s.answer(11_000 * MS, 11_001 * MS + rebooted, 11_002 * MS), Update::Jump);
        assert_eq!(s.answer(12_000 * MS, 12_001 * MS + rebooted, 12_002 * MS), Update::Reset(rebooted));
        s.forget();
        assert_eq!(s.offset_ns(), None);
    }
}
