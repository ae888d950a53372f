//! ROS messages to kestrel samples: `header.stamp` is the stamp (ROS 1 `header.seq` is not
//! used: ROS 2 has none and many bags carry 0), `seq` is the message's index on its topic,
//! values are scaled by the units the user names and never silently; an IMU message with a
//! value that is not finite is refused and counted, as is a beam without a return.

use kestrel_types::{ImuSample, LIDAR_SCAN_CAPACITY, LidarScan, RangeFlags, RangeSample};

use crate::msg::{ImuMsg, RangeMsg, ScanMsg};

/// Scale factors from the bag's units to SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Units {
    /// rad/s per gyro unit of the bag (1 for rad/s, as REP 103 says).
    pub gyro_rad_s: f64,
    /// m/s² per accelerometer unit of the bag (1 for m/s², as REP 103 says).
    pub accel_m_s2: f64,
}

impl Default for Units {
    fn default() -> Self {
        Self { gyro_rad_s: 1.0, accel_m_s2: 1.0 }
    }
}

/// Messages refused, with the first one named.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Refused {
    /// How many.
    pub count: u64,
    /// The first: its index on the topic and why.
    pub first: Option<String>,
}

impl Refused {
    fn note(&mut self, index: u64, why: impl FnOnce() -> String) {
        self.count += 1;
        if self.first.is_none() {
            self.first = Some(format!("message {index}: {}", why()));
        }
    }
}

fn stamp_s(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

/// The sample of IMU message `index`, or why it is refused.
pub fn imu_sample(m: &ImuMsg, index: u64, units: Units) -> Result<ImuSample, String> {
    let Some(stamp) = m.header.stamp_ns else { return Err("header.stamp is before 1970".into()) };
    if m.angular_velocity_cov0 == -1.0 {
        return Err("angular_velocity_covariance[0] = -1: the message holds no angular velocity".into());
    }
    if m.linear_acceleration_cov0 == -1.0 {
        return Err("linear_acceleration_covariance[0] = -1: the message holds no linear acceleration".into());
    }
    let named = [
        ("angular_velocity.x", m.angular_velocity[0]),
        ("angular_velocity.y", m.angular_velocity[1]),
        ("angular_velocity.z", m.angular_velocity[2]),
        ("linear_acceleration.x", m.linear_acceleration[0]),
        ("linear_acceleration.y", m.linear_acceleration[1]),
        ("linear_acceleration.z", m.linear_acceleration[2]),
    ];
    if let Some((field, v)) = named.iter().find(|(_, v)| !v.is_finite()) {
        return Err(format!("{field} is {v} (stamp {:.6} s)", stamp_s(stamp)));
    }
    let gyro = m.angular_velocity.map(|v| v * units.gyro_rad_s);
    let accel = m.linear_acceleration.map(|v| v * units.accel_m_s2);
    Ok(ImuSample::new(stamp, index, gyro, accel))
}

/// The IMU samples of a topic, with the refused messages counted.
pub fn imu_samples<'a>(
    messages: impl Iterator<Item = (u64, &'a ImuMsg)>,
    units: Units,
) -> (Vec<(ImuSample, u64)>, Refused) {
    let mut refused = Refused::default();
    let mut out = Vec::new();
    for (index, (receive_ns, m)) in (0u64..).zip(messages) {
        match imu_sample(m, index, units) {
            Ok(s) => out.push((s, receive_ns)),
            Err(why) => refused.note(index, || why),
        }
    }
    (out, refused)
}

/// The sample of Range message `index`, or why it is refused (a stamp before 1970). A
/// distance that is not finite (REP 117's ±inf, NaN) or outside `[min_range, max_range]`
/// is kept as a sample that is not valid, as kestrel's rangefinder drivers publish it.
pub fn range_sample(m: &RangeMsg, index: u64) -> Result<RangeSample, String> {
    let Some(stamp) = m.header.stamp_ns else { return Err("header.stamp is before 1970".into()) };
    let lo = if m.min_range.is_finite() { m.min_range.max(0.0) } else { 0.0 };
    let hi = if m.max_range.is_finite() && m.max_range > lo { m.max_range } else { f32::INFINITY };
    let mut s = RangeSample::new(stamp, index, if m.range.is_finite() { m.range } else { 0.0 }, lo, hi);
    s.field_of_view_rad = if m.field_of_view.is_finite() { m.field_of_view } else { 0.0 };
    if !(m.range.is_finite() && m.range > 0.0 && m.range >= lo && m.range <= hi) {
        s.flags &= !RangeFlags::VALID;
    }
    Ok(s)
}

/// The rangefinder samples of a topic, with the refused messages counted and the samples
/// that are not valid counted apart.
pub fn range_samples<'a>(messages: impl Iterator<Item = &'a RangeMsg>) -> (Vec<RangeSample>, Refused, u64) {
    let (mut refused, mut invalid, mut out) = (Refused::default(), 0, Vec::new());
    for (index, m) in (0u64..).zip(messages) {
        match range_sample(m, index) {
            Ok(s) => {
                invalid += u64::from(!s.is_valid());
                out.push(s);
            }
            Err(why) => refused.note(index, || why),
        }
    }
    (out, refused, invalid)
}

