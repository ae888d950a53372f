//! Sanity checks of what comes in from a bag, each said in one line with what to pass to
//! fix it: real bags carry gyros in deg/s, accelerations in g or cm/s², stamps from two
//! clocks, gaps and frame mix-ups. Nothing is rescaled here; the user's flags do that.

use kestrel_types::{ImuSample, LidarScan};
use nalgebra::Vector3;

const STANDARD_GRAVITY: f64 = 9.80665;
/// MEMS gyros end at ±2000 °/s ≈ 35 rad/s: a larger reading is not rad/s.
const GYRO_MAX_RAD_S: f64 = 35.0;

/// Which check a finding comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Check {
    /// |a| at rest far from g.
    AccelUnit,
    /// Gyro rates implausible for rad/s.
    GyroUnit,
    /// IMU stamps going back, repeating or with gaps.
    ImuStamps,
    /// Scan stamps going back, repeating or with gaps.
    ScanStamps,
    /// IMU and LiDAR stamps from two clocks.
    ClockOffset,
    /// Messages of one topic naming several frames.
    Frames,
    /// Scans without per-beam times.
    BeamTime,
}

/// One thing that looks wrong, as one line for the user.
#[derive(Debug, Clone, PartialEq)]
pub struct Finding {
    /// The check.
    pub check: Check,
    /// The line: what was seen and what to pass.
    pub message: String,
}

