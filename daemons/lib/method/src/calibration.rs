//! IMU calibration after Tedaldi, Pretto and Menegatti, "A robust and easy to implement
//! method for IMU calibration without external equipments" (ICRA 2014), as in imu_tk.
//!
//! The user holds the IMU still for an initial period (30 s by default), then in many
//! orientations, a few seconds each. [`calibrate`] finds the static intervals, fits the
//! accelerometer (9 parameters) so every static reading is as long as gravity, and the gyro
//! (9, or 12 with its bias) so the rotation it integrates between two static intervals turns
//! one interval's gravity into the next's. Raw counts and SI input both work: initial guesses
//! come from the data.

mod accel_fit;
mod gyro_fit;
pub mod lm;
mod model;
pub mod static_intervals;

use nalgebra::Vector3;

pub use gyro_fit::integrate_rk4;
pub use model::{
    AccelCalibration, Calibration, CalibrationModel, CalibrationParseError, FitSummary, GyroCalibration,
    accel_misalignment, gyro_misalignment,
};
use static_intervals::Interval;

/// The distinct static orientations below which a calibration is refused (Tedaldi: at
/// least 9 for a unique solution).
pub const MIN_ORIENTATIONS: usize = 9;

/// Settings of [`calibrate`].
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationSettings {
    /// Local gravity, m/s².
    pub gravity_m_s2: f64,
    /// Length of the initial still period, s.
    pub init_static_s: f64,
    /// Gyro scale guess (rad/s per input unit) for raw counts.
    pub gyro_scale_guess: f64,
    /// Length of the centred variance window, s (imu_tk: 101 samples at 100 Hz).
    pub window_s: f64,
    /// Static intervals shorter than this are dropped; of longer ones the central part of
    /// this length is used, s (imu_tk: 100 samples).
    pub interval_s: f64,
    /// Threshold multipliers `k` tried (threshold = k × the initial period's variance norm).
    pub threshold_multipliers: Vec<f64>,
    /// Gravity directions closer than this count as one orientation, rad.
    pub distinct_angle_rad: f64,
    /// Also refine the gyro bias (else it is the mean of the initial still period).
    pub optimise_gyro_bias: bool,
}

impl Default for CalibrationSettings {
    fn default() -> Self {
        Self {
            gravity_m_s2: 9.80665,
            init_static_s: 30.0,
            gyro_scale_guess: 1.0,
            window_s: 1.0,
            interval_s: 1.0,
            threshold_multipliers: (2..=10).map(f64::from).collect(),
            distinct_angle_rad: 10f64.to_radians(),
            optimise_gyro_bias: false,
        }
    }
}

/// Raw readings to calibrate from. Accelerometer and gyro may have their own stamps.
#[derive(Debug, Clone, Copy)]
pub struct CalibrationInput<'a> {
    /// Accelerometer sample times, s, increasing.
    pub accel_t_s: &'a [f64],
    /// Raw accelerometer readings (any unit).
    pub accel: &'a [Vector3<f64>],
    /// Gyro sample times, s, increasing.
    pub gyro_t_s: &'a [f64],
    /// Raw gyro readings (any unit).
    pub gyro: &'a [Vector3<f64>],
}

/// What went wrong, in terms the user can act on.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CalibrationError {
    /// Times and readings differ in length.
    #[error("{what}: {times} times but {values} readings")]
    LengthMismatch {
        /// Which sensor.
        what: &'static str,
        /// Number of times.
        times: usize,
        /// Number of readings.
        values: usize,
    },
    /// A time or a reading is NaN or infinite.
    #[error("{what}: sample {index} holds a value that is not a finite number")]
    NotFinite {
        /// Which sensor.
        what: &'static str,
        /// Index of the offending sample.
        index: usize,
    },
    /// The fit ended in values that are not finite numbers (degenerate input).
    #[error("the fit gave a calibration whose {key} is not finite: the input does not determine it")]
    Diverged {
        /// The calibration key.
        key: &'static str,
    },
    /// A time does not increase.
    #[error("{what}: time goes backwards at sample {index}")]
    TimeNotIncreasing {
        /// Which sensor.
        what: &'static str,
        /// Index of the offending sample.
        index: usize,
    },
    /// Not enough data after the initial still period.
    #[error("the recording ({duration_s:.1} s) is not longer than the initial still period ({init_s:.1} s)")]
    TooShort {
        /// Length of the recording, s.
        duration_s: f64,
        /// Initial still period, s.
        init_s: f64,
    },
    /// The initial period is not still (zero variance means no noise: likely not real data).
    #[error("the initial {init_s:.1} s are not a usable still period (accelerometer variance {variance:e})")]
    InitialPeriodUnusable {
        /// Initial still period, s.
        init_s: f64,
        /// Its variance norm.
        variance: f64,
    },
    /// Fewer distinct orientations than the method needs.
    #[error(
        "only {found} distinct static orientations found (at least {needed} needed): hold the IMU still in more orientations, a few seconds each"
    )]
    TooFewOrientations {
        /// Distinct orientations found at the most permissive threshold.
        found: usize,
        /// The minimum.
        needed: usize,
    },
}

