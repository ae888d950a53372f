//! The node and the typed ports every kestrel process talks through.
//!
//! A [`Bus`] is one iceoryx2 node plus the service prefix. Its ports open each topic with
//! the settings of [`crate::settings`] and pair it with two event services, both notified
//! after every publish: the one of the same name (`ipc::Service`, unix datagrams: WaitSets,
//! the Python and C++ bindings) and the [`Fast`] one named by
//! [`kestrel_types::wake_service_name`] (a semaphore: the default [`WaitMode::Event`]). A
//! second node of type [`Fast`] holds the latter. A port is opened with the topic's typed
//! constant (`bus.publisher(IMU_RAW, …)` gives a `Publisher<ImuSample>`), so a wrong type on
//! a topic does not compile; [`Bus::any_subscriber`] and [`Bus::any_publisher`] open a topic
//! chosen at run time.

mod any;
mod ports;

pub use any::{AnyPublisher, AnySubscriber};
pub use ports::{ATTACH_GRACE, ChunkPublisher, ChunkSubscriber, Publisher, Subscriber};

use core::cell::RefCell;
use core::fmt::Debug;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use iceoryx2::identifiers::UniqueNodeId;
use iceoryx2::node::NodeView;
use iceoryx2::port::BackpressureAction;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::Builder as PubSubBuilder;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use kestrel_types::{
    ChunkElement, ChunkHeader, ChunkTopic, SamplePayload, SampleTopic, Topic, TopicVisitor, service_name,
    wake_service_name,
};

pub use crate::Ipc;
use crate::fast::{self, Fast};
use crate::gaps::SeqTracker;
use crate::settings::{EVENT_DATA, EVENT_ID_MAX, EVENT_NOTIFIER_DEAD, settings};
use crate::shutdown;
use crate::wake::{WaitMode, WakeListener};
use ports::{AttachGrace, PublisherParts, SubscriberParts};

/// The cause of a bus error: iceoryx2's own error.
pub type Cause = Box<dyn std::error::Error + Send + Sync>;

/// What went wrong on the bus; every variant names the service.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// The node could not be created (shared memory or /tmp/iceoryx2 unusable).
    #[error("cannot create the iceoryx2 node `{node}`")]
    Node {
        /// The node's name.
        node: String,
        /// iceoryx2's error.
        #[source]
        source: Cause,
    },
    /// The node could not be created because this user may not use iceoryx2's directories
    /// (not in their group, see [`crate::access`]).
    #[error("cannot create the iceoryx2 node `{node}`: {refusal}")]
    Refused {
        /// The node's name.
        node: String,
        /// The directory refused and its group.
        refusal: crate::access::Refusal,
        /// iceoryx2's error.
        #[source]
        source: Cause,
    },
    /// The name is not a valid iceoryx2 service name.
    #[error("`{service}` is not a valid service name")]
    Name {
        /// The name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: Cause,
    },
    /// iceoryx2 refused an operation.
    #[error("{what} on service {service} failed: {source}")]
    Port {
        /// The operation.
        what: &'static str,
        /// The service.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: Cause,
    },
    /// A receive loop was asked to wait on a subscriber without the listener its wait mode
    /// needs (opened for busy-polling or for the other mode, or never to be woken).
    #[error(
        "a subscriber opened for another wait mode (Bus::with_wait_mode) cannot be waited on: a WaitSet needs the ipc::Service listener, the event mode the semaphore one"
    )]
    NotWaitable,
    /// A publisher of one topic was given a sample of another.
    #[error("a sample of {topic} cannot be published on {service}")]
    WrongTopic {
        /// The publisher's service.
        service: String,
        /// The sample's topic.
        topic: Topic,
    },
    /// Another live process publishes what this one is about to: the subscribers would get
    /// both streams mixed into one.
    #[error(
        "{service} is already published by the live process(es) {by}: a second publisher would mix its samples into theirs. \
         Is another kestrel pipeline running on this prefix (`kestrel list`)? Stop it, or give this one another [bus] prefix"
    )]
    AlreadyPublished {
        /// The service.
        service: String,
        /// The other processes' node names.
        by: String,
    },
}

pub(crate) fn port_err<E: std::error::Error + Send + Sync + 'static>(
    what: &'static str,
    service: &str,
    e: E,
) -> BusError {
    BusError::Port { what, service: service.to_string(), source: Box::new(e) }
}

