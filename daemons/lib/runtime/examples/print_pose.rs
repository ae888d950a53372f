//! A Rust consumer of kestrel's live pose: what a controller does to follow the vehicle.
//!
//! ```sh
//! cargo run --release -p kestrel-runtime --example print_pose -- [--prefix kestrel] [--count N] [--busy-poll] [--csv]
//! ```
//!
//! It opens `pose/live` through `kestrel_runtime::Bus` (the project's one set of service
//! settings, so it attaches to a running estimator), sleeps on a WaitSet (or spins with
//! `--busy-poll`) and prints each pose with its latency: from the IMU sample's stamp to this
//! print, on the same `CLOCK_MONOTONIC` the daemons use. Ctrl-C ends it; a gap in `seq` (a
//! pose this consumer missed) is counted and printed at the end.

use std::time::Duration;

use clap::Parser;
use kestrel_runtime::bus::{Bus, BusError};
use kestrel_runtime::receive::{self, Flow, WaitMode, Wake};
use kestrel_types::clock;

#[derive(Parser)]
struct Args {
    /// Service-name prefix of the pipeline.
    #[arg(long, default_value = "kestrel")]
    prefix: String,
    /// Exit after this many poses (0: until Ctrl-C).
    #[arg(long, default_value_t = 0)]
    count: u64,
    /// Spin instead of sleeping: lowest latency, one core busy.
    #[arg(long)]
    busy_poll: bool,
    /// Machine-readable lines: `seq,imu_seq,stamp_ns,x,y,z,qw,qx,qy,qz,state`.
    #[arg(long)]
    csv: bool,
}

fn main() -> Result<(), BusError> {
    let args = Args::parse();
    kestrel_runtime::shutdown::install();
    let mode = if args.busy_poll { WaitMode::BusyPoll } else { WaitMode::Event };
    let bus = Bus::new(&format!("print-pose-{}", std::process::id()), &args.prefix)?.with_wait_mode(mode);
    let poses = bus.subscriber(kestrel_types::POSE_LIVE)?;
    let mut printed = 0u64;
    receive::run::<BusError>(&[&poses], mode, Duration::from_millis(200), |wake| {
        if wake == Wake::PublisherDied {
            eprintln!("the estimator died; waiting for it to come back");
        }
        let mut done = false;
        poses.drain(|p| {
            if done {
                return;
            }
            let [x, y, z] = p.position_m;
            let [w, qx, qy, qz] = p.world_from_body;
            if args.csv {
                println!("{},{},{},{x},{y},{z},{w},{qx},{qy},{qz},{}", p.seq, p.imu_seq, p.stamp_ns, p.motion_state);
            } else {
                let latency_us = clock::monotonic_ns().saturating_sub(p.stamp_ns) as f64 / 1e3;
                let state = p.state().map_or("unknown".to_string(), |s| format!("{s:?}").to_lowercase());
                println!(
                    "seq {} imu_seq {} pos [{x:+.3} {y:+.3} {z:+.3}] m q [{w:+.4} {qx:+.4} {qy:+.4} {qz:+.4}] {state} epoch {} latency {latency_us:.0} us",
                    p.seq, p.imu_seq, p.correction_epoch
                );
            }
            printed += 1;
            done = args.count > 0 && printed >= args.count;
        })?;
        Ok(if done { Flow::Stop } else { Flow::Continue })
    })?;
    let gaps = poses.gap_stats();
    eprintln!("{printed} poses printed; {} missed in {} gaps", gaps.missed, gaps.gaps);
    Ok(())
}
