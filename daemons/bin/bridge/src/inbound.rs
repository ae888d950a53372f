//! The topics other machines send: one thread per incoming topic takes its Zenoh samples,
//! checks and decodes them ([`crate::wire`]), and republishes each vehicle's under
//! `remote/<vehicle>/` of the local prefix.
//!
//! Each thread owns its iceoryx2 ports (they are single-threaded), one node per remote
//! vehicle whose prefix is that vehicle's remote prefix, so the services are named exactly
//! as `kestrel_types::resolve_name` finds them.

use std::sync::Arc;
use std::time::{Duration, Instant};

use kestrel_runtime::gaps::SeqTracker;
use kestrel_runtime::{AnyPublisher, Bus, Delivery, shutdown};
use kestrel_types::{Topic, remote_prefix};
use zenoh::Wait;
use zenoh::handlers::{FifoChannelHandler, RingChannelHandler};
use zenoh::pubsub::Subscriber;
use zenoh::sample::{Locality, Sample};

use crate::config::{Policy, Route};
use crate::counters::Counters;
use crate::link::{self, LinkError, POLL};
use crate::wire::{Decoder, WireError};

/// Samples of a reliable topic Zenoh holds for a republisher that is behind, before it
/// stops reading the link (which then holds up the sender: nothing is lost).
const RELIABLE_QUEUE: usize = 1024;

/// Remote vehicles one incoming topic takes at most: a peer that invents vehicle names
/// cannot make the bridge open nodes without bound.
const MAX_VEHICLES: usize = 32;

/// How long a reliable republish may wait for a full local subscriber.
const RELIABLE_GIVE_UP: Duration = Duration::from_millis(200);

/// Refusals of one kind logged at most this often.
const LOG_EVERY: Duration = Duration::from_secs(5);

enum Incoming {
    /// Every sample, in order, with a bounded queue.
    Fifo(Subscriber<FifoChannelHandler<Sample>>),
    /// The newest sample only.
    Ring(Subscriber<RingChannelHandler<Sample>>),
}

impl Incoming {
    fn recv_timeout(&self, timeout: Duration) -> Result<Option<Sample>, ()> {
        match self {
            Incoming::Fifo(s) => s.recv_timeout(timeout).map_err(|_| ()),
            Incoming::Ring(s) => s.recv_timeout(timeout).map_err(|_| ()),
        }
    }
}

/// Declares the Zenoh subscriber of `route` (on `session`, so that a bad key is an error
/// at start) and starts its thread.
pub fn start(
    session: &zenoh::Session,
    route: &Route,
    prefix: &str,
    own_vehicle: &str,
    counters: Arc<Counters>,
) -> Result<std::thread::JoinHandle<()>, LinkError> {
    let key = link::key(route.from.as_deref().unwrap_or("*"), route.topic);
    let declare_err =
        |e: zenoh::Error| LinkError::Declare { what: "subscriber", key: key.clone(), message: e.to_string() };
    // Never our own publications (a `both` topic), only other machines'.
    let builder = session.declare_subscriber(&key).allowed_origin(Locality::Remote);
    let incoming = match route.policy {
        Policy::Reliable => {
            Incoming::Fifo(builder.with(zenoh::handlers::FifoChannel::new(RELIABLE_QUEUE)).wait().map_err(declare_err)?)
        }
        Policy::Latest => {
            Incoming::Ring(builder.with(zenoh::handlers::RingChannel::new(1)).wait().map_err(declare_err)?)
        }
    };
    let (topic, policy, prefix, own_vehicle) = (route.topic, route.policy, prefix.to_string(), own_vehicle.to_string());
    tracing::info!(topic = %route.topic, key = %key, policy = ?route.policy, "taking from the Zenoh network");
    std::thread::Builder::new()
        .name(format!("in {}", route.topic))
        .spawn(move || {
            // Made in the thread: the iceoryx2 ports it opens stay on it.
            let mut worker = Worker {
                topic,
                policy,
                prefix,
                own_vehicle,
                decoder: Decoder::new(topic),
                remotes: Vec::new(),
                refusals: Refusals { topic, counters: Arc::clone(&counters), last_log: [None; Refusal::KINDS] },
                counters,
            };
            worker.run(incoming)
        })
        .map_err(|e| LinkError::Declare { what: "subscriber thread", key: String::new(), message: e.to_string() })
}
/// One remote vehicle of one topic: its node, its publisher, its `seq` count.
struct Remote {
    vehicle: String,
    publisher: Box<dyn AnyPublisher>,
    gaps: SeqTracker<u8>,
    dropped_before: u64,
    // The node must outlive its port: fields drop in declaration order.
    _bus: Bus,
}

struct Worker {
    topic: Topic,
    policy: Policy,
    prefix: String,
    own_vehicle: String,
    decoder: Decoder,
    remotes: Vec<Remote>,
    counters: Arc<Counters>,
    refusals: Refusals,
}

