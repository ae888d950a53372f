//! The node and the typed ports every kestrel process talks through.
//!
//! A [`Bus`] is one iceoryx2 node plus the service prefix. Its ports open each topic with
//! the settings of [`crate::settings`], pair it with the event service of the same name
//! (a publish wakes the subscribers' wait sets) and check that the Rust type matches the
//! topic's versioned type name, so a wrong type is an error at start-up, not garbage.

use core::cell::RefCell;
use core::fmt::Debug;
use core::mem::MaybeUninit;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use iceoryx2::identifiers::UniqueNodeId;
use iceoryx2::node::NodeView;
use iceoryx2::port::BackpressureAction;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher as IoxPublisher;
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::service::builder::publish_subscribe::Builder as PubSubBuilder;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use kestrel_types::{Stamped, Topic, TopicKind, service_name};

use crate::gaps::{GapStats, SeqTracker};
use crate::receive::WaitMode;
use crate::settings::{EVENT_DATA, EVENT_ID_MAX, EVENT_NOTIFIER_DEAD, settings};
use crate::shutdown;

/// The iceoryx2 service flavour kestrel uses: inter-process, single-threaded ports.
pub type Ipc = ipc::Service;

/// What went wrong on the bus; every variant names the service.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// The node could not be created (shared memory or /tmp/iceoryx2 unusable).
    #[error("cannot create the iceoryx2 node `{node}`: {detail}")]
    Node { node: String, detail: String },
    /// The name is not a valid iceoryx2 service name.
    #[error("`{service}` is not a valid service name: {detail}")]
    Name { service: String, detail: String },
    /// The Rust type does not carry the topic's type name.
    #[error("service {service} carries {expected}, not {actual}")]
    TypeMismatch { service: String, expected: &'static str, actual: &'static str },
    /// The topic is a chunk topic used as a sample topic or the other way round.
    #[error("service {service} is a {kind:?} topic")]
    KindMismatch { service: String, kind: TopicKind },
    /// iceoryx2 refused an operation.
    #[error("{what} on service {service} failed: {detail}")]
    Port { what: &'static str, service: String, detail: String },
    /// Another live process publishes what this one is about to: the subscribers would get
    /// both streams mixed into one.
    #[error(
        "{service} is already published by the live process(es) {by}: a second publisher would mix its samples into theirs. \
         Is another kestrel pipeline running on this prefix (`kestrel list`)? Stop it, or give this one another [bus] prefix"
    )]
    AlreadyPublished { service: String, by: String },
}

fn port_err(what: &'static str, service: &str, e: impl Debug) -> BusError {
    BusError::Port { what, service: service.to_string(), detail: format!("{e:?}") }
}

/// Who is on a service right now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PortCounts {
    /// Publishers connected.
    pub publishers: usize,
    /// Subscribers connected.
    pub subscribers: usize,
    /// Processes (nodes) that have the service open.
    pub nodes: usize,
}

/// A look at a service: its ports, and which live processes besides this one publish.
struct ServiceView {
    counts: PortCounts,
    /// Names of the alive nodes other than ours with a publisher (a crashed process's
    /// leftover publisher is not one of them).
    live_publishers: Vec<String>,
}

fn inspect<P: Debug + IceoryxSend + ?Sized, H: Debug + ZeroCopySend>(
    factory: &PubSubFactory<Ipc, P, H>,
    own: &UniqueNodeId,
) -> ServiceView {
    let dynamic = factory.dynamic_config();
    let mut publisher_nodes = Vec::new();
    dynamic.list_publishers(|p| {
        publisher_nodes.push(p.node_id);
        CallbackProgression::Continue
    });
    let mut nodes = 0usize;
    let mut live_publishers = Vec::new();
    // A node that cannot be inspected is simply not counted.
    let _ = factory.nodes(|state| {
        nodes += 1;
        if let NodeState::Alive(view) = state
            && view.id() != own
            && publisher_nodes.contains(view.id())
        {
            live_publishers
                .push(view.details().as_ref().map_or_else(|| format!("{:?}", view.id()), |d| d.name().to_string()));
        }
        CallbackProgression::Continue
    });
    let counts = PortCounts {
        publishers: dynamic.number_of_publishers(),
        subscribers: dynamic.number_of_subscribers(),
        // Our own node opened the service to count; do not count it.
        nodes: nodes.saturating_sub(1),
    };
    ServiceView { counts, live_publishers }
}

