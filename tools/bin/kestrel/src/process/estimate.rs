//! The one path of `kestrel process` for every source: the samples and scans through the
//! method's input stage (as the live daemon does), the rule that a result needs most of
//! the input, and the trajectory files.

use std::io::Write;
use std::path::Path;

use anyhow::{Context, Result, bail};
use kestrel_eval::trajectory::Trajectory;
use kestrel_method::estimator::{DEFAULT_SCAN_QUEUE, EstimatorStats, MatchStats, replay};
use kestrel_method::{Calibration, Estimator, EstimatorConfig, EstimatorSink, Input};
use kestrel_types::{
    ImuSample, LidarScan, MotionEvent, MotionEventKind, PointChunkHeader, Pose, RangeSample, WorldPoint,
};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// What a run produced.
#[derive(Debug, Default)]
pub struct Outcome {
    /// The corrected trajectory, every accepted IMU sample once.
    pub corrected: Vec<Pose>,
    /// The raw trajectory (no drift removal), one pose per accepted IMU sample.
    pub raw: Vec<Pose>,
    /// Standstill events.
    pub events: Vec<MotionEvent>,
    /// World points placed.
    pub points: u64,
    /// The world points with the `seq` of the scan each came from.
    pub cloud: Vec<(WorldPoint, u64)>,
    /// IMU samples the estimator refused, with the first reason.
    pub rejected: (u64, Option<String>),
    /// The estimator's counters.
    pub stats: EstimatorStats,
    /// The scan-matching correction's counters, when it ran.
    pub matches: Option<MatchStats>,
}

impl EstimatorSink for Outcome {
    type Error = std::convert::Infallible;
    fn motion(&mut self, event: &MotionEvent) -> Result<(), Self::Error> {
        self.events.push(*event);
        Ok(())
    }
    fn corrected(&mut self, poses: &[Pose]) -> Result<(), Self::Error> {
        self.corrected.extend_from_slice(poses);
        Ok(())
    }
    fn points(&mut self, header: &PointChunkHeader, points: &[WorldPoint]) -> Result<(), Self::Error> {
        self.points += points.len() as u64;
        self.cloud.extend(points.iter().map(|p| (*p, header.scan_seq)));
        Ok(())
    }
}

/// Drives one estimator over samples and scans in time order (the loop every offline input
/// shares). The input is borrowed, so that the same samples can be run again with other
/// settings (the standstill correction beside scan matching).
pub fn estimate(
    config: EstimatorConfig,
    calibration: &Calibration,
    imu: &[ImuSample],
    scans: &[Box<LidarScan>],
    ranges: &[RangeSample],
) -> Result<Outcome> {
    let n = imu.len();
    let mut input = Input::new(Estimator::new(config, calibration)?, DEFAULT_SCAN_QUEUE);
    let mut outcome =
        Outcome { raw: Vec::with_capacity(imu.len()), corrected: Vec::with_capacity(imu.len()), ..Outcome::default() };
    let mut raw = Vec::with_capacity(imu.len());
    let mut rejected = (0u64, None);
    let Ok(()) = replay(
        &mut input,
        imu.iter().copied(),
        scans,
        ranges.iter().copied(),
        &mut outcome,
        |_, r| raw.push(*r),
        |e| {
            rejected.0 += 1;
            rejected.1.get_or_insert_with(|| e.to_string());
        },
    );
    outcome.raw = raw;
    outcome.rejected = rejected;
    outcome.stats = input.estimator().stats();
    outcome.matches = input.estimator().match_stats();
    enough_data(n, &outcome)?;
    Ok(outcome)
}

/// A trajectory is only worth writing when most of the input went into it: more than half
/// of the IMU samples refused (NaN values, time going back) means the input is not what
/// the user thinks it is, and a path built on the rest would look like a result.
fn enough_data(given: usize, outcome: &Outcome) -> Result<()> {
    let (refused, first) = (outcome.rejected.0, outcome.rejected.1.as_deref().unwrap_or(""));
    if refused as usize * 2 > given {
        bail!(
            "the estimator refused {refused} of {given} IMU samples (first: {first}): no result is written from the rest"
        );
    }
    if outcome.stats.imu_samples < 2 {
        bail!("only {} of {given} IMU samples have distinct stamps: no trajectory to write", outcome.stats.imu_samples);
    }
    Ok(())
}

/// Writes `t_s,x,y,z,qw,qx,qy,qz`; a pose that is not finite is an error, never a row.
pub fn write_trajectory(path: &Path, poses: &[Pose]) -> Result<()> {
    if let Some(p) = poses.iter().find(|p| !p.position_m.iter().chain(&p.world_from_body).all(|v| v.is_finite())) {
        bail!(
            "{}: the pose at {} ns (IMU seq {}) is not finite: no trajectory is written",
            path.display(),
            p.stamp_ns,
            p.imu_seq
        );
    }
    let file = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = std::io::BufWriter::new(file);
    writeln!(w, "t_s,x,y,z,qw,qx,qy,qz")?;
    for p in poses {
        let [x, y, z] = p.position_m;
        let [qw, qx, qy, qz] = p.world_from_body;
        writeln!(w, "{:.9},{x:.6},{y:.6},{z:.6},{qw:.9},{qx:.9},{qy:.9},{qz:.9}", p.stamp_ns as f64 * 1e-9)?;
    }
    w.flush().with_context(|| format!("writing {}", path.display()))
}