/// Counts refused messages and logs them, each kind at most once per [`LOG_EVERY`] (the
/// count is in `bridge/health`): a flood of garbage does not hide a type mismatch.
struct Refusals {
    topic: Topic,
    counters: Arc<Counters>,
    last_log: [Option<Instant>; Refusal::KINDS],
}

/// Why a message was refused, for the log's rate limit.
#[derive(Debug, Clone, Copy)]
enum Refusal {
    NotKestrel,
    TypeMismatch,
    Malformed,
    /// Not the message: its vehicle or the local side.
    Other,
}

impl Refusal {
    const KINDS: usize = 4;

    fn of(e: &WireError) -> Refusal {
        match e {
            WireError::NotKestrel { .. } | WireError::Version(_) => Refusal::NotKestrel,
            WireError::TypeMismatch { .. } => Refusal::TypeMismatch,
            WireError::Malformed { .. } => Refusal::Malformed,
        }
    }
}

impl Refusals {
    fn refuse(&mut self, vehicle: &str, kind: Refusal, why: &dyn std::fmt::Display) {
        Counters::add(&self.counters.refused, 1);
        let last = &mut self.last_log[kind as usize];
        if last.is_none_or(|t| t.elapsed() >= LOG_EVERY) {
            *last = Some(Instant::now());
            let total = self.counters.refused.load(std::sync::atomic::Ordering::Relaxed);
            tracing::warn!(topic = %self.topic, vehicle, refused_total = total, "message skipped: {why}");
        }
    }
}

impl Worker {
    fn run(&mut self, incoming: Incoming) {
        while !shutdown::requested() {
            match incoming.recv_timeout(POLL) {
                Ok(Some(sample)) => self.on_sample(&sample),
                Ok(None) => {}
                // The session closed: the daemon is stopping.
                Err(()) => break,
            }
        }
        for r in &self.remotes {
            let s = r.gaps.stats();
            tracing::info!(topic = %self.topic, vehicle = %r.vehicle, received = s.received, lost = s.missed, "incoming topic finished");
        }
    }

    fn on_sample(&mut self, sample: &Sample) {
        let key = sample.key_expr().as_str();
        let Some(vehicle) = link::vehicle_of(key) else {
            return self.refusals.refuse("?", Refusal::Other, &format_args!("key `{key}` names no vehicle"));
        };
        if vehicle == self.own_vehicle {
            return self.refusals.refuse(
                vehicle,
                Refusal::Other,
                &"a peer uses this bridge's own vehicle name; give each machine its own [bridge] vehicle",
            );
        }
        // Checked before anything is opened for the vehicle: garbage costs a count only.
        let bytes = sample.payload().to_bytes();
        let decoded = match self.decoder.decode(&bytes) {
            Ok(s) => s,
            Err(e) => return self.refusals.refuse(vehicle, Refusal::of(&e), &e),
        };
        let index = match self.remotes.iter().position(|r| r.vehicle == vehicle) {
            Some(i) => i,
            None => match open_remote(self.topic, self.policy, &self.prefix, vehicle, self.remotes.len()) {
                Ok(remote) => {
                    self.remotes.push(remote);
                    self.remotes.len() - 1
                }
                Err(e) => return self.refusals.refuse(vehicle, Refusal::Other, &e),
            },
        };
        let remote = &mut self.remotes[index];
        if self.policy == Policy::Reliable {
            // Only a reliable topic's gaps are losses: a `latest` one skips by design. The
            // tracker logs them (service, missed, missed_total), at most once a second.
            Counters::add(&self.counters.lost, remote.gaps.record(0, decoded.seq()));
        }
        match remote.publisher.publish_any(decoded) {
            Ok(_) => Counters::add(&self.counters.received, 1),
            Err(e) => return self.refusals.refuse(vehicle, Refusal::Other, &e),
        }
        let dropped = remote.publisher.dropped();
        Counters::add(&self.counters.dropped, dropped - remote.dropped_before);
        remote.dropped_before = dropped;
    }
}

/// The node, publisher and `seq` count of a vehicle seen for the first time on `topic`.
fn open_remote(
    topic: Topic,
    policy: Policy,
    prefix: &str,
    vehicle: &str,
    open: usize,
) -> Result<Remote, Box<dyn std::error::Error + Send + Sync>> {
    if open >= MAX_VEHICLES {
        return Err(format!("already {MAX_VEHICLES} vehicles on {topic}; vehicle `{vehicle}` not taken").into());
    }
    let bus = Bus::new(&format!("kestrel-bridge-{}-{vehicle}", std::process::id()), &remote_prefix(prefix, vehicle))?;
    bus.claim(topic)?;
    let delivery = match policy {
        Policy::Latest => Delivery::Lossy,
        Policy::Reliable => Delivery::Blocking { give_up_after: RELIABLE_GIVE_UP },
    };
    let publisher = bus.any_publisher(topic, delivery)?;
    let service = bus.service_name(topic);
    tracing::info!(topic = %topic, vehicle, service = %service, "new remote vehicle");
    Ok(Remote {
        vehicle: vehicle.to_string(),
        publisher,
        gaps: SeqTracker::new(&service),
        dropped_before: 0,
        _bus: bus,
    })
}
