//! Position by double integration with drift removal at standstills (paper eq. 10–15, and
//! beyond it).
//!
//! Each sample's calibrated specific force is rotated into the world, gravity is removed
//! (eq. 10–12), and velocity and position are integrated (eq. 13–14). At a standstill the
//! velocity must be zero, so the constant `ν = v(t_stop) / (Σ Δt)` is removed from the whole
//! motion phase before it, retroactively (eq. 15: `Δt·k` with a constant `Δt`), and the
//! positions of the phase are integrated again. While still, velocity is held at zero, and
//! the still samples re-estimate the gyro bias and the accelerometer bias along gravity —
//! beyond the paper. A raw trajectory with none of this is kept beside the corrected one.
//!
//! Detectors decide late: a stop is known only after a window of quiet, motion after a
//! jolt. Both transitions therefore take the time at which they happened, and the samples
//! since then are re-integrated under the new state; [`Integrator::reorient_after`] also
//! gives them the orientations the filter finds when it runs over them again under that
//! state.
//!
//! Buffer: the samples since the last final one are held in a buffer preallocated for
//! `max_phase_samples`. Samples become final (ready to publish, never changed again) when a
//! correction covers them, when still samples are older than `still_final_after_s`, or when
//! the buffer is full: then the older half of a motion phase is given out uncorrected, and
//! the correction at the next stop is spread over the samples still held, which still brings
//! the velocity at the stop to zero.

use kestrel_config::{Invalid, Validate};
use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::projection::TimedPose;

/// Settings of the integrator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IntegratorConfig {
    /// Samples the buffer holds: the longest motion phase that is corrected whole.
    pub max_phase_samples: usize,
    /// Re-estimate the gyro bias from the still samples of each standstill.
    pub reestimate_gyro_bias: bool,
    /// Re-estimate the accelerometer bias along gravity from the still samples.
    pub reestimate_accel_bias: bool,
    /// Re-estimate biases only from standstills at least this long, s.
    pub bias_min_still_s: f64,
    /// Still samples this much older than the newest are final, s. Until then a start
    /// decided late can still be dated among them.
    pub still_final_after_s: f64,
    /// A step in IMU time longer than this (and than five typical sample intervals) is a
    /// gap, s: it is integrated as one typical interval, not at the last velocity for its
    /// whole length, and the pose is flagged degraded until the next standstill.
    pub max_gap_s: f64,
}

impl Default for IntegratorConfig {
    fn default() -> Self {
        Self {
            max_phase_samples: 400 * 120,
            reestimate_gyro_bias: true,
            reestimate_accel_bias: true,
            bias_min_still_s: 1.0,
            still_final_after_s: 2.0,
            max_gap_s: 0.05,
        }
    }
}

impl Validate for IntegratorConfig {
    /// The first key that is out of range, with the reason.
    fn validate(&self) -> Result<(), Invalid> {
        if !(16..=100_000_000).contains(&self.max_phase_samples) {
            return Err(Invalid::new("max_phase_samples", "must be between 16 and 100000000"));
        }
        if !(self.bias_min_still_s.is_finite() && self.bias_min_still_s >= 0.0) {
            return Err(Invalid::new("bias_min_still_s", "must be a non-negative number"));
        }
        if !(self.still_final_after_s.is_finite() && self.still_final_after_s >= 0.0) {
            return Err(Invalid::new("still_final_after_s", "must be a non-negative number"));
        }
        kestrel_config::positive(&[("max_gap_s", self.max_gap_s)])
    }
}

/// One integrated sample of the corrected trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectorySample {
    /// Time, ns.
    pub t_ns: u64,
    /// `seq` of the IMU sample.
    pub imu_seq: u64,
    /// Time since the previous sample, s.
    pub dt_s: f64,
    /// Orientation from the filter.
    pub world_from_body: UnitQuaternion<f64>,
    /// Eq. 12: calibrated specific force rotated to the world, minus gravity, m/s².
    pub accel_world_m_s2: Vector3<f64>,
    /// Calibrated specific force, body frame, m/s² (to date transitions, and to filter the
    /// sample again under a new state).
    pub accel_body_m_s2: Vector3<f64>,
    /// Calibrated angular rate, body frame, rad/s (for the bias at standstills).
    pub gyro_body_rad_s: Vector3<f64>,
    /// The magnetometer reading the filter was given, body frame, µT.
    pub mag_body_ut: Option<Vector3<f64>>,
    /// Velocity in the world, m/s.
    pub velocity_m_s: Vector3<f64>,
    /// Position in the world, m.
    pub position_m: Vector3<f64>,
    /// Held still (velocity zero by decision, not by integration).
    pub still: bool,
}

