//! The viewer's loop: every topic of the table taken from the bus every `poll_ms`, into the
//! view, out to the WebSocket clients.

use std::time::{Duration, Instant};

use kestrel_runtime::daemon::{BodyResult, Context};
use kestrel_runtime::{AnySubscriber, shutdown};
use kestrel_types::Topic;

use crate::config::{ViewerConfig, parse_bind};
use crate::server::Server;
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

/// How often `/health` goes out and drops are looked at.
const REPORT_EVERY: Duration = Duration::from_secs(1);

/// The daemon body.
pub fn run(ctx: &mut Context<ViewerConfig>, args: ViewerArgs) -> BodyResult {
    let mut config = ctx.config.clone();
    if let Some(bind) = args.bind {
        config.server.bind = bind;
    }
    let addr = parse_bind(&config.server.bind).map_err(|m| ctx.invalid("server.bind", m))?;
    // Every topic of the table: what is drawn and what is only counted for /health. Polled,
    // never woken: the viewer samples the pipeline and no publish waits on it.
    let subscribers = Topic::ALL
        .iter()
        .map(|&t| ctx.bus.any_polled_subscriber(t))
        .collect::<Result<Vec<Box<dyn AnySubscriber>>, _>>()?;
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
    let mut view = View::new(&config, &server);
    let snapshot = crate::snapshot::start(ctx.bus.prefix());

    let tick = ctx.systemd.suggested_tick(ctx.config.bus.tick());
    let poll = Duration::from_millis(config.channels.poll_ms);
    ctx.systemd.ready();
    let mut next_tick = Instant::now() + tick;
    let mut last_report = Instant::now();
    let mut result: BodyResult = Ok(());
    while !shutdown::requested() {
        // A flood (a replay at full speed) is taken without pause; else the viewer sleeps:
        // nobody wakes it, so it costs nothing between polls.
        let mut flooded = false;
        for s in &subscribers {
            match s.drain_any(DRAIN_MAX, &mut |sample| view.on_sample(sample)) {
                Ok(n) => flooded |= n == DRAIN_MAX,
                Err(e) => {
                    result = Err(e.into());
                    break;
                }
            }
        }
        if result.is_err() {
            break;
        }
        if let Ok(points) = snapshot.try_recv() {
            view.fill_map(&points);
        }
        view.flush(&server);
        let now = Instant::now();
        if now >= next_tick {
            next_tick = now + tick;
            ctx.systemd.tick();
            if now.duration_since(last_report) >= REPORT_EVERY {
                last_report = now;
                view.report(&server, &subscribers);
            }
        }
        if !flooded {
            std::thread::sleep(poll);
        }
    }
    view.report(&server, &subscribers);
    let sent = view.sent;
    tracing::info!(
        tf = sent.tf,
        pose = sent.pose,
        scan = sent.scan,
        points = sent.points,
        map_updates = sent.map_updates,
        whole_maps = sent.map_catch_ups,
        path = sent.path,
        motion = sent.motion,
        health = sent.health,
        map_voxels = view.map_voxels(),
        client_drops = view.dropped(),
        "viewer finished"
    );
    server.stop();
    result
}
