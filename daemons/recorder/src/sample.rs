//! A sample of any kestrel topic, borrowed (what the writer takes) or owned (what the
//! reader gives back).

use kestrel_types::{
    Health, ImuSample, LidarScan, MotionEvent, PointChunkHeader, Pose, PoseChunkHeader, Stamped, Topic, WorldPoint,
};

/// A borrowed sample of one kestrel topic: what [`crate::RecordingWriter::write`] takes.
#[derive(Debug, Clone, Copy)]
pub enum SampleRef<'a> {
    /// `imu/raw`.
    Imu(&'a ImuSample),
    /// `lidar/scan`.
    Scan(&'a LidarScan),
    /// `pose/live`.
    Pose(&'a Pose),
    /// `motion`.
    Motion(&'a MotionEvent),
    /// `imu/health` or `lidar/health`.
    Health(&'a Health),
    /// `pose/corrected`: a chunk header and its poses.
    Poses(&'a PoseChunkHeader, &'a [Pose]),
    /// `points` or `map`: a chunk header and its points.
    Points(&'a PointChunkHeader, &'a [WorldPoint]),
}

/// An owned sample of one kestrel topic, decoded from a recording.
#[derive(Debug, Clone)]
pub enum Sample {
    /// `imu/raw`.
    Imu(ImuSample),
    /// `lidar/scan` (boxed: 57 KB).
    Scan(Box<LidarScan>),
    /// `pose/live`.
    Pose(Pose),
    /// `motion`.
    Motion(MotionEvent),
    /// `imu/health` or `lidar/health`.
    Health(Health),
    /// `pose/corrected`.
    Poses(PoseChunkHeader, Vec<Pose>),
    /// `points` or `map`.
    Points(PointChunkHeader, Vec<WorldPoint>),
}

impl PartialEq for SampleRef<'_> {
    fn eq(&self, other: &Self) -> bool {
        use SampleRef::*;
        match (self, other) {
            (Imu(a), Imu(b)) => a == b,
            (Scan(a), Scan(b)) => scans_equal(a, b),
            (Pose(a), Pose(b)) => a == b,
            (Motion(a), Motion(b)) => a == b,
            (Health(a), Health(b)) => a == b,
            (Poses(ha, a), Poses(hb, b)) => ha == hb && a == b,
            (Points(ha, a), Points(hb, b)) => ha == hb && a == b,
            _ => false,
        }
    }
}

impl PartialEq for Sample {
    fn eq(&self, other: &Self) -> bool {
        self.as_ref() == other.as_ref()
    }
}

/// Header and the first `point_count` points equal; the unused tail is not part of a scan.
fn scans_equal(a: &LidarScan, b: &LidarScan) -> bool {
    let n = a.len();
    a.stamp_ns == b.stamp_ns
        && a.device_stamp_ns == b.device_stamp_ns
        && a.seq == b.seq
        && a.duration_ns == b.duration_ns
        && a.point_count == b.point_count
        && a.flags == b.flags
        && a.time_offset_ns[..n] == b.time_offset_ns[..n]
        && a.angle_rad[..n].iter().map(|x| x.to_bits()).eq(b.angle_rad[..n].iter().map(|x| x.to_bits()))
        && a.range_m[..n].iter().map(|x| x.to_bits()).eq(b.range_m[..n].iter().map(|x| x.to_bits()))
        && a.intensity[..n] == b.intensity[..n]
}

impl<'a> SampleRef<'a> {
    /// The payload's (or chunk header's) `seq`.
    pub fn seq(&self) -> u64 {
        match self {
            SampleRef::Imu(s) => s.seq,
            SampleRef::Scan(s) => s.seq,
            SampleRef::Pose(s) => s.seq,
            SampleRef::Motion(s) => s.seq,
            SampleRef::Health(s) => s.seq,
            SampleRef::Poses(h, _) => h.seq,
            SampleRef::Points(h, _) => h.seq,
        }
    }

    /// The time the data refers to (chunks: their last stamp), `CLOCK_MONOTONIC` ns.
    pub fn stamp_ns(&self) -> u64 {
        match self {
            SampleRef::Imu(s) => s.stamp_ns(),
            SampleRef::Scan(s) => s.stamp_ns(),
            SampleRef::Pose(s) => s.stamp_ns(),
            SampleRef::Motion(s) => s.stamp_ns(),
            SampleRef::Health(s) => s.stamp_ns(),
            SampleRef::Poses(h, _) => h.stamp_ns(),
            SampleRef::Points(h, _) => h.stamp_ns(),
        }
    }

    /// True when this kind of sample travels on `topic`.
    pub fn fits(&self, topic: Topic) -> bool {
        matches!(
            (self, topic),
            (SampleRef::Imu(_), Topic::ImuRaw)
                | (SampleRef::Scan(_), Topic::LidarScan)
                | (SampleRef::Pose(_), Topic::PoseLive)
                | (SampleRef::Motion(_), Topic::Motion)
                | (SampleRef::Health(_), Topic::ImuHealth | Topic::LidarHealth)
                | (SampleRef::Poses(..), Topic::PoseCorrected)
                | (SampleRef::Points(..), Topic::Points | Topic::Map)
        )
    }

    /// The variant's name, for messages.
    pub fn kind_name(&self) -> &'static str {
        match self {
            SampleRef::Imu(_) => "ImuSample",
            SampleRef::Scan(_) => "LidarScan",
            SampleRef::Pose(_) => "Pose",
            SampleRef::Motion(_) => "MotionEvent",
            SampleRef::Health(_) => "Health",
            SampleRef::Poses(..) => "PoseChunkHeader + [Pose]",
            SampleRef::Points(..) => "PointChunkHeader + [WorldPoint]",
        }
    }
}

impl Sample {
    /// The sample borrowed, e.g. to write it to another recording or publish it.
    pub fn as_ref(&self) -> SampleRef<'_> {
        match self {
            Sample::Imu(s) => SampleRef::Imu(s),
            Sample::Scan(s) => SampleRef::Scan(s),
            Sample::Pose(s) => SampleRef::Pose(s),
            Sample::Motion(s) => SampleRef::Motion(s),
            Sample::Health(s) => SampleRef::Health(s),
            Sample::Poses(h, p) => SampleRef::Poses(h, p),
            Sample::Points(h, p) => SampleRef::Points(h, p),
        }
    }

    /// The payload's (or chunk header's) `seq`.
    pub fn seq(&self) -> u64 {
        self.as_ref().seq()
    }

    /// The time the data refers to, `CLOCK_MONOTONIC` ns.
    pub fn stamp_ns(&self) -> u64 {
        self.as_ref().stamp_ns()
    }
}