impl TimedPose for TrajectorySample {
    fn t_ns(&self) -> u64 {
        self.t_ns
    }
    fn world_from_body(&self) -> UnitQuaternion<f64> {
        self.world_from_body
    }
    fn position_m(&self) -> Vector3<f64> {
        self.position_m
    }
}

/// What a standstill's correction did to the motion phase before it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Correction {
    /// Time of the sample the phase started from, ns.
    pub phase_start_ns: u64,
    /// Time of the last sample of the phase (the stop), ns.
    pub stop_ns: u64,
    /// The velocity found at the stop and removed, m/s.
    pub velocity_removed_m_s: Vector3<f64>,
    /// `ν` of eq. 15, m/s².
    pub nu_m_s2: Vector3<f64>,
    /// `k` of eq. 15: samples in the phase.
    pub samples: usize,
}

/// What a standstill told about the biases.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StillEstimate {
    /// When the device started to move, ns.
    pub moved_ns: u64,
    /// Still samples used.
    pub samples: usize,
    /// Mean calibrated rate while still (the gyro bias), when the standstill was long
    /// enough and re-estimation is on.
    pub gyro_bias_rad_s: Option<Vector3<f64>>,
    /// Mean vertical world acceleration while still (the accelerometer bias along
    /// gravity), m/s², under the same conditions.
    pub accel_bias_up_m_s2: Option<f64>,
}

#[derive(Debug, Clone, Copy, Default)]
struct StillSums {
    gyro: Vector3<f64>,
    accel_up: f64,
    count: usize,
    duration_s: f64,
}

impl StillSums {
    fn add(&mut self, s: &TrajectorySample, sign: f64) {
        self.gyro += s.gyro_body_rad_s * sign;
        self.accel_up += s.accel_world_m_s2.z * sign;
        self.duration_s += s.dt_s * sign;
        if sign > 0.0 {
            self.count += 1;
        } else {
            self.count = self.count.saturating_sub(1);
        }
    }
}

/// The integrator with its phase buffer.
#[derive(Debug, Clone)]
pub struct Integrator {
    config: IntegratorConfig,
    gravity_m_s2: f64,
    buf: Vec<TrajectorySample>,
    /// Leading samples of `buf` already handed out (0 before the first release, else 1: the
    /// anchor that the next samples integrate from).
    released: usize,
    /// End (exclusive) of the final samples.
    ready_end: usize,
    /// Index of the sample the current motion phase integrates from, or where the current
    /// standstill began.
    anchor: usize,
    still: bool,
    sums: StillSums,
    accel_bias_up_m_s2: f64,
    raw_velocity_m_s: Vector3<f64>,
    raw_position_m: Vector3<f64>,
    dropped: u64,
}

impl Integrator {
    /// An integrator at rest at the origin, its buffer allocated.
    pub fn new(config: IntegratorConfig, gravity_m_s2: f64) -> Self {
        Self {
            buf: Vec::with_capacity(config.max_phase_samples),
            config,
            gravity_m_s2,
            released: 0,
            ready_end: 0,
            anchor: 0,
            still: false,
            sums: StillSums::default(),
            accel_bias_up_m_s2: 0.0,
            raw_velocity_m_s: Vector3::zeros(),
            raw_position_m: Vector3::zeros(),
            dropped: 0,
        }
    }

