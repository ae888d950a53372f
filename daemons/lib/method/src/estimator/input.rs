//! The one input stage of the estimator, live and offline: IMU samples and scans go to the
//! estimator in the order they happened, a scan right before the first IMU sample stamped
//! at or after its last point (the estimator needs the IMU up to a scan's end to deskew
//! and place it). The estimator daemon pushes what arrives on the bus; `kestrel process`
//! pushes a file's samples through [`replay`]. Both drive this code, so live and offline
//! agree by construction, not by comparison.
//!
//! Rangefinder samples wait the same way, for the IMU to pass their stamp, and go in before
//! the first IMU sample stamped after them (after the scans that ended by then): one stamped
//! like an IMU sample may arrive just before or just after it, and goes in after it either
//! way, so that live and offline agree.
//!
//! Scans wait in boxes allocated at start-up (a scan is 57 KB); nothing is allocated per
//! sample or scan.

use std::collections::VecDeque;

use kestrel_types::{ImuSample, LidarScan, Pose, RangeSample};

use super::{Estimator, EstimatorSink, PushError};

/// Scans held by default while the IMU catches up: 1.6 s of a 10 Hz LiDAR, far more than
/// the IMU's lead over the scans of any source kestrel reads.
pub const DEFAULT_SCAN_QUEUE: usize = 16;

/// Rangefinder samples held while the IMU catches up: 0.64 s of a 100 Hz sensor.
const RANGE_QUEUE: usize = 64;

/// An IMU sample without a newer one for this many ticks lets every held scan go in (the
/// IMU stopped; the scans should not wait for it forever).
const STALE_TICKS: u32 = 10;

/// The estimator behind its input order.
pub struct Input {
    estimator: Estimator,
    free: Vec<Box<LidarScan>>,
    waiting: VecDeque<Box<LidarScan>>,
    ranges: VecDeque<RangeSample>,
    last_imu_ns: u64,
    late: u64,
    ticks_without_imu: u32,
}

fn end_ns(scan: &LidarScan) -> u64 {
    scan.stamp_ns + scan.duration_ns
}

impl Input {
    /// The stage in front of `estimator`, with room for `scan_capacity` waiting scans (at
    /// least one).
    pub fn new(estimator: Estimator, scan_capacity: usize) -> Self {
        let capacity = scan_capacity.max(1);
        Self {
            estimator,
            free: (0..capacity).map(|_| LidarScan::boxed()).collect(),
            waiting: VecDeque::with_capacity(capacity),
            ranges: VecDeque::with_capacity(RANGE_QUEUE),
            last_imu_ns: 0,
            late: 0,
            ticks_without_imu: 0,
        }
    }

    /// The estimator, for its poses, counters and configuration.
    pub fn estimator(&self) -> &Estimator {
        &self.estimator
    }

    /// [`Estimator::resume`] on the estimator inside.
    pub fn resume(&mut self, checkpoint: &crate::estimator::Checkpoint) -> bool {
        self.estimator.resume(checkpoint)
    }

    /// True while a scan can be held without handing an older one to the estimator early.
    pub fn has_room(&self) -> bool {
        !self.free.is_empty()
    }

    /// True while a rangefinder sample can be held without handing an older one to the
    /// estimator early (a reader of a queue that is ahead, a replay's, takes no more).
    pub fn has_range_room(&self) -> bool {
        self.ranges.len() < RANGE_QUEUE
    }

    /// Scans that arrived after the IMU had passed their end (they went in at once).
    pub fn late_scans(&self) -> u64 {
        self.late
    }

    /// A scan arrived. One the IMU has already passed goes straight in (and is counted
    /// late); when every box is taken the oldest waiting scan goes in to make room.
    pub fn push_scan<S: EstimatorSink>(&mut self, scan: &LidarScan, sink: &mut S) -> Result<(), S::Error> {
        if end_ns(scan) < self.last_imu_ns && self.waiting.is_empty() {
            self.late += 1;
            return self.estimator.push_scan(scan, sink);
        }
        let (mut slot, result) = match self.free.pop() {
            Some(slot) => (slot, Ok(())),
            None => {
                let oldest = self.waiting.pop_front().expect("capacity is at least one");
                let r = self.estimator.push_scan(&oldest, sink);
                (oldest, r)
            }
        };
        slot.copy_from(scan);
        self.waiting.push_back(slot);
        result
    }

