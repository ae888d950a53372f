//! `kestrel export --rosbag2 RECORDING.mcap DIR`: a recording as a rosbag2 directory of only
//! ROS 2 messages, which `rosbags` and `ros2 bag` open (a kestrel recording mixes in its
//! lossless channels, so its MCAP profile cannot be `ros2`).
//!
//! Converted from the lossless channels, not copied from the ROS 2 mirror, so a recording
//! written without mirror channels, or imported from a bag, exports too. Every topic with a
//! ROS 2 type gets the mirror's type and messages ([`kestrel_recording::ros2`]), except that
//! a scan topic whose every scan has evenly spaced angles becomes `sensor_msgs/msg/LaserScan`
//! (a first pass over the file decides, so a topic has one type). Topics without a ROS 2
//! type (motion events, health) are left out and said so.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, Result};
use kestrel_recording::channels::{ros2_channel, ros2_type};
use kestrel_recording::ros2::{self, EVEN_ANGLE_TOLERANCE_RAD, LaserScanLimits, RosEncoder, RosType};
use kestrel_recording::rosbag2::{Rosbag2Writer, TopicId};
use kestrel_recording::{Recording, SampleRef};
use kestrel_types::{ChunkElement, ChunkHeader, ChunkRef, ChunkTopic, LidarScan, SamplePayload, SampleTopic, Topic};

use crate::recording_cli;

/// Write a recording as a rosbag2 directory.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Write a rosbag2 (MCAP storage, profile `ros2`, `metadata.yaml`); the only format.
    #[arg(long, required = true)]
    rosbag2: bool,
    /// The kestrel recording.
    #[arg(value_name = "RECORDING.mcap")]
    recording: PathBuf,
    /// The bag directory to create (never overwritten).
    #[arg(value_name = "DIR")]
    dir: PathBuf,
    /// Export a recording cut short (a killed recorder) up to the cut instead of failing.
    #[arg(long)]
    allow_truncated: bool,
}

/// The scan of a sample whose payload is a [`LidarScan`], whatever its topic.
fn as_scan(sample: SampleRef<'_>) -> Option<&LidarScan> {
    struct Scan;
    impl<'a> kestrel_types::SampleVisitor<'a> for Scan {
        type Output = Option<&'a LidarScan>;
        fn sample<T: SamplePayload>(self, _: SampleTopic<T>, value: &'a T) -> Self::Output {
            (value as &dyn core::any::Any).downcast_ref::<LidarScan>()
        }
        fn chunk<H: ChunkHeader, E: ChunkElement>(self, _: ChunkTopic<H, E>, _: ChunkRef<'a, H, E>) -> Self::Output {
            None
        }
    }
    sample.visit(Scan)
}

/// What the first pass learns about one scan topic.
#[derive(Debug, Default)]
struct ScanSurvey {
    scans: u64,
    /// The first scan whose angles are not evenly spaced: its seq.
    uneven_seq: Option<u64>,
    stamps: Vec<u64>,
    range_min_m: f32,
    range_max_m: f32,
}

impl ScanSurvey {
    fn add(&mut self, scan: &LidarScan) {
        if self.uneven_seq.is_none() && ros2::even_angles(scan, EVEN_ANGLE_TOLERANCE_RAD).is_none() {
            self.uneven_seq = Some(scan.seq);
        }
        self.stamps.push(scan.stamp_ns);
        for &r in scan.range_m[..scan.len()].iter().filter(|&&r| r > 0.0 && r.is_finite()) {
            self.range_min_m = if self.range_min_m == 0.0 { r } else { self.range_min_m.min(r) };
            self.range_max_m = self.range_max_m.max(r);
        }
        self.scans += 1;
    }

    /// The `LaserScan` fields kestrel scans do not carry: the median time between scan
    /// stamps, and the shortest and longest range seen on the topic (so no measurement is
    /// outside the limits).
    fn limits(&mut self) -> LaserScanLimits {
        self.stamps.sort_unstable();
        let mut periods: Vec<u64> = self.stamps.windows(2).map(|w| w[1] - w[0]).collect();
        periods.sort_unstable();
        let scan_time_s = periods.get(periods.len() / 2).map_or(0.0, |&ns| ns as f32 * 1e-9);
        LaserScanLimits { scan_time_s, range_min_m: self.range_min_m, range_max_m: self.range_max_m }
    }
}

