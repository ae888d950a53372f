//! `kestrel hz SERVICE`: rate, seq gaps and stamp-to-receive latency, once a second.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::Result;
use kestrel_runtime::receive::Flow;
use kestrel_types::clock;

use crate::{bus_cli, tap};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The service, as `imu/raw` or `kestrel/imu/raw`; a remote vehicle's as
    /// `remote/VEHICLE/imu/raw` (kestrel-bridge).
    service: String,
    /// Seconds between reports.
    #[arg(long, default_value_t = 1.0, value_name = "S")]
    window: f64,
    /// Stop after this many seconds and print a summary.
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// One JSON object per report.
    #[arg(long)]
    json: bool,
}

/// Latency statistics over one window, µs. Sorting a window's latencies once a second is
/// the tool's cost, not the pipeline's.
fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

struct Window {
    start: Instant,
    count: u64,
    latencies_us: Vec<f64>,
    missed_before: u64,
}

pub fn run(args: Args, config: Option<&Path>) -> Result<()> {
    anyhow::ensure!(args.window > 0.0, "--window must be positive");
    let (bus_config, topic) = bus_cli::any_topic(&bus_cli::bus_config(config)?, &args.service)?;
    let bus = bus_cli::open("hz", &bus_config)?;
    let window = Duration::from_secs_f64(args.window);
    let started = Instant::now();
    let mut w = Window { start: Instant::now(), count: 0, latencies_us: Vec::with_capacity(4096), missed_before: 0 };
    let mut total = 0u64;
    let service = bus.service_name(topic);
    let json = args.json;
    let report = |w: &mut Window, missed_total: u64| {
        let secs = w.start.elapsed().as_secs_f64();
        w.latencies_us.sort_by(f64::total_cmp);
        let rate = w.count as f64 / secs;
        let missed = missed_total - w.missed_before;
        let (p50, p99, max) = (
            percentile(&w.latencies_us, 0.5),
            percentile(&w.latencies_us, 0.99),
            w.latencies_us.last().copied().unwrap_or(f64::NAN),
        );
        if json {
            println!(
                "{}",
                serde_json::json!({
                    "service": service, "rate_hz": rate, "samples": w.count, "missed": missed,
                    "latency_us_p50": p50, "latency_us_p99": p99, "latency_us_max": max,
                })
            );
        } else {
            println!(
                "{service}: {rate:9.2} Hz  {:6} samples  {missed} missed  latency p50 {p50:.1} µs  p99 {p99:.1} µs  max {max:.1} µs",
                w.count
            );
        }
        *w = Window {
            start: Instant::now(),
            count: 0,
            latencies_us: std::mem::take(&mut w.latencies_us),
            missed_before: missed_total,
        };
        w.latencies_us.clear();
    };
    let tick = bus_config.tick().min(Duration::from_millis(100));
    let (_, gaps) = tap::run(&bus, topic, bus_config.wait, tick, |event| {
        match event {
            tap::Event::Item(item) => {
                let now = clock::monotonic_ns();
                w.count += 1;
                total += 1;
                w.latencies_us.push((now as f64 - item.stamp_ns() as f64) * 1e-3);
            }
            tap::Event::Tick(gaps) => {
                if w.start.elapsed() >= window {
                    report(&mut w, gaps.missed);
                }
                if args.duration.is_some_and(|d| started.elapsed().as_secs_f64() >= d) {
                    return Flow::Stop;
                }
            }
        }
        Flow::Continue
    })?;
    if w.count > 0 {
        report(&mut w, gaps.missed);
    }
    if json {
        println!(
            "{}",
            serde_json::json!({"service": service, "total": total, "missed": gaps.missed, "gaps": gaps.gaps, "out_of_order": gaps.out_of_order, "restarts": gaps.new_publishers})
        );
    } else {
        println!(
            "{service}: {total} samples received, {} missed in {} gaps, {} publisher restarts",
            gaps.missed, gaps.gaps, gaps.new_publishers
        );
    }
    Ok(())
}