fn finding(check: Check, message: String) -> Finding {
    Finding { check, message }
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

/// Median time between consecutive stamps (sorted), s.
pub fn median_period_s(stamps: &[u64]) -> Option<f64> {
    let mut s = stamps.to_vec();
    s.sort_unstable();
    median(s.windows(2).filter(|w| w[1] > w[0]).map(|w| (w[1] - w[0]) as f64 * 1e-9).collect())
}

/// The stillest second of the IMU (smallest spread of |a|): its index range.
fn stillest_window(imu: &[ImuSample], period_s: f64) -> std::ops::Range<usize> {
    let n = ((1.0 / period_s).round() as usize).clamp(10, imu.len().max(1));
    if imu.len() <= n {
        return 0..imu.len();
    }
    let norm: Vec<f64> = imu.iter().map(|s| Vector3::from(s.accel_m_s2).norm()).collect();
    let spread = |r: std::ops::Range<usize>| {
        let w = &norm[r];
        let mean = w.iter().sum::<f64>() / w.len() as f64;
        w.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / w.len() as f64
    };
    let step = (n / 4).max(1);
    (0..=imu.len() - n)
        .step_by(step)
        .map(|i| i..i + n)
        .min_by(|a, b| spread(a.clone()).total_cmp(&spread(b.clone())))
        .unwrap_or(0..n)
}

/// |a| in the stillest second against g, naming the likely unit.
fn accel_unit(imu: &[ImuSample], period_s: f64, flag_given: bool) -> Option<Finding> {
    let w = stillest_window(imu, period_s);
    let n = w.len() as f64;
    let rest = imu[w].iter().map(|s| Vector3::from(s.accel_m_s2).norm()).sum::<f64>() / n;
    let ratio = rest / STANDARD_GRAVITY;
    if (0.9..=1.1).contains(&ratio) {
        return None;
    }
    let likely = |unit_in_m_s2: f64| ((rest * unit_in_m_s2) / STANDARD_GRAVITY - 1.0).abs() < 0.1;
    let advice = if likely(STANDARD_GRAVITY) {
        "likely g: pass --accel-unit g".to_string()
    } else if likely(0.01) {
        "likely cm/s²: pass --accel-unit cm-s2".to_string()
    } else {
        format!("no common unit fits ({ratio:.3} g)")
    };
    Some(finding(
        Check::AccelUnit,
        format!(
            "IMU: |a| at rest is {rest:.4} m/s² (the stillest second{}), far from g = {STANDARD_GRAVITY}: {advice}",
            if flag_given { ", with the --accel-unit given" } else { "" }
        ),
    ))
}

/// How the gyro's turning compares with the accelerometer's: at low linear acceleration
/// the measured specific force turns as `ȧ = −ω × a`, so the least-squares scale `s` of
/// the gyro in `ȧ ≈ −s ω × a` is 1 for rad/s and 1/57.3 for a gyro in deg/s. `None` when
/// the IMU hardly tilts (turning about the vertical alone tells nothing) or the fit is
/// poor (`ȧ` and `−ω × a` correlate by less than 0.5).
pub fn gyro_scale_from_tilt(imu: &[ImuSample], period_s: f64) -> Option<f64> {
    let m = ((0.05 / period_s).round() as usize).max(1);
    if imu.len() < 2 * m + 1 {
        return None;
    }
    let rest = {
        let w = stillest_window(imu, period_s);
        imu[w.clone()].iter().map(|s| Vector3::from(s.accel_m_s2).norm()).sum::<f64>() / w.len() as f64
    };
    let (mut num, mut den, mut tilt_energy, mut seen) = (0.0, 0.0, 0.0, 0.0);
    for i in m..imu.len() - m {
        let a = Vector3::from(imu[i].accel_m_s2);
        if (a.norm() - rest).abs() > 0.15 * rest {
            continue;
        }
        let dt = (imu[i + m].stamp_ns as f64 - imu[i - m].stamp_ns as f64) * 1e-9;
        if dt <= 0.0 {
            continue;
        }
        let a_dot = (Vector3::from(imu[i + m].accel_m_s2) - Vector3::from(imu[i - m].accel_m_s2)) / dt;
        let w: Vector3<f64> =
            imu[i - m..=i + m].iter().map(|s| Vector3::from(s.gyro_rad_s)).sum::<Vector3<f64>>() / (2 * m + 1) as f64;
        let turn = -w.cross(&a);
        num += a_dot.dot(&turn);
        seen += a_dot.norm_squared();
        den += turn.norm_squared();
        tilt_energy += (turn.norm() / rest).powi(2) * period_s;
    }
    // Less than (0.1 rad/s)² for a second of tilting by the gyro's reading: too little.
    if den <= 0.0 || tilt_energy < 0.01 {
        return None;
    }
    // Walking's own accelerations swamp a small tilt: only a clear fit decides.
    let correlation = num / (den * seen).sqrt();
    if correlation < 0.5 {
        return None;
    }
    Some(num / den)
}

/// Gyro rates implausible for rad/s.
fn gyro_unit(imu: &[ImuSample], period_s: f64, flag_given: bool) -> Option<Finding> {
    let max = imu.iter().flat_map(|s| s.gyro_rad_s).map(f64::abs).fold(0.0, f64::max);
    let fix = if flag_given { "check --gyro-unit" } else { "likely deg/s: pass --gyro-unit deg-s" };
    if max > GYRO_MAX_RAD_S {
        return Some(finding(
            Check::GyroUnit,
            format!(
                "IMU: gyro rates up to {max:.1} rad/s are implausible for rad/s (MEMS gyros end at ±{GYRO_MAX_RAD_S} rad/s = 2000 °/s): {fix}"
            ),
        ));
    }
    let s = gyro_scale_from_tilt(imu, period_s)?;
    let deg = 1f64.to_radians();
    if s > 0.0 && (s / deg).ln().abs() < 2f64.ln() {
        return Some(finding(
            Check::GyroUnit,
            format!(
                "IMU: the gyro says the IMU tilts {:.0} times more than the accelerometer sees it tilt: {fix}",
                1.0 / s
            ),
        ));
    }
    if (s * deg).ln().abs() < 2f64.ln() {
        return Some(finding(
            Check::GyroUnit,
            format!(
                "IMU: the gyro says the IMU tilts {s:.0} times less than the accelerometer sees it tilt: the bag is in rad/s (drop --gyro-unit deg-s)"
            ),
        ));
    }
    None
}

/// Stamps that go back or repeat (in the bag's order) and gaps.
fn stamps(what: &str, check: Check, stamps: &[u64], out: &mut Vec<Finding>) {
    let back = stamps.windows(2).filter(|w| w[1] < w[0]).count();
    let repeated = stamps.windows(2).filter(|w| w[1] == w[0]).count();
    if back + repeated > 0 {
        out.push(finding(
            check,
            format!(
                "{what}: header stamps are not monotonic: {back} go back and {repeated} repeat the one before (in the bag's order); they are processed in stamp order, repeats once"
            ),
        ));
    }
    let Some(period) = median_period_s(stamps) else { return };
    let mut sorted = stamps.to_vec();
    sorted.sort_unstable();
    let gaps: Vec<f64> =
        sorted.windows(2).map(|w| (w[1] - w[0]) as f64 * 1e-9).filter(|&dt| dt > 2.5 * period).collect();
    if let Some(longest) = gaps.iter().copied().reduce(f64::max) {
        out.push(finding(
            check,
            format!(
                "{what}: {} gaps in the stamps longer than 2.5 periods ({:.1} ms), the longest {longest:.3} s: messages are missing (nothing to pass: the estimator integrates across them)",
                gaps.len(),
                period * 1e3
            ),
        ));
    }
}

/// IMU and LiDAR stamps against the bag's receive clock: the difference of their median
/// delays is the offset between their clocks (plus the scan's own transport delay, which
/// stays below a scan period).
fn clock_offset(imu: &[(ImuSample, u64)], scans: &[(Box<LidarScan>, u64)], offset_ns: i64) -> Option<Finding> {
    let delay = |stamp: u64, receive: u64| receive as f64 * 1e-9 - stamp as f64 * 1e-9;
    let imu_delay = median(imu.iter().map(|(s, r)| delay(s.stamp_ns, *r)).collect())?;
    let scan_delay = median(scans.iter().map(|(s, r)| delay(s.stamp_ns, *r)).collect())?;
    let scan_stamps: Vec<u64> = scans.iter().map(|(s, _)| s.stamp_ns).collect();
    let period = median_period_s(&scan_stamps)?;
    let offset = scan_delay - imu_delay;
    if offset.abs() <= period {
        return None;
    }
    let total = offset + offset_ns as f64 * 1e-9;
    Some(finding(
        Check::ClockOffset,
        format!(
            "IMU and LiDAR stamps are {offset:.3} s apart against the bag's receive times, more than a scan period ({:.1} ms): two clocks? pass --lidar-time-offset {total:.3} (added to the scans' stamps)",
            period * 1e3
        ),
    ))
}

/// Every frame a topic's messages name, in order of appearance.
pub fn frames_named<'a>(frames: impl Iterator<Item = &'a str>) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for f in frames {
        if !out.iter().any(|o| o == f) {
            out.push(f.to_string());
        }
    }
    out
}

