//! The one streaming estimator: calibration → Valenti filter → standstill detection →
//! drift-corrected integration → projection of the scans. The live daemon and the offline
//! `kestrel process` both drive this type, so their outputs are the same.
//!
//! - [`Estimator::push_imu`] for every IMU sample returns the live pose (corrected up to the
//!   last standstill, dead-reckoned since).
//! - [`Estimator::push_scan`] for every LiDAR revolution.
//! - Results that become final go to an [`EstimatorSink`]: standstill began/ended events,
//!   corrected trajectory segments (every sample exactly once, in order), and the scans of
//!   each corrected phase as world points.
//!
//! Transitions are decided after the fact (the LiDAR detector knows of a start about 0.3 s
//! later, of a stop a window later). When one is decided, the IMU dates it
//! ([`crate::standstill::timing`], modes `lidar` and `both`), and the held samples since
//! that time are filtered again with the new state's gains and integrated again
//! (`filter.refilter_transitions`): otherwise the accelerometer would have corrected the
//! orientation at full gain while a walk already accelerated, and the tilt it caused would
//! stay for the whole motion phase. That is a few hundred samples once per transition; the
//! filter then goes on from the state of the newest one. The live pose of a sample is
//! whatever the estimator knew when it came, so it can jump at a transition.
//!
//! Nothing on these paths allocates after [`Estimator::new`]: the phase buffer, the scan
//! buffer and the output scratch are preallocated (see [`EstimatorConfig`] for their sizes
//! and [`crate::integrator`] for what happens when a phase outlasts the buffer).

mod config;
pub mod input;
mod scan_matching;
mod scans;

use kestrel_config::{Invalid, Validate};
use kestrel_types::{
    ImuFlags, ImuSample, LidarScan, MotionEvent, MotionEventKind, MotionState, PointChunkHeader, Pose, RangeSample,
    WorldPoint,
};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};

pub use config::{ConfigError, Correction, EstimatorConfig, ScanBufferConfig};
pub use input::{DEFAULT_SCAN_QUEUE, Input, replay};
pub use scan_matching::MatchStats;

use crate::calibration::{Calibration, CalibrationModel};
use crate::eskf::EskfState;
use crate::filter::ValentiFilter;
use crate::integrator::{Integrator, TrajectorySample};
use crate::noise::NoiseModel;
use crate::scan_match::Match;
use crate::standstill::{StandstillDetector, StandstillMode, Transition, timing};
use scan_matching::ScanMatching;
use scans::ScanBuffer;

/// Corrected poses are handed to the sink in chunks of at most this many.
pub const POSE_CHUNK: usize = 1024;

/// Where the estimator's final results go. Every method has a default that takes the
/// output and does nothing with it.
///
/// A sink may fail (a publisher whose service went away). The estimator never leaves a
/// step half done because of it: every output of the step is still offered, its state
/// moves on, and the step returns the first failure, so the caller decides once what a
/// failed output means (the daemon stops; an offline run cannot fail).
pub trait EstimatorSink {
    /// Why an output could not be taken.
    type Error;
    /// A standstill began (with the correction it caused) or ended.
    fn motion(&mut self, _event: &MotionEvent) -> Result<(), Self::Error> {
        Ok(())
    }
    /// A run of consecutive final poses of the corrected trajectory.
    fn corrected(&mut self, _poses: &[Pose]) -> Result<(), Self::Error> {
        Ok(())
    }
    /// The world points of (part of) one scan, placed with the corrected trajectory.
    fn points(&mut self, _header: &PointChunkHeader, _points: &[WorldPoint]) -> Result<(), Self::Error> {
        Ok(())
    }
}

/// A sink that ignores everything.
impl EstimatorSink for () {
    type Error = std::convert::Infallible;
}

/// Offers the step's outputs to a sink and keeps the first failure: the rest are offered
/// all the same (another topic may still take them).
struct Offer<'a, S: EstimatorSink> {
    sink: &'a mut S,
    failed: Option<S::Error>,
}

impl<'a, S: EstimatorSink> Offer<'a, S> {
    fn new(sink: &'a mut S) -> Self {
        Self { sink, failed: None }
    }

