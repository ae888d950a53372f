//! The topics this machine sends: the local subscriber of each, and its Zenoh publisher
//! with the QoS of its policy.

use kestrel_runtime::{AnySubscriber, Bus, BusError};
use kestrel_types::SampleRef;
use zenoh::Wait;
use zenoh::pubsub::Publisher;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::Locality;

use crate::config::{Policy, Route};
use crate::counters::Counters;
use crate::link::{self, LinkError};
use crate::wire::Encoder;

/// One outgoing topic's sending side (its local subscriber is held apart, so that the
/// receive loop can wait on it while this is changed).
pub struct Sender {
    publisher: Publisher<'static>,
    min_interval_ns: u64,
    last_sent_ns: Option<u64>,
    missed_before: u64,
}

/// Opens the local subscriber of `route` and declares its Zenoh publisher on
/// `kestrel/<vehicle>/<topic>`.
pub fn open(
    bus: &Bus,
    session: &zenoh::Session,
    route: &Route,
    vehicle: &str,
) -> Result<(Box<dyn AnySubscriber>, Sender), OpenError> {
    let key = link::key(vehicle, route.topic);
    // `latest`: a congested link drops (the next sample is newer anyway), at a high
    // priority, unbatched. `reliable`: Block, which holds the bridge's loop (never the
    // pipeline: the bridge's own subscriber is what fills) until the link takes it or
    // Zenoh closes the link after its bound (`link::BLOCK_BEFORE_CLOSE_US`).
    let (congestion, priority, express) = match route.policy {
        Policy::Latest => (CongestionControl::Drop, Priority::DataHigh, true),
        Policy::Reliable => (CongestionControl::Block, Priority::Data, false),
    };
    let publisher = session
        .declare_publisher(key.clone())
        .congestion_control(congestion)
        .priority(priority)
        .express(express)
        .allowed_destination(Locality::Remote)
        .wait()
        .map_err(|e| LinkError::Declare { what: "publisher", key: key.clone(), message: e.to_string() })?;
    let subscriber = bus.any_subscriber(route.topic)?;
    tracing::info!(topic = %route.topic, key = %key, policy = ?route.policy, "sending to the Zenoh network");
    let sender = Sender { publisher, min_interval_ns: route.min_interval_ns, last_sent_ns: None, missed_before: 0 };
    Ok((subscriber, sender))
}

/// An outgoing topic could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// On the bus.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// On Zenoh.
    #[error(transparent)]
    Link(#[from] LinkError),
}

/// Samples taken from one subscriber per wake-up at most, so that a burst of points cannot
/// hold up the other topics or the watchdog.
const DRAIN_MAX: usize = 256;

impl Sender {
    /// Sends what is waiting on `subscriber`, this topic's local subscriber.
    pub fn pump(
        &mut self,
        subscriber: &dyn AnySubscriber,
        encoder: &mut Encoder,
        counters: &Counters,
    ) -> Result<(), BusError> {
        let Sender { publisher, min_interval_ns, last_sent_ns, .. } = self;
        subscriber.drain_any(DRAIN_MAX, &mut |sample: SampleRef<'_>| {
            let stamp = sample.stamp_ns();
            // A `latest` topic at a reduced rate: the first sample after each interval.
            if *min_interval_ns > 0 && last_sent_ns.is_some_and(|t| stamp.saturating_sub(t) < *min_interval_ns) {
                return;
            }
            *last_sent_ns = Some(stamp);
            match publisher.put(encoder.encode(sample)).wait() {
                Ok(()) => Counters::add(&counters.sent, 1),
                Err(e) => {
                    Counters::add(&counters.dropped, 1);
                    tracing::warn!(topic = %sample.topic(), "Zenoh refused a sample: {e}");
                }
            }
        })?;
        let missed = subscriber.gap_stats().missed;
        Counters::add(&counters.dropped, missed - self.missed_before);
        self.missed_before = missed;
        Ok(())
    }
}