/// The settings of both event services of `topic`, from the one table: the same for the
/// `ipc::Service` and the [`Fast`] one.
fn event_settings<S: iceoryx2::service::Service>(
    topic: Topic,
    builder: iceoryx2::service::builder::event::Builder<S>,
) -> iceoryx2::service::builder::event::Builder<S> {
    let s = settings(topic);
    builder
        .max_notifiers(s.max_publishers)
        .max_listeners(s.max_subscribers)
        .max_nodes(s.max_nodes)
        .event_id_max_value(EVENT_ID_MAX)
        .notifier_dead_event(EventId::new(EVENT_NOTIFIER_DEAD))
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

/// Whether a subscriber is woken by its publishers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Waking {
    /// As the bus's wait mode says: a semaphore listener for [`WaitMode::Event`], a
    /// unix-datagram one for a WaitSet, none for busy-polling.
    AsConfigured,
    /// Never: no listener; the owner polls.
    Never,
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
///
/// One change: a node does not clean up dead nodes when it is dropped, because it would do so
/// with its own service type's event mechanism whatever the dead node's was; [`Bus`]'s `Drop`
/// does it instead, each type with its own (see [`crate::fast`]).
fn iceoryx2_config() -> &'static iceoryx2::config::Config {
    &config_and_cleanup().0
}

/// The configuration of [`iceoryx2_config`], and whether it asked for dead nodes to be
/// cleaned up when a node is dropped (then [`Bus`]'s `Drop` does it).
fn config_and_cleanup() -> &'static (iceoryx2::config::Config, bool) {
    static CONFIG: std::sync::OnceLock<(iceoryx2::config::Config, bool)> = std::sync::OnceLock::new();
    CONFIG.get_or_init(|| {
        let home = std::env::var_os("HOME").map(std::path::PathBuf::from);
        let candidates = [
            Some(std::path::PathBuf::from("config/iceoryx2.toml")),
            home.map(|h| h.join(".config/iceoryx2/iceoryx2.toml")),
            Some(std::path::PathBuf::from("/etc/iceoryx2/iceoryx2.toml")),
        ];
        let mut config = if candidates.iter().flatten().any(|p| p.is_file()) {
            iceoryx2::config::Config::global_config().clone()
        } else {
            iceoryx2::config::Config::default()
        };
        let cleanup_on_drop = config.global.node.cleanup_dead_nodes_on_destruction;
        config.global.node.cleanup_dead_nodes_on_destruction = false;
        (config, cleanup_on_drop)
    })
}

/// One iceoryx2 node and the service prefix: the handle every daemon and tool opens
/// its ports from.
#[derive(Debug)]
pub struct Bus {
    node: Node<Ipc>,
    /// The node of the [`Fast`] event services (iceoryx2 builds a service of a node's own
    /// type only).
    fast_node: Node<Fast>,
    prefix: String,
    wait: WaitMode,
    spin_budget: f64,
}

impl Drop for Bus {
    fn drop(&mut self) {
        // What iceoryx2's node destruction would do, with each dead node's own type: the
        // fast nodes first, then the rest.
        if config_and_cleanup().1 {
            let _ = fast::remove_dead_nodes(self.node.config());
            let _ = self.node.try_cleanup_dead_nodes();
        }
    }
}