    fn keep(&mut self, r: Result<(), S::Error>) {
        if let Err(e) = r {
            self.failed.get_or_insert(e);
        }
    }

    fn motion(&mut self, event: &MotionEvent) {
        let r = self.sink.motion(event);
        self.keep(r);
    }

    fn corrected(&mut self, poses: &[Pose]) {
        let r = self.sink.corrected(poses);
        self.keep(r);
    }

    fn points(&mut self, header: &PointChunkHeader, points: &[WorldPoint]) {
        let r = self.sink.points(header, points);
        self.keep(r);
    }

    fn done(self) -> Result<(), S::Error> {
        self.failed.map_or(Ok(()), Err)
    }
}

/// Why an IMU sample gave no live pose.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PushError<E> {
    /// The sample was refused: nothing changed.
    #[error(transparent)]
    Refused(EstimatorError),
    /// The sample went in, but the sink failed to take one of its outputs.
    #[error("the estimator's output failed")]
    Sink(#[source] E),
}

/// What the estimator refuses.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EstimatorError {
    /// The configuration is not usable.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A sample without gyro or accelerometer, or with a value that is not finite.
    #[error("IMU sample {seq}: gyro and accelerometer must be valid and finite")]
    BadSample {
        /// The sample's `seq`.
        seq: u64,
    },
    /// A stamp before the previous one.
    #[error("IMU sample {seq}: stamp {stamp_ns} ns is before the previous {previous_ns} ns")]
    TimeWentBack {
        /// The sample's `seq`.
        seq: u64,
        /// Its stamp.
        stamp_ns: u64,
        /// The previous stamp.
        previous_ns: u64,
    },
}

/// Counters for health reporting.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct EstimatorStats {
    /// IMU samples integrated.
    pub imu_samples: u64,
    /// IMU samples ignored because they repeated the previous stamp.
    pub duplicate_stamps: u64,
    /// Scans received.
    pub scans: u64,
    /// Rangefinder samples received (used by the scan-matching correction only).
    pub ranges: u64,
    /// Standstills detected.
    pub standstills: u64,
    /// Scans dropped because the scan buffer was full.
    pub dropped_scans: u64,
    /// Points that had no trajectory at their time.
    pub dropped_points: u64,
    /// Trajectory samples lost because the phase buffer overflowed unreleased.
    pub dropped_samples: u64,
    /// Gaps in the IMU's time (`integrator.max_gap_s`), each integrated as one interval.
    pub imu_gaps: u64,
    /// The longest of them, ns.
    pub longest_imu_gap_ns: u64,
    /// Went on from a [`Checkpoint`].
    pub resumed: bool,
}

/// The state a restarted estimator resumes from: what the one before it knew after its
/// last sample. Small and plain (the daemon writes it to a file every few milliseconds).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Checkpoint {
    /// Stamp of the last sample, `CLOCK_MONOTONIC` ns.
    pub stamp_ns: u64,
    /// Orientation then (Hamilton w, x, y, z).
    pub world_from_body: [f64; 4],
    /// Position then, m.
    pub position_m: [f64; 3],
    /// Velocity then, m/s.
    pub velocity_m_s: [f64; 3],
    /// The gyro bias being removed, rad/s.
    pub gyro_bias_rad_s: [f64; 3],
    /// The accelerometer bias along gravity in use, m/s².
    pub accel_bias_up_m_s2: f64,
    /// The accelerometer bias of the scan-matching correction's Kalman filter, body frame,
    /// m/s² (zero with the standstill correction; absent from older checkpoints).
    #[serde(default)]
    pub accel_bias_m_s2: [f64; 3],
    /// The typical IMU sample interval, s.
    pub interval_s: f64,
    /// Corrections applied so far.
    pub correction_epoch: u32,
}

impl Checkpoint {
    /// True when every number is finite and the quaternion is a rotation.
    pub fn is_sane(&self) -> bool {
        let q = self.world_from_body;
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        let numbers = q
            .iter()
            .chain(&self.position_m)
            .chain(&self.velocity_m_s)
            .chain(&self.gyro_bias_rad_s)
            .chain(&self.accel_bias_m_s2);
        numbers.chain([&self.accel_bias_up_m_s2, &self.interval_s]).all(|v| v.is_finite())
            && (norm - 1.0).abs() < 1e-6
            && self.interval_s > 0.0
    }
}