/// The calibration and the figures that tell how good it is.
#[derive(Debug, Clone)]
pub struct CalibrationReport {
    /// The result, with its [`FitSummary`].
    pub calibration: Calibration,
    /// `[mean, std]` of `|â|` over the static samples used, input units.
    pub accel_norm_before: [f64; 2],
    /// `[mean, std]` of `|a|` after calibration, m/s².
    pub accel_norm_after: [f64; 2],
    /// Static intervals used.
    pub static_intervals: usize,
    /// Distinct orientations among them.
    pub distinct_orientations: usize,
    /// The threshold multiplier that gave the best fit.
    pub threshold_multiplier: f64,
    /// RMS of the accelerometer residual, m/s².
    pub accel_rms_m_s2: f64,
    /// RMS of the gyro gravity-direction residual.
    pub gyro_rms: f64,
}

fn check_series(what: &'static str, t: &[f64], v: &[Vector3<f64>]) -> Result<(), CalibrationError> {
    if t.len() != v.len() {
        return Err(CalibrationError::LengthMismatch { what, times: t.len(), values: v.len() });
    }
    let finite = |i: usize| t[i].is_finite() && v[i].iter().all(|x| x.is_finite());
    if let Some(index) = (0..t.len()).find(|&i| !finite(i)) {
        return Err(CalibrationError::NotFinite { what, index });
    }
    if let Some(index) = t.windows(2).position(|w| !(w[1] >= w[0])) {
        return Err(CalibrationError::TimeNotIncreasing { what, index: index + 1 });
    }
    Ok(())
}

fn mean_std(values: impl Iterator<Item = f64> + Clone) -> [f64; 2] {
    let n = values.clone().count().max(1) as f64;
    let mean = values.clone().sum::<f64>() / n;
    let var = values.map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
    [mean, var.sqrt()]
}

fn mean(v: &[Vector3<f64>]) -> Vector3<f64> {
    v.iter().sum::<Vector3<f64>>() / v.len().max(1) as f64
}