impl Bus {
    /// Creates the node `name` (cleaning up the remains of crashed processes on the way)
    /// and installs the SIGINT/SIGTERM handler of [`crate::shutdown`].
    pub fn new(name: &str, prefix: &str) -> Result<Self, BusError> {
        shutdown::install();
        let node_err = |source: Cause| BusError::Node { node: name.to_string(), source };
        let node_name = NodeName::new(name).map_err(|e| node_err(Box::new(e)))?;
        let config = iceoryx2_config();
        // iceoryx2 says `InternalError` when it may not use its directories: say why.
        let create_err = |source: Cause| {
            let root = std::path::PathBuf::from(config.global.root_path().to_string());
            match crate::access::refusal(&root) {
                Some(refusal) => BusError::Refused { node: name.to_string(), refusal, source },
                None => node_err(source),
            }
        };
        // Services and tags this prefix's processes left half made when killed while
        // creating them: iceoryx2's clean-up cannot see them, and they wedge it or every open.
        crate::hung::clean_up(config, prefix);
        // Dead fast nodes first, with their own type: the `ipc::Service` node's creation
        // below would remove them too, but with unix-datagram events (leaving their
        // semaphores behind and telling nobody that their notifiers died).
        let (removed, failed) = fast::remove_dead_nodes(config);
        // kestrel handles signals itself (see `shutdown`), so that every wait in every
        // process ends the same way and the latch is never consumed twice.
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| create_err(Box::new(e)))?;
        let fast_name = format!("{name}{}", fast::NODE_SUFFIX);
        let fast_node_name = NodeName::new(&fast_name).map_err(|e| node_err(Box::new(e)))?;
        let fast_node = NodeBuilder::new()
            .name(&fast_node_name)
            .config(config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Fast>()
            .map_err(|e| create_err(Box::new(e)))?;
        // Creation already removed what it could; a second pass reports what is left.
        let cleanup = node.try_cleanup_dead_nodes();
        let (cleaned, failed) = (cleanup.cleanups + removed, cleanup.failed_cleanups + failed);
        if cleaned > 0 || failed > 0 {
            tracing::info!(cleaned, failed, "removed the remains of dead iceoryx2 nodes");
        }
        Ok(Self {
            node,
            fast_node,
            prefix: prefix.to_string(),
            wait: WaitMode::default(),
            spin_budget: crate::anticipate::DEFAULT_SPIN_BUDGET,
        })
    }

    /// How this process's receive loops will wait (default: [`WaitMode::Event`]). Subscribers of a
    /// busy-polling process open no listener, so publishers skip the wake-up syscall for
    /// them: that is most of the latency left once nobody sleeps.
    pub fn with_wait_mode(mut self, wait: WaitMode) -> Self {
        self.wait = wait;
        self
    }

    /// Changes how the receive loops of subscribers opened from now on will wait (see
    /// [`Bus::with_wait_mode`]).
    pub fn set_wait_mode(&mut self, wait: WaitMode) {
        self.wait = wait;
    }

