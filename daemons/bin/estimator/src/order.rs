//! Holding scans until the IMU has passed their end, so the estimator sees samples and
//! scans in the order `kestrel process` feeds them: a scan right before the first IMU
//! sample stamped at or after its last point.

use std::collections::VecDeque;

use kestrel_method::{Estimator, EstimatorSink};
use kestrel_types::LidarScan;

/// Scans waiting for the IMU, in preallocated boxes (a scan is 57 KB; none is allocated
/// after start-up).
pub struct ScanQueue {
    free: Vec<Box<LidarScan>>,
    waiting: VecDeque<Box<LidarScan>>,
    last_imu_ns: u64,
    late: u64,
    ticks_without_imu: u32,
}

fn end_ns(scan: &LidarScan) -> u64 {
    scan.stamp_ns + scan.duration_ns
}

impl ScanQueue {
    /// Room for `capacity` scans.
    pub fn new(capacity: usize) -> Self {
        Self {
            free: (0..capacity).map(|_| LidarScan::boxed()).collect(),
            waiting: VecDeque::with_capacity(capacity),
            last_imu_ns: 0,
            late: 0,
            ticks_without_imu: 0,
        }
    }

    /// A scan arrived. A scan the IMU has already passed goes straight in (and is counted
    /// late); when the queue is full the oldest scan goes in to make room.
    pub fn push(&mut self, scan: &LidarScan, estimator: &mut Estimator, sink: &mut impl EstimatorSink) {
        if end_ns(scan) < self.last_imu_ns && self.waiting.is_empty() {
            self.late += 1;
            estimator.push_scan(scan, sink);
            return;
        }
        let mut slot = match self.free.pop() {
            Some(slot) => slot,
            None => match self.waiting.pop_front() {
                Some(oldest) => {
                    estimator.push_scan(&oldest, sink);
                    oldest
                }
                // Capacity 0 cannot be configured; hand the scan straight on all the same.
                None => {
                    estimator.push_scan(scan, sink);
                    return;
                }
            },
        };
        slot.copy_from(scan);
        self.waiting.push_back(slot);
    }

    /// True while a scan can be queued without handing an older one to the estimator early.
    pub fn has_room(&self) -> bool {
        !self.free.is_empty()
    }

    /// The next IMU sample is stamped `stamp_ns`: every scan that ended by then goes in.
    pub fn release_until(&mut self, stamp_ns: u64, estimator: &mut Estimator, sink: &mut impl EstimatorSink) {
        self.last_imu_ns = self.last_imu_ns.max(stamp_ns);
        self.ticks_without_imu = 0;
        while self.waiting.front().is_some_and(|s| end_ns(s) <= stamp_ns) {
            if let Some(scan) = self.waiting.pop_front() {
                estimator.push_scan(&scan, sink);
                self.free.push(scan);
            }
        }
    }

    /// Called every tick: after ten ticks without an IMU sample the held scans go in.
    pub fn release_stale(&mut self, estimator: &mut Estimator, sink: &mut impl EstimatorSink) {
        self.ticks_without_imu = self.ticks_without_imu.saturating_add(1);
        if self.ticks_without_imu >= 10 {
            self.release_all(estimator, sink);
        }
    }

    /// Every held scan goes in.
    pub fn release_all(&mut self, estimator: &mut Estimator, sink: &mut impl EstimatorSink) {
        while let Some(scan) = self.waiting.pop_front() {
            estimator.push_scan(&scan, sink);
            self.free.push(scan);
        }
    }

    /// Scans that arrived after the IMU had passed their end.
    pub fn late(&self) -> u64 {
        self.late
    }
}
