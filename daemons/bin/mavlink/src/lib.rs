//! The kestrel-mavlink daemon: feeds the estimator's pose to an ArduPilot or PX4 flight
//! controller over MAVLink, so its EKF can fly without GPS.
//!
//! It subscribes to `pose/live` (and `motion`, for when the dead reckoning began) and sends
//! `ODOMETRY` (#331) at `odometry.rate_hz` from the newest pose, never a backlog: a message
//! goes out with the first pose that arrives after it is due, so it is as fresh as the
//! estimator can make it. Position in `MAV_FRAME_LOCAL_FRD`, velocity and angular rate in
//! `MAV_FRAME_BODY_FRD` ([`frames`], the one tested place where kestrel's frames become
//! MAVLink's); the covariance grows with the time since the last standstill by the IMU's
//! noise figures ([`uncertainty`]); `quality` falls with it, and is −1 while the estimator
//! initialises or when it diverged; `reset_counter` counts the pose's jumps (each
//! standstill correction, an estimator restart), so the EKF re-anchors instead of fighting
//! them. `VISION_POSITION_ESTIMATE` / `VISION_SPEED_ESTIMATE` are the fallback for older
//! firmware. The link ([`link`]: UDP out, UDP in, or a serial port) runs on a thread of its
//! own behind one latest-wins slot per message kind, with the heartbeat
//! (`MAV_TYPE_ONBOARD_CONTROLLER`, component 197), `TIMESYNC` ([`timesync`]) and the EKF
//! origin (`SET_GPS_GLOBAL_ORIGIN`); it publishes a [`kestrel_types::LinkHealth`] on
//! `mavlink/health` once a second.
//!
//! Not for: reading the autopilot's IMU (that is kestrel-imu's `mavlink` source), commanding
//! the vehicle, or routing MAVLink between several programs (mavlink-router or MAVProxy do
//! that; docs/autopilot.md has the layout).
//!
//! Adding a message: a builder in [`messages`], a [`link::Slot`] if the daemon's loop sends
//! it (the link thread's own messages need none), and a line where the loop sends it.

pub mod config;
pub mod frames;
pub mod link;
pub mod messages;
pub mod timesync;
pub mod tracker;
pub mod uncertainty;

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use kestrel_runtime::Delivery;
use kestrel_runtime::Wakeable;
use kestrel_runtime::config::Validate;
use kestrel_runtime::daemon::{BodyResult, Context};
use kestrel_runtime::receive::{self, Flow, Wake};
use kestrel_types::{HealthState, LinkHealth, TimeBase, Topic, clock};

pub use config::{Cli, MavlinkDaemonConfig};

use config::{TimeBaseChoice, WhenUnusable};
use frames::Frames;
use link::{Link, Shared, Slot};
use tracker::{Estimate, Tracker};
use uncertainty::{Figures, Model};

/// The topics kestrel-mavlink is the one publisher of, claimed before it publishes, and by
/// `kestrel run` before it starts anything.
pub const CLAIMS: &[Topic] = &[Topic::MavlinkHealth];

/// When the next pose message is due.
#[derive(Debug, Clone, Copy)]
struct Pacer {
    period_ns: u64,
    next_ns: u64,
}

impl Pacer {
    fn new(rate_hz: f64) -> Self {
        Self { period_ns: (1e9 / rate_hz) as u64, next_ns: 0 }
    }

    /// Whether a message is due at `now_ns`; schedules the next. The schedule keeps the
    /// mean rate exact; after a gap (no poses) it starts again from now.
    fn due(&mut self, now_ns: u64) -> bool {
        if now_ns < self.next_ns {
            return false;
        }
        self.next_ns = if now_ns - self.next_ns > self.period_ns {
            now_ns + self.period_ns
        } else {
            self.next_ns + self.period_ns
        };
        true
    }
}

/// `time_usec` of a pose stamped `stamp_ns` on our clock, and the clock it is on.
fn time_usec(choice: TimeBaseChoice, shared: &Shared, stamp_ns: u64) -> (u64, TimeBase) {
    let synced = shared.synced.load(Ordering::Relaxed);
    let autopilot = match choice {
        TimeBaseChoice::Companion => false,
        TimeBaseChoice::Autopilot => synced,
        TimeBaseChoice::Auto => synced && !shared.autopilot_is_px4(),
    };
    if autopilot {
        let t = stamp_ns as i64 + shared.offset_ns.load(Ordering::Relaxed);
        ((t.max(0) / 1000) as u64, TimeBase::Autopilot)
    } else {
        (stamp_ns / 1000, TimeBase::Companion)
    }
}

/// What the daemon's loop counts itself, for the health report.
#[derive(Debug, Default)]
struct Counts {
    refused: u64,
    reset_counter: u8,
    quality: i8,
    time_base: Option<TimeBase>,
    last_usable: Option<Instant>,
}