/// The streaming estimator. See the module documentation.
#[derive(Debug)]
pub struct Estimator {
    config: EstimatorConfig,
    calibration: CalibrationModel,
    noise: Option<NoiseModel>,
    body_from_lidar: Isometry3<f64>,
    filter: ValentiFilter,
    detector: StandstillDetector,
    integrator: Integrator,
    scans: ScanBuffer,
    /// The scan-matching correction's filter and matcher (`correction = "scan-matching"`);
    /// the integrator is then unused.
    matching: Option<ScanMatching>,
    last_stamp_ns: Option<u64>,
    live: Pose,
    raw: Pose,
    pose_seq: u64,
    event_seq: u64,
    chunk_seq: u64,
    epoch: u32,
    seen_standstill: bool,
    /// The typical IMU sample interval (a slow running mean of the steps that are not gaps), s.
    interval_s: Option<f64>,
    /// A gap in the IMU's time since the last standstill.
    degraded: bool,
    pose_scratch: Vec<Pose>,
    stats: EstimatorStats,
}

fn wxyz(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}

impl Estimator {
    /// Validates the configuration and allocates every buffer.
    pub fn new(config: EstimatorConfig, calibration: &Calibration) -> Result<Self, EstimatorError> {
        config.validate().map_err(ConfigError::from)?;
        let body_from_lidar = config.projection.body_from_lidar().ok_or_else(|| {
            ConfigError::from(Invalid::new("projection.body_from_lidar_wxyz", "must be a finite, non-zero quaternion"))
        })?;
        Ok(Self {
            calibration: calibration.model(),
            noise: calibration.noise.clone(),
            body_from_lidar,
            filter: ValentiFilter::new(config.filter.clone()),
            detector: StandstillDetector::new(
                &config.standstill,
                config.gravity_m_s2,
                calibration.noise.as_ref().and_then(NoiseModel::white_densities),
            ),
            integrator: Integrator::new(config.integrator.clone(), config.gravity_m_s2),
            scans: ScanBuffer::new(&config.scans, &config.projection),
            matching: (config.correction == Correction::ScanMatching).then(|| {
                ScanMatching::new(
                    &config.eskf,
                    &config.scan_match,
                    &config.projection,
                    &config.floor,
                    &config.range,
                    config.gravity_m_s2,
                    calibration.noise.as_ref().and_then(NoiseModel::white_densities),
                )
            }),
            last_stamp_ns: None,
            live: Pose::INITIAL,
            raw: Pose::INITIAL,
            pose_seq: 0,
            event_seq: 0,
            chunk_seq: 0,
            epoch: 0,
            seen_standstill: false,
            interval_s: None,
            degraded: false,
            pose_scratch: Vec::with_capacity(POSE_CHUNK),
            stats: EstimatorStats::default(),
            config,
        })
    }

    /// The configuration in use.
    pub fn config(&self) -> &EstimatorConfig {
        &self.config
    }

    /// The IMU's noise model from the calibration (`[noise]`, from `kestrel calibrate
    /// --noise`), if it has one: the white-noise densities, bias instabilities and random
    /// walks an uncertainty of the pose is to be propagated from. The estimator reports no
    /// uncertainty yet; this is where that computation (and the autopilot link) takes them.
    pub fn noise_model(&self) -> Option<&NoiseModel> {
        self.noise.as_ref()
    }

    /// The state to resume from after a restart, once there is one worth resuming: after
    /// the first standstill (before it the position means nothing yet). With scan matching,
    /// the Kalman filter's state and biases.
    pub fn checkpoint(&self) -> Option<Checkpoint> {
        let (stamp_ns, interval_s) = (self.last_stamp_ns?, self.interval_s?);
        let (latest, gyro_bias, accel_bias, accel_bias_up) = match &self.matching {
            Some(m) => {
                let latest = m.latest()?;
                let bias = m.accel_bias_m_s2();
                // Its component along gravity, as the standstill correction keeps it.
                let up_in_body = latest.world_from_body.inverse() * Vector3::z();
                (latest, m.gyro_bias_rad_s(), bias, bias.dot(&up_in_body))
            }
            None => (
                *self.integrator.latest()?,
                self.filter.gyro_bias_rad_s(),
                Vector3::zeros(),
                self.integrator.accel_bias_up_m_s2(),
            ),
        };
        self.seen_standstill.then(|| Checkpoint {
            stamp_ns,
            world_from_body: wxyz(&latest.world_from_body),
            position_m: latest.position_m.into(),
            velocity_m_s: latest.velocity_m_s.into(),
            gyro_bias_rad_s: gyro_bias.into(),
            accel_bias_up_m_s2: accel_bias_up,
            accel_bias_m_s2: accel_bias.into(),
            interval_s,
            correction_epoch: self.epoch,
        })
    }