    /// How much of a periodic topic's period the semaphore listeners opened from now on may
    /// spin before and after each expected sample ([`crate::anticipate`]; 0: they only
    /// sleep). Default [`crate::anticipate::DEFAULT_SPIN_BUDGET`].
    pub fn with_spin_budget(mut self, budget: f64) -> Self {
        self.spin_budget = budget;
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
    pub fn service_name(&self, topic: impl Into<Topic>) -> String {
        service_name(&self.prefix, topic)
    }

    fn iox_name(&self, topic: Topic) -> Result<ServiceName, BusError> {
        let service = self.service_name(topic);
        ServiceName::new(&service).map_err(|e| BusError::Name { service, source: Box::new(e) })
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
        let service = self.service_name(topic);
        event_settings(topic, self.node.service_builder(&self.iox_name(topic)?).event())
            .open_or_create()
            .map_err(|e| port_err("opening the event service", &service, e))
    }

    fn fast_event(&self, topic: Topic) -> Result<EventFactory<Fast>, BusError> {
        let service = wake_service_name(&self.prefix, topic);
        let name =
            ServiceName::new(&service).map_err(|e| BusError::Name { service: service.clone(), source: Box::new(e) })?;
        event_settings(topic, self.fast_node.service_builder(&name).event())
            .open_or_create()
            .map_err(|e| port_err("opening the event service", &service, e))
    }

    /// The notifiers of both event services: the fast one first, it wakes the latency-bound
    /// consumers.
    fn notifiers(&self, topic: Topic) -> Result<(Notifier<Fast>, Notifier<Ipc>), BusError> {
        let fast = self
            .fast_event(topic)?
            .notifier_builder()
            .default_event_id(EventId::new(EVENT_DATA))
            .create()
            .map_err(|e| port_err("creating the notifier", &wake_service_name(&self.prefix, topic), e))?;
        let compat = self
            .event(topic)?
            .notifier_builder()
            .default_event_id(EventId::new(EVENT_DATA))
            .create()
            .map_err(|e| port_err("creating the notifier", &self.service_name(topic), e))?;
        Ok((fast, compat))
    }

    fn listener(&self, topic: Topic) -> Result<Option<WakeListener>, BusError> {
        match self.wait {
            WaitMode::BusyPoll => Ok(None),
            WaitMode::Waitset => self
                .event(topic)?
                .listener_builder()
                .create()
                .map(|l| Some(WakeListener::Waitset(l)))
                .map_err(|e| port_err("creating the listener", &self.service_name(topic), e)),
            WaitMode::Event => self
                .fast_event(topic)?
                .listener_builder()
                .create()
                .map(|l| Some(WakeListener::event(l, self.spin_budget)))
                .map_err(|e| port_err("creating the listener", &wake_service_name(&self.prefix, topic), e)),
        }
    }

    /// Publishers, subscribers and nodes on `topic` right now; `None` when the service
    /// does not exist. Opens the service for a moment without taking a port.
    pub fn port_counts(&self, topic: impl Into<Topic>) -> Result<Option<PortCounts>, BusError> {
        Ok(self.inspect(topic.into())?.map(|v| v.counts))
    }

    /// The prefixes of the remote vehicles whose topics exist under this prefix now
    /// (`kestrel/remote/V`, as kestrel-bridge brings them in), sorted, each once.
    pub fn remote_prefixes(&self) -> Result<Vec<String>, BusError> {
        let mut found = std::collections::BTreeSet::new();
        let listed = <Ipc as iceoryx2::service::Service>::list(self.node.config(), |details| {
            let name = details.static_details.name().to_string();
            if let Some((prefix, _)) = kestrel_types::resolve_name(&self.prefix, &name)
                && prefix != self.prefix
                && name.starts_with(&prefix)
            {
                found.insert(prefix);
            }
            CallbackProgression::Continue
        });
        listed.map_err(|e| port_err("listing", &format!("{}/{}", self.prefix, kestrel_types::REMOTE), e))?;
        Ok(found.into_iter().collect())
    }

    /// Makes sure no other live process publishes on `topic`, before this one starts to:
    /// a daemon's output has one source (two estimators or two IMU daemons on one prefix
    /// would interleave their streams, and every consumer would take the mix for one).
    /// A crashed predecessor's leftover publisher does not count.
    pub fn claim(&self, topic: impl Into<Topic>) -> Result<(), BusError> {
        let topic = topic.into();
        match self.inspect(topic)? {
            Some(v) if !v.live_publishers.is_empty() => {
                Err(BusError::AlreadyPublished { service: self.service_name(topic), by: v.live_publishers.join(", ") })
            }
            _ => Ok(()),
        }
    }

    fn inspect(&self, topic: Topic) -> Result<Option<ServiceView>, BusError> {
        struct Inspect<'a>(&'a Bus);
        impl TopicVisitor for Inspect<'_> {
            type Output = Result<Option<ServiceView>, BusError>;
            fn sample<T: SamplePayload>(self, topic: SampleTopic<T>) -> Self::Output {
                self.0.inspect_as::<T, ()>(topic.topic(), false)
            }
            fn chunk<H: ChunkHeader, E: ChunkElement>(self, topic: ChunkTopic<H, E>) -> Self::Output {
                self.0.inspect_as::<E, H>(topic.topic(), true)
            }
        }
        topic.visit(Inspect(self))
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

    fn publisher_parts(
        &self,
        topic: Topic,
        delivery: Delivery,
        dropped: Arc<AtomicU64>,
    ) -> Result<PublisherParts, BusError> {
        let (notifier, compat_notifier) = self.notifiers(topic)?;
        Ok(PublisherParts {
            notifier,
            compat_notifier,
            dropped,
            service: self.service_name(topic),
            attach: AttachGrace::for_delivery(delivery),
        })
    }

    fn subscriber_parts(&self, topic: Topic, wake: Waking) -> Result<SubscriberParts, BusError> {
        let service = self.service_name(topic);
        let listener = match wake {
            Waking::AsConfigured => self.listener(topic)?,
            Waking::Never => None,
        };
        Ok(SubscriberParts { listener, gaps: RefCell::new(SeqTracker::new(&service)), service })
    }

