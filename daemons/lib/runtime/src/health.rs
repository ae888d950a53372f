//! The once-a-second report of a daemon that consumes and republishes (the estimator, the
//! mapper) on its own `<daemon>/health` topic, in the `Health` layout the acquisition
//! sources use, so that `kestrel echo`, the viewer's `/health`, the recorder and the
//! clients read it as they read theirs. What each counter means for a daemon:
//!
//! | field | meaning |
//! | --- | --- |
//! | `frames_ok` | input samples taken |
//! | `checksum_errors` | input samples refused (non-finite, time going backwards, …) |
//! | `resyncs` | gaps in the input's time (a silent source) |
//! | `reconnects` | input publishers restarted (a new publisher of an input topic) |
//! | `dropped` | samples lost here: missed on an input (`seq` gaps) plus outputs not delivered to a subscriber |
//!
//! `state` is `starting` until the first input sample, `degraded` while refusals, gaps or
//! losses grow from one report to the next, `ok` otherwise.

use std::time::{Duration, Instant};

use kestrel_types::{Health, HealthState, SampleTopic, clock};

use crate::bus::{Bus, BusError, Delivery, Publisher};

/// How often the report goes out.
pub const PERIOD: Duration = Duration::from_secs(1);

/// The counters of one report, totals since the daemon started.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// Input samples taken.
    pub taken: u64,
    /// Input samples refused.
    pub refused: u64,
    /// Gaps in the input's time.
    pub time_gaps: u64,
    /// Input publishers restarted.
    pub restarts: u64,
    /// Samples lost here (inputs missed plus outputs not delivered).
    pub lost: u64,
}

/// Publishes a daemon's [`Counts`] at most once per [`PERIOD`]. Allocation-free after
/// construction.
pub struct Reporter {
    out: Publisher<Health>,
    report: Health,
    next: Instant,
    trouble: u64,
}

impl Reporter {
    /// The reporter of `source` (e.g. `"estimator"`) on `topic`; the daemon claims the topic
    /// with its other outputs.
    pub fn new(bus: &Bus, topic: SampleTopic<Health>, source: &str) -> Result<Self, BusError> {
        Ok(Self {
            out: bus.publisher(topic, Delivery::Lossy)?,
            report: Health::new(source),
            next: Instant::now(),
            trouble: 0,
        })
    }

    /// Publishes `counts` when a report is due (the first call always is).
    pub fn offer(&mut self, counts: Counts) -> Result<(), BusError> {
        let now = Instant::now();
        if now < self.next {
            return Ok(());
        }
        self.next = now + PERIOD;
        self.publish(counts)
    }

    /// Publishes `counts` now (at the stop, so that the last figures are out).
    pub fn publish(&mut self, counts: Counts) -> Result<(), BusError> {
        fill(&mut self.report, counts, &mut self.trouble, clock::monotonic_ns());
        self.out.publish(&self.report).map(|_| ())
    }
}

/// The report of `counts`; `trouble` carries the refusals, gaps and losses of the previous one.
fn fill(report: &mut Health, c: Counts, trouble: &mut u64, stamp_ns: u64) {
    let now = c.refused + c.time_gaps + c.lost;
    let state = if c.taken == 0 {
        HealthState::Starting
    } else if now > *trouble {
        HealthState::Degraded
    } else {
        HealthState::Ok
    };
    *trouble = now;
    report.stamp_ns = stamp_ns;
    report.seq += 1;
    report.frames_ok = c.taken;
    report.checksum_errors = c.refused;
    report.resyncs = c.time_gaps;
    report.reconnects = c.restarts;
    report.dropped = c.lost;
    report.state = state as u32;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_state_follows_the_counts() {
        let mut h = Health::new("estimator");
        let mut trouble = 0;
        let state = |h: &Health| h.health_state().expect("a known state");
        fill(&mut h, Counts::default(), &mut trouble, 1);
        assert_eq!((state(&h), h.seq), (HealthState::Starting, 1));
        fill(&mut h, Counts { taken: 100, ..Counts::default() }, &mut trouble, 2);
        assert_eq!(state(&h), HealthState::Ok);
        fill(&mut h, Counts { taken: 200, lost: 3, ..Counts::default() }, &mut trouble, 3);
        assert_eq!((state(&h), h.dropped, h.frames_ok), (HealthState::Degraded, 3, 200));
        fill(&mut h, Counts { taken: 300, lost: 3, refused: 0, ..Counts::default() }, &mut trouble, 4);
        assert_eq!(state(&h), HealthState::Ok, "no new loss since the last report");
        fill(&mut h, Counts { taken: 400, lost: 3, refused: 1, time_gaps: 1, restarts: 2 }, &mut trouble, 5);
        assert_eq!(
            (state(&h), h.checksum_errors, h.resyncs, h.reconnects, h.stamp_ns, h.seq),
            (HealthState::Degraded, 1, 1, 2, 5, 5)
        );
    }
}