    /// Goes on from `checkpoint` instead of from rest at the origin: a fresh estimator (no
    /// sample yet) takes its orientation, position, velocity and biases. The IMU's silence
    /// while no estimator ran is a gap like any other (integrated as one interval), so the
    /// poses say `degraded` until the next standstill. False when samples were already
    /// pushed or the checkpoint is not sane (then nothing changes).
    pub fn resume(&mut self, checkpoint: &Checkpoint) -> bool {
        if self.last_stamp_ns.is_some() || !checkpoint.is_sane() {
            return false;
        }
        let [w, x, y, z] = checkpoint.world_from_body;
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
        let (p, v) = (Vector3::from(checkpoint.position_m), Vector3::from(checkpoint.velocity_m_s));
        let resumed = match self.matching.as_mut() {
            // The submap starts over with the next scan, at the resumed pose.
            Some(m) => m.resume(&EskfState {
                world_from_body: q,
                position_m: p,
                velocity_m_s: v,
                accel_bias_m_s2: Vector3::from(checkpoint.accel_bias_m_s2),
                gyro_bias_rad_s: Vector3::from(checkpoint.gyro_bias_rad_s),
            }),
            None => self.integrator.resume(checkpoint.stamp_ns, q, p, v, checkpoint.accel_bias_up_m_s2),
        };
        if !resumed {
            return false;
        }
        self.filter.restore(&q, &Vector3::zeros());
        self.filter.set_gyro_bias_rad_s(Vector3::from(checkpoint.gyro_bias_rad_s));
        self.last_stamp_ns = Some(checkpoint.stamp_ns);
        self.interval_s = Some(checkpoint.interval_s);
        self.seen_standstill = true;
        self.degraded = true;
        self.epoch = checkpoint.correction_epoch;
        self.stats.resumed = true;
        true
    }

    /// The latest live pose.
    pub fn live_pose(&self) -> &Pose {
        &self.live
    }

    /// The latest pose of the raw trajectory (no standstill correction, no zero-velocity
    /// hold, no re-estimated accelerometer bias); same orientation as the live pose.
    pub fn raw_pose(&self) -> &Pose {
        &self.raw
    }

    /// Counters.
    pub fn stats(&self) -> EstimatorStats {
        EstimatorStats {
            dropped_scans: self.scans.dropped_scans(),
            dropped_points: self.scans.dropped_points(),
            dropped_samples: self.integrator.dropped(),
            ..self.stats
        }
    }

    /// The gyro bias the filter removes now, rad/s (the Kalman filter's, with scan matching).
    pub fn gyro_bias_rad_s(&self) -> Vector3<f64> {
        match &self.matching {
            Some(m) => m.gyro_bias_rad_s(),
            None => self.filter.gyro_bias_rad_s(),
        }
    }

    /// The counters of the scan-matching correction, when it is the one in use.
    pub fn match_stats(&self) -> Option<MatchStats> {
        self.matching.as_ref().map(ScanMatching::stats)
    }

    /// The latest scan's match (scan-matching correction), fused or not.
    pub fn last_match(&self) -> Option<&Match> {
        self.matching.as_ref().and_then(ScanMatching::last_match)
    }

    fn motion_state(&self) -> MotionState {
        if let Some(m) = &self.matching {
            return if !self.seen_standstill && m.stats().fused == 0 {
                MotionState::Initialising
            } else if self.detector.is_still() {
                MotionState::Standstill
            } else if self.degraded {
                MotionState::Degraded
            } else {
                MotionState::Moving
            };
        }
        if !self.seen_standstill {
            MotionState::Initialising
        } else if self.integrator.is_still() {
            MotionState::Standstill
        } else if self.degraded {
            MotionState::Degraded
        } else {
            MotionState::Moving
        }
    }