/// Runs the full calibration.
pub fn calibrate(
    input: CalibrationInput<'_>,
    settings: &CalibrationSettings,
) -> Result<CalibrationReport, CalibrationError> {
    check_series("accelerometer", input.accel_t_s, input.accel)?;
    check_series("gyroscope", input.gyro_t_s, input.gyro)?;
    let (t, acc) = (input.accel_t_s, input.accel);
    let g = settings.gravity_m_s2;
    let duration_s = match (t.first(), t.last()) {
        (Some(a), Some(b)) => b - a,
        _ => 0.0,
    };
    if duration_s <= settings.init_static_s {
        return Err(CalibrationError::TooShort { duration_s, init_s: settings.init_static_s });
    }
    let rate_hz = (t.len() - 1) as f64 / duration_s;
    let t0 = t[0];
    let init_end = t.partition_point(|&x| x < t0 + settings.init_static_s);
    let init_variance = static_intervals::variance(&acc[..init_end]).norm();
    if !(init_variance > 0.0 && init_variance.is_finite()) {
        return Err(CalibrationError::InitialPeriodUnusable {
            init_s: settings.init_static_s,
            variance: init_variance,
        });
    }
    let half = ((settings.window_s * rate_hz / 2.0).round() as usize).max(1);
    let interval_n = ((settings.interval_s * rate_hz).round() as usize).max(2);
    let var_norm = static_intervals::windowed_variance_norm(acc, half);

    struct Best {
        k: f64,
        intervals: Vec<Interval>,
        distinct: usize,
        fit: accel_fit::AccelFit,
    }
    let mut best: Option<Best> = None;
    let mut most_distinct = 0;
    for &k in &settings.threshold_multipliers {
        let intervals =
            static_intervals::central_parts(&static_intervals::detect(&var_norm, k * init_variance), interval_n);
        let means: Vec<Vector3<f64>> = intervals.iter().map(|iv| mean(&acc[iv.start..iv.end])).collect();
        // Orientations are told apart after the guess: raw readings may sit on an offset
        // (unsigned counts near 32 768) that makes every raw mean point the same way.
        let guess = accel_fit::initial_guess(&means, g);
        let directions: Vec<Vector3<f64>> = means.iter().map(|m| accel_fit::guessed_direction(&guess, m)).collect();
        let distinct = static_intervals::distinct_directions(&directions, settings.distinct_angle_rad);
        most_distinct = most_distinct.max(distinct);
        if distinct < MIN_ORIENTATIONS {
            continue;
        }
        let samples: Vec<Vector3<f64>> =
            intervals.iter().flat_map(|iv| acc[iv.start..iv.end].iter().copied()).collect();
        let fit = accel_fit::fit(&samples, &guess, g);
        if best.as_ref().is_none_or(|b| fit.rms_m_s2 < b.fit.rms_m_s2) {
            best = Some(Best { k, intervals, distinct, fit });
        }
    }
    let Some(best) = best else {
        return Err(CalibrationError::TooFewOrientations { found: most_distinct, needed: MIN_ORIENTATIONS });
    };

    let accel_cal = best.fit.calibration.clone();
    let accel_model = Calibration { accel: accel_cal.clone(), ..Calibration::identity() }.model();
    let used = || best.intervals.iter().flat_map(|iv| acc[iv.start..iv.end].iter());
    let accel_norm_before = mean_std(used().map(|a| a.norm()));
    let accel_norm_after = mean_std(used().map(|a| accel_model.accel(a).norm()));

    // Gyro: bias from the initial still period, then the motions between static intervals.
    let (gt, gyr) = (input.gyro_t_s, input.gyro);
    let gyro_init_end = gt.partition_point(|&x| x < gt.first().copied().unwrap_or(0.0) + settings.init_static_s);
    let gyro_bias = mean(&gyr[..gyro_init_end]);
    let gravity_dirs: Vec<Vector3<f64>> = best
        .intervals
        .iter()
        .map(|iv| mean(&acc[iv.start..iv.end]))
        .map(|m| accel_model.accel(&m).normalize())
        .collect();
    let mut motions = Vec::new();
    for i in 1..best.intervals.len() {
        let t_from = t[best.intervals[i - 1].end - 1];
        let t_to = t[best.intervals[i].start];
        let lo = gt.partition_point(|&x| x < t_from);
        let hi = gt.partition_point(|&x| x <= t_to);
        if hi >= lo + 2 {
            motions.push(gyro_fit::Motion {
                gravity_before: gravity_dirs[i - 1],
                gravity_after: gravity_dirs[i],
                t_s: &gt[lo..hi],
                raw: &gyr[lo..hi],
            });
        }
    }
    let gyro = gyro_fit::fit(&motions, gyro_bias, settings.gyro_scale_guess, settings.optimise_gyro_bias);

    let static_count = best.intervals.len();
    let calibration = Calibration {
        accel: accel_cal,
        gyro: gyro.calibration,
        fit: Some(FitSummary { static_intervals: static_count, accel_norm_after }),
        noise: None,
    };
    if let Some(key) = calibration.invalid_key() {
        return Err(CalibrationError::Diverged { key });
    }
    Ok(CalibrationReport {
        calibration,
        accel_norm_before,
        accel_norm_after,
        static_intervals: static_count,
        distinct_orientations: best.distinct,
        threshold_multiplier: best.k,
        accel_rms_m_s2: best.fit.rms_m_s2,
        gyro_rms: gyro.rms,
    })
}