/// How a publisher behaves when a subscriber's buffer is full.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Delivery {
    /// Skip that subscriber for this sample and count it (live sensors and live outputs:
    /// a stuck consumer must never stall acquisition). The subscriber sees a `seq` gap.
    Lossy,
    /// Wait until the subscriber has room (replay, offline runs: nothing may be lost); a
    /// subscriber that takes no sample for `give_up_after` is skipped and counted. After a
    /// shutdown request a daemon still delivers what it drains for [`STOP_DRAIN`], then
    /// stops waiting.
    Blocking {
        /// How long one subscriber may hold up a publish.
        give_up_after: Duration,
    },
}

/// How long after a stop request blocked publishes keep waiting for their subscribers: a
/// daemon that drains its input at a stop (the estimator after a replay) hands the rest to
/// recorder and mapper, which stop after it, yet a stuck subscriber cannot hold the stop up.
pub const STOP_DRAIN: Duration = Duration::from_millis(500);

/// Sets the backpressure strategy and a handler that counts what could not be delivered.
macro_rules! with_delivery {
    ($builder:expr, $delivery:expr, $dropped:expr) => {{
        let dropped = Arc::clone(&$dropped);
        match $delivery {
            Delivery::Lossy => $builder
                .backpressure_strategy(BackpressureStrategy::DiscardData)
                .set_backpressure_handler(move |_info: &iceoryx2::port::BackpressureInfo| {
                    dropped.fetch_add(1, Ordering::Relaxed);
                    BackpressureAction::DiscardData
                }),
            Delivery::Blocking { give_up_after } => $builder
                .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
                .set_backpressure_handler(move |info: &iceoryx2::port::BackpressureInfo| {
                    let drain_over = shutdown::stopping_for().is_some_and(|t| t >= STOP_DRAIN);
                    if info.elapsed_time >= give_up_after || drain_over {
                        dropped.fetch_add(1, Ordering::Relaxed);
                        return BackpressureAction::DiscardData;
                    }
                    // Waiting for a slow subscriber is not being hung: the watchdog hears
                    // from a blocked publish too (a burst of blocked chunks can outlast it).
                    crate::systemd::keepalive();
                    // Spin briefly for the low-latency case, then sleep so a slow reader
                    // does not cost a whole core.
                    if info.retries > 64 {
                        std::thread::sleep(Duration::from_micros(100));
                    } else {
                        std::thread::yield_now();
                    }
                    BackpressureAction::Retry
                }),
        }
    }};
}

/// iceoryx2's global configuration when one of its files exists, else its defaults.
///
/// iceoryx2 reads `$PWD/config/iceoryx2.toml`, `~/.config/iceoryx2/iceoryx2.toml` and
/// `/etc/iceoryx2/iceoryx2.toml`; without any it warns on every lookup. Going straight to the
/// defaults gives the same settings without the noise, and a file, where a user has one,
/// still applies to kestrel exactly as to their other iceoryx2 processes.
fn iceoryx2_config() -> &'static iceoryx2::config::Config {
    static DEFAULTS: std::sync::OnceLock<iceoryx2::config::Config> = std::sync::OnceLock::new();
    let home = std::env::var_os("HOME").map(std::path::PathBuf::from);
    let candidates = [
        Some(std::path::PathBuf::from("config/iceoryx2.toml")),
        home.map(|h| h.join(".config/iceoryx2/iceoryx2.toml")),
        Some(std::path::PathBuf::from("/etc/iceoryx2/iceoryx2.toml")),
    ];
    if candidates.iter().flatten().any(|p| p.is_file()) {
        iceoryx2::config::Config::global_config()
    } else {
        DEFAULTS.get_or_init(iceoryx2::config::Config::default)
    }
}

/// One iceoryx2 node and the service prefix: the handle every daemon and tool opens
/// its ports from.
#[derive(Debug)]
pub struct Bus {
    node: Node<Ipc>,
    prefix: String,
    wait: WaitMode,
}

