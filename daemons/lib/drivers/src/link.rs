//! Link bookkeeping shared by the serial and USB links: reopen backoff, and the health
//! state published once a second, with a log line per fault burst rather than per fault.

use std::time::{Duration, Instant};

use kestrel_types::{Health, HealthState};

use crate::stats::ParseStats;

/// Exponential reopen backoff: 100 ms doubling to 2 s, reset by a successful open.
#[derive(Debug, Clone)]
pub struct Backoff {
    min: Duration,
    max: Duration,
    next: Duration,
    retry_at: Option<Instant>,
}

impl Default for Backoff {
    fn default() -> Self {
        Self::new(Duration::from_millis(100), Duration::from_secs(2))
    }
}

impl Backoff {
    /// A backoff from `min` doubling to `max`.
    pub fn new(min: Duration, max: Duration) -> Self {
        Self { min, max, next: min, retry_at: None }
    }

    /// Time left before the next attempt may be made (zero: try now).
    pub fn wait_left(&self, now: Instant) -> Duration {
        self.retry_at.map_or(Duration::ZERO, |t| t.saturating_duration_since(now))
    }

    /// An attempt failed: the next one waits longer.
    pub fn failed(&mut self, now: Instant) {
        self.retry_at = Some(now + self.next);
        self.next = (self.next * 2).min(self.max);
    }

    /// An attempt succeeded.
    pub fn succeeded(&mut self) {
        self.next = self.min;
        self.retry_at = None;
    }
}

/// The state of a device link, as the link itself sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkState {
    /// Not open: waiting to (re)open.
    Closed,
    /// Open, nothing received since.
    Opened,
    /// Open and bytes (reports) arrive.
    Receiving,
}

/// What the health tracker wants logged after a period.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum HealthEvent {
    /// Faults began in this period after a clean one (log once per burst).
    FaultsBegan {
        /// Frames with a bad checksum, in total.
        checksum_errors: u64,
        /// Resynchronisations, in total.
        resyncs: u64,
        /// Malformed frames, in total.
        malformed: u64,
    },
    /// A period without faults after a burst.
    FaultsEnded {
        /// Frames with a bad checksum, in total.
        checksum_errors: u64,
        /// Resynchronisations, in total.
        resyncs: u64,
        /// Malformed frames, in total.
        malformed: u64,
    },
}

/// Turns link state and parser counters into the published [`Health`], once per period.
#[derive(Debug, Clone)]
pub struct HealthTracker {
    health: Health,
    last: ParseStats,
    in_burst: bool,
    burst_start: ParseStats,
}

impl HealthTracker {
    /// A tracker for the source named `source` (e.g. `ydlidar:/dev/ttyUSB0`).
    pub fn new(source: &str) -> Self {
        Self {
            health: Health::new(source),
            last: ParseStats::default(),
            in_burst: false,
            burst_start: ParseStats::default(),
        }
    }

