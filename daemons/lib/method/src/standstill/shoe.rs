//! The stance hypothesis optimal detector (SHOE, Skog et al. 2010, "Zero-velocity detection —
//! an algorithm evaluation"), as OpenShoe and PyShoe use it on foot-mounted IMUs, with a
//! threshold that follows the data instead of one tuned walk.
//!
//! The test statistic over the last `W` samples (a few, `window_s`) is the likelihood ratio
//! of "at rest" against "moving", each sample's specific force compared with gravity along the
//! window's mean direction and its rate with zero, each scaled by the sensor's noise:
//!
//! ```text
//! T = 1/(2W) Σ_k ( |a_k − g·ā/|ā||² / (3σ_a²) + |ω_k|² / (3σ_ω²) )
//! ```
//!
//! so that `T ≈ 1` for a device at rest whose noise is `σ_a`, `σ_ω` per axis.
//!
//! **Noise.** `σ_a` and `σ_ω` are the configured values when given, else those the calibration's
//! `[noise]` white-noise densities imply at the sample rate (`N/√dt`), else they are measured on the first `noise_window_s` of the data
//! when the device is at rest then (the absolute limits below hold over the whole stretch),
//! else typical MEMS figures. Measured values are clamped to plausible MEMS ranges, so a
//! start in motion cannot make every later sample "still".
//!
//! **Threshold.** A foot at stance is not at rest to the sensor's noise: its residual rates
//! at a walk are tens of times the noise, at a run a hundred times and more, so one fixed
//! threshold either misses the stances of a run or lets a walk's heel-strikes through. The
//! stance's own level is, however, the lowest the statistic reaches in each stride, and it
//! varies slowly with the gait. So a sample is still while
//! - `T < max(floor, relative · m)`, with `m` the lowest `T` of the last `history_s` (about
//!   two strides): at rest the noise floor decides (`floor` in units of the noise, a χ²-like
//!   margin), in a gait the stance level of the last strides does. A gait is a swing (a
//!   window turning at `swing_rad_s` or more) in the last `history_s`, not counting the time
//!   within the limits (a walker who stops is still on foot); without one only the floor
//!   counts, so a body-mounted IMU walking smoothly (a backpack, a vehicle) is not
//!   taken as standing at its quietest moments; and
//! - the window's RMS rate stays below `gyro_rms_rad_s`, the RMS deviation of the specific
//!   force from gravity below `accel_dev_m_s2`, and `| |ā| − g |` below the gravity tolerance:
//!   absolute limits no stance exceeds, so a slow phase of continuous motion is not a stance.
//!
//! Per sample the window is summed once (`W` ≤ 64) and the history's minimum kept as the
//! minima of `HISTORY_BLOCKS` blocks, so the cost is constant and nothing is allocated.

use kestrel_config::{Invalid, Validate, positive};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Most samples a SHOE window holds (`window_s` at the sample rate is capped to this).
pub const MAX_WINDOW: usize = 64;

/// Blocks the history's minimum is kept in.
const HISTORY_BLOCKS: usize = 8;

/// Typical accelerometer noise of a MEMS IMU per sample, m/s² (used when nothing better is
/// known).
pub const TYPICAL_ACCEL_NOISE_M_S2: f64 = 0.03;
/// Typical gyro noise of a MEMS IMU per sample, rad/s.
pub const TYPICAL_GYRO_NOISE_RAD_S: f64 = 0.005;
/// Plausible range of a measured accelerometer noise, m/s².
const ACCEL_NOISE_RANGE: (f64, f64) = (0.003, 0.3);
/// Plausible range of a measured gyro noise, rad/s.
const GYRO_NOISE_RANGE: (f64, f64) = (0.0005, 0.05);