impl Bus {
    /// Creates the node `name` (cleaning up the remains of crashed processes on the way)
    /// and installs the SIGINT/SIGTERM handler of [`crate::shutdown`].
    pub fn new(name: &str, prefix: &str) -> Result<Self, BusError> {
        shutdown::install();
        let node_err = |detail: String| BusError::Node { node: name.to_string(), detail };
        let node_name = NodeName::new(name).map_err(|e| node_err(format!("{e:?}")))?;
        // kestrel handles signals itself (see `shutdown`), so that every wait in every
        // process ends the same way and the latch is never consumed twice.
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(iceoryx2_config())
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| node_err(format!("{e:?}")))?;
        // Creation already removed what it could; a second pass reports what is left.
        let cleanup = node.try_cleanup_dead_nodes();
        if cleanup.cleanups > 0 || cleanup.failed_cleanups > 0 {
            tracing::info!(
                cleaned = cleanup.cleanups,
                failed = cleanup.failed_cleanups,
                "removed the remains of dead iceoryx2 nodes"
            );
        }
        Ok(Self { node, prefix: prefix.to_string(), wait: WaitMode::Waitset })
    }

    /// How this process's receive loops will wait (default: WaitSet). Subscribers of a
    /// busy-polling process open no listener, so publishers skip the wake-up syscall for
    /// them: that is most of the latency left once nobody sleeps.
    pub fn with_wait_mode(mut self, wait: WaitMode) -> Self {
        self.wait = wait;
        self
    }

    /// The wait mode subscribers are opened for.
    pub fn wait_mode(&self) -> WaitMode {
        self.wait
    }

    /// The iceoryx2 node.
    pub fn node(&self) -> &Node<Ipc> {
        &self.node
    }

    /// The service prefix (`kestrel` by default).
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// The full service name of `topic`.
    pub fn service_name(&self, topic: Topic) -> String {
        service_name(&self.prefix, topic)
    }

    fn iox_name(&self, topic: Topic) -> Result<ServiceName, BusError> {
        let service = self.service_name(topic);
        ServiceName::new(&service).map_err(|e| BusError::Name { service, detail: format!("{e:?}") })
    }

    fn check_topic<T: ZeroCopySend, H: ZeroCopySend>(&self, topic: Topic, kind: TopicKind) -> Result<(), BusError> {
        let service = self.service_name(topic);
        if topic.kind() != kind {
            return Err(BusError::KindMismatch { service, kind: topic.kind() });
        }
        // SAFETY: type_name only returns a static string.
        let actual = unsafe { <T as ZeroCopySend>::type_name() };
        if actual != topic.payload_type_name() {
            return Err(BusError::TypeMismatch { service, expected: topic.payload_type_name(), actual });
        }
        if let Some(expected) = topic.header_type_name() {
            // SAFETY: as above.
            let actual = unsafe { <H as ZeroCopySend>::type_name() };
            if actual != expected {
                return Err(BusError::TypeMismatch { service, expected, actual });
            }
        }
        Ok(())
    }

    /// The publish-subscribe builder of `topic` with the settings of [`settings`] applied.
    fn configured<P: Debug + IceoryxSend + ?Sized, H: Debug + ZeroCopySend>(
        &self,
        topic: Topic,
    ) -> Result<PubSubBuilder<P, H, Ipc>, BusError> {
        let s = settings(topic);
        Ok(self
            .node
            .service_builder(&self.iox_name(topic)?)
            .publish_subscribe::<P>()
            .user_header::<H>()
            .enable_safe_overflow(false)
            .subscriber_max_buffer_size(s.subscriber_buffer)
            .history_size(s.history)
            .max_publishers(s.max_publishers)
            .max_subscribers(s.max_subscribers)
            .max_nodes(s.max_nodes)
            .subscriber_max_borrowed_samples(s.max_borrowed))
    }

    fn sample_service<T: Debug + ZeroCopySend + 'static>(
        &self,
        topic: Topic,
    ) -> Result<PubSubFactory<Ipc, T, ()>, BusError> {
        self.configured::<T, ()>(topic)?
            .open_or_create()
            .map_err(|e| port_err("opening the publish-subscribe service", &self.service_name(topic), e))
    }

    fn chunk_service<T: Debug + ZeroCopySend + 'static, H: Debug + ZeroCopySend + 'static>(
        &self,
        topic: Topic,
    ) -> Result<PubSubFactory<Ipc, [T], H>, BusError> {
        self.configured::<[T], H>(topic)?
            .open_or_create()
            .map_err(|e| port_err("opening the publish-subscribe service", &self.service_name(topic), e))
    }

    fn event(&self, topic: Topic) -> Result<EventFactory<Ipc>, BusError> {
        let s = settings(topic);
        let service = self.service_name(topic);
        self.node
            .service_builder(&self.iox_name(topic)?)
            .event()
            .max_notifiers(s.max_publishers)
            .max_listeners(s.max_subscribers)
            .max_nodes(s.max_nodes)
            .event_id_max_value(EVENT_ID_MAX)
            .notifier_dead_event(EventId::new(EVENT_NOTIFIER_DEAD))
            .open_or_create()
            .map_err(|e| port_err("opening the event service", &service, e))
    }

    fn notifier(&self, topic: Topic) -> Result<Notifier<Ipc>, BusError> {
        self.event(topic)?
            .notifier_builder()
            .default_event_id(EventId::new(EVENT_DATA))
            .create()
            .map_err(|e| port_err("creating the notifier", &self.service_name(topic), e))
    }

    fn listener(&self, topic: Topic) -> Result<Option<Listener<Ipc>>, BusError> {
        if self.wait == WaitMode::BusyPoll {
            return Ok(None);
        }
        self.event(topic)?
            .listener_builder()
            .create()
            .map(Some)
            .map_err(|e| port_err("creating the listener", &self.service_name(topic), e))
    }

    /// Publishers, subscribers and nodes on `topic` right now; `None` when the service
    /// does not exist. Opens the service for a moment without taking a port.
    pub fn port_counts(&self, topic: Topic) -> Result<Option<PortCounts>, BusError> {
        Ok(self.inspect(topic)?.map(|v| v.counts))
    }

    /// Makes sure no other live process publishes on `topic`, before this one starts to:
    /// a daemon's output has one source (two estimators or two IMU daemons on one prefix
    /// would interleave their streams, and every consumer would take the mix for one).
    /// A crashed predecessor's leftover publisher does not count.
    pub fn claim(&self, topic: Topic) -> Result<(), BusError> {
        match self.inspect(topic)? {
            Some(v) if !v.live_publishers.is_empty() => {
                Err(BusError::AlreadyPublished { service: self.service_name(topic), by: v.live_publishers.join(", ") })
            }
            _ => Ok(()),
        }
    }

    fn inspect(&self, topic: Topic) -> Result<Option<ServiceView>, BusError> {
        use kestrel_types::*;
        match topic {
            Topic::ImuRaw => self.inspect_as::<ImuSample, ()>(topic, false),
            Topic::LidarScan => self.inspect_as::<LidarScan, ()>(topic, false),
            Topic::PoseLive => self.inspect_as::<Pose, ()>(topic, false),
            Topic::Motion => self.inspect_as::<MotionEvent, ()>(topic, false),
            Topic::ImuHealth | Topic::LidarHealth => self.inspect_as::<Health, ()>(topic, false),
            Topic::PoseCorrected => self.inspect_as::<Pose, PoseChunkHeader>(topic, true),
            Topic::Points | Topic::Map => self.inspect_as::<WorldPoint, PointChunkHeader>(topic, true),
        }
    }

    fn inspect_as<T: Debug + ZeroCopySend + 'static, H: Debug + ZeroCopySend + 'static>(
        &self,
        topic: Topic,
        chunk: bool,
    ) -> Result<Option<ServiceView>, BusError> {
        let name = self.iox_name(topic)?;
        let service = self.service_name(topic);
        let exists = Ipc::does_exist(&name, self.node.config(), MessagingPattern::PublishSubscribe)
            .map_err(|e| port_err("looking up", &service, e))?;
        if !exists {
            return Ok(None);
        }
        let builder = self.node.service_builder(&name);
        let own = self.node.id();
        let view = if chunk {
            let f = builder.publish_subscribe::<[T]>().user_header::<H>().open();
            inspect(&f.map_err(|e| port_err("opening", &service, e))?, own)
        } else {
            let f = builder.publish_subscribe::<T>().user_header::<H>().open();
            inspect(&f.map_err(|e| port_err("opening", &service, e))?, own)
        };
        Ok(Some(view))
    }

    /// A publisher of fixed-size samples on `topic`.
    pub fn publisher<T>(&self, topic: Topic, delivery: Delivery) -> Result<Publisher<T>, BusError>
    where
        T: Debug + ZeroCopySend + Stamped + 'static,
    {
        self.check_topic::<T, ()>(topic, TopicKind::Sample)?;
        let service = self.service_name(topic);
        let dropped = Arc::new(AtomicU64::new(0));
        let factory = self.sample_service::<T>(topic)?;
        let builder = factory.publisher_builder();
        let port = with_delivery!(builder, delivery, dropped)
            .create()
            .map_err(|e| port_err("creating the publisher", &service, e))?;
        Ok(Publisher {
            port,
            notifier: self.notifier(topic)?,
            dropped,
            service,
            attach: AttachGrace::for_delivery(delivery),
        })
    }

    /// A subscriber of fixed-size samples on `topic`.
    pub fn subscriber<T>(&self, topic: Topic) -> Result<Subscriber<T>, BusError>
    where
        T: Debug + ZeroCopySend + Stamped + 'static,
    {
        self.check_topic::<T, ()>(topic, TopicKind::Sample)?;
        let service = self.service_name(topic);
        let port = self
            .sample_service::<T>(topic)?
            .subscriber_builder()
            .create()
            .map_err(|e| port_err("creating the subscriber", &service, e))?;
        Ok(Subscriber { port, listener: self.listener(topic)?, gaps: RefCell::new(SeqTracker::new(&service)), service })
    }

    /// A publisher of chunks (header `H` plus a slice of `T`) on `topic`.
    pub fn chunk_publisher<T, H>(&self, topic: Topic, delivery: Delivery) -> Result<ChunkPublisher<T, H>, BusError>
    where
        T: Debug + ZeroCopySend + Copy + 'static,
        H: Debug + ZeroCopySend + Stamped + Default + 'static,
    {
        self.check_topic::<T, H>(topic, TopicKind::Chunk)?;
        let service = self.service_name(topic);
        let dropped = Arc::new(AtomicU64::new(0));
        let factory = self.chunk_service::<T, H>(topic)?;
        let builder = factory
            .publisher_builder()
            .initial_max_slice_len(settings(topic).initial_chunk_len)
            .allocation_strategy(AllocationStrategy::PowerOfTwo);
        let port = with_delivery!(builder, delivery, dropped)
            .create()
            .map_err(|e| port_err("creating the chunk publisher", &service, e))?;
        Ok(ChunkPublisher {
            port,
            notifier: self.notifier(topic)?,
            dropped,
            service,
            attach: AttachGrace::for_delivery(delivery),
        })
    }

    /// A subscriber of chunks (header `H` plus a slice of `T`) on `topic`.
    pub fn chunk_subscriber<T, H>(&self, topic: Topic) -> Result<ChunkSubscriber<T, H>, BusError>
    where
        T: Debug + ZeroCopySend + 'static,
        H: Debug + ZeroCopySend + Stamped + 'static,
    {
        self.check_topic::<T, H>(topic, TopicKind::Chunk)?;
        let service = self.service_name(topic);
        let port = self
            .chunk_service::<T, H>(topic)?
            .subscriber_builder()
            .create()
            .map_err(|e| port_err("creating the chunk subscriber", &service, e))?;
        Ok(ChunkSubscriber {
            port,
            listener: self.listener(topic)?,
            gaps: RefCell::new(SeqTracker::new(&service)),
            service,
        })
    }
}

