//! `kestrel pub SERVICE`: a synthetic test signal, for trying consumers and the bus without
//! hardware (like `ros2 topic pub`). The IMU rests upright and turns slowly about z; the
//! LiDAR turns with it at the centre of a 6 m × 4 m room; `points` are the walls of that
//! room as world-frame chunks, one ring a chunk, climbing 1 cm per chunk.

use std::f64::consts::TAU;
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{Result, bail};
use kestrel_runtime::{Delivery, shutdown};
use kestrel_types::{Frame, ImuSample, LidarScan, PointChunkHeader, Pose, Topic, WorldPoint, clock};

use crate::bus_cli;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// `imu/raw`, `lidar/scan`, `pose/live` or `points`.
    service: String,
    /// Samples (revolutions) per second; default 1000 for the IMU, 10 for scans.
    #[arg(long, value_name = "HZ")]
    rate: Option<f64>,
    /// Stop after this many samples; without it, run until Ctrl-C.
    #[arg(long, short = 'n', value_name = "N")]
    count: Option<u64>,
    /// Points per revolution (scans) or per chunk (points).
    #[arg(long, default_value_t = 500, value_name = "N")]
    points: usize,
    /// Yaw rate of the synthetic device, rad/s (negative: clockwise seen from above).
    #[arg(long, default_value_t = 0.2, value_name = "RAD_S", allow_negative_numbers = true)]
    yaw_rate: f64,
    /// Wait for this many subscribers before the first sample.
    #[arg(long, default_value_t = 0, value_name = "N")]
    wait_subscribers: usize,
    /// Block while a subscriber's buffer is full instead of dropping for it.
    #[arg(long)]
    reliable: bool,
}

const GRAVITY_M_S2: f64 = 9.80665;

/// Distance from the room's centre to its wall along the world direction `yaw`.
fn room_range_m(yaw: f64) -> f64 {
    let (half_x, half_y) = (3.0, 2.0);
    let (s, c) = yaw.sin_cos();
    let tx = if c.abs() > 1e-12 { half_x / c.abs() } else { f64::INFINITY };
    let ty = if s.abs() > 1e-12 { half_y / s.abs() } else { f64::INFINITY };
    tx.min(ty)
}

fn fill_scan(
    scan: &mut LidarScan,
    seq: u64,
    stamp_ns: u64,
    period_s: f64,
    points: usize,
    yaw_rate: f64,
    t0_s: f64,
) -> &mut LidarScan {
    scan.seq = seq;
    scan.stamp_ns = stamp_ns;
    scan.duration_ns = clock::s_to_ns(period_s * (points.saturating_sub(1)) as f64 / points as f64);
    for i in 0..points {
        let dt = period_s * i as f64 / points as f64;
        let angle = TAU * i as f64 / points as f64;
        let yaw = yaw_rate * (t0_s + dt);
        scan.push(clock::s_to_ns(dt) as u32, angle as f32, room_range_m(yaw + angle) as f32, 100);
    }
    scan.flags |= LidarScan::FLAG_INTENSITY_VALID;
    scan
}

impl Args {
    /// The yaw rate asked for, rad/s.
    #[cfg(test)]
    pub fn yaw_rate(&self) -> f64 {
        self.yaw_rate
    }
}