/// Sends the pose messages the configuration asks for, for `e`.
fn send(config: &MavlinkDaemonConfig, link: &Link, e: &Estimate, counts: &mut Counts) {
    let (t_us, base) = time_usec(config.time.base, link.shared(), e.stamp_ns);
    if counts.time_base.is_some_and(|b| b != base) {
        tracing::info!(time_base = base.name(), "time_usec now on the {} clock", base.name());
    }
    counts.time_base = Some(base);
    counts.reset_counter = e.reset_counter;
    counts.quality = e.quality;
    if e.usable {
        counts.last_usable = Some(Instant::now());
    }
    let m = config.odometry.messages;
    if m.odometry() && (e.usable || config.odometry.when_unusable == WhenUnusable::Failed) {
        link.send(Slot::Odometry, messages::odometry(e, t_us));
    }
    if m.vision() && e.usable {
        link.send(Slot::VisionPosition, messages::vision_position(e, t_us));
        link.send(Slot::VisionSpeed, messages::vision_speed(e, t_us));
    }
}

fn health(link_name: &str, shared: &Shared, counts: &Counts, seq: u64, degraded: bool) -> LinkHealth {
    let mut h = LinkHealth::new(link_name);
    let l = |a: &std::sync::atomic::AtomicU64| a.load(Ordering::Relaxed);
    h.stamp_ns = clock::monotonic_ns();
    h.seq = seq;
    h.sent = l(&shared.sent);
    h.odometry_sent = l(&shared.odometry_sent);
    h.dropped = l(&shared.dropped);
    h.write_errors = l(&shared.write_errors);
    h.frames_received = l(&shared.frames_received);
    h.checksum_errors = l(&shared.checksum_errors);
    h.autopilot_losses = l(&shared.autopilot_losses);
    h.poses_refused = counts.refused;
    if shared.synced.load(Ordering::Relaxed) {
        h.time_offset_ns = shared.offset_ns.load(Ordering::Relaxed);
        h.timesync_rtt_ns = l(&shared.rtt_ns);
    }
    let state = shared.state.load(Ordering::Relaxed);
    h.state = if degraded && state == HealthState::Ok as u32 { HealthState::Degraded as u32 } else { state };
    h.time_base = counts.time_base.unwrap_or(TimeBase::Companion) as u32;
    h.reset_counter = u32::from(counts.reset_counter);
    h.quality = i32::from(counts.quality);
    h.autopilot_system_id = shared.autopilot_system.load(Ordering::Relaxed);
    h
}

/// The calibration's noise model, when `uncertainty.calibration` names one.
fn noise_model(ctx: &Context<MavlinkDaemonConfig>) -> Result<Option<kestrel_method::noise::NoiseModel>, BoxError> {
    let path = ctx.config.uncertainty.calibration.as_str();
    if path.is_empty() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(path)
        .map_err(|e| ctx.invalid("uncertainty.calibration", format!("cannot read {path}: {e}")))?;
    let calibration = kestrel_method::Calibration::from_toml(&text)
        .map_err(|e| ctx.invalid("uncertainty.calibration", format!("{path}: {e}")))?;
    if calibration.noise.is_none() {
        tracing::warn!(
            path,
            "the calibration has no [noise] section (kestrel calibrate --noise): the configured [noise] figures are used"
        );
    }
    Ok(calibration.noise)
}

/// Error of the daemon's body.
pub type BoxError = Box<dyn std::error::Error + Send + Sync>;