    /// Starts a fresh integrator from a state a previous one left (a restarted estimator):
    /// one sample at `t_ns` with that pose and velocity, already handed out, that the next
    /// sample integrates from. False (and nothing changed) when samples are already held.
    pub fn resume(
        &mut self,
        t_ns: u64,
        world_from_body: UnitQuaternion<f64>,
        position_m: Vector3<f64>,
        velocity_m_s: Vector3<f64>,
        accel_bias_up_m_s2: f64,
    ) -> bool {
        if !self.buf.is_empty() {
            return false;
        }
        self.buf.push(TrajectorySample {
            t_ns,
            imu_seq: 0,
            dt_s: 0.0,
            world_from_body,
            accel_world_m_s2: Vector3::zeros(),
            accel_body_m_s2: world_from_body.inverse() * Vector3::new(0.0, 0.0, self.gravity_m_s2),
            gyro_body_rad_s: Vector3::zeros(),
            mag_body_ut: None,
            velocity_m_s,
            position_m,
            still: false,
        });
        (self.released, self.ready_end, self.anchor) = (1, 1, 0);
        self.accel_bias_up_m_s2 = accel_bias_up_m_s2;
        (self.raw_position_m, self.raw_velocity_m_s) = (position_m, velocity_m_s);
        true
    }

    /// True while held still.
    pub fn is_still(&self) -> bool {
        self.still
    }

    /// The newest sample.
    pub fn latest(&self) -> Option<&TrajectorySample> {
        self.buf.last()
    }

    /// Every sample held, final or not (for interpolation).
    pub fn held(&self) -> &[TrajectorySample] {
        &self.buf
    }

    /// The final samples not yet handed out, oldest first.
    pub fn ready(&self) -> &[TrajectorySample] {
        &self.buf[self.released.min(self.ready_end)..self.ready_end]
    }

    /// The final samples still held, from the anchor on (for interpolation).
    pub fn final_held(&self) -> &[TrajectorySample] {
        &self.buf[..self.ready_end]
    }

    /// Hands out [`Integrator::ready`]: drops those samples but keeps the newest final one
    /// as the anchor. Allocation-free (moves the rest to the front).
    pub fn release(&mut self) {
        if self.ready_end == 0 {
            return;
        }
        let drop = self.ready_end - 1;
        if drop > 0 {
            self.buf.drain(..drop);
            self.anchor = self.anchor.saturating_sub(drop);
            self.ready_end -= drop;
        }
        self.released = self.ready_end;
    }

    /// Samples dropped without being handed out (the buffer filled while nobody released).
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Position and velocity of the raw trajectory (never corrected, never held), m, m/s.
    pub fn raw(&self) -> (Vector3<f64>, Vector3<f64>) {
        (self.raw_position_m, self.raw_velocity_m_s)
    }

    /// The accelerometer bias along gravity in use, m/s².
    pub fn accel_bias_up_m_s2(&self) -> f64 {
        self.accel_bias_up_m_s2
    }

    /// True when the next push needs room: make some final ([`Integrator::make_room`]) and
    /// release them first.
    pub fn is_full(&self) -> bool {
        self.buf.len() >= self.buf.capacity()
    }

    /// Makes samples final to free the buffer: all still samples, or the older half of a
    /// motion phase, which then goes out uncorrected.
    pub fn make_room(&mut self) {
        let len = self.buf.len();
        let end = if self.still { len } else { (len / 2).max(self.ready_end) };
        self.ready_end = self.ready_end.max(end);
        self.anchor = self.anchor.max(self.ready_end.saturating_sub(1));
    }

    /// Makes every sample final (end of data).
    pub fn finish(&mut self) {
        self.ready_end = self.buf.len();
        self.anchor = self.anchor.max(self.ready_end.saturating_sub(1));
    }