    /// A rangefinder sample arrived: held until an IMU sample stamped after it (one the IMU
    /// has passed goes straight in; when the queue is full its oldest goes in to make room).
    pub fn push_range(&mut self, sample: &RangeSample) {
        if sample.stamp_ns < self.last_imu_ns && self.ranges.is_empty() {
            self.estimator.push_range(sample);
            return;
        }
        if self.ranges.len() == RANGE_QUEUE
            && let Some(oldest) = self.ranges.pop_front()
        {
            self.estimator.push_range(&oldest);
        }
        self.ranges.push_back(*sample);
    }

    /// An IMU sample arrived: every scan that ended by its stamp goes in first, then the
    /// sample. Returns the live pose when this sample made one (not for a repeated stamp).
    pub fn push_imu<S: EstimatorSink>(
        &mut self,
        sample: &ImuSample,
        sink: &mut S,
    ) -> Result<Option<Pose>, PushError<S::Error>> {
        self.ticks_without_imu = 0;
        let released = self.release_until(sample.stamp_ns, sink);
        let pose = self.estimator.push_imu(sample, sink);
        released.map_err(PushError::Sink)?;
        let pose = pose?;
        Ok((pose.stamp_ns == sample.stamp_ns && pose.imu_seq == sample.seq).then_some(pose))
    }

    /// The caller's housekeeping tick: after ten ticks without an IMU sample the held
    /// scans go in.
    pub fn tick<S: EstimatorSink>(&mut self, sink: &mut S) -> Result<(), S::Error> {
        self.ticks_without_imu = self.ticks_without_imu.saturating_add(1);
        if self.ticks_without_imu >= STALE_TICKS { self.release_all(sink) } else { Ok(()) }
    }

    /// End of data: every held scan goes in, then everything the estimator holds becomes
    /// final.
    pub fn finish<S: EstimatorSink>(&mut self, sink: &mut S) -> Result<(), S::Error> {
        let released = self.release_all(sink);
        let finished = self.estimator.finish(sink);
        released.and(finished)
    }

    fn release_until<S: EstimatorSink>(&mut self, stamp_ns: u64, sink: &mut S) -> Result<(), S::Error> {
        self.last_imu_ns = self.last_imu_ns.max(stamp_ns);
        let mut result = Ok(());
        while self.waiting.front().is_some_and(|s| end_ns(s) <= stamp_ns) {
            let scan = self.waiting.pop_front().expect("front exists");
            result = result.and(self.estimator.push_scan(&scan, sink));
            self.free.push(scan);
        }
        while let Some(range) = self.ranges.front().filter(|r| r.stamp_ns < stamp_ns).copied() {
            self.ranges.pop_front();
            self.estimator.push_range(&range);
        }
        result
    }

    fn release_all<S: EstimatorSink>(&mut self, sink: &mut S) -> Result<(), S::Error> {
        let mut result = Ok(());
        while let Some(scan) = self.waiting.pop_front() {
            result = result.and(self.estimator.push_scan(&scan, sink));
            self.free.push(scan);
        }
        while let Some(range) = self.ranges.pop_front() {
            self.estimator.push_range(&range);
        }
        result
    }
}

