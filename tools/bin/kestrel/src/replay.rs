//! `kestrel replay FILE`: publishes a recording's lossless channels into shared memory, with
//! the recorded timing (`--rate` scales it) or as fast as the subscribers take the samples
//! (`--max`). Publishers block while a subscriber's buffer is full, so nothing is lost; a
//! subscriber that takes nothing for `--give-up-s` is skipped and counted.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Result, bail};
use kestrel_runtime::{AnyPublisher, Bus, Delivery, shutdown};
use kestrel_types::Topic;

use crate::{bus_cli, recording_cli};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The MCAP recording.
    file: PathBuf,
    /// Speed relative to the recorded timing (2.0: twice as fast).
    #[arg(long, default_value_t = 1.0, value_name = "R")]
    rate: f64,
    /// Ignore the timing: publish as fast as the subscribers take the samples.
    #[arg(long)]
    max: bool,
    /// Only these topics, e.g. `imu/raw,lidar/scan` (default: every recorded one).
    #[arg(long, value_delimiter = ',', value_name = "TOPICS")]
    topics: Vec<String>,
    /// How long one full subscriber may hold up a publish before it is skipped, s.
    #[arg(long = "give-up-s", default_value_t = 5.0, value_name = "S")]
    give_up_s: f64,
    /// Before the first sample, wait for this many subscribers on every topic the
    /// recording's summary lists.
    #[arg(long, default_value_t = 0, value_name = "N")]
    wait_subscribers: usize,
    /// Replay the complete part of a file that is cut short (recorder killed).
    #[arg(long)]
    allow_truncated: bool,
}

/// Opens the publisher of `topic` for a replay, after making sure no live process publishes
/// it: replayed samples mixed into a live daemon's would be nonsense to every consumer.
fn open(bus: &Bus, topic: Topic, delivery: Delivery) -> Result<Box<dyn AnyPublisher>> {
    bus.claim(topic)?;
    Ok(bus.any_publisher(topic, delivery)?)
}

pub fn run(args: Args, config: Option<&Path>) -> Result<()> {
    let rate_ok = args.rate > 0.0 && args.rate.is_finite();
    if !args.max && !rate_ok {
        bail!("--rate must be a positive number, got {}", args.rate);
    }
    if !(args.give_up_s > 0.0 && args.give_up_s.is_finite()) {
        bail!("--give-up-s must be a positive number, got {}", args.give_up_s);
    }
    let bus_config = bus_cli::bus_config(config)?;
    let only: Vec<Topic> = args.topics.iter().map(|t| bus_cli::topic(&bus_config.prefix, t)).collect::<Result<_>>()?;
    let rec = recording_cli::open(&args.file)?;
    let total = recording_cli::check_whole(&rec, args.allow_truncated)?;
    let bus = bus_cli::open("replay", &bus_config)?;
    let delivery = Delivery::Blocking { give_up_after: Duration::from_secs_f64(args.give_up_s) };
    let wanted = |t: Topic| only.is_empty() || only.contains(&t);
    let mut pubs: [Option<Box<dyn AnyPublisher>>; Topic::ALL.len()] = Default::default();

    // Topics the summary lists get their publishers up front, so subscribers can connect
    // (and --wait-subscribers can wait for them) before the first sample.
    let listed: Vec<Topic> = rec
        .summary()
        .map(|s| {
            s.channels
                .values()
                .filter_map(|c| kestrel_recording::reader::kestrel_topic(c))
                .filter(|&t| wanted(t))
                .collect()
        })
        .unwrap_or_default();
    for &t in &listed {
        if pubs[t.index()].is_none() {
            pubs[t.index()] = Some(open(&bus, t, delivery)?);
        }
    }
    while args.wait_subscribers > 0 && !shutdown::requested() {
        let mut ready = true;
        for &t in &listed {
            ready &= bus.port_counts(t)?.is_some_and(|c| c.subscribers >= args.wait_subscribers);
        }
        if ready {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }

    let bar = recording_cli::progress(Some(total), "replay");
    let mut first: Option<(u64, Instant)> = None;
    let mut started = [false; Topic::ALL.len()];
    let mut published = 0u64;
    let mut end = None;
    // The check read `total` good messages; the stream ends there (a cut allowed and
    // warned about already), or in an error the file did not have a moment ago.
    for message in rec.messages()?.take(total as usize) {
        if shutdown::requested() {
            break;
        }
        let m = match message {
            Ok(m) => m,
            Err(e) => {
                end = Some(e);
                break;
            }
        };
        bar.inc(1);
        if !wanted(m.topic) {
            continue;
        }
        if !args.max {
            let (t0, start) = *first.get_or_insert((m.log_time_ns, Instant::now()));
            let offset = Duration::from_nanos(m.log_time_ns.saturating_sub(t0)).div_f64(args.rate);
            if let Some(wait) = (start + offset).checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
        let slot = &mut pubs[m.topic.index()];
        if slot.is_none() {
            *slot = Some(open(&bus, m.topic, delivery)?);
        }
        if let Some(p) = slot {
            let t = Instant::now();
            p.publish_any(m.sample.as_ref())?;
            // A topic's first publish waits for the subscribers to attach (see
            // kestrel_runtime::bus::ATTACH_GRACE): the recorded timing resumes after it.
            if !started[m.topic.index()] {
                started[m.topic.index()] = true;
                if let Some((_, start)) = first.as_mut() {
                    *start += t.elapsed();
                }
            }
        }
        published += 1;
    }
    bar.finish_and_clear();
    let dropped: u64 = pubs.iter().flatten().map(|p| p.dropped()).sum();
    let interrupted = if shutdown::requested() { " (interrupted)" } else { "" };
    eprintln!(
        "kestrel replay: {published} samples published{interrupted}, {dropped} skipped for a subscriber that stopped taking them"
    );
    match end {
        Some(e) => recording_cli::stream_ended(e, false),
        None => Ok(()),
    }
}