    /// One IMU sample: returns the live pose for it. A sample with the same stamp as the
    /// previous one is ignored (the previous live pose is returned). Allocation-free.
    pub fn push_imu<S: EstimatorSink>(
        &mut self,
        sample: &ImuSample,
        sink: &mut S,
    ) -> Result<Pose, PushError<S::Error>> {
        self.check(sample).map_err(PushError::Refused)?;
        let mut offer = Offer::new(sink);
        let pose = self.update(sample, &mut offer);
        offer.done().map_err(PushError::Sink)?;
        Ok(pose)
    }

    /// Refuses a sample the estimator cannot use, before anything changes.
    fn check(&self, sample: &ImuSample) -> Result<(), EstimatorError> {
        let finite = sample.gyro_rad_s.iter().chain(&sample.accel_m_s2).all(|v| v.is_finite());
        if !finite || !sample.has(ImuFlags::GYRO_VALID | ImuFlags::ACCEL_VALID) {
            return Err(EstimatorError::BadSample { seq: sample.seq });
        }
        match self.last_stamp_ns {
            Some(prev) if sample.stamp_ns < prev => {
                Err(EstimatorError::TimeWentBack { seq: sample.seq, stamp_ns: sample.stamp_ns, previous_ns: prev })
            }
            _ => Ok(()),
        }
    }

    /// The time step to integrate a sample `step_ns` after the previous one over, s. A gap
    /// (longer than `integrator.max_gap_s` and five typical intervals: an unplugged or
    /// restarted IMU) counts as one typical interval: what the device did in it is unknown,
    /// and integrating the last velocity and acceleration over it moved a killed IMU
    /// daemon's 0.52 s hole into a 0.45 m jump in one step. It is counted and flags the
    /// pose degraded until the next standstill.
    fn step_s(&mut self, step_ns: u64) -> f64 {
        /// Weight of one step in the running mean of the interval.
        const RATE: f64 = 0.01;
        /// A gap is longer than this many typical intervals too (a 2 Hz telemetry IMU's
        /// every step is longer than 50 ms).
        const GAP_INTERVALS: f64 = 5.0;
        let dt_s = step_ns as f64 * 1e-9;
        let typical = *self.interval_s.get_or_insert(dt_s);
        if dt_s > self.config.integrator.max_gap_s.max(GAP_INTERVALS * typical) {
            self.stats.imu_gaps += 1;
            self.stats.longest_imu_gap_ns = self.stats.longest_imu_gap_ns.max(step_ns);
            self.degraded |= self.seen_standstill;
            self.detector.imu_gap();
            return typical;
        }
        self.interval_s = Some(typical + RATE * (dt_s - typical));
        dt_s
    }

