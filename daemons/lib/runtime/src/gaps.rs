//! Counting what a subscriber missed, from the `seq` every payload carries.

use std::time::{Duration, Instant};

use iceoryx2::identifiers::UniquePublisherId;

/// Publishers tracked at once per subscriber; a topic allows 2, the rest covers restarts.
const TRACKED_PUBLISHERS: usize = 8;

/// Totals of one subscriber.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GapStats {
    /// Samples received.
    pub received: u64,
    /// Samples missing between received ones (sum of the gap sizes).
    pub missed: u64,
    /// Number of places where samples were missing.
    pub gaps: u64,
    /// Samples whose `seq` was not above the previous one from the same publisher.
    pub out_of_order: u64,
    /// Publishers heard after the first: a restarted publisher is a new one (its `seq`
    /// starts again at 0), as is a second publisher of a topic that allows two.
    pub new_publishers: u64,
}

/// Tracks the last `seq` per publisher, counts gaps and logs them at most once a second.
///
/// Each publisher counts its own `seq`, and a restarted publisher is a new publisher with a
/// new id, so a restart is not a gap. No allocation after construction.
#[derive(Debug)]
pub struct SeqTracker<I = UniquePublisherId> {
    service: String,
    last: [(Option<I>, u64, u64); TRACKED_PUBLISHERS],
    stats: GapStats,
    logged_missed: u64,
    last_log: Option<Instant>,
}

impl<I: Copy + PartialEq> SeqTracker<I> {
    /// A tracker for the subscriber of `service` (used in log lines).
    pub fn new(service: &str) -> Self {
        Self {
            service: service.to_string(),
            last: [(None, 0, 0); TRACKED_PUBLISHERS],
            stats: GapStats::default(),
            logged_missed: 0,
            last_log: None,
        }
    }

    /// Records a sample `seq` from `publisher`; returns the number of samples missed
    /// right before it.
    pub fn record(&mut self, publisher: I, seq: u64) -> u64 {
        self.stats.received += 1;
        let mut tick = 0;
        let mut oldest = 0;
        for (i, entry) in self.last.iter().enumerate() {
            tick = tick.max(entry.2);
            if entry.2 < self.last[oldest].2 {
                oldest = i;
            }
        }
        let slot = self.last.iter().position(|e| e.0 == Some(publisher));
        let missed = match slot {
            Some(i) => {
                let prev = self.last[i].1;
                self.last[i].1 = seq;
                self.last[i].2 = tick + 1;
                if seq > prev + 1 {
                    seq - prev - 1
                } else {
                    if seq <= prev {
                        self.stats.out_of_order += 1;
                    }
                    0
                }
            }
            None => {
                // A publisher we have not seen: its first sample starts the count. Evict
                // the least recently heard publisher when the table is full.
                let i = self.last.iter().position(|e| e.0.is_none()).unwrap_or(oldest);
                if self.stats.received > 1 {
                    self.stats.new_publishers += 1;
                }
                self.last[i] = (Some(publisher), seq, tick + 1);
                0
            }
        };
        if missed > 0 {
            self.stats.missed += missed;
            self.stats.gaps += 1;
            self.log_gaps();
        }
        missed
    }

    fn log_gaps(&mut self) {
        let now = Instant::now();
        if self.last_log.is_some_and(|t| now.duration_since(t) < Duration::from_secs(1)) {
            return;
        }
        tracing::warn!(
            service = %self.service,
            missed = self.stats.missed - self.logged_missed,
            missed_total = self.stats.missed,
            gaps_total = self.stats.gaps,
            "samples missing (seq gap)"
        );
        self.logged_missed = self.stats.missed;
        self.last_log = Some(now);
    }

    /// The totals so far.
    pub fn stats(&self) -> GapStats {
        self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn consecutive_seqs_have_no_gaps() {
        let mut t = SeqTracker::<u32>::new("test");
        for seq in 0..100 {
            assert_eq!(t.record(1, seq), 0);
        }
        assert_eq!(t.stats(), GapStats { received: 100, missed: 0, gaps: 0, out_of_order: 0, new_publishers: 0 });
    }

    #[test]
    fn a_jump_counts_the_missing_samples() {
        let mut t = SeqTracker::<u32>::new("test");
        t.record(1, 0);
        assert_eq!(t.record(1, 5), 4);
        t.record(1, 6);
        assert_eq!(t.record(1, 10), 3);
        assert_eq!(t.stats().missed, 7);
        assert_eq!(t.stats().gaps, 2);
    }

    #[test]
    fn publishers_are_counted_apart_and_a_restart_is_not_a_gap() {
        let mut t = SeqTracker::<u32>::new("test");
        t.record(1, 100);
        t.record(2, 0);
        t.record(1, 101);
        t.record(2, 1);
        // Publisher 3 is publisher 1 restarted: its seq starts again at 0.
        assert_eq!(t.record(3, 0), 0);
        assert_eq!(t.stats().missed, 0);
        // Two publishers after the first: the second of the topic and the restart, which
        // `kestrel hz` reports.
        assert_eq!(t.stats().new_publishers, 2);
    }

    #[test]
    fn repeated_or_older_seq_counts_as_out_of_order() {
        let mut t = SeqTracker::<u32>::new("test");
        t.record(1, 3);
        t.record(1, 3);
        t.record(1, 2);
        assert_eq!(t.stats().out_of_order, 2);
        assert_eq!(t.stats().missed, 0);
    }

    #[test]
    fn many_publishers_evict_the_least_recent() {
        let mut t = SeqTracker::<u32>::new("test");
        for p in 0..20 {
            t.record(p, 0);
        }
        // Publisher 19 is still tracked.
        assert_eq!(t.record(19, 2), 1);
    }
}