/// What the checks see.
pub struct Inputs<'a> {
    /// IMU samples (scaled) with receive times, in the bag's order.
    pub imu: &'a [(ImuSample, u64)],
    /// Scans (stamps moved by `lidar_offset_ns`) with receive times, in the bag's order.
    pub scans: &'a [(Box<LidarScan>, u64)],
    /// `--lidar-time-offset` given, ns.
    pub lidar_offset_ns: i64,
    /// Frames the IMU messages name.
    pub imu_frames: &'a [String],
    /// Frames the scan messages name.
    pub scan_frames: &'a [String],
    /// Scans without per-beam times.
    pub without_beam_time: u64,
    /// The user named the gyro's unit.
    pub gyro_unit_given: bool,
    /// The user named the accelerometer's unit.
    pub accel_unit_given: bool,
}

/// Every check over what was read.
pub fn run(i: &Inputs<'_>) -> Vec<Finding> {
    let mut out = Vec::new();
    let imu_stamps: Vec<u64> = i.imu.iter().map(|(s, _)| s.stamp_ns).collect();
    let mut sorted: Vec<ImuSample> = i.imu.iter().map(|(s, _)| *s).collect();
    sorted.sort_by_key(|s| s.stamp_ns);
    if let Some(period) = median_period_s(&imu_stamps) {
        out.extend(accel_unit(&sorted, period, i.accel_unit_given));
        out.extend(gyro_unit(&sorted, period, i.gyro_unit_given));
    }
    stamps("IMU", Check::ImuStamps, &imu_stamps, &mut out);
    let scan_stamps: Vec<u64> = i.scans.iter().map(|(s, _)| s.stamp_ns).collect();
    stamps("scans", Check::ScanStamps, &scan_stamps, &mut out);
    out.extend(clock_offset(i.imu, i.scans, i.lidar_offset_ns));
    for (what, frames) in [("IMU", i.imu_frames), ("scan", i.scan_frames)] {
        if frames.len() > 1 {
            out.push(finding(
                Check::Frames,
                format!(
                    "{what} messages name {} frames ({}): the mounting is looked up from the first; pass --{}-frame to choose",
                    frames.len(),
                    frames.join(", "),
                    what.to_lowercase()
                ),
            ));
        }
    }
    if i.without_beam_time > 0 {
        out.push(finding(
            Check::BeamTime,
            format!(
                "{} scans have no positive time_increment: each beam gets its scan's stamp (no per-beam deskewing)",
                i.without_beam_time
            ),
        ));
    }
    out
}