    /// A checked sample through the filter, the detector and the integrator.
    fn update<S: EstimatorSink>(&mut self, sample: &ImuSample, sink: &mut Offer<'_, S>) -> Pose {
        let t_ns = sample.stamp_ns;
        let dt_s = match self.last_stamp_ns {
            Some(prev) if t_ns == prev => {
                self.stats.duplicate_stamps += 1;
                return self.live;
            }
            Some(prev) => self.step_s(t_ns - prev),
            None => 0.0,
        };
        self.last_stamp_ns = Some(t_ns);
        self.stats.imu_samples += 1;

        let accel = self.calibration.accel(&Vector3::from(sample.accel_m_s2));
        let gyro = self.calibration.gyro(&Vector3::from(sample.gyro_rad_s));
        let mag = sample
            .has(ImuFlags::MAG_VALID)
            .then(|| Vector3::from(sample.mag_ut))
            .filter(|m| m.iter().all(|v| v.is_finite()));
        // Until the first standstill nothing says the accelerometer is unreliable: correct
        // with it as the ROS filter would.
        self.filter.set_moving(self.seen_standstill && !self.detector.is_still());
        let world_from_body = self.filter.update(&gyro, &accel, mag.as_ref(), dt_s);
        let unbiased = gyro - self.filter.gyro_bias_rad_s();
        let transition = self.detector.push_imu(t_ns, &accel, &unbiased);
        if self.matching.is_some() {
            return self.update_matching(sample, dt_s, world_from_body, (accel, gyro, mag), transition, sink);
        }

        if self.integrator.is_full() {
            self.integrator.make_room();
            self.emit_ready(sink);
        }
        let s = *self.integrator.push(t_ns, sample.seq, dt_s, world_from_body, &accel, &gyro, mag);
        // In `lidar` mode an IMU sample changes the decision only through the IMU's veto
        // (vertical motion the scans cannot see).
        if let Some(tr) = transition {
            self.apply(tr, t_ns, sink);
        }
        if self.integrator.ready().len() >= POSE_CHUNK {
            self.emit_ready(sink);
        }

        self.pose_seq += 1;
        // A transition may have filtered this sample again.
        let latest = self.integrator.latest().copied().unwrap_or(s);
        self.live = self.pose_of(t_ns, sample.seq, &latest);
        let (raw_p, raw_v) = self.integrator.raw();
        self.raw = Pose {
            position_m: raw_p.into(),
            velocity_m_s: raw_v.into(),
            motion_state: MotionState::Moving as u32,
            correction_epoch: 0,
            ..self.live
        };
        self.live
    }

    /// The live pose of the newest state, numbered as the next `pose/live` sample.
    fn pose_of(&self, t_ns: u64, imu_seq: u64, state: &TrajectorySample) -> Pose {
        Pose {
            stamp_ns: t_ns,
            seq: self.pose_seq,
            imu_seq,
            world_from_body: wxyz(&state.world_from_body),
            position_m: state.position_m.into(),
            velocity_m_s: state.velocity_m_s.into(),
            source_stamp_ns: 0,
            motion_state: self.motion_state() as u32,
            correction_epoch: self.epoch,
        }
    }

    /// One LiDAR revolution: held for projection, and fed to the LiDAR detector (which in
    /// `lidar` and `both` mode may begin or end a standstill). Allocation-free.
    pub fn push_scan<S: EstimatorSink>(&mut self, scan: &LidarScan, sink: &mut S) -> Result<(), S::Error> {
        let mut offer = Offer::new(sink);
        let sink = &mut offer;
        self.stats.scans += 1;
        self.scans.push(scan);
        let transition = self.detector.push_scan(scan);
        if self.matching.is_some() {
            if let Some(tr) =
                transition.filter(|_| matches!(self.detector.mode(), StandstillMode::Lidar | StandstillMode::Both))
            {
                self.motion_matching(tr, scan.stamp_ns + scan.duration_ns, sink);
            }
            if let Some(m) = self.matching.as_mut() {
                m.push_scan(scan, &self.body_from_lidar);
            }
            self.emit_matching(sink);
            return offer.done();
        }
        if let Some(tr) =
            transition.filter(|_| matches!(self.detector.mode(), StandstillMode::Lidar | StandstillMode::Both))
        {
            self.apply(tr, scan.stamp_ns + scan.duration_ns, sink);
        }
        offer.done()
    }

    /// One downward rangefinder distance: a height measurement of the scan-matching
    /// correction's filter (see [`rangefinder`](crate::rangefinder)); counted and left
    /// aside by the standstill correction, whose height is the paper's retroactive one.
    /// Allocation-free.
    pub fn push_range(&mut self, sample: &RangeSample) {
        self.stats.ranges += 1;
        if let Some(m) = self.matching.as_mut() {
            m.push_range(sample);
        }
    }

    /// End of data: everything held becomes final (the last motion phase uncorrected) and
    /// goes to the sink.
    pub fn finish<S: EstimatorSink>(&mut self, sink: &mut S) -> Result<(), S::Error> {
        let mut offer = Offer::new(sink);
        if self.matching.is_some() {
            self.emit_matching(&mut offer);
            return offer.done();
        }
        self.integrator.finish();
        self.emit_ready(&mut offer);
        offer.done()
    }