/// Settings of the SHOE test (`[estimator.standstill.imu.shoe]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ShoeConfig {
    /// Window length, s (at least 3 samples, at most 64).
    pub window_s: f64,
    /// Still while `T` stays below this, in units of the noise (`T ≈ 1` at rest).
    pub floor: f64,
    /// ...or below this times the lowest `T` of the last `history_s`.
    pub relative: f64,
    /// The history the stance level is taken from, s.
    pub history_s: f64,
    /// The stance level counts only while a swing was seen in the history: a window's RMS
    /// rate of at least this, rad/s (a foot swings at 3–10 rad/s every stride; a body, a
    /// vehicle at walking pace, does not).
    pub swing_rad_s: f64,
    /// Still only while the RMS deviation of the specific force from gravity stays below
    /// this, m/s².
    pub accel_dev_m_s2: f64,
    /// The noise is measured on this first stretch of the data when the device is at rest
    /// then, s.
    pub noise_window_s: f64,
    /// Accelerometer noise per sample, m/s² (else from the calibration or measured).
    pub accel_noise_m_s2: Option<f64>,
    /// Gyro noise per sample, rad/s (else from the calibration or measured).
    pub gyro_noise_rad_s: Option<f64>,
}

impl Default for ShoeConfig {
    fn default() -> Self {
        Self {
            window_s: 0.02,
            floor: 20.0,
            relative: 4.0,
            history_s: 2.0,
            swing_rad_s: 2.0,
            accel_dev_m_s2: 2.0,
            noise_window_s: 0.3,
            accel_noise_m_s2: None,
            gyro_noise_rad_s: None,
        }
    }
}

impl Validate for ShoeConfig {
    /// The first key that is out of range, with the reason.
    fn validate(&self) -> Result<(), Invalid> {
        positive(&[
            ("window_s", self.window_s),
            ("floor", self.floor),
            ("history_s", self.history_s),
            ("swing_rad_s", self.swing_rad_s),
            ("accel_dev_m_s2", self.accel_dev_m_s2),
            ("noise_window_s", self.noise_window_s),
        ])?;
        if !(self.relative.is_finite() && self.relative >= 1.0) {
            return Err(Invalid::new("relative", "must be a number of at least 1"));
        }
        for (key, v) in [("accel_noise_m_s2", self.accel_noise_m_s2), ("gyro_noise_rad_s", self.gyro_noise_rad_s)] {
            if let Some(v) = v {
                positive(&[(key, v)])?;
            }
        }
        Ok(())
    }
}

/// Where the noise the statistic is scaled by came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoiseSource {
    /// The configuration or the calibration's `[noise]`.
    Given,
    /// Measured on the still start of the data.
    Measured,
    /// Typical MEMS figures: the start was not at rest.
    Typical,
}

/// Per-sample noise, the statistic's scale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Noise {
    /// Accelerometer, m/s² per axis.
    pub accel_m_s2: f64,
    /// Gyro, rad/s per axis.
    pub gyro_rad_s: f64,
    /// Where it came from.
    pub source: NoiseSource,
}

/// Absolute limits of a stance, shared with the variance test.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// RMS rate, rad/s.
    pub gyro_rms_rad_s: f64,
    /// `| |ā| − g |`, m/s².
    pub gravity_tolerance_m_s2: f64,
    /// Local gravity, m/s².
    pub gravity_m_s2: f64,
}

#[derive(Debug, Clone, Copy, Default)]
struct Entry {
    t_ns: u64,
    accel: Vector3<f64>,
    gyro: Vector3<f64>,
}

/// Running sums of the noise measurement.
#[derive(Debug, Clone, Copy, Default)]
struct NoiseSums {
    n: f64,
    t0_ns: u64,
    sum_a: Vector3<f64>,
    sum_a2: Vector3<f64>,
    sum_w2: f64,
}

/// Sums over the SHOE window.
struct WindowStats {
    /// Mean squared rate, (rad/s)².
    rate2: f64,
    /// Mean squared deviation of the specific force from gravity along `mean_a`, (m/s²)².
    dev2: f64,
    /// Mean specific force, m/s².
    mean_a: Vector3<f64>,
}