/// How long a blocking publisher waits after its first sample for the subscribers that
/// existed before it to attach.
///
/// iceoryx2 0.10 drops a sample silently, without asking the back-pressure handler, when a
/// subscriber's buffer is full and that subscriber has not yet connected to a new
/// publisher (`NoConnectedReceiverAndBufferIsFull`): a subscriber connects on its next
/// receive. A blocking publisher that goes as fast as it can (a replay with `--max`) fills
/// a 2048-sample buffer in milliseconds, before a sleeping subscriber has woken. So after
/// its first sample, which wakes them, it gives them this long. Subscribers created later
/// connect to the publisher when they are created, so once is enough.
pub const ATTACH_GRACE: Duration = Duration::from_millis(300);

/// The once-per-publisher attach wait of blocking publishers.
#[derive(Debug)]
struct AttachGrace(core::cell::Cell<bool>);

impl AttachGrace {
    fn for_delivery(delivery: Delivery) -> Self {
        Self(core::cell::Cell::new(matches!(delivery, Delivery::Blocking { .. })))
    }

    fn after_send(&self) {
        if self.0.replace(false) {
            // In slices, with the watchdog told: a daemon's four outputs can each wait
            // once, back to back, longer than a short watchdog interval.
            let until = std::time::Instant::now() + ATTACH_GRACE;
            while let Some(left) = until.checked_duration_since(std::time::Instant::now()).filter(|d| !d.is_zero()) {
                std::thread::sleep(left.min(Duration::from_millis(50)));
                crate::systemd::keepalive();
            }
        }
    }
}