/// Feeds recorded samples, scans and rangefinder samples (each in stamp order) through
/// `input` as they would have arrived live, a scan once the IMU reached its end, a
/// rangefinder sample before the first IMU sample stamped after it, then finishes. `on_pose` sees
/// the live pose and the raw pose of every sample that made one; refused samples go to
/// `on_refused` and are skipped. Returns the sink's first failure.
pub fn replay<S, I, L, R>(
    input: &mut Input,
    imu: I,
    scans: L,
    ranges: R,
    sink: &mut S,
    mut on_pose: impl FnMut(&Pose, &Pose),
    mut on_refused: impl FnMut(&super::EstimatorError),
) -> Result<(), S::Error>
where
    S: EstimatorSink,
    I: IntoIterator<Item = ImuSample>,
    L: IntoIterator,
    L::Item: AsRef<LidarScan>,
    R: IntoIterator<Item = RangeSample>,
{
    let mut scans = scans.into_iter().peekable();
    let mut ranges = ranges.into_iter().peekable();
    let mut failed = None;
    let mut keep = |r: Result<(), S::Error>| {
        if let Err(e) = r {
            failed.get_or_insert(e);
        }
    };
    for sample in imu {
        while let Some(scan) = scans.next_if(|s| end_ns(s.as_ref()) <= sample.stamp_ns) {
            keep(input.push_scan(scan.as_ref(), sink));
        }
        while let Some(range) = ranges.next_if(|r| r.stamp_ns < sample.stamp_ns) {
            input.push_range(&range);
        }
        match input.push_imu(&sample, sink) {
            Ok(Some(live)) => on_pose(&live, input.estimator().raw_pose()),
            Ok(None) => {}
            Err(PushError::Refused(e)) => on_refused(&e),
            Err(PushError::Sink(e)) => keep(Err(e)),
        }
    }
    for scan in scans {
        keep(input.push_scan(scan.as_ref(), sink));
    }
    for range in ranges {
        input.push_range(&range);
    }
    keep(input.finish(sink));
    failed.map_or(Ok(()), Err)
}

#[cfg(test)]
mod tests {
    use kestrel_types::{MotionEvent, PointChunkHeader, WorldPoint};

    use super::*;
    use crate::{Calibration, EstimatorConfig};

    /// Records the order in which the estimator saw scans relative to IMU samples.
    #[derive(Default)]
    struct Seen {
        points: Vec<u64>,
    }

    impl EstimatorSink for Seen {
        type Error = std::convert::Infallible;
        fn points(&mut self, header: &PointChunkHeader, _: &[WorldPoint]) -> Result<(), Self::Error> {
            self.points.push(header.scan_seq);
            Ok(())
        }
    }

    fn imu(seq: u64, stamp_ns: u64) -> ImuSample {
        ImuSample::new(stamp_ns, seq, [0.0; 3], [0.0, 0.0, 9.80665])
    }

    fn scan(seq: u64, stamp_ns: u64) -> Box<LidarScan> {
        let mut s = LidarScan::boxed();
        s.seq = seq;
        s.stamp_ns = stamp_ns;
        s.duration_ns = 100_000_000;
        s
    }

    fn input(capacity: usize) -> Input {
        let e = Estimator::new(EstimatorConfig::default(), &Calibration::identity()).expect("defaults");
        Input::new(e, capacity)
    }

    #[test]
    fn a_scan_waits_for_the_imu_to_pass_its_end() {
        let mut i = input(4);
        let mut sink = Seen::default();
        i.push_imu(&imu(0, 0), &mut sink).expect("ok");
        i.push_scan(&scan(7, 0), &mut sink).expect("ok");
        i.push_imu(&imu(1, 50_000_000), &mut sink).expect("ok");
        assert_eq!(i.estimator().stats().scans, 0, "the scan ends at 100 ms");
        i.push_imu(&imu(2, 100_000_000), &mut sink).expect("ok");
        assert_eq!(i.estimator().stats().scans, 1, "released before the sample at its end");
        assert_eq!(i.late_scans(), 0);
    }

