//! The scans of the current motion phase, held until the trajectory under them is final,
//! then projected into the world point by point at each point's own time.

use kestrel_types::{Frame, LIDAR_SCAN_CAPACITY, LidarScan, PointChunkHeader, WorldPoint};
use nalgebra::Isometry3;

use super::config::ScanBufferConfig;
use crate::integrator::TrajectorySample;
use crate::projection::{self, ProjectionConfig};

#[derive(Debug, Clone, Copy, Default)]
struct PendingPoint {
    t_ns: u64,
    angle_rad: f32,
    range_m: f32,
    intensity: u16,
}

#[derive(Debug, Clone, Copy, Default)]
struct PendingScan {
    seq: u64,
    /// Points of this scan: `points[first..first + count]`.
    first: usize,
    count: usize,
}

/// Preallocated pending scans and the scratch chunk they are projected into.
#[derive(Debug, Clone)]
pub struct ScanBuffer {
    points: Vec<PendingPoint>,
    scans: Vec<PendingScan>,
    chunk: Vec<WorldPoint>,
    min_range_m: f32,
    max_range_m: f32,
    dropped_scans: u64,
    dropped_points: u64,
}

impl ScanBuffer {
    /// Allocates the buffers.
    pub fn new(config: &ScanBufferConfig, projection: &ProjectionConfig) -> Self {
        Self {
            points: Vec::with_capacity(config.max_points),
            scans: Vec::with_capacity(config.max_scans),
            chunk: Vec::with_capacity(LIDAR_SCAN_CAPACITY),
            min_range_m: projection.min_range_m as f32,
            max_range_m: projection.max_range_m.min(f64::from(f32::MAX)) as f32,
            dropped_scans: 0,
            dropped_points: 0,
        }
    }

    /// Scans dropped because the buffer was full.
    pub fn dropped_scans(&self) -> u64 {
        self.dropped_scans
    }

    /// Points dropped because no trajectory was held at their time.
    pub fn dropped_points(&self) -> u64 {
        self.dropped_points
    }

    fn drop_oldest(&mut self) {
        if self.scans.is_empty() {
            return;
        }
        let n = self.scans[0].count;
        self.points.drain(..n);
        self.scans.remove(0);
        for s in &mut self.scans {
            s.first -= n;
        }
        self.dropped_scans += 1;
    }

    /// Holds the returns of `scan`, dropping the oldest scans when full. Allocation-free.
    pub fn push(&mut self, scan: &LidarScan) {
        let returns =
            scan.returns().filter(|r| r.2.is_finite() && r.2 >= self.min_range_m && r.2 <= self.max_range_m).count();
        while !self.scans.is_empty()
            && (self.scans.len() == self.scans.capacity() || self.points.len() + returns > self.points.capacity())
        {
            self.drop_oldest();
        }
        let first = self.points.len();
        for (dt, angle_rad, range_m, intensity) in scan.returns() {
            if !(range_m.is_finite() && range_m >= self.min_range_m && range_m <= self.max_range_m)
                || self.points.len() == self.points.capacity()
            {
                continue;
            }
            self.points.push(PendingPoint { t_ns: scan.stamp_ns + u64::from(dt), angle_rad, range_m, intensity });
        }
        self.scans.push(PendingScan { seq: scan.seq, first, count: self.points.len() - first });
    }

    /// Projects every held point at or before the last of `trajectory` (final samples,
    /// sorted), one chunk per scan into `emit`, and forgets those points. Points before the
    /// first sample cannot be placed and are dropped.
    pub fn project_until(
        &mut self,
        trajectory: &[TrajectorySample],
        body_from_lidar: &Isometry3<f64>,
        correction_epoch: u32,
        chunk_seq: &mut u64,
        mut emit: impl FnMut(&PointChunkHeader, &[WorldPoint]),
    ) {
        let (Some(first), Some(last)) = (trajectory.first(), trajectory.last()) else {
            return;
        };
        let (t_first, t_last) = (first.t_ns, last.t_ns);
        let mut write = 0;
        let mut kept_scans = 0;
        for si in 0..self.scans.len() {
            let scan = self.scans[si];
            self.chunk.clear();
            let (mut lo, mut hi) = (u64::MAX, 0);
            let kept_from = write;
            for pi in scan.first..scan.first + scan.count {
                let p = self.points[pi];
                if p.t_ns > t_last {
                    self.points[write] = p;
                    write += 1;
                    continue;
                }
                if p.t_ns < t_first {
                    self.dropped_points += 1;
                    continue;
                }
                let Some(world_from_body) = projection::interpolate(trajectory, p.t_ns) else {
                    self.dropped_points += 1;
                    continue;
                };
                let in_lidar = projection::point_in_lidar(f64::from(p.angle_rad), f64::from(p.range_m));
                let w = projection::point_in_world(&world_from_body, body_from_lidar, &in_lidar);
                self.chunk.push(WorldPoint {
                    position_m: [w.x as f32, w.y as f32, w.z as f32],
                    intensity: f32::from(p.intensity),
                });
                lo = lo.min(p.t_ns);
                hi = hi.max(p.t_ns);
            }
            if !self.chunk.is_empty() {
                *chunk_seq += 1;
                let header = PointChunkHeader {
                    seq: *chunk_seq,
                    first_stamp_ns: lo,
                    last_stamp_ns: hi,
                    scan_seq: scan.seq,
                    frame: Frame::World as u32,
                    point_count: self.chunk.len() as u32,
                    correction_epoch,
                    voxel_um: 0,
                };
                emit(&header, &self.chunk);
            }
            let left = write - kept_from;
            if left > 0 {
                self.scans[kept_scans] = PendingScan { seq: scan.seq, first: kept_from, count: left };
                kept_scans += 1;
            }
        }
        self.points.truncate(write);
        self.scans.truncate(kept_scans);
    }
}