/// What one sample showed: the test and, when decided, the verdict.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShoeVerdict {
    /// Still according to this sample.
    pub still: bool,
    /// The window's first sample, ns (a stop's time).
    pub window_start_ns: u64,
    /// The sample before this one, ns (a start's time).
    pub previous_ns: u64,
}

/// The SHOE detector. Holds fixed-size arrays only.
#[derive(Debug, Clone)]
pub struct Shoe {
    config: ShoeConfig,
    limits: Limits,
    noise: Option<Noise>,
    density: Option<(f64, f64)>,
    sums: NoiseSums,
    /// The noise stretch stayed within the limits so far.
    start_at_rest: bool,
    ring: [Entry; MAX_WINDOW],
    head: usize,
    len: usize,
    /// Window length in samples, known once the rate is.
    window: usize,
    /// Minimum of `T` per history block (oldest first after rotation), and the block now
    /// filling.
    block_min: [f64; HISTORY_BLOCKS],
    current_min: f64,
    block_start_ns: u64,
    last_t_ns: u64,
    /// When a window last turned at least `swing_rad_s`, ns.
    last_swing_ns: Option<u64>,
}

impl Shoe {
    /// A detector with nothing seen yet; `density` is the accelerometer's and the gyro's
    /// white-noise density (m/s²/√Hz, rad/s/√Hz) when the calibration's `[noise]` has them:
    /// the noise per sample is then the density over √dt once the rate is known.
    pub fn new(config: ShoeConfig, limits: Limits, density: Option<(f64, f64)>) -> Self {
        Self {
            noise: None,
            density,
            config,
            limits,
            sums: NoiseSums::default(),
            start_at_rest: true,
            ring: [Entry::default(); MAX_WINDOW],
            head: 0,
            len: 0,
            window: 0,
            block_min: [f64::INFINITY; HISTORY_BLOCKS],
            current_min: f64::INFINITY,
            block_start_ns: 0,
            last_t_ns: 0,
            last_swing_ns: None,
        }
    }

    /// A swing was seen in the last `history_s` of motion: the device is on a foot (or moves
    /// like one), and its stances are judged by their level in the last strides.
    pub fn in_gait(&self) -> bool {
        let history_ns = (self.config.history_s * 1e9) as u64;
        self.last_swing_ns.is_some_and(|t| self.last_t_ns.saturating_sub(t) <= history_ns)
    }

    /// The noise given by the configuration, else by the calibration's densities at this
    /// sample interval.
    fn given_noise(&self, dt_s: f64) -> Option<Noise> {
        let from_density = self.density.map(|(a, w)| (a / dt_s.sqrt(), w / dt_s.sqrt()));
        let accel = self.config.accel_noise_m_s2.or(from_density.map(|d| d.0));
        let gyro = self.config.gyro_noise_rad_s.or(from_density.map(|d| d.1));
        (accel.is_some() || gyro.is_some()).then(|| Noise {
            accel_m_s2: accel.unwrap_or(TYPICAL_ACCEL_NOISE_M_S2),
            gyro_rad_s: gyro.unwrap_or(TYPICAL_GYRO_NOISE_RAD_S),
            source: NoiseSource::Given,
        })
    }

    /// The noise in use, once known.
    pub fn noise(&self) -> Option<Noise> {
        self.noise
    }

    fn entry(&self, i: usize) -> &Entry {
        // i = 0 is the oldest.
        &self.ring[(self.head + MAX_WINDOW - self.len + i) % MAX_WINDOW]
    }