    /// Eq. 10–14 for one sample. `dt_s` is the time since the previous sample (0 for the
    /// first); the caller keeps time increasing. `mag_body_ut` is only kept, for filtering
    /// the sample again ([`Integrator::reorient_after`]).
    #[allow(clippy::too_many_arguments)]
    pub fn push(
        &mut self,
        t_ns: u64,
        imu_seq: u64,
        dt_s: f64,
        world_from_body: UnitQuaternion<f64>,
        accel_body_m_s2: &Vector3<f64>,
        gyro_body_rad_s: &Vector3<f64>,
        mag_body_ut: Option<Vector3<f64>>,
    ) -> &TrajectorySample {
        if self.is_full() {
            // The caller did not release: lose the oldest final samples rather than grow.
            self.make_room();
            let before = self.buf.len();
            self.release();
            self.dropped += (before - self.buf.len()) as u64;
            self.released = self.released.min(self.ready_end);
        }
        let accel_world_m_s2 = world_from_body * accel_body_m_s2 - Vector3::new(0.0, 0.0, self.gravity_m_s2);
        self.raw_velocity_m_s += accel_world_m_s2 * dt_s;
        self.raw_position_m += self.raw_velocity_m_s * dt_s;
        let mut s = TrajectorySample {
            t_ns,
            imu_seq,
            dt_s,
            world_from_body,
            accel_world_m_s2,
            accel_body_m_s2: *accel_body_m_s2,
            gyro_body_rad_s: *gyro_body_rad_s,
            mag_body_ut,
            velocity_m_s: Vector3::zeros(),
            position_m: Vector3::zeros(),
            still: self.still,
        };
        if let Some(prev) = self.buf.last() {
            self.step(&mut s, prev.velocity_m_s, prev.position_m);
        }
        if self.still {
            self.sums.add(&s, 1.0);
        }
        self.buf.push(s);
        if self.still {
            let horizon = t_ns.saturating_sub((self.config.still_final_after_s * 1e9) as u64);
            let end = self.buf.partition_point(|x| x.t_ns <= horizon);
            self.ready_end = self.ready_end.max(end.min(self.buf.len()));
        }
        &self.buf[self.buf.len() - 1]
    }

    fn step(&self, s: &mut TrajectorySample, v_prev: Vector3<f64>, p_prev: Vector3<f64>) {
        if s.still {
            s.velocity_m_s = Vector3::zeros();
            s.position_m = p_prev;
        } else {
            let a = s.accel_world_m_s2 - Vector3::new(0.0, 0.0, self.accel_bias_up_m_s2);
            s.velocity_m_s = v_prev + a * s.dt_s;
            s.position_m = p_prev + s.velocity_m_s * s.dt_s;
        }
    }

    /// The samples a transition may still change, oldest first: from the newest final one
    /// (the anchor the others integrate from) on. Transitions dated before its first sample
    /// take that sample's time.
    pub fn open(&self) -> &[TrajectorySample] {
        &self.buf[self.open_from()..]
    }

    /// The sample that [`Integrator::reorient_after`] with `t_ns` starts from: the last one
    /// at or before `t_ns`, but not before [`Integrator::open`].
    pub fn sample_at(&self, t_ns: u64) -> Option<&TrajectorySample> {
        (!self.buf.is_empty()).then(|| &self.buf[self.index_at(t_ns, self.open_from())])
    }

    fn open_from(&self) -> usize {
        self.anchor.max(self.ready_end.saturating_sub(1)).min(self.buf.len().saturating_sub(1))
    }

    /// Gives every sample after the last one at or before `t_ns` a new orientation,
    /// `orient(sample)`, called oldest first, and integrates them again (still samples stay
    /// still, their bias sums follow). Only samples that are not final change; the raw
    /// trajectory's state is moved to where the new orientations would have brought it, so
    /// it goes on from them (what it already gave out stays). Allocation-free.
    pub fn reorient_after(&mut self, t_ns: u64, mut orient: impl FnMut(&TrajectorySample) -> UnitQuaternion<f64>) {
        if self.buf.is_empty() {
            return;
        }
        let k = self.index_at(t_ns, self.open_from());
        let up = Vector3::new(0.0, 0.0, self.gravity_m_s2);
        // How the raw state would have moved: Σ Δa dt into velocity, and that running sum
        // times dt into position.
        let (mut dv_raw, mut dp_raw) = (Vector3::zeros(), Vector3::zeros());
        for j in k + 1..self.buf.len() {
            let old = self.buf[j];
            let q = orient(&old);
            let mut s = old;
            s.world_from_body = q;
            s.accel_world_m_s2 = q * s.accel_body_m_s2 - up;
            dv_raw += (s.accel_world_m_s2 - old.accel_world_m_s2) * s.dt_s;
            dp_raw += dv_raw * s.dt_s;
            let (v_prev, p_prev) = (self.buf[j - 1].velocity_m_s, self.buf[j - 1].position_m);
            self.step(&mut s, v_prev, p_prev);
            if s.still {
                self.sums.add(&old, -1.0);
                self.sums.add(&s, 1.0);
            }
            self.buf[j] = s;
        }
        self.raw_velocity_m_s += dv_raw;
        self.raw_position_m += dp_raw;
    }