/// What converting the scans counted.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ScanCounts {
    /// Scans refused (a stamp before 1970), the first named.
    pub refused: Refused,
    /// Beams in all scans.
    pub beams: u64,
    /// Fewest and most beams in one scan.
    pub beams_min_max: Option<(usize, usize)>,
    /// Beams without a return: not finite (+inf, NaN, a multi-echo beam without echo) or
    /// outside `[range_min, range_max]`; they become range 0, kestrel's "no return".
    pub no_return: u64,
    /// Scans whose `time_increment` is not a positive number: their beams all get the
    /// scan's stamp.
    pub without_beam_time: u64,
}

/// Why a scan cannot become a kestrel scan at all.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ScanError {
    /// More beams than [`LIDAR_SCAN_CAPACITY`].
    TooManyBeams(usize),
}

/// Scan message `index` as a kestrel scan, its stamp moved by `offset_ns`; `None` (counted)
/// when its stamp is before 1970.
pub fn lidar_scan(
    m: &ScanMsg,
    index: u64,
    offset_ns: i64,
    counts: &mut ScanCounts,
) -> Result<Option<Box<LidarScan>>, ScanError> {
    let n = m.ranges.len();
    if n > LIDAR_SCAN_CAPACITY {
        return Err(ScanError::TooManyBeams(n));
    }
    let Some(stamp) = m.header.stamp_ns.and_then(|s| s.checked_add_signed(offset_ns)) else {
        counts.refused.note(index, || "header.stamp is before 1970".into());
        return Ok(None);
    };
    let lo = if m.range_min.is_finite() { m.range_min.max(0.0) } else { 0.0 };
    let hi = if m.range_max.is_finite() && m.range_max > lo { m.range_max } else { f32::INFINITY };
    let per_beam_time = m.offsets_ns.len() == n && n > 0;
    let beam_time = per_beam_time || (m.time_increment.is_finite() && m.time_increment > 0.0);
    if !beam_time {
        counts.without_beam_time += 1;
    }
    let with_intensity = m.intensities.len() == n;
    let mut scan = LidarScan::boxed();
    scan.stamp_ns = stamp;
    scan.seq = index;
    if with_intensity {
        scan.flags |= LidarScan::FLAG_INTENSITY_VALID;
    }
    for (i, &r) in m.ranges.iter().enumerate() {
        let angle = match m.angles.get(i) {
            Some(&a) => f64::from(a),
            None => f64::from(m.angle_min) + i as f64 * f64::from(m.angle_increment),
        };
        let offset = if per_beam_time {
            m.offsets_ns[i]
        } else if beam_time {
            (i as f64 * f64::from(m.time_increment) * 1e9).round() as u32
        } else {
            0
        };
        let range = if r.is_finite() && r > 0.0 && r >= lo && r <= hi {
            r
        } else {
            counts.no_return += 1;
            0.0
        };
        let intensity = match m.intensities.get(i) {
            Some(&v) if with_intensity && v.is_finite() => v.round().clamp(0.0, f32::from(u16::MAX)) as u16,
            _ => 0,
        };
        scan.push(offset, angle as f32, range, intensity);
    }
    scan.duration_ns = scan.time_offset_ns[..n].iter().copied().max().map_or(0, u64::from);
    counts.beams += n as u64;
    counts.beams_min_max = Some(match counts.beams_min_max {
        None => (n, n),
        Some((lo, hi)) => (lo.min(n), hi.max(n)),
    });
    Ok(Some(scan))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::Header;

    fn imu(gyro: [f64; 3]) -> ImuMsg {
        ImuMsg {
            header: Header { stamp_ns: Some(5_000_000_000), frame_id: "imu".into() },
            angular_velocity: gyro,
            angular_velocity_cov0: 0.0,
            linear_acceleration: [0.0, 0.0, 1.0],
            linear_acceleration_cov0: 0.0,
        }
    }

    fn range(range: f32) -> RangeMsg {
        RangeMsg {
            header: Header { stamp_ns: Some(7_000_000_000), frame_id: "range".into() },
            radiation_type: 1,
            field_of_view: 0.0611,
            min_range: 0.1,
            max_range: 12.0,
            range,
        }
    }

    #[test]
    fn a_range_message_keeps_its_distance_and_rep_117_s_infinities_are_samples_that_are_not_valid() {
        let msgs = [range(1.27), range(f32::NEG_INFINITY), range(f32::INFINITY), range(f32::NAN), range(12.5)];
        let (samples, refused, invalid) = range_samples(msgs.iter());
        assert_eq!((samples.len(), refused.count, invalid), (5, 0, 4));
        let s = samples[0];
        assert!(s.is_valid());
        assert_eq!((s.stamp_ns, s.seq, s.distance_m), (7_000_000_000, 0, 1.27));
        assert_eq!((s.min_range_m, s.max_range_m, s.field_of_view_rad), (0.1, 12.0, 0.0611));
        assert!(samples[1..].iter().all(|s| !s.is_valid() && s.distance_m.is_finite()));
        let mut early = range(1.0);
        early.header.stamp_ns = None;
        let (samples, refused, _) = range_samples([early].iter());
        assert!(samples.is_empty() && refused.first.is_some_and(|f| f.contains("before 1970")));
    }

    #[test]
    fn a_non_finite_imu_message_is_refused_counted_and_named() {
        let msgs = [imu([0.1, 0.0, 0.0]), imu([0.0, f64::NAN, 0.0]), imu([0.0, 0.0, f64::INFINITY])];
        let units = Units { gyro_rad_s: 2.0, accel_m_s2: 9.80665 };
        let (samples, refused) = imu_samples(msgs.iter().map(|m| (0, m)), units);
        assert_eq!(samples.len(), 1);
        assert_eq!(samples[0].0.gyro_rad_s, [0.2, 0.0, 0.0]);
        assert_eq!(samples[0].0.accel_m_s2, [0.0, 0.0, 9.80665]);
        assert_eq!(refused.count, 2);
        let first = refused.first.expect("named");
        assert!(first.starts_with("message 1: angular_velocity.y is NaN"), "{first}");
    }

    #[test]
    fn beams_out_of_range_or_without_echo_are_no_return_and_beam_times_follow_time_increment() {
        let m = ScanMsg {
            header: Header { stamp_ns: Some(1_000), frame_id: "laser".into() },
            angle_min: -1.0,
            angle_increment: 0.5,
            time_increment: 0.001,
            scan_time: 0.1,
            range_min: 0.1,
            range_max: 10.0,
            ranges: vec![1.0, f32::INFINITY, f32::NAN, 0.05, 10.5, 2.0],
            intensities: vec![],
            angles: vec![],
            offsets_ns: vec![],
        };
        let mut counts = ScanCounts::default();
        let s = lidar_scan(&m, 4, 500, &mut counts).expect("fits").expect("stamped");
        assert_eq!((s.stamp_ns, s.seq, s.len()), (1_500, 4, 6));
        assert_eq!(&s.range_m[..6], &[1.0, 0.0, 0.0, 0.0, 0.0, 2.0]);
        assert_eq!(s.angle_rad[5], 1.5);
        assert_eq!((s.time_offset_ns[5], s.duration_ns), (5_000_000, 5_000_000));
        assert_eq!(counts.no_return, 4);
        assert_eq!(s.flags & LidarScan::FLAG_INTENSITY_VALID, 0);
        let big = ScanMsg { ranges: vec![1.0; LIDAR_SCAN_CAPACITY + 1], ..m };
        assert_eq!(lidar_scan(&big, 0, 0, &mut counts).err(), Some(ScanError::TooManyBeams(LIDAR_SCAN_CAPACITY + 1)));
    }
}