pub fn run(args: Args, config: Option<&Path>) -> Result<()> {
    let bus_config = bus_cli::bus_config(config)?;
    let topic = bus_cli::topic(&bus_config.prefix, &args.service)?;
    let rate = args.rate.unwrap_or(if topic == Topic::LidarScan { 10.0 } else { 1000.0 });
    if !(rate > 0.0 && rate <= 100_000.0) {
        bail!("--rate must be in (0, 100000], got {rate}");
    }
    if args.points == 0 || args.points > kestrel_types::LIDAR_SCAN_CAPACITY {
        bail!("--points must be in 1..={}", kestrel_types::LIDAR_SCAN_CAPACITY);
    }
    let bus = bus_cli::open("pub", &bus_config)?;
    let delivery =
        if args.reliable { Delivery::Blocking { give_up_after: Duration::from_secs(5) } } else { Delivery::Lossy };
    let period = Duration::from_secs_f64(1.0 / rate);
    let service = bus.service_name(topic);

    enum Source {
        Imu(kestrel_runtime::Publisher<ImuSample>),
        Pose(kestrel_runtime::Publisher<Pose>),
        Scan(kestrel_runtime::Publisher<LidarScan>),
        Points(kestrel_runtime::ChunkPublisher<PointChunkHeader, WorldPoint>, Vec<WorldPoint>),
    }
    let mut source = match topic {
        Topic::ImuRaw => Source::Imu(bus.publisher(kestrel_types::IMU_RAW, delivery)?),
        Topic::PoseLive => Source::Pose(bus.publisher(kestrel_types::POSE_LIVE, delivery)?),
        Topic::LidarScan => Source::Scan(bus.publisher(kestrel_types::LIDAR_SCAN, delivery)?),
        Topic::Points => {
            Source::Points(bus.chunk_publisher(kestrel_types::POINTS, delivery)?, Vec::with_capacity(args.points))
        }
        other => bail!("`kestrel pub` makes imu/raw, lidar/scan, pose/live and points signals, not {}", other.path()),
    };

    while bus.port_counts(topic)?.is_some_and(|c| c.subscribers < args.wait_subscribers) {
        if shutdown::requested() {
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(10));
    }

    let start = Instant::now();
    let t0_ns = clock::monotonic_ns();
    let mut seq = 0u64;
    while args.count.is_none_or(|n| seq < n) && !shutdown::requested() {
        // Absolute deadlines: the rate does not drift with the time spent publishing.
        let deadline = start + period.mul_f64(seq as f64);
        if let Some(wait) = deadline.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let stamp_ns = clock::monotonic_ns();
        let t_s = clock::ns_to_s(stamp_ns - t0_ns);
        match &mut source {
            Source::Imu(p) => {
                p.publish(&ImuSample::new(stamp_ns, seq, [0.0, 0.0, args.yaw_rate], [0.0, 0.0, GRAVITY_M_S2]))?;
            }
            Source::Pose(p) => {
                // The device at rest in the room's centre, turning about z.
                let half_yaw = 0.5 * args.yaw_rate * t_s;
                let world_from_body = [half_yaw.cos(), 0.0, 0.0, half_yaw.sin()];
                p.publish(&Pose {
                    stamp_ns,
                    seq,
                    imu_seq: seq,
                    source_stamp_ns: stamp_ns,
                    world_from_body,
                    ..Pose::INITIAL
                })?;
            }
            Source::Scan(p) => {
                p.publish_in_place(|slot| {
                    let scan = LidarScan::init_in(slot);
                    fill_scan(scan, seq, stamp_ns, period.as_secs_f64(), args.points, args.yaw_rate, t_s)
                })?;
            }
            Source::Points(p, ring) => {
                ring.clear();
                let z = 0.01 * seq as f64;
                ring.extend((0..args.points).map(|i| {
                    let a = TAU * i as f64 / args.points as f64;
                    let r = room_range_m(a);
                    WorldPoint { position_m: [(r * a.cos()) as f32, (r * a.sin()) as f32, z as f32], intensity: 100.0 }
                }));
                let header = PointChunkHeader {
                    seq,
                    first_stamp_ns: stamp_ns,
                    last_stamp_ns: stamp_ns,
                    scan_seq: seq,
                    frame: Frame::World as u32,
                    point_count: ring.len() as u32,
                    correction_epoch: 0,
                    voxel_um: 0,
                };
                p.publish(&header, ring)?;
            }
        }
        seq += 1;
    }
    let dropped = match &source {
        Source::Imu(p) => p.dropped(),
        Source::Pose(p) => p.dropped(),
        Source::Scan(p) => p.dropped(),
        Source::Points(p, _) => p.dropped(),
    };
    eprintln!("kestrel pub: {seq} samples on {service}, {dropped} not delivered to a full subscriber");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn room_ranges_hit_the_walls() {
        assert!((room_range_m(0.0) - 3.0).abs() < 1e-12);
        assert!((room_range_m(std::f64::consts::FRAC_PI_2) - 2.0).abs() < 1e-12);
        assert!((room_range_m(std::f64::consts::PI) - 3.0).abs() < 1e-12);
        // The corner direction of a 6 x 4 room.
        let corner = (2.0f64).atan2(3.0);
        assert!((room_range_m(corner) - 13f64.sqrt()).abs() < 1e-9);
    }
}