/// Reads every lossless message of the recording, stopping at a cut when allowed.
fn for_each_message(
    rec: &Recording,
    allow_truncated: bool,
    what: &str,
    mut f: impl FnMut(&kestrel_recording::Message) -> Result<()>,
) -> Result<()> {
    let bar = recording_cli::progress(recording_cli::lossless_messages(rec), what);
    for m in rec.messages()? {
        match m {
            Ok(m) => f(&m)?,
            Err(e) => {
                bar.finish_and_clear();
                return recording_cli::stream_ended(e, allow_truncated);
            }
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(())
}

/// Runs `kestrel export`.
pub fn run(args: Args) -> Result<()> {
    let rec = recording_cli::open(&args.recording)?;
    // First pass: may each scan topic be a LaserScan?
    let mut surveys: BTreeMap<Topic, ScanSurvey> = BTreeMap::new();
    for_each_message(&rec, args.allow_truncated, "checking scans", |m| {
        if let Some(scan) = as_scan(m.sample.as_ref()) {
            surveys.entry(m.topic).or_default().add(scan);
        }
        Ok(())
    })?;
    let laser: BTreeMap<Topic, LaserScanLimits> =
        surveys.iter_mut().filter(|(_, s)| s.uneven_seq.is_none()).map(|(&t, s)| (t, s.limits())).collect();

    let mut bag = Rosbag2Writer::create(&args.dir)?;
    let mut ids: BTreeMap<Topic, TopicId> = BTreeMap::new();
    let mut skipped: BTreeMap<Topic, u64> = BTreeMap::new();
    let (mut encoder, mut buf) = (RosEncoder::new(), Vec::new());
    for_each_message(&rec, args.allow_truncated, "exporting", |m| {
        let sample = m.sample.as_ref();
        let Some(mirror) = ros2_type(m.topic) else {
            *skipped.entry(m.topic).or_default() += 1;
            return Ok(());
        };
        let ros_type = if laser.contains_key(&m.topic) { RosType::LaserScan } else { mirror };
        let id = match ids.get(&m.topic) {
            Some(&id) => id,
            None => *ids.entry(m.topic).or_insert(bag.add_topic(&ros2_channel(m.topic), ros_type)?),
        };
        if let (Some(limits), Some(scan)) = (laser.get(&m.topic), as_scan(sample)) {
            // The first pass found these angles even; an error here is a file changed since.
            let angles = ros2::even_angles(scan, EVEN_ANGLE_TOLERANCE_RAD)
                .with_context(|| format!("scan seq {} is no longer evenly spaced", scan.seq))?;
            encoder.laser_scan(scan, angles, *limits, &mut buf)?;
            bag.write(id, scan.seq as u32, m.log_time_ns, scan.stamp_ns, &buf)?;
            return Ok(());
        }
        let mut index = 0;
        while let Some((seq, stamp)) = encoder.encode(sample, index, &mut buf)? {
            bag.write(id, seq as u32, m.log_time_ns, stamp, &buf)?;
            index += 1;
        }
        Ok(())
    })?;
    let summary = bag.finish()?;

    println!(
        "wrote rosbag2 {} (metadata.yaml, {}: MCAP profile ros2, cdr, {} bytes): {} messages over {:.3} s",
        summary.dir.display(),
        summary.mcap.file_name().map(|n| n.to_string_lossy()).unwrap_or_default(),
        summary.mcap_bytes,
        summary.messages(),
        summary.duration_ns as f64 * 1e-9
    );
    for t in &summary.topics {
        let topic = Topic::ALL.into_iter().find(|&k| ros2_channel(k) == t.name);
        let note = match (topic.and_then(|k| laser.get(&k)), topic.and_then(|k| surveys.get(&k))) {
            (Some(l), _) => format!(
                "  (every scan's angles evenly spaced; no return = +inf (REP 117); scan_time {:.4} s = the median scan period, range_min/max {:.3}/{:.3} m = the extremes seen)",
                l.scan_time_s, l.range_min_m, l.range_max_m
            ),
            (None, Some(s)) => format!(
                "  (not LaserScan: scan seq {} has angles not evenly spaced within {EVEN_ANGLE_TOLERANCE_RAD} rad; a PointCloud2 of each scan, as the recording's ROS 2 mirror writes)",
                s.uneven_seq.unwrap_or_default()
            ),
            (None, None) => String::new(),
        };
        println!("  {:<16} {:<32} {:>8}{note}", t.name, t.ros_type.name(), t.messages);
    }
    for (topic, n) in &skipped {
        println!("  left out: {} ({n} samples): no ROS 2 message type", topic.path());
    }
    Ok(())
}