/// Publishes fixed-size samples of `T` and wakes the subscribers.
pub struct Publisher<T: Debug + ZeroCopySend + 'static> {
    port: IoxPublisher<Ipc, T, ()>,
    notifier: Notifier<Ipc>,
    dropped: Arc<AtomicU64>,
    service: String,
    attach: AttachGrace,
}

impl<T: Debug + ZeroCopySend + 'static> Publisher<T> {
    /// Publishes a copy of `value`; returns the number of subscribers it reached.
    pub fn publish(&self, value: T) -> Result<usize, BusError> {
        self.publish_in_place(|slot| slot.write(value))
    }

    /// Publishes a sample written straight into shared memory: `init` must initialise the
    /// slot and return it (large payloads such as scans are never built on the stack).
    pub fn publish_in_place(&self, init: impl FnOnce(&mut MaybeUninit<T>) -> &mut T) -> Result<usize, BusError> {
        let mut sample = self.port.loan_uninit().map_err(|e| port_err("loaning a sample", &self.service, e))?;
        let slot = sample.payload_mut();
        let slot_ptr = slot.as_ptr();
        let written: *const T = init(slot);
        assert!(core::ptr::eq(written, slot_ptr), "publish_in_place: init must return the slot it was given");
        // SAFETY: `init` returned a `&mut T` to this very slot, so it is initialised.
        let sample = unsafe { sample.assume_init() };
        let reached = sample.send().map_err(|e| port_err("sending a sample", &self.service, e))?;
        self.wake()?;
        Ok(reached)
    }

    fn wake(&self) -> Result<(), BusError> {
        self.notifier.notify().map(|_| ()).map_err(|e| port_err("notifying", &self.service, e))?;
        self.attach.after_send();
        Ok(())
    }

    /// Samples not delivered to some subscriber because its buffer was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// The service this publisher writes to.
    pub fn service(&self) -> &str {
        &self.service
    }
}

