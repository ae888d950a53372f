//! What the bridge counts, shared by its threads, and the `bridge/health` report made of it.

use std::sync::atomic::{AtomicU64, Ordering};

use kestrel_types::{Health, HealthState};

/// Totals since the start, updated by the outbound loop and the inbound threads.
#[derive(Debug, Default)]
pub struct Counters {
    /// Samples published to Zenoh.
    pub sent: AtomicU64,
    /// Samples taken from Zenoh and republished locally.
    pub received: AtomicU64,
    /// Messages from peers refused: not kestrel's wire format, another type or version,
    /// malformed.
    pub refused: AtomicU64,
    /// Samples of reliable topics lost in transit (seq gaps on the receiving side).
    pub lost: AtomicU64,
    /// Samples the bridge's own subscribers missed locally, or that a local subscriber
    /// could not take, or that Zenoh refused to send.
    pub dropped: AtomicU64,
}

impl Counters {
    /// Adds `n` to `counter`.
    pub fn add(counter: &AtomicU64, n: u64) {
        counter.fetch_add(n, Ordering::Relaxed);
    }

    fn get(counter: &AtomicU64) -> u64 {
        counter.load(Ordering::Relaxed)
    }
}

/// The link as `bridge/health` tells it, from one look a second at Zenoh's connections.
#[derive(Debug, Default)]
pub struct LinkState {
    ever_connected: bool,
    connected: bool,
    /// Times another machine came back after every one had gone.
    pub reconnects: u64,
    last_trouble: u64,
}

impl LinkState {
    /// Takes the number of connected Zenoh nodes now; returns a line to log when the link
    /// came up or went down.
    pub fn observe(&mut self, peers: usize) -> Option<String> {
        let up = peers > 0;
        let change = match (self.connected, up) {
            (false, true) if self.ever_connected => {
                self.reconnects += 1;
                Some(format!("link up again: {peers} Zenoh node(s) connected (reconnect {})", self.reconnects))
            }
            (false, true) => Some(format!("link up: {peers} Zenoh node(s) connected")),
            (true, false) => Some("link down: no Zenoh node connected; retrying".to_string()),
            _ => None,
        };
        self.ever_connected |= up;
        self.connected = up;
        change
    }

    /// The report: `starting` before any peer, `disconnected` when all are gone, `degraded`
    /// while samples are lost or refused, `ok` otherwise.
    pub fn report(&mut self, health: &mut Health, counters: &Counters, stamp_ns: u64) {
        let received = Counters::get(&counters.received);
        let refused = Counters::get(&counters.refused);
        let lost = Counters::get(&counters.lost);
        let dropped = Counters::get(&counters.dropped);
        let trouble = refused + lost + dropped;
        let state = match (self.ever_connected, self.connected) {
            (false, _) => HealthState::Starting,
            (true, false) => HealthState::Disconnected,
            (true, true) if trouble > self.last_trouble => HealthState::Degraded,
            (true, true) => HealthState::Ok,
        };
        self.last_trouble = trouble;
        health.stamp_ns = stamp_ns;
        health.seq += 1;
        health.frames_ok = Counters::get(&counters.sent) + received;
        health.checksum_errors = refused;
        health.resyncs = lost;
        health.reconnects = self.reconnects;
        health.dropped = dropped;
        health.state = state as u32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_state_follows_the_link_and_the_losses() {
        let mut link = LinkState::default();
        let counters = Counters::default();
        let mut h = Health::new("bridge:v1");
        link.report(&mut h, &counters, 1);
        assert_eq!(h.health_state(), Some(HealthState::Starting));
        assert!(link.observe(1).is_some());
        link.report(&mut h, &counters, 2);
        assert_eq!(h.health_state(), Some(HealthState::Ok));
        Counters::add(&counters.lost, 3);
        link.report(&mut h, &counters, 3);
        assert_eq!((h.health_state(), h.resyncs), (Some(HealthState::Degraded), 3));
        assert!(link.observe(0).is_some());
        link.report(&mut h, &counters, 4);
        assert_eq!(h.health_state(), Some(HealthState::Disconnected));
        assert!(link.observe(2).is_some());
        assert!(link.observe(2).is_none());
        link.report(&mut h, &counters, 5);
        assert_eq!((h.health_state(), h.reconnects, h.seq), (Some(HealthState::Ok), 1, 5));
    }
}