    fn apply<S: EstimatorSink>(&mut self, transition: Transition, decided_ns: u64, sink: &mut Offer<'_, S>) {
        let source = self.detector.mode().source() as u32;
        match transition {
            Transition::Began { at_ns } => {
                let at_ns = if self.refines() {
                    timing::refine_stop(self.integrator.open(), at_ns, &self.config.standstill.timing)
                } else {
                    at_ns
                };
                let Some(c) = self.integrator.begin_standstill(at_ns) else { return };
                if self.config.filter.refilter_transitions {
                    self.refilter_after(c.stop_ns, false);
                }
                self.epoch += 1;
                self.seen_standstill = true;
                self.degraded = false;
                self.stats.standstills += 1;
                self.event_seq += 1;
                sink.motion(&MotionEvent {
                    stamp_ns: decided_ns,
                    seq: self.event_seq,
                    event_time_ns: c.stop_ns,
                    phase_start_ns: c.phase_start_ns,
                    velocity_removed_m_s: c.velocity_removed_m_s.into(),
                    kind: MotionEventKind::StandstillBegan as u32,
                    source,
                    correction_epoch: self.epoch,
                    phase_samples: c.samples.min(u32::MAX as usize) as u32,
                    reserved: 0,
                });
            }
            Transition::Ended { at_ns } => {
                let at_ns = if self.refines() {
                    timing::refine_start(self.integrator.open(), at_ns, &self.config.standstill.timing)
                } else {
                    at_ns
                };
                let Some(e) = self.integrator.end_standstill(at_ns) else { return };
                if let Some(b) = e.gyro_bias_rad_s {
                    self.filter.set_gyro_bias_rad_s(b);
                }
                if self.config.filter.refilter_transitions {
                    self.refilter_after(e.moved_ns, true);
                }
                self.event_seq += 1;
                sink.motion(&MotionEvent {
                    stamp_ns: decided_ns,
                    seq: self.event_seq,
                    event_time_ns: e.moved_ns,
                    phase_start_ns: 0,
                    velocity_removed_m_s: [0.0; 3],
                    kind: MotionEventKind::StandstillEnded as u32,
                    source,
                    correction_epoch: self.epoch,
                    phase_samples: 0,
                    reserved: 0,
                });
            }
        }
        self.emit_ready(sink);
    }

    /// Whether the IMU dates the transitions: only those the LiDAR takes part in. The IMU
    /// detector's own times are the IMU's already, at the thresholds it was given (a foot
    /// in stance rolls on the ground, which a test against the stance's own noise calls
    /// motion).
    fn refines(&self) -> bool {
        self.config.standstill.timing.refine
            && matches!(self.detector.mode(), StandstillMode::Lidar | StandstillMode::Both)
    }

    /// Filters the held samples after the one at `t_ns` again, from that sample's state, as
    /// `moving` (or still), and integrates them again. The filter ends in the state of the
    /// newest sample, as if it had known all along. A few hundred samples once per
    /// transition; allocation-free.
    fn refilter_after(&mut self, t_ns: u64, moving: bool) {
        let Some(from) = self.integrator.sample_at(t_ns).copied() else { return };
        self.filter.restore(&from.world_from_body, &from.gyro_body_rad_s);
        self.filter.set_moving(moving);
        let filter = &mut self.filter;
        self.integrator.reorient_after(t_ns, |s| {
            filter.update(&s.gyro_body_rad_s, &s.accel_body_m_s2, s.mag_body_ut.as_ref(), s.dt_s)
        });
    }

    /// Hands the final samples to the sink, then the scan points up to their end.
    fn emit_ready<S: EstimatorSink>(&mut self, sink: &mut Offer<'_, S>) {
        let ready = self.integrator.ready();
        if ready.is_empty() {
            return;
        }
        for chunk in ready.chunks(POSE_CHUNK) {
            self.pose_scratch.clear();
            for s in chunk {
                self.pose_seq += 1;
                self.pose_scratch.push(corrected_pose(s, self.pose_seq, self.epoch));
            }
            sink.corrected(&self.pose_scratch);
        }
        // The final samples, with the anchor before them, place the points.
        let trajectory = self.integrator.final_held();
        self.scans.project_until(trajectory, &self.body_from_lidar, self.epoch, &mut self.chunk_seq, |h, p| {
            sink.points(h, p)
        });
        self.integrator.release();
    }
}