    /// The window's mean squared rate and squared deviation of the specific force from
    /// gravity along its mean direction, and its mean specific force.
    fn window_stats(&self) -> WindowStats {
        let n = self.len as f64;
        let (mut sum_a, mut sum_w2) = (Vector3::zeros(), 0.0);
        for i in 0..self.len {
            let e = self.entry(i);
            sum_a += e.accel;
            sum_w2 += e.gyro.norm_squared();
        }
        let mean_a: Vector3<f64> = sum_a / n;
        let g_vec = mean_a.normalize() * self.limits.gravity_m_s2;
        let mut dev2 = 0.0;
        for i in 0..self.len {
            dev2 += (self.entry(i).accel - g_vec).norm_squared();
        }
        WindowStats { rate2: sum_w2 / n, dev2: dev2 / n, mean_a }
    }

    fn within_limits(&self, w: &WindowStats) -> bool {
        w.rate2.sqrt() < self.limits.gyro_rms_rad_s
            && w.dev2.sqrt() < self.config.accel_dev_m_s2
            && (w.mean_a.norm() - self.limits.gravity_m_s2).abs() < self.limits.gravity_tolerance_m_s2
    }

    /// Measures the noise on the first stretch; sets it once the stretch is complete.
    fn measure(&mut self, t_ns: u64, accel: &Vector3<f64>, gyro: &Vector3<f64>, in_limits: bool) {
        let s = &mut self.sums;
        if s.n == 0.0 {
            s.t0_ns = t_ns;
        }
        s.n += 1.0;
        s.sum_a += accel;
        s.sum_a2 += accel.component_mul(accel);
        s.sum_w2 += gyro.norm_squared();
        self.start_at_rest &= in_limits || self.len < self.window;
        let span_s = t_ns.saturating_sub(s.t0_ns) as f64 * 1e-9;
        if span_s < self.config.noise_window_s {
            return;
        }
        let noise = if self.start_at_rest && s.n >= 8.0 {
            let mean = s.sum_a / s.n;
            let var_a = (s.sum_a2 / s.n - mean.component_mul(&mean)).sum() / 3.0;
            let rms_w = (s.sum_w2 / s.n / 3.0).sqrt();
            let accel_m_s2 = var_a.max(0.0).sqrt().clamp(ACCEL_NOISE_RANGE.0, ACCEL_NOISE_RANGE.1);
            let gyro_rad_s = rms_w.clamp(GYRO_NOISE_RANGE.0, GYRO_NOISE_RANGE.1);
            Noise { accel_m_s2, gyro_rad_s, source: NoiseSource::Measured }
        } else {
            Noise {
                accel_m_s2: TYPICAL_ACCEL_NOISE_M_S2,
                gyro_rad_s: TYPICAL_GYRO_NOISE_RAD_S,
                source: NoiseSource::Typical,
            }
        };
        self.noise = Some(noise);
    }

    /// The statistic over the window, with the given noise.
    fn statistic(noise: &Noise, w: &WindowStats) -> f64 {
        (w.dev2 / (3.0 * noise.accel_m_s2.powi(2)) + w.rate2 / (3.0 * noise.gyro_rad_s.powi(2))) / 2.0
    }

    /// The lowest statistic of the history, with `t` in it.
    fn history_min(&mut self, t_ns: u64, stat: f64) -> f64 {
        let block_ns = (self.config.history_s / HISTORY_BLOCKS as f64 * 1e9) as u64;
        if t_ns.saturating_sub(self.block_start_ns) >= block_ns {
            self.block_min.rotate_left(1);
            self.block_min[HISTORY_BLOCKS - 1] = self.current_min;
            self.current_min = f64::INFINITY;
            self.block_start_ns = t_ns;
        }
        self.current_min = self.current_min.min(stat);
        self.block_min.iter().fold(self.current_min, |m, &b| m.min(b))
    }

    /// A gap in the data: the window fills again from the next sample (rate, noise and
    /// history are kept).
    pub fn gap(&mut self) {
        self.len = 0;
    }