    /// The report for the period that just ended: `stats` and `reconnects` are totals,
    /// `dropped` the publisher's undelivered count. Returns the report and what to log.
    pub fn report(
        &mut self,
        stamp_ns: u64,
        link: LinkState,
        stats: &ParseStats,
        reconnects: u64,
        dropped: u64,
    ) -> (Health, Option<HealthEvent>) {
        let faults = |s: &ParseStats| s.checksum_errors + s.resyncs + s.malformed;
        let faulty = faults(stats) > faults(&self.last);
        let progressing = stats.frames_ok > self.last.frames_ok;
        let state = match link {
            LinkState::Closed => HealthState::Disconnected,
            LinkState::Opened => HealthState::Starting,
            LinkState::Receiving if faulty || !progressing => HealthState::Degraded,
            LinkState::Receiving => HealthState::Ok,
        };
        let event = if faulty && !self.in_burst {
            self.in_burst = true;
            self.burst_start = self.last;
            Some(HealthEvent::FaultsBegan {
                checksum_errors: stats.checksum_errors - self.last.checksum_errors,
                resyncs: stats.resyncs - self.last.resyncs,
                malformed: stats.malformed - self.last.malformed,
            })
        } else if !faulty && self.in_burst {
            self.in_burst = false;
            Some(HealthEvent::FaultsEnded {
                checksum_errors: stats.checksum_errors - self.burst_start.checksum_errors,
                resyncs: stats.resyncs - self.burst_start.resyncs,
                malformed: stats.malformed - self.burst_start.malformed,
            })
        } else {
            None
        };
        self.last = *stats;
        let h = &mut self.health;
        h.stamp_ns = stamp_ns;
        h.frames_ok = stats.frames_ok;
        h.checksum_errors = stats.checksum_errors;
        h.resyncs = stats.resyncs;
        h.reconnects = reconnects;
        h.dropped = dropped;
        h.state = state as u32;
        let report = *h;
        h.seq += 1;
        (report, event)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_doubles_to_its_cap_and_resets() {
        let t = Instant::now();
        let mut b = Backoff::new(Duration::from_millis(100), Duration::from_millis(350));
        assert_eq!(b.wait_left(t), Duration::ZERO);
        b.failed(t);
        assert_eq!(b.wait_left(t), Duration::from_millis(100));
        b.failed(t);
        b.failed(t);
        assert_eq!(b.wait_left(t), Duration::from_millis(350));
        b.succeeded();
        assert_eq!(b.wait_left(t), Duration::ZERO);
    }

    #[test]
    fn a_fault_burst_is_reported_once_and_its_end_once() {
        let mut h = HealthTracker::new("x");
        let mut s = ParseStats { frames_ok: 10, ..Default::default() };
        let (r, e) = h.report(1, LinkState::Receiving, &s, 0, 0);
        assert_eq!((r.health_state(), e), (Some(HealthState::Ok), None));
        s.frames_ok = 20;
        s.checksum_errors = 2;
        let (r, e) = h.report(2, LinkState::Receiving, &s, 0, 0);
        assert_eq!(r.health_state(), Some(HealthState::Degraded));
        assert!(matches!(e, Some(HealthEvent::FaultsBegan { checksum_errors: 2, .. })));
        s.frames_ok = 30;
        s.checksum_errors = 5;
        assert_eq!(h.report(3, LinkState::Receiving, &s, 0, 0).1, None);
        s.frames_ok = 40;
        let (r, e) = h.report(4, LinkState::Receiving, &s, 0, 0);
        assert_eq!(r.health_state(), Some(HealthState::Ok));
        assert!(matches!(e, Some(HealthEvent::FaultsEnded { checksum_errors: 5, .. })));
        assert_eq!(r.seq, 3);
        assert_eq!(h.report(5, LinkState::Closed, &s, 1, 0).0.health_state(), Some(HealthState::Disconnected));
    }
}

/// What one [`ByteLink::read`] gave.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Received {
    /// `n` bytes, the last of which arrived at about host time `t_ns`.
    Data {
        /// Bytes read.
        n: usize,
        /// When they arrived (monotonic clock), ns.
        t_ns: u64,
    },
    /// Nothing within the wait.
    Idle,
    /// The link just closed (the caller marks partial data incomplete).
    Lost,
}

/// A link that delivers bytes: a serial port, a UDP socket.
pub trait ByteLink {
    /// Reads what arrived into `buf`, waiting at most about 50 ms; never fails (trouble
    /// closes and reopens the link, and shows in [`ByteLink::state`]).
    fn read(&mut self, buf: &mut [u8]) -> Received;
    /// The link's state.
    fn state(&self) -> LinkState;
    /// Times the link came back after it was lost.
    fn reconnects(&self) -> u64;
    /// Bytes one read may deliver (a datagram link: its largest datagram).
    const READ_BYTES: usize = 4096;
}

/// A link and the decoder of its protocol: what a daemon polls.
pub struct StreamSource<L, D> {
    link: L,
    decoder: D,
    buf: Box<[u8]>,
    name: String,
}

impl<L: ByteLink, D: crate::StreamDecoder> StreamSource<L, D> {
    /// A source named `name` (e.g. `ydlidar:/dev/ttyUSB0`) reading `link` into `decoder`.
    pub fn new(name: String, link: L, decoder: D) -> Self {
        Self { link, decoder, buf: vec![0u8; L::READ_BYTES].into_boxed_slice(), name }
    }

    /// Reads once (waiting at most about 50 ms) and decodes; items go to `out`.
    pub fn poll(&mut self, out: &mut dyn FnMut(&D::Item)) {
        match self.link.read(&mut self.buf) {
            Received::Data { n, t_ns } => self.decoder.push(&self.buf[..n], t_ns, out),
            Received::Idle => {}
            Received::Lost => self.decoder.link_lost(out),
        }
    }

    /// The source's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Link state, parser counters, reconnects.
    pub fn status(&self) -> (LinkState, crate::ParseStats, u64) {
        (self.link.state(), self.decoder.stats(), self.link.reconnects())
    }
}