/// The daemon body: applies the command line, opens the link and sends until SIGINT/SIGTERM.
pub fn run(ctx: &mut Context<MavlinkDaemonConfig>, cli: Cli) -> BodyResult {
    cli.apply(&mut ctx.config);
    if let Err(e) = ctx.config.validate() {
        return Err(ctx.invalid(&e.key, e.message).into());
    }
    let config = ctx.config.clone();
    let noise = noise_model(ctx)?;
    let f = &config.frames;
    let frames = Frames::new(f.world, f.vehicle_from_imu_wxyz, f.imu_in_vehicle_m)
        .ok_or_else(|| ctx.invalid("frames.vehicle_from_imu_wxyz", "must be a finite, non-zero quaternion"))?;
    let model = Model::new(Figures::new(&config.noise, noise.as_ref()), &config.uncertainty);
    let mut tracker = Tracker::new(frames, model, config.odometry.max_speed_m_s, config.odometry.rate_window_ms);

    let bus = &ctx.bus;
    let poses = bus.subscriber(kestrel_types::POSE_LIVE)?;
    let motion = bus.subscriber(kestrel_types::MOTION)?;
    for &topic in CLAIMS {
        bus.claim(topic)?;
    }
    let health_out = bus.publisher(kestrel_types::MAVLINK_HEALTH, Delivery::Lossy)?;
    let link = match Link::start(&config) {
        Ok(l) => l,
        Err(e @ link::LinkError::Resolve { key, .. }) => return Err(ctx.invalid(key, e.to_string()).into()),
        Err(e) => return Err(e.into()),
    };
    let link_name = config.link.describe();
    tracing::info!(link = %link_name, rate_hz = config.odometry.rate_hz, "sending the live pose to the autopilot");

    let tick = ctx.systemd.suggested_tick(config.bus.tick());
    ctx.systemd.ready();
    let systemd = &mut ctx.systemd;
    let sources: [&dyn Wakeable; 2] = [&poses, &motion];
    let mut pacer = Pacer::new(config.odometry.rate_hz);
    let mut counts = Counts::default();
    let health_every = Duration::from_millis(config.health.period_ms);
    let mut last_health = Instant::now();
    let mut health_seq = 0u64;
    let mut reported_faults = 0u64;
    receive::run::<BoxError>(&sources, config.bus.wait, tick, |wake| {
        match wake {
            Wake::Data => {
                motion.drain(|e| tracker.motion(e))?;
                let mut fresh = false;
                poses.drain(|p| match tracker.push(p) {
                    Ok(()) => fresh = true,
                    Err(e) => {
                        counts.refused += 1;
                        if counts.refused.is_power_of_two() {
                            tracing::warn!(refused = counts.refused, "pose/live sample skipped: {e}");
                        }
                    }
                })?;
                if fresh
                    && pacer.due(clock::monotonic_ns())
                    && let Some(e) = tracker.estimate()
                {
                    send(&config, &link, &e, &mut counts);
                }
            }
            Wake::PublisherDied => tracing::warn!("a publisher of pose/live or motion died"),
            Wake::Tick => {
                systemd.tick();
                let shared = link.shared();
                let active = counts.last_usable.is_some_and(|t| t.elapsed() < Duration::from_secs(1));
                shared.active.store(active, Ordering::Relaxed);
                if last_health.elapsed() >= health_every {
                    last_health = Instant::now();
                    let faults = shared.dropped.load(Ordering::Relaxed) + shared.write_errors.load(Ordering::Relaxed);
                    let h = health(&link_name, shared, &counts, health_seq, faults > reported_faults);
                    reported_faults = faults;
                    health_seq += 1;
                    health_out.publish(&h)?;
                }
            }
        }
        Ok(Flow::Continue)
    })?;
    let s = link.shared();
    tracing::info!(
        sent = s.sent.load(Ordering::Relaxed),
        odometry = s.odometry_sent.load(Ordering::Relaxed),
        dropped = s.dropped.load(Ordering::Relaxed),
        write_errors = s.write_errors.load(Ordering::Relaxed),
        received = s.frames_received.load(Ordering::Relaxed),
        autopilot_losses = s.autopilot_losses.load(Ordering::Relaxed),
        poses_refused = counts.refused,
        poses_missed = poses.gap_stats().missed,
        "kestrel-mavlink finished"
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pacer_keeps_the_mean_rate_from_a_faster_input() {
        let mut p = Pacer::new(30.0);
        // Poses every 4 ms for 10 s.
        let sent = (0..2500u64).filter(|i| p.due(1_000_000_000 + i * 4_000_000)).count();
        assert!((299..=301).contains(&sent), "{sent}");
        // After a gap the schedule starts again instead of bursting.
        let mut after_gap = 0;
        for i in 0..25u64 {
            after_gap += usize::from(p.due(100_000_000_000 + i * 4_000_000));
        }
        assert_eq!(after_gap, 3, "0, 33.3 and 66.7 ms into 100 ms");
    }

    #[test]
    fn time_usec_takes_the_autopilot_clock_once_synced_except_for_px4() {
        let shared = Shared::default();
        assert_eq!(time_usec(TimeBaseChoice::Auto, &shared, 5_000_000), (5_000, TimeBase::Companion));
        shared.synced.store(true, Ordering::Relaxed);
        shared.offset_ns.store(2_000_000_000, Ordering::Relaxed);
        assert_eq!(time_usec(TimeBaseChoice::Auto, &shared, 5_000_000), (2_005_000, TimeBase::Autopilot));
        assert_eq!(time_usec(TimeBaseChoice::Companion, &shared, 5_000_000), (5_000, TimeBase::Companion));
        shared
            .autopilot_kind
            .store(mavlink::dialects::ardupilotmega::MavAutopilot::MAV_AUTOPILOT_PX4 as u32, Ordering::Relaxed);
        assert_eq!(time_usec(TimeBaseChoice::Auto, &shared, 5_000_000), (5_000, TimeBase::Companion));
        assert_eq!(time_usec(TimeBaseChoice::Autopilot, &shared, 5_000_000), (2_005_000, TimeBase::Autopilot));
    }
}