    /// Feeds one calibrated sample (body frame, m/s² and rad/s). Allocation-free.
    pub fn push(&mut self, t_ns: u64, accel_m_s2: &Vector3<f64>, gyro_rad_s: &Vector3<f64>) -> ShoeVerdict {
        let previous_ns = if self.len > 0 { self.last_t_ns } else { t_ns };
        if self.window == 0 {
            if self.len == 0 {
                self.block_start_ns = t_ns;
            } else {
                // The rate from the first interval; later intervals do not change the window.
                let dt_s = t_ns.saturating_sub(self.last_t_ns) as f64 * 1e-9;
                if dt_s > 0.0 {
                    self.window = ((self.config.window_s / dt_s).round() as usize).clamp(3, MAX_WINDOW);
                    self.noise = self.given_noise(dt_s);
                }
            }
        }
        self.last_t_ns = t_ns;
        self.ring[self.head] = Entry { t_ns, accel: *accel_m_s2, gyro: *gyro_rad_s };
        self.head = (self.head + 1) % MAX_WINDOW;
        self.len = (self.len + 1).min(self.window.max(1));
        let full = self.window > 0 && self.len == self.window;
        let stats = self.window_stats();
        let in_limits = self.within_limits(&stats);
        // A gait lasts while the foot stands (within the limits) and for `history_s` of
        // motion without a swing.
        if stats.rate2.sqrt() >= self.config.swing_rad_s || (in_limits && self.in_gait()) {
            self.last_swing_ns = Some(t_ns);
        }
        let mut window_start_ns = self.entry(0).t_ns;
        if self.noise.is_none() && self.window > 0 {
            self.measure(t_ns, accel_m_s2, gyro_rad_s, in_limits);
            if self.noise.is_some_and(|n| n.source == NoiseSource::Measured) {
                // At rest since the noise stretch began.
                window_start_ns = self.sums.t0_ns;
            }
        }
        let (Some(noise), true) = (self.noise, full) else {
            return ShoeVerdict { still: false, window_start_ns, previous_ns };
        };
        let stat = Self::statistic(&noise, &stats);
        let level = self.history_min(t_ns, stat);
        let threshold =
            if self.in_gait() { self.config.floor.max(self.config.relative * level) } else { self.config.floor };
        ShoeVerdict { still: in_limits && stat < threshold, window_start_ns, previous_ns }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> Limits {
        Limits { gyro_rms_rad_s: 1.0, gravity_tolerance_m_s2: 1.0, gravity_m_s2: 9.81 }
    }

    /// A deterministic pseudo-random sequence in [−1, 1).
    fn noise(k: u64, axis: u64) -> f64 {
        let x = (k * 3 + axis).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 11;
        (x as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    #[test]
    fn measures_the_noise_of_a_still_start_and_is_still_there() {
        let mut d = Shoe::new(ShoeConfig::default(), limits(), None);
        let dt = 5_000_000u64; // 200 Hz
        let mut verdicts = Vec::new();
        for k in 0..400u64 {
            let a = Vector3::new(0.02 * noise(k, 0), 0.02 * noise(k, 1), 9.81 + 0.02 * noise(k, 2));
            let w = Vector3::new(0.003 * noise(k, 3), 0.003 * noise(k, 4), 0.003 * noise(k, 5));
            verdicts.push(d.push(k * dt, &a, &w).still);
        }
        let n = d.noise().expect("measured");
        assert_eq!(n.source, NoiseSource::Measured);
        // Uniform in ±0.02: σ = 0.02/√3.
        assert!((n.accel_m_s2 / (0.02 / 3f64.sqrt()) - 1.0).abs() < 0.15, "{n:?}");
        assert!((n.gyro_rad_s / (0.003 / 3f64.sqrt()) - 1.0).abs() < 0.15, "{n:?}");
        // Undecided while measuring (0.3 s), then still throughout.
        assert!(verdicts[..59].iter().all(|s| !s));
        assert!(verdicts[61..].iter().all(|&s| s), "{:?}", verdicts.iter().position(|s| !s));
    }

    #[test]
    fn the_calibrations_densities_give_the_noise_at_the_sample_rate() {
        let mut d = Shoe::new(ShoeConfig::default(), limits(), Some((0.003, 0.0002)));
        let g = Vector3::new(0.0, 0.0, 9.81);
        d.push(0, &g, &Vector3::zeros());
        d.push(5_000_000, &g, &Vector3::zeros());
        let n = d.noise().expect("given");
        assert_eq!(n.source, NoiseSource::Given);
        // σ = N / √dt at 200 Hz.
        assert!((n.accel_m_s2 - 0.003 * 200f64.sqrt()).abs() < 1e-12, "{n:?}");
        assert!((n.gyro_rad_s - 0.0002 * 200f64.sqrt()).abs() < 1e-12, "{n:?}");
    }

    #[test]
    fn a_start_in_motion_falls_back_to_typical_noise() {
        let mut d = Shoe::new(ShoeConfig::default(), limits(), None);
        for k in 0..100u64 {
            let w = Vector3::new(3.0 * (k as f64 * 0.1).sin(), 0.0, 0.0);
            d.push(k * 5_000_000, &Vector3::new(0.0, 0.0, 9.81), &w);
        }
        assert_eq!(d.noise().map(|n| n.source), Some(NoiseSource::Typical));
    }

    #[test]
    fn a_stance_far_above_the_noise_is_found_by_its_level_in_the_last_strides() {
        // A run: swing at 6 rad/s, stance at 0.4 rad/s for 60 ms — 400 times the noise's T
        // floor, but the lowest level of each stride.
        let mut d = Shoe::new(
            ShoeConfig { gyro_noise_rad_s: Some(0.005), accel_noise_m_s2: Some(0.03), ..ShoeConfig::default() },
            limits(),
            None,
        );
        let dt = 5_000_000u64;
        let (mut stances, mut was_still) = (0, false);
        for k in 0..2000u64 {
            let phase = k % 100; // 0.5 s strides
            let rate = if phase < 12 { 0.4 } else { 6.0 };
            let v = d.push(k * dt, &Vector3::new(0.0, 0.0, 9.81), &Vector3::new(rate, 0.0, 0.0));
            if v.still && !was_still {
                stances += 1;
                assert!(phase < 12, "still only at stance: phase {phase}");
            }
            was_still = v.still;
        }
        assert!(stances >= 18, "a stance in nearly every stride: {stances}");
    }

    #[test]
    fn without_a_swing_the_quietest_moments_of_a_smooth_motion_are_not_stances() {
        // A body-mounted IMU walking: rates between 0.1 and 0.5 rad/s, far above the
        // noise, within the limits, never a foot's swing.
        let config =
            ShoeConfig { gyro_noise_rad_s: Some(0.005), accel_noise_m_s2: Some(0.03), ..ShoeConfig::default() };
        let mut d = Shoe::new(config, limits(), None);
        for k in 0..2000u64 {
            let rate = 0.3 + 0.2 * (k as f64 * 0.03).sin();
            let v = d.push(k * 5_000_000, &Vector3::new(0.0, 0.0, 9.81), &Vector3::new(0.0, rate, 0.0));
            assert!(!v.still, "sample {k}");
        }
        assert!(!d.in_gait());
    }

    #[test]
    fn continuous_motion_beyond_the_limits_is_never_a_stance() {
        let mut d = Shoe::new(
            ShoeConfig { gyro_noise_rad_s: Some(0.005), accel_noise_m_s2: Some(0.03), ..ShoeConfig::default() },
            limits(),
            None,
        );
        for k in 0..2000u64 {
            let rate = 2.0 + 0.8 * (k as f64 * 0.05).sin();
            assert!(!d.push(k * 5_000_000, &Vector3::new(0.0, 0.0, 9.81), &Vector3::new(0.0, 0.0, rate)).still);
        }
    }
}
