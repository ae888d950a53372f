//! The offline driving loop: IMU samples and scans from a recording or files, fed to the
//! estimator in the order they would have arrived live (a scan once its last point was
//! measured). `kestrel process` uses it for CSV files and recordings alike.

use kestrel_types::{ImuSample, LidarScan, Pose};

use super::{Estimator, EstimatorError, EstimatorSink};

/// Feeds every sample and scan to `estimator`, in time order, then finishes it. `on_pose`
/// sees the live pose and the raw pose of every accepted IMU sample. Samples the estimator
/// refuses go to `on_rejected` (and are skipped).
pub fn replay<S, I, L>(
    estimator: &mut Estimator,
    imu: I,
    scans: L,
    sink: &mut S,
    mut on_pose: impl FnMut(&Pose, &Pose),
    mut on_rejected: impl FnMut(&EstimatorError),
) where
    S: EstimatorSink,
    I: IntoIterator<Item = ImuSample>,
    L: IntoIterator,
    L::Item: AsRef<LidarScan>,
{
    let mut scans = scans.into_iter().peekable();
    let scan_end = |s: &LidarScan| s.stamp_ns + s.duration_ns;
    for sample in imu {
        while let Some(scan) = scans.next_if(|s| scan_end(s.as_ref()) <= sample.stamp_ns) {
            estimator.push_scan(scan.as_ref(), sink);
        }
        match estimator.push_imu(&sample, sink) {
            Ok(live) => {
                if live.stamp_ns == sample.stamp_ns && live.imu_seq == sample.seq {
                    on_pose(&live, estimator.raw_pose());
                }
            }
            Err(e) => on_rejected(&e),
        }
    }
    for scan in scans {
        estimator.push_scan(scan.as_ref(), sink);
    }
    estimator.finish(sink);
}