    #[test]
    fn a_full_queue_hands_on_its_oldest_and_a_late_scan_goes_straight_in() {
        let mut i = input(2);
        let mut sink = Seen::default();
        i.push_imu(&imu(0, 1_000_000_000), &mut sink).expect("ok");
        i.push_scan(&scan(1, 0), &mut sink).expect("ok");
        assert_eq!((i.estimator().stats().scans, i.late_scans()), (1, 1), "ended before the IMU: late");
        for k in 0..3 {
            i.push_scan(&scan(10 + k, 2_000_000_000 + k * 100_000_000), &mut sink).expect("ok");
        }
        assert!(!i.has_room());
        assert_eq!(i.estimator().stats().scans, 2, "the third made the first go in");
        i.finish(&mut sink).expect("ok");
        assert_eq!(i.estimator().stats().scans, 4);
    }

    #[test]
    fn a_range_waits_for_the_imu_to_reach_its_stamp() {
        let mut i = input(4);
        let mut sink = Seen::default();
        i.push_imu(&imu(0, 0), &mut sink).expect("ok");
        let range = |seq, stamp_ns| RangeSample::new(stamp_ns, seq, 1.0, 0.1, 12.0);
        i.push_range(&range(0, 15_000_000));
        i.push_imu(&imu(1, 10_000_000), &mut sink).expect("ok");
        assert_eq!(i.estimator().stats().ranges, 0, "stamped after the IMU's 10 ms");
        i.push_imu(&imu(2, 20_000_000), &mut sink).expect("ok");
        assert_eq!(i.estimator().stats().ranges, 1, "in before the sample at 20 ms");
        i.push_range(&range(1, 5_000_000));
        assert_eq!(i.estimator().stats().ranges, 2, "one the IMU has passed goes straight in");
        // Stamped like the last IMU sample: it goes in after it, as it would have had it
        // arrived first.
        i.push_range(&range(2, 20_000_000));
        assert_eq!(i.estimator().stats().ranges, 2);
        i.push_imu(&imu(3, 30_000_000), &mut sink).expect("ok");
        assert_eq!(i.estimator().stats().ranges, 3);
        for k in 0..RANGE_QUEUE as u64 + 1 {
            i.push_range(&range(3 + k, 40_000_000 + k));
        }
        assert_eq!(i.estimator().stats().ranges, 4, "a full queue hands on its oldest");
        i.finish(&mut sink).expect("ok");
        assert_eq!(i.estimator().stats().ranges, RANGE_QUEUE as u64 + 4);
    }

    #[test]
    fn ticks_without_imu_release_the_held_scans() {
        let mut i = input(4);
        let mut sink = Seen::default();
        i.push_scan(&scan(1, 0), &mut sink).expect("ok");
        for _ in 0..STALE_TICKS - 1 {
            i.tick(&mut sink).expect("ok");
        }
        assert_eq!(i.estimator().stats().scans, 0);
        i.tick(&mut sink).expect("ok");
        assert_eq!(i.estimator().stats().scans, 1);
    }

    /// A sink that fails every motion event: the step still completes and says so.
    struct Refusing(u32);

    impl EstimatorSink for Refusing {
        type Error = &'static str;
        fn motion(&mut self, _: &MotionEvent) -> Result<(), Self::Error> {
            self.0 += 1;
            Err("gone")
        }
    }

    #[test]
    fn a_failing_sink_is_reported_and_the_estimator_moves_on() {
        let mut config = EstimatorConfig::default();
        config.standstill.mode = crate::standstill::StandstillMode::Imu;
        let e = Estimator::new(config, &Calibration::identity()).expect("valid");
        let mut i = Input::new(e, 1);
        let mut sink = Refusing(0);
        let mut failures = 0;
        // Two seconds still at 100 Hz: the IMU detector declares a standstill.
        for k in 0..200 {
            match i.push_imu(&imu(k, k * 10_000_000), &mut sink) {
                Ok(_) => {}
                Err(PushError::Sink("gone")) => failures += 1,
                Err(e) => panic!("{e:?}"),
            }
        }
        assert!(failures >= 1 && sink.0 == failures, "{failures} failures, {} events offered", sink.0);
        assert_eq!(i.estimator().stats().imu_samples, 200, "every sample went in");
    }
}