/// Publishes chunks: a header `H` and a slice of `T` of any length.
pub struct ChunkPublisher<T: Debug + ZeroCopySend + 'static, H: Debug + ZeroCopySend + 'static> {
    port: IoxPublisher<Ipc, [T], H>,
    notifier: Notifier<Ipc>,
    dropped: Arc<AtomicU64>,
    service: String,
    attach: AttachGrace,
}

impl<T, H> ChunkPublisher<T, H>
where
    T: Debug + ZeroCopySend + Copy + 'static,
    H: Debug + ZeroCopySend + Default + 'static,
{
    /// Publishes `header` and a copy of `items`; returns the subscribers reached.
    pub fn publish(&self, header: H, items: &[T]) -> Result<usize, BusError> {
        let mut sample =
            self.port.loan_slice_uninit(items.len()).map_err(|e| port_err("loaning a chunk", &self.service, e))?;
        *sample.user_header_mut() = header;
        let sample = sample.write_from_slice(items);
        let reached = sample.send().map_err(|e| port_err("sending a chunk", &self.service, e))?;
        self.notifier.notify().map_err(|e| port_err("notifying", &self.service, e))?;
        self.attach.after_send();
        Ok(reached)
    }

    /// Chunks not delivered to some subscriber because its buffer was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// The service this publisher writes to.
    pub fn service(&self) -> &str {
        &self.service
    }
}

/// Anything the receive loop can wait on: a subscriber with its paired listener.
pub trait Wakeable {
    /// The listener of the paired event service (none when opened for busy-polling).
    fn listener(&self) -> Option<&Listener<Ipc>>;
    /// True when at least one sample waits.
    fn has_samples(&self) -> bool;
    /// Consumes pending wake-ups; returns true when a publisher's process died.
    fn clear_wakeups(&self) -> bool {
        let mut publisher_died = false;
        if let Some(listener) = self.listener() {
            // A failing listener only means no wake-up to consume; the samples are read anyway.
            let _ = listener.try_wait(|event| {
                if event.id.as_value() == EVENT_NOTIFIER_DEAD {
                    publisher_died = true;
                }
            });
        }
        publisher_died
    }
}