/// The poses as a trajectory of the evaluation (times in s).
fn trajectory(poses: &[Pose]) -> Trajectory {
    Trajectory {
        t_s: poses.iter().map(|p| p.stamp_ns as f64 * 1e-9).collect(),
        position: poses.iter().map(|p| Vector3::from(p.position_m)).collect(),
        orientation: poses
            .iter()
            .map(|p| {
                let [w, x, y, z] = p.world_from_body;
                UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))
            })
            .collect(),
    }
}

/// The figure's title for the input file `input`.
pub fn plot_title(input: &Path) -> String {
    let name = input.file_name().map_or_else(|| input.display().to_string(), |n| n.to_string_lossy().into_owned());
    format!("kestrel process {name}: top view, from the first pose")
}

/// The file of the trajectories from above.
pub const PLOT: &str = "trajectories.png";

/// Writes the figure [`PLOT`] at `path`: the corrected trajectory from above with `other`
/// (another estimate of the same input) beside it, and on a second panel, on its own scale,
/// the IMU alone without drift removal (`raw`, when there is one). There is no truth to draw
/// on recorded data.
pub fn plot_trajectories(
    path: &Path,
    title: &str,
    (label, corrected): (&str, &[Pose]),
    other: Option<(&str, &[Pose])>,
    raw: Option<&[Pose]>,
) -> Result<()> {
    let other = other.map(|(name, poses)| (name, trajectory(poses)));
    let others: Vec<(&str, &Trajectory)> = other.iter().map(|(name, t)| (*name, t)).collect();
    // The figure's error names its file.
    Ok(kestrel_eval::plot::trajectories(
        path,
        None,
        (label, &trajectory(corrected)),
        &others,
        raw.map(trajectory).as_ref(),
        title,
    )?)
}

/// Path length and end-point distance from the start, m.
pub fn path_and_end(poses: &[Pose]) -> (f64, f64) {
    let p = |pose: &Pose| Vector3::from(pose.position_m);
    let path = poses.windows(2).map(|w| (p(&w[1]) - p(&w[0])).norm()).sum();
    let end = match (poses.first(), poses.last()) {
        (Some(a), Some(b)) => (p(b) - p(a)).norm(),
        _ => 0.0,
    };
    (path, end)
}

/// The standstills of `events` as `(began, ended)` in seconds after `t0_ns` (the first IMU
/// sample); `ended` is `None` for one still going at the end.
pub fn standstills(events: &[MotionEvent], t0_ns: u64) -> Vec<(f64, Option<f64>)> {
    let s = |ns: u64| ns.saturating_sub(t0_ns) as f64 * 1e-9;
    let mut out: Vec<(f64, Option<f64>)> = Vec::new();
    for e in events {
        match e.event_kind() {
            Some(MotionEventKind::StandstillBegan) => out.push((s(e.event_time_ns), None)),
            Some(MotionEventKind::StandstillEnded) => {
                if let Some(last) = out.last_mut().filter(|l| l.1.is_none()) {
                    last.1 = Some(s(e.event_time_ns));
                }
            }
            None => {}
        }
    }
    out
}

/// The summary's line saying which correction ran and, for scan matching, what became of
/// the scans.
pub fn correction_line(matches: Option<&MatchStats>) -> String {
    match matches {
        None => "correction: standstill (velocity drift removed at each standstill)".to_string(),
        Some(m) => {
            let ranges = if m.ranges + m.ranges_refused + m.ranges_skipped > 0 {
                format!(
                    "; rangefinder heights fused {}, refused {}, not used {}",
                    m.ranges, m.ranges_refused, m.ranges_skipped
                )
            } else {
                String::new()
            };
            format!(
                "correction: scan-matching ({} scans fused, {} of them with a weak direction; {} refused by the filter ({} of them in a run of refusals, which widened it), {} unmatched, {} submap restarts; {} points of horizontal surfaces left out; {} points where the submap saw through left out (people walking by); floor height fused from {} scans, refused in {}{ranges})",
                m.fused,
                m.degenerate,
                m.refused,
                m.widened,
                m.failed,
                m.resets,
                m.horizontal,
                m.moved_in,
                m.floors,
                m.floors_refused
            )
        }
    }
}

/// The summary's line about gaps in the IMU's time (`integrator.max_gap_s`), if there were any.
pub fn gaps_line(stats: &EstimatorStats) -> Option<String> {
    (stats.imu_gaps > 0).then(|| {
        format!(
            "IMU gaps: {} (longest {:.3} s), each integrated as one sample interval, not at the last velocity",
            stats.imu_gaps,
            stats.longest_imu_gap_ns as f64 * 1e-9
        )
    })
}

/// The standstills as the summary prints them: `0.000–2.135 s, 4.200 s–end`, the first
/// eight.
pub fn standstills_line(intervals: &[(f64, Option<f64>)]) -> String {
    let mut parts: Vec<String> = intervals
        .iter()
        .take(8)
        .map(|(a, b)| match b {
            Some(b) => format!("{a:.3}–{b:.3} s"),
            None => format!("{a:.3} s–end"),
        })
        .collect();
    if intervals.len() > 8 {
        parts.push(format!("{} more", intervals.len() - 8));
    }
    if parts.is_empty() { String::new() } else { format!(" ({} after the first IMU sample)", parts.join(", ")) }
}
