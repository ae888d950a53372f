//! The kestrel-bridge daemon: carries chosen topics between machines over Zenoh, so that a
//! ground station, another vehicle or a second computer on the same vehicle sees the
//! pipeline as the vehicle's own processes do.
//!
//! Each `[[bridge.topic]]` goes `out` (this machine's topic published on the key
//! expression `kestrel/<vehicle>/<topic>`), `in` (the others' taken from
//! `kestrel/<from>/<topic>`, `from` a vehicle or `*`, and republished into local shared
//! memory as `remote/<vehicle>/<topic>` under the local prefix, where `kestrel echo`,
//! `kestrel hz`, the C and Python clients and the viewer find it) or `both`. Its policy is
//! `latest` (newest wins, optionally at `rate_hz`: congestion control Drop) or `reliable`
//! (congestion control Block with a bound, a bounded queue at the receiver that holds up
//! the sender rather than drop: nothing is lost while the link is up; what an outage loses
//! is counted from `seq` at the receiver).
//!
//! On the wire a sample is its own `#[repr(C)]` bytes behind a header naming its versioned
//! type and sizes ([`wire`]); a receiver whose table says otherwise refuses it and counts
//! it, and so any message that is not kestrel's. Chunks (and large samples) are LZ4
//! compressed. Every incoming topic has a thread of its own; the outgoing ones share the
//! daemon's receive loop, which also publishes `bridge/health` once a second:
//!
//! | `Health` field | meaning for the bridge |
//! | --- | --- |
//! | `frames_ok` | samples sent plus samples received and republished |
//! | `checksum_errors` | messages refused (not kestrel's, another type or version, malformed) |
//! | `resyncs` | samples of reliable topics lost in transit (`seq` gaps at the receiver) |
//! | `reconnects` | times another machine came back after all had gone |
//! | `dropped` | samples lost on this machine (its own subscribers full, a local subscriber full) |
//! | `state` | `starting` (no peer yet), `ok`, `degraded` (losses or refusals in the last second), `disconnected` |
//! | `source` | `bridge:<vehicle>` |
//!
//! The consumers never slow the pipeline: the bridge takes samples like any subscriber,
//! and a blocked link fills only the bridge's own buffers, counted in `dropped`.
//!
//! Not for: a home-made network protocol (the transport, discovery, TLS and access control
//! are Zenoh's, configured by a Zenoh file), or for carrying topics within one machine
//! (shared memory does that without a copy).
//!
//! # Adding a policy
//! A variant of [`config::Policy`], its Zenoh QoS in [`outbound::open`], its receive queue
//! in [`inbound::start`], what it counts as lost in `inbound`, and its line in
//! `config/bridge.toml`.

pub mod config;
pub mod counters;
pub mod inbound;
pub mod link;
pub mod outbound;
pub mod wire;

use std::sync::Arc;
use std::time::{Duration, Instant};

use kestrel_runtime::daemon::{BodyResult, Context};
use kestrel_runtime::receive::{self, Flow, Wake};
use kestrel_runtime::{BusError, Delivery, WaitMode, Wakeable};
use kestrel_types::{Health, Topic, clock};

use crate::config::BridgeConfig;
use crate::counters::{Counters, LinkState};

/// The topics kestrel-bridge is the one publisher of (the remote ones, under
/// `remote/<vehicle>/`, it claims as each vehicle appears).
pub const CLAIMS: &[Topic] = &[Topic::BridgeHealth];

/// How often `bridge/health` goes out and the link is looked at.
const REPORT_EVERY: Duration = Duration::from_secs(1);

/// The daemon body.
pub fn run(ctx: &mut Context<BridgeConfig>) -> BodyResult {
    let config = ctx.config.clone();
    let vehicle = config.bridge.vehicle.clone();
    let routes = config.routes();
    let zenoh_config = link::zenoh_config(&config).map_err(|e| ctx.invalid("zenoh", e.to_string()))?;
    for topic in CLAIMS {
        ctx.bus.claim(*topic)?;
    }
    let health_out = ctx.bus.publisher(kestrel_types::BRIDGE_HEALTH, Delivery::Lossy)?;
    let session = link::open(zenoh_config)?;
    let counters = Arc::new(Counters::default());

    // Every outgoing topic must wake the bridge at once: the semaphore wait of `wait =
    // "event"` sleeps on the first subscriber alone and looks at the others every 5 ms
    // (`receive::POLL_INTERVAL`: 2.5 ms more on average for points beside poses, measured);
    // a WaitSet wakes on any of them, for a few µs more per wake-up than a semaphore.
    let outgoing = routes.iter().filter(|r| r.direction.sends()).count();
    if outgoing > 1 && ctx.bus.wait_mode() == WaitMode::Event {
        ctx.bus.set_wait_mode(WaitMode::Waitset);
        tracing::info!(
            topics = outgoing,
            "waiting on a WaitSet rather than a semaphore ([bus] wait = \"event\"): each outgoing topic wakes the bridge"
        );
    }
    let mut subscribers = Vec::new();
    let mut senders = Vec::new();
    for route in routes.iter().filter(|r| r.direction.sends()) {
        let (subscriber, sender) = outbound::open(&ctx.bus, &session, route, &vehicle)?;
        subscribers.push(subscriber);
        senders.push(sender);
    }
    let mut threads = Vec::new();
    for route in routes.iter().filter(|r| r.direction.receives()) {
        threads.push(inbound::start(&session, route, ctx.bus.prefix(), &vehicle, Arc::clone(&counters))?);
    }
    tracing::info!(vehicle = %vehicle, zid = %session.zid(), out = senders.len(), r#in = threads.len(), "bridge up");

    let mut encoder = wire::Encoder::default();
    let mut link_state = LinkState::default();
    let mut health = Health::new(&format!("bridge:{vehicle}"));
    let mut last_report: Option<Instant> = None;
    let tick = ctx.systemd.suggested_tick(ctx.config.bus.tick());
    ctx.systemd.ready();
    let sources: Vec<&dyn Wakeable> = subscribers.iter().map(|s| s.as_wakeable()).collect();
    let systemd = &mut ctx.systemd;
    let result = receive::run(&sources, ctx.bus.wait_mode(), tick, |wake| -> Result<Flow, BusError> {
        for (subscriber, sender) in subscribers.iter().zip(senders.iter_mut()) {
            sender.pump(subscriber.as_ref(), &mut encoder, &counters)?;
        }
        if wake == Wake::Tick {
            systemd.tick();
            if last_report.is_none_or(|t| t.elapsed() >= REPORT_EVERY) {
                last_report = Some(Instant::now());
                if let Some(change) = link_state.observe(link::connected(&session)) {
                    tracing::info!(vehicle = %vehicle, "{change}");
                }
                link_state.report(&mut health, &counters, clock::monotonic_ns());
                health_out.publish(&health)?;
            }
        }
        Ok(Flow::Continue)
    });
    // The inbound threads see the shutdown request within `link::POLL`; a loop that ended
    // on an error asks them to stop too.
    kestrel_runtime::shutdown::request();
    for t in threads {
        let _ = t.join();
    }
    link_state.report(&mut health, &counters, clock::monotonic_ns());
    tracing::info!(
        sent = counters.sent.load(std::sync::atomic::Ordering::Relaxed),
        received = counters.received.load(std::sync::atomic::Ordering::Relaxed),
        refused = health.checksum_errors,
        lost = health.resyncs,
        dropped = health.dropped,
        reconnects = health.reconnects,
        "bridge finished"
    );
    drop(session);
    result?;
    Ok(())
}