    /// Index of the last held sample at or before `t_ns`, at least `min`.
    fn index_at(&self, t_ns: u64, min: usize) -> usize {
        let i = self.buf.partition_point(|s| s.t_ns <= t_ns);
        i.saturating_sub(1).max(min).min(self.buf.len().saturating_sub(1))
    }

    /// The device stopped at `stop_ns`: eq. 15 over the phase, velocity held from then on.
    /// `None` when already still or nothing is held.
    pub fn begin_standstill(&mut self, stop_ns: u64) -> Option<Correction> {
        if self.still || self.buf.is_empty() {
            return None;
        }
        let a = self.anchor;
        let k = self.index_at(stop_ns, a.max(self.ready_end.saturating_sub(1)));
        let v_stop = self.buf[k].velocity_m_s;
        let t_anchor = self.buf[a].t_ns;
        let span_s = (self.buf[k].t_ns - t_anchor) as f64 * 1e-9;
        let nu = if span_s > 0.0 { v_stop / span_s } else { Vector3::zeros() };
        for j in a + 1..=k {
            let p_prev = self.buf[j - 1].position_m;
            let elapsed_s = (self.buf[j].t_ns - t_anchor) as f64 * 1e-9;
            let s = &mut self.buf[j];
            s.velocity_m_s -= nu * elapsed_s;
            s.position_m = p_prev + s.velocity_m_s * s.dt_s;
        }
        self.still = true;
        self.sums = StillSums::default();
        let p_stop = self.buf[k].position_m;
        for j in k + 1..self.buf.len() {
            let s = &mut self.buf[j];
            s.still = true;
            s.velocity_m_s = Vector3::zeros();
            s.position_m = p_stop;
            let copy = *s;
            self.sums.add(&copy, 1.0);
        }
        self.anchor = k;
        self.ready_end = self.ready_end.max(k + 1);
        Some(Correction {
            phase_start_ns: t_anchor,
            stop_ns: self.buf[k].t_ns,
            velocity_removed_m_s: v_stop,
            nu_m_s2: nu,
            samples: k - a,
        })
    }

