//! The viewer's loop: every topic of the table taken from the bus every `poll_ms`, into the
//! view, out to the WebSocket clients.

use std::time::{Duration, Instant};

use kestrel_runtime::daemon::{BodyResult, Context};
use kestrel_runtime::{AnySubscriber, Bus, BusError, shutdown};
use kestrel_types::{Topic, remote_prefix, remote_vehicle};

use crate::config::{ViewerConfig, parse_bind};
use crate::server::{ClientDrops, Server, channel_topic};
use crate::view::View;

/// `kestrel-viewer`'s own arguments.
#[derive(Debug, Clone, Default, clap::Args)]
#[command(about = None, long_about = None)]
pub struct ViewerArgs {
    /// Listen on ADDR:PORT instead of the configuration's `[server] bind` (default
    /// 127.0.0.1:8765, this machine only; port 0 takes any free port).
    #[arg(long, value_name = "ADDR:PORT")]
    pub bind: Option<String>,
}

/// Samples taken from one subscriber per wake-up at most, so that a flood on one topic
/// cannot hold up the others or the watchdog.
const DRAIN_MAX: usize = 4096;

/// How often `/health` goes out, drops are looked at and, with `remote = ["*"]`, new remote
/// vehicles are looked for.
const REPORT_EVERY: Duration = Duration::from_secs(1);

/// How often at most the log says that slow clients dropped messages.
const DROP_LOG_EVERY: Duration = Duration::from_secs(10);

/// One pipeline shown: its view and a subscriber of every topic of the table under its
/// prefix.
struct Shown {
    view: View,
    subscribers: Vec<Box<dyn AnySubscriber>>,
    /// A remote vehicle's node (its topics live under `<prefix>/remote/V`); `None` for this
    /// prefix's own pipeline, whose subscribers are the daemon's node's.
    _bus: Option<Bus>,
}

/// Every topic of the table under `bus`'s prefix: what is drawn and what is only counted for
/// /health. Polled, never woken: the viewer samples the pipeline and no publish waits on it.
fn subscribe_all(bus: &Bus) -> Result<Vec<Box<dyn AnySubscriber>>, BusError> {
    Topic::ALL.iter().map(|&t| bus.any_polled_subscriber(t)).collect()
}

/// Starts showing remote vehicle `vehicle`: its channels, its view, its subscribers.
fn show_remote(
    config: &ViewerConfig,
    server: &Server,
    prefix: &str,
    vehicle: &str,
) -> Result<Shown, Box<dyn std::error::Error + Send + Sync>> {
    let bus = Bus::new(&format!("kestrel-viewer-{}-{vehicle}", std::process::id()), &remote_prefix(prefix, vehicle))?;
    let subscribers = subscribe_all(&bus)?;
    let channels = server.add_channels(Some(vehicle))?;
    tracing::info!(vehicle, prefix = bus.prefix(), channels = %channel_topic(Some(vehicle), "/…"), "showing a remote vehicle");
    Ok(Shown { view: View::new(config, channels, Some(vehicle)), subscribers, _bus: Some(bus) })
}

/// The clients' queue drops, and when the log last said so.
#[derive(Debug, Default)]
struct ClientWatch {
    drops: Vec<ClientDrops>,
    dropped_logged: u64,
    last_log: Option<Instant>,
}

impl ClientWatch {
    fn dropped(&self) -> u64 {
        self.drops.iter().map(|c| c.dropped).sum()
    }

    /// Takes the figures from the server; a log line (at most every [`DROP_LOG_EVERY`]) when a
    /// client's queue dropped messages.
    fn poll(&mut self, server: &Server) {
        server.client_drops(&mut self.drops);
        let dropped = self.dropped();
        if dropped > self.dropped_logged && self.last_log.is_none_or(|t| t.elapsed() >= DROP_LOG_EVERY) {
            self.last_log = Some(Instant::now());
            let per_client: Vec<String> = self
                .drops
                .iter()
                .filter(|c| c.dropped > 0)
                .map(|c| format!("client {}: {}", c.id, c.dropped))
                .collect();
            tracing::warn!(
                dropped = dropped - self.dropped_logged,
                total = dropped,
                "slow clients: their queues were full and dropped their oldest messages ({})",
                per_client.join(", ")
            );
            self.dropped_logged = dropped;
        }
    }
}