/// Receives fixed-size samples of `T`, counting `seq` gaps per publisher.
pub struct Subscriber<T: Debug + ZeroCopySend + 'static> {
    port: IoxSubscriber<Ipc, T, ()>,
    listener: Option<Listener<Ipc>>,
    gaps: RefCell<SeqTracker>,
    service: String,
}

impl<T: Debug + ZeroCopySend + Stamped + 'static> Subscriber<T> {
    /// The next sample, if one waits.
    pub fn receive(&self) -> Result<Option<Sample<Ipc, T, ()>>, BusError> {
        let sample = self.port.receive().map_err(|e| port_err("receiving", &self.service, e))?;
        if let Some(s) = &sample {
            self.gaps.borrow_mut().record(s.header().publisher_id(), s.payload().seq());
        }
        Ok(sample)
    }

    /// Hands every waiting sample to `f`; returns how many there were.
    pub fn drain(&self, f: impl FnMut(&T)) -> Result<usize, BusError> {
        self.drain_up_to(usize::MAX, f)
    }

    /// Hands at most `max` waiting samples to `f`; returns how many. A loop that must
    /// also do other things (ping its watchdog) takes a flood in slices this way.
    pub fn drain_up_to(&self, max: usize, mut f: impl FnMut(&T)) -> Result<usize, BusError> {
        let mut n = 0;
        while n < max
            && let Some(sample) = self.receive()?
        {
            f(sample.payload());
            n += 1;
        }
        Ok(n)
    }

    /// Received and missed totals.
    pub fn gap_stats(&self) -> GapStats {
        self.gaps.borrow().stats()
    }

    /// The service this subscriber reads.
    pub fn service(&self) -> &str {
        &self.service
    }
}

impl<T: Debug + ZeroCopySend + 'static> Wakeable for Subscriber<T> {
    fn listener(&self) -> Option<&Listener<Ipc>> {
        self.listener.as_ref()
    }
    fn has_samples(&self) -> bool {
        self.port.has_samples().unwrap_or(false)
    }
}

/// Receives chunks (header `H` plus a slice of `T`), counting `seq` gaps per publisher.
pub struct ChunkSubscriber<T: Debug + ZeroCopySend + 'static, H: Debug + ZeroCopySend + 'static> {
    port: IoxSubscriber<Ipc, [T], H>,
    listener: Option<Listener<Ipc>>,
    gaps: RefCell<SeqTracker>,
    service: String,
}

impl<T, H> ChunkSubscriber<T, H>
where
    T: Debug + ZeroCopySend + 'static,
    H: Debug + ZeroCopySend + Stamped + 'static,
{
    /// The next chunk, if one waits.
    pub fn receive(&self) -> Result<Option<Sample<Ipc, [T], H>>, BusError> {
        let sample = self.port.receive().map_err(|e| port_err("receiving", &self.service, e))?;
        if let Some(s) = &sample {
            self.gaps.borrow_mut().record(s.header().publisher_id(), s.user_header().seq());
        }
        Ok(sample)
    }

    /// Hands every waiting chunk to `f`; returns how many there were.
    pub fn drain(&self, f: impl FnMut(&H, &[T])) -> Result<usize, BusError> {
        self.drain_up_to(usize::MAX, f)
    }

    /// Hands at most `max` waiting chunks to `f`; returns how many.
    pub fn drain_up_to(&self, max: usize, mut f: impl FnMut(&H, &[T])) -> Result<usize, BusError> {
        let mut n = 0;
        while n < max
            && let Some(sample) = self.receive()?
        {
            f(sample.user_header(), sample.payload());
            n += 1;
        }
        Ok(n)
    }

    /// Received and missed totals.
    pub fn gap_stats(&self) -> GapStats {
        self.gaps.borrow().stats()
    }

    /// The service this subscriber reads.
    pub fn service(&self) -> &str {
        &self.service
    }
}

impl<T: Debug + ZeroCopySend + 'static, H: Debug + ZeroCopySend + 'static> Wakeable for ChunkSubscriber<T, H> {
    fn listener(&self) -> Option<&Listener<Ipc>> {
        self.listener.as_ref()
    }
    fn has_samples(&self) -> bool {
        self.port.has_samples().unwrap_or(false)
    }
}