    /// The device started to move at `moved_ns`: the samples since then are integrated as
    /// motion, and the standstill's biases are returned (and the accelerometer's applied).
    /// `None` when not still.
    pub fn end_standstill(&mut self, moved_ns: u64) -> Option<StillEstimate> {
        if !self.still || self.buf.is_empty() {
            return None;
        }
        let k = self.index_at(moved_ns, self.anchor.max(self.ready_end.saturating_sub(1)));
        for j in k + 1..self.buf.len() {
            let s = self.buf[j];
            self.sums.add(&s, -1.0);
        }
        let sums = self.sums;
        let long_enough = sums.count > 0 && sums.duration_s >= self.config.bias_min_still_s;
        let n = sums.count.max(1) as f64;
        let gyro_bias = (long_enough && self.config.reestimate_gyro_bias).then(|| sums.gyro / n);
        let accel_bias = (long_enough && self.config.reestimate_accel_bias).then(|| sums.accel_up / n);
        if let Some(b) = accel_bias {
            self.accel_bias_up_m_s2 = b;
        }
        self.still = false;
        for j in k + 1..self.buf.len() {
            let (v_prev, p_prev) = (self.buf[j - 1].velocity_m_s, self.buf[j - 1].position_m);
            let mut s = self.buf[j];
            s.still = false;
            self.step(&mut s, v_prev, p_prev);
            self.buf[j] = s;
        }
        self.anchor = k;
        self.ready_end = self.ready_end.max(k + 1);
        Some(StillEstimate {
            moved_ns: self.buf[k].t_ns,
            samples: sums.count,
            gyro_bias_rad_s: gyro_bias,
            accel_bias_up_m_s2: accel_bias,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: f64 = 9.81;
    const DT_NS: u64 = 10_000_000;

    fn push_accel(i: &mut Integrator, k: u64, accel_world_rel: Vector3<f64>) {
        let a_body = accel_world_rel + Vector3::new(0.0, 0.0, G);
        let dt = if k == 0 { 0.0 } else { DT_NS as f64 * 1e-9 };
        i.push(k * DT_NS, k, dt, UnitQuaternion::identity(), &a_body, &Vector3::zeros(), None);
    }

    #[test]
    fn a_constant_accelerometer_bias_is_removed_at_the_stop() {
        // 1 s pushing forward then 1 s braking, with a bias of 0.05 m/s² along x all along:
        // the true path ends at rest 1 m ahead.
        let mut i = Integrator::new(IntegratorConfig::default(), G);
        let bias = Vector3::new(0.05, 0.0, 0.0);
        for k in 0..=200u64 {
            let a = if k == 0 {
                0.0
            } else if k <= 100 {
                1.0
            } else {
                -1.0
            };
            push_accel(&mut i, k, Vector3::new(a, 0.0, 0.0) + bias);
        }
        let before = i.latest().expect("held").velocity_m_s;
        assert!((before.x - 0.1).abs() < 1e-9, "drift 0.05 × 2 s: {before}");
        let c = i.begin_standstill(200 * DT_NS).expect("corrects");
        assert_eq!(c.samples, 200);
        assert!((c.nu_m_s2.x - 0.05).abs() < 1e-9, "{:?}", c.nu_m_s2);
        let last = i.ready().last().expect("final");
        assert!(last.velocity_m_s.norm() < 1e-12);
        assert!((last.position_m.x - 1.0).abs() < 0.02, "{}", last.position_m);
        let (raw_p, raw_v) = i.raw();
        assert!((raw_v.x - 0.1).abs() < 1e-9);
        assert!(raw_p.x > last.position_m.x + 0.05);
    }

    #[test]
    fn a_late_stop_holds_the_samples_since_the_stop_still() {
        let mut i = Integrator::new(IntegratorConfig::default(), G);
        for k in 0..=100u64 {
            push_accel(&mut i, k, Vector3::new(if k <= 50 { 0.2 } else { 0.0 }, 0.0, 0.0));
        }
        // Decided at sample 100 that the device stopped at sample 60.
        let c = i.begin_standstill(60 * DT_NS).expect("corrects");
        assert_eq!(c.samples, 60);
        let held = i.held();
        let p60 = held.iter().find(|s| s.t_ns == 60 * DT_NS).expect("held").position_m;
        for s in held.iter().filter(|s| s.t_ns > 60 * DT_NS) {
            assert!(s.still);
            assert_eq!(s.velocity_m_s, Vector3::zeros());
            assert_eq!(s.position_m, p60);
        }
        assert_eq!(i.ready().last().map(|s| s.t_ns), Some(60 * DT_NS));
    }

    #[test]
    fn a_late_start_reintegrates_the_samples_since_the_move() {
        let mut i = Integrator::new(IntegratorConfig { bias_min_still_s: 0.5, ..IntegratorConfig::default() }, G);
        push_accel(&mut i, 0, Vector3::zeros());
        i.begin_standstill(0);
        // Still for 1 s with an accelerometer reading 0.02 m/s² too much upwards, then it
        // accelerates at 1 m/s² from sample 100, noticed at sample 110.
        for k in 1..=110u64 {
            let a = if k > 100 { 1.0 } else { 0.0 };
            push_accel(&mut i, k, Vector3::new(a, 0.0, 0.02));
        }
        assert_eq!(i.latest().expect("held").velocity_m_s, Vector3::zeros());
        let e = i.end_standstill(100 * DT_NS).expect("was still");
        assert_eq!(e.samples, 100);
        assert!((e.accel_bias_up_m_s2.expect("long enough") - 0.02).abs() < 1e-9);
        assert!(e.gyro_bias_rad_s.expect("long enough").norm() < 1e-12);
        let v = i.latest().expect("held").velocity_m_s;
        assert!((v.x - 0.1).abs() < 1e-9, "10 samples at 1 m/s²: {v}");
        assert!(v.z.abs() < 1e-9, "the bias along gravity is removed: {v}");
    }

    #[test]
    fn reorienting_integrates_again_and_moves_the_raw_state_along() {
        // 1 s at 1 m/s² forward, first integrated with an orientation tilted by 5° (which
        // turns gravity into a horizontal acceleration), then given the true one.
        let tilt = UnitQuaternion::from_euler_angles(0.0, 5f64.to_radians(), 0.0);
        let mut i = Integrator::new(IntegratorConfig::default(), G);
        let mut truth = Integrator::new(IntegratorConfig::default(), G);
        for k in 0..=100u64 {
            let a_body = Vector3::new(if k == 0 { 0.0 } else { 1.0 }, 0.0, G);
            let dt = if k == 0 { 0.0 } else { DT_NS as f64 * 1e-9 };
            i.push(
                k * DT_NS,
                k,
                dt,
                if k <= 20 { UnitQuaternion::identity() } else { tilt },
                &a_body,
                &Vector3::zeros(),
                None,
            );
            truth.push(k * DT_NS, k, dt, UnitQuaternion::identity(), &a_body, &Vector3::zeros(), None);
        }
        let off = i.latest().expect("held").velocity_m_s;
        assert!((off - truth.latest().expect("held").velocity_m_s).norm() > 0.5, "{off}");
        let mut calls = 0;
        i.reorient_after(20 * DT_NS, |s| {
            calls += 1;
            assert!(s.t_ns > 20 * DT_NS);
            UnitQuaternion::identity()
        });
        assert_eq!(calls, 80);
        for (a, b) in i.held().iter().zip(truth.held()) {
            assert!((a.velocity_m_s - b.velocity_m_s).norm() < 1e-12 && (a.position_m - b.position_m).norm() < 1e-12);
        }
        let ((p, v), (tp, tv)) = (i.raw(), truth.raw());
        assert!((v - tv).norm() < 1e-12 && (p - tp).norm() < 1e-12, "{p} {v} vs {tp} {tv}");
    }

    #[test]
    fn still_samples_become_final_after_the_delay() {
        let mut i = Integrator::new(IntegratorConfig { still_final_after_s: 0.5, ..IntegratorConfig::default() }, G);
        push_accel(&mut i, 0, Vector3::zeros());
        i.begin_standstill(0);
        i.release();
        for k in 1..=100u64 {
            push_accel(&mut i, k, Vector3::zeros());
        }
        let ready = i.ready();
        assert_eq!(ready.last().map(|s| s.t_ns), Some(50 * DT_NS));
        i.release();
        assert_eq!(i.held().first().map(|s| s.t_ns), Some(50 * DT_NS));
        assert!(i.ready().is_empty());
    }

    #[test]
    fn a_full_buffer_gives_out_the_older_half_and_still_ends_at_zero_velocity() {
        let mut i = Integrator::new(IntegratorConfig { max_phase_samples: 64, ..IntegratorConfig::default() }, G);
        let mut out = Vec::new();
        for k in 0..=150u64 {
            if i.is_full() {
                i.make_room();
                out.extend_from_slice(i.ready());
                i.release();
            }
            push_accel(&mut i, k, Vector3::new(0.01, 0.0, 0.0));
        }
        i.begin_standstill(150 * DT_NS).expect("corrects");
        out.extend_from_slice(i.ready());
        i.release();
        assert_eq!(i.dropped(), 0);
        assert_eq!(out.len(), 151, "every sample once");
        assert!(out.windows(2).all(|w| w[1].t_ns == w[0].t_ns + DT_NS));
        assert!(out.last().expect("some").velocity_m_s.norm() < 1e-12);
    }
}