/// The scan-matching correction's steps (see [`scan_matching`]).
impl Estimator {
    /// A checked, filtered sample through the Kalman filter.
    fn update_matching<S: EstimatorSink>(
        &mut self,
        sample: &ImuSample,
        dt_s: f64,
        valenti: UnitQuaternion<f64>,
        (accel, gyro, mag): (Vector3<f64>, Vector3<f64>, Option<Vector3<f64>>),
        transition: Option<Transition>,
        sink: &mut Offer<'_, S>,
    ) -> Pose {
        let t_ns = sample.stamp_ns;
        if let Some(tr) = transition {
            self.motion_matching(tr, t_ns, sink);
        }
        if self.matching.as_ref().is_some_and(ScanMatching::is_full) {
            self.emit_matching(sink);
        }
        // The zero-velocity update needs the IMU's agreement: the LiDAR decides a start
        // revolutions late, and holding the first steps of a walk at zero velocity would
        // teach the filter the walk's acceleration as accelerometer bias.
        let still = self.detector.is_still() && self.detector.imu_is_still();
        let Some(m) = self.matching.as_mut() else { return self.live };
        let s = m.push_imu(t_ns, sample.seq, dt_s, valenti, &accel, &gyro, mag, still);
        if m.pending().len() >= POSE_CHUNK {
            self.emit_matching(sink);
        }
        self.pose_seq += 1;
        self.live = self.pose_of(t_ns, sample.seq, &s);
        // No standstill correction to leave out: the raw pose is the filtered one.
        self.raw = self.live;
        self.live
    }

    /// A standstill began or ended: the event (the zero-velocity update follows from the
    /// detector's state, sample by sample).
    fn motion_matching<S: EstimatorSink>(&mut self, transition: Transition, decided_ns: u64, sink: &mut Offer<'_, S>) {
        let velocity =
            self.matching.as_ref().and_then(ScanMatching::latest).map_or(Vector3::zeros(), |s| s.velocity_m_s);
        let (kind, at_ns, removed) = match transition {
            Transition::Began { at_ns } => {
                self.epoch += 1;
                self.seen_standstill = true;
                self.degraded = false;
                self.stats.standstills += 1;
                (MotionEventKind::StandstillBegan, at_ns, velocity)
            }
            Transition::Ended { at_ns } => (MotionEventKind::StandstillEnded, at_ns, Vector3::zeros()),
        };
        self.event_seq += 1;
        sink.motion(&MotionEvent {
            stamp_ns: decided_ns,
            seq: self.event_seq,
            event_time_ns: at_ns,
            phase_start_ns: 0,
            velocity_removed_m_s: removed.into(),
            kind: kind as u32,
            source: self.detector.mode().source() as u32,
            correction_epoch: self.epoch,
            phase_samples: 0,
            reserved: 0,
        });
    }

    /// Hands the filtered samples not yet given out to the sink, then the scan points the
    /// trajectory covers; forgets the oldest samples.
    fn emit_matching<S: EstimatorSink>(&mut self, sink: &mut Offer<'_, S>) {
        let Some(m) = self.matching.as_mut() else { return };
        for chunk in m.pending().chunks(POSE_CHUNK) {
            self.pose_scratch.clear();
            for s in chunk {
                self.pose_seq += 1;
                self.pose_scratch.push(corrected_pose(s, self.pose_seq, self.epoch));
            }
            sink.corrected(&self.pose_scratch);
        }
        m.mark_emitted();
        self.scans.project_until(m.history(), &self.body_from_lidar, self.epoch, &mut self.chunk_seq, |h, p| {
            sink.points(h, p)
        });
        m.trim();
    }
}

fn corrected_pose(s: &TrajectorySample, seq: u64, epoch: u32) -> Pose {
    Pose {
        stamp_ns: s.t_ns,
        seq,
        imu_seq: s.imu_seq,
        world_from_body: wxyz(&s.world_from_body),
        position_m: s.position_m.into(),
        velocity_m_s: s.velocity_m_s.into(),
        source_stamp_ns: 0,
        motion_state: if s.still { MotionState::Standstill } else { MotionState::Moving } as u32,
        correction_epoch: epoch,
    }
}