/// The daemon body.
pub fn run(ctx: &mut Context<ViewerConfig>, args: ViewerArgs) -> BodyResult {
    let mut config = ctx.config.clone();
    if let Some(bind) = args.bind {
        config.server.bind = bind;
    }
    let addr = parse_bind(&config.server.bind).map_err(|m| ctx.invalid("server.bind", m))?;
    let server = Server::start(&config, addr)?;
    if server.addr().ip().is_loopback() {
        tracing::info!(addr = %server.addr(), "serving Foxglove and Lichtblick on ws://{}", server.addr());
    } else {
        tracing::warn!(
            addr = %server.addr(),
            "serving on ws://{}, which is not this machine's loopback: every host that reaches it can watch the pipeline (set by configuration)",
            server.addr()
        );
    }
    let prefix = ctx.bus.prefix().to_string();
    let mut shown = Vec::new();
    if config.vehicles.local {
        let channels = server.add_channels(None)?;
        shown.push(Shown {
            view: View::new(&config, channels, None),
            subscribers: subscribe_all(&ctx.bus)?,
            _bus: None,
        });
    }
    for vehicle in config.vehicles.named_remotes() {
        shown.push(show_remote(&config, &server, &prefix, vehicle)?);
    }
    // The mapper's map from before the viewer started: this prefix's own mapper only (a
    // remote vehicle's map/save request does not cross the bridge).
    let snapshot = config.vehicles.local.then(|| crate::snapshot::start(&prefix));
    let mut watch = ClientWatch::default();
    let mut catch_up = Vec::new();

    let tick = ctx.systemd.suggested_tick(ctx.config.bus.tick());
    let poll = Duration::from_millis(config.channels.poll_ms);
    ctx.systemd.ready();
    let mut next_tick = Instant::now() + tick;
    let mut last_report = Instant::now();
    let mut result: BodyResult = Ok(());
    'run: while !shutdown::requested() {
        // A flood (a replay at full speed) is taken without pause; else the viewer sleeps:
        // nobody wakes it, so it costs nothing between polls.
        let mut flooded = false;
        for p in &mut shown {
            for s in &p.subscribers {
                match s.drain_any(DRAIN_MAX, &mut |sample| p.view.on_sample(sample)) {
                    Ok(n) => flooded |= n == DRAIN_MAX,
                    Err(e) => {
                        result = Err(e.into());
                        break 'run;
                    }
                }
            }
        }
        if let Some(points) = snapshot.as_ref().and_then(|s| s.try_recv().ok()) {
            shown[0].view.fill_map(&points);
        }
        server.take_catch_up(&mut catch_up);
        for p in &mut shown {
            p.view.flush(&mut catch_up);
        }
        let now = Instant::now();
        if now >= next_tick {
            next_tick = now + tick;
            ctx.systemd.tick();
            if now.duration_since(last_report) >= REPORT_EVERY {
                last_report = now;
                if config.vehicles.every_remote() {
                    add_new_remotes(&config, &server, &ctx.bus, &mut shown);
                }
                watch.poll(&server);
                for p in &mut shown {
                    p.view.report(server.client_count(), &watch.drops, &p.subscribers);
                }
            }
        }
        if !flooded {
            std::thread::sleep(poll);
        }
    }
    watch.poll(&server);
    for p in &mut shown {
        p.view.report(server.client_count(), &watch.drops, &p.subscribers);
        let sent = p.view.sent;
        tracing::info!(
            vehicle = p.view.vehicle().unwrap_or("(this prefix)"),
            tf = sent.tf,
            pose = sent.pose,
            scan = sent.scan,
            points = sent.points,
            map_updates = sent.map_updates,
            whole_maps = sent.map_catch_ups,
            path = sent.path,
            motion = sent.motion,
            health = sent.health,
            imu = sent.imu,
            range = sent.range,
            map_voxels = p.view.map_voxels(),
            client_drops = watch.dropped(),
            "viewer finished"
        );
    }
    server.stop();
    result
}

/// With `remote = ["*"]`: starts showing every remote vehicle whose topics appeared under
/// the prefix since the last look. A vehicle that cannot be shown is logged and tried again
/// at the next look; the vehicles shown already keep going.
fn add_new_remotes(config: &ViewerConfig, server: &Server, bus: &Bus, shown: &mut Vec<Shown>) {
    let remotes = match bus.remote_prefixes() {
        Ok(r) => r,
        Err(e) => {
            tracing::warn!(error = %e, "cannot list the remote vehicles; trying again in a second");
            return;
        }
    };
    for remote in remotes {
        let Some(vehicle) = remote_vehicle(bus.prefix(), &remote) else { continue };
        if shown.iter().any(|p| p.view.vehicle() == Some(vehicle)) {
            continue;
        }
        match show_remote(config, server, bus.prefix(), vehicle) {
            Ok(p) => shown.push(p),
            Err(e) => tracing::warn!(vehicle, error = %e, "cannot show the remote vehicle; trying again in a second"),
        }
    }
}