    /// A publisher of `topic`'s samples.
    pub fn publisher<T: SamplePayload>(
        &self,
        topic: SampleTopic<T>,
        delivery: Delivery,
    ) -> Result<Publisher<T>, BusError> {
        let t = topic.topic();
        let service = self.service_name(t);
        let dropped = Arc::new(AtomicU64::new(0));
        let factory = self.sample_service::<T>(t)?;
        let builder = factory.publisher_builder();
        let port = with_delivery!(builder, delivery, dropped)
            .create()
            .map_err(|e| port_err("creating the publisher", &service, e))?;
        Ok(Publisher { topic, port, parts: self.publisher_parts(t, delivery, dropped)? })
    }

    /// A subscriber of `topic`'s samples.
    pub fn subscriber<T: SamplePayload>(&self, topic: SampleTopic<T>) -> Result<Subscriber<T>, BusError> {
        self.subscriber_waking(topic, Waking::AsConfigured)
    }

    fn subscriber_waking<T: SamplePayload>(
        &self,
        topic: SampleTopic<T>,
        wake: Waking,
    ) -> Result<Subscriber<T>, BusError> {
        let t = topic.topic();
        let port = self
            .sample_service::<T>(t)?
            .subscriber_builder()
            .create()
            .map_err(|e| port_err("creating the subscriber", &self.service_name(t), e))?;
        Ok(Subscriber { topic, port, parts: self.subscriber_parts(t, wake)? })
    }

    /// A publisher of `topic`'s chunks (header `H` plus a slice of `E`).
    pub fn chunk_publisher<H: ChunkHeader, E: ChunkElement>(
        &self,
        topic: ChunkTopic<H, E>,
        delivery: Delivery,
    ) -> Result<ChunkPublisher<H, E>, BusError> {
        let t = topic.topic();
        let service = self.service_name(t);
        let dropped = Arc::new(AtomicU64::new(0));
        let factory = self.chunk_service::<E, H>(t)?;
        let builder = factory
            .publisher_builder()
            .initial_max_slice_len(settings(t).initial_chunk_len)
            .allocation_strategy(AllocationStrategy::PowerOfTwo);
        let port = with_delivery!(builder, delivery, dropped)
            .create()
            .map_err(|e| port_err("creating the chunk publisher", &service, e))?;
        Ok(ChunkPublisher { topic, port, parts: self.publisher_parts(t, delivery, dropped)? })
    }

    /// A subscriber of `topic`'s chunks (header `H` plus a slice of `E`).
    pub fn chunk_subscriber<H: ChunkHeader, E: ChunkElement>(
        &self,
        topic: ChunkTopic<H, E>,
    ) -> Result<ChunkSubscriber<H, E>, BusError> {
        self.chunk_subscriber_waking(topic, Waking::AsConfigured)
    }

    fn chunk_subscriber_waking<H: ChunkHeader, E: ChunkElement>(
        &self,
        topic: ChunkTopic<H, E>,
        wake: Waking,
    ) -> Result<ChunkSubscriber<H, E>, BusError> {
        let t = topic.topic();
        let port = self
            .chunk_service::<E, H>(t)?
            .subscriber_builder()
            .create()
            .map_err(|e| port_err("creating the chunk subscriber", &self.service_name(t), e))?;
        Ok(ChunkSubscriber { topic, port, parts: self.subscriber_parts(t, wake)? })
    }

    /// A subscriber of `topic`, whatever its types.
    pub fn any_subscriber(&self, topic: Topic) -> Result<Box<dyn AnySubscriber>, BusError> {
        topic.visit(any::OpenSubscriber(self, Waking::AsConfigured))
    }

    /// A subscriber of `topic`, whatever its types, that is never woken: it opens no
    /// listener whatever the wait mode, so publishers send it no wake-up (a publish costs
    /// them nothing more for it), and its owner polls it on a timer. For consumers that
    /// sample the pipeline rather than follow every sample at once (kestrel-viewer): they
    /// must poll often enough for the topic's buffer ([`crate::settings`]).
    pub fn any_polled_subscriber(&self, topic: Topic) -> Result<Box<dyn AnySubscriber>, BusError> {
        topic.visit(any::OpenSubscriber(self, Waking::Never))
    }

    /// A publisher of `topic`, whatever its types.
    pub fn any_publisher(&self, topic: Topic, delivery: Delivery) -> Result<Box<dyn AnyPublisher>, BusError> {
        topic.visit(any::OpenPublisher(self, delivery))
    }
}
