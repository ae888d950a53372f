//! What `replay`, `info` and `process` share about recordings: opening one, the progress
//! bar, and the one rule for a file that is cut short.

use std::path::Path;
use std::time::Duration;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use kestrel_recording::{ReadError, Recording};

/// Opens `path` as a recording (an error names the file and what is wrong with it).
pub fn open(path: &Path) -> Result<Recording> {
    Recording::open(path).with_context(|| format!("opening recording {}", path.display()))
}

/// Messages on the lossless channels by the summary, when the file has one.
pub fn lossless_messages(rec: &Recording) -> Option<u64> {
    let summary = rec.summary()?;
    let stats = summary.stats.as_ref()?;
    Some(
        summary
            .channels
            .iter()
            .filter(|(_, c)| kestrel_recording::reader::kestrel_topic(c).is_some())
            .map(|(id, _)| stats.channel_message_counts.get(id).copied().unwrap_or(0))
            .sum(),
    )
}

/// A progress bar on stderr (drawn only on a terminal) over `total` items, or a spinner.
pub fn progress(total: Option<u64>, what: &str) -> ProgressBar {
    let bar = match total {
        Some(n) => ProgressBar::new(n),
        None => ProgressBar::new_spinner(),
    };
    let template = if total.is_some() {
        "{prefix} [{elapsed_precise}] {wide_bar} {pos}/{len} ({per_sec}, eta {eta})"
    } else {
        "{prefix} [{elapsed_precise}] {spinner} {pos} ({per_sec})"
    };
    if let Ok(style) = ProgressStyle::with_template(template) {
        bar.set_style(style);
    }
    bar.set_prefix(what.to_string());
    bar.enable_steady_tick(Duration::from_millis(200));
    bar
}

/// The message stream ended in `e`. A file cut short (a killed recorder) is an error
/// unless `allow_truncated`, which keeps everything before the cut with a warning; any
/// other damage is always an error.
pub fn stream_ended(e: ReadError, allow_truncated: bool) -> Result<()> {
    if allow_truncated && e.is_truncated() {
        eprintln!("kestrel: warning: {e}; used everything before the cut (--allow-truncated)");
        return Ok(());
    }
    let hint = if e.is_truncated() { " (--allow-truncated uses the complete part)" } else { "" };
    Err(anyhow::Error::new(e)).context(format!("reading the recording{hint}"))
}

/// Reads every lossless message of `rec` once, without using it, and returns how many
/// there are (before the cut, with `allow_truncated`): commands that act on samples
/// (`replay` publishes them) check the whole file first, so that a damaged file is an error
/// before anything happened, not after half of it went out.
pub fn check_whole(rec: &Recording, allow_truncated: bool) -> Result<u64> {
    let bar = progress(lossless_messages(rec), "checking");
    let mut n = 0u64;
    let mut end = None;
    for m in rec.messages()? {
        match m {
            Ok(_) => n += 1,
            Err(e) => {
                end = Some(e);
                break;
            }
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    if let Some(e) = end {
        stream_ended(e, allow_truncated)?;
    }
    Ok(n)
}

/// The IMU samples of a recording's lossless `imu/raw` channel, sorted by stamp, and those
/// left out because a value is not finite.
#[derive(Debug)]
pub struct ImuChannel {
    /// The samples with finite values, sorted by stamp.
    pub samples: Vec<kestrel_types::ImuSample>,
    /// Samples left out for a NaN or infinite value.
    pub non_finite: u64,
    /// The `seq` of the first of them.
    pub first_non_finite_seq: Option<u64>,
}

/// The IMU samples of a recording's lossless `imu/raw` channel, sorted by stamp, with a
/// progress bar; samples with a value that is not finite are skipped with a warning.
pub fn read_imu(path: &Path, allow_truncated: bool) -> Result<Vec<kestrel_types::ImuSample>> {
    let channel = read_imu_channel(path, allow_truncated)?;
    if let Some(seq) = channel.first_non_finite_seq {
        eprintln!(
            "kestrel: warning: {}: {} IMU samples skipped because a value is not a finite number (first: seq {seq})",
            path.display(),
            channel.non_finite
        );
    }
    Ok(channel.samples)
}

/// [`read_imu`] that leaves what to do about non-finite samples to the caller.
pub fn read_imu_channel(path: &Path, allow_truncated: bool) -> Result<ImuChannel> {
    let rec = open(path)?;
    let bar = progress(lossless_messages(&rec), "reading");
    let mut imu = Vec::new();
    let mut end = None;
    let (mut non_finite, mut first_seq) = (0u64, None);
    for m in rec.messages()? {
        bar.inc(1);
        match m {
            Ok(kestrel_recording::Message { sample: kestrel_recording::Sample::ImuRaw(s), .. })
                if !s.gyro_rad_s.iter().chain(&s.accel_m_s2).all(|v| v.is_finite()) =>
            {
                non_finite += 1;
                first_seq.get_or_insert(s.seq);
            }
            Ok(kestrel_recording::Message { sample: kestrel_recording::Sample::ImuRaw(s), .. }) => imu.push(s),
            Ok(_) => {}
            Err(e) => {
                end = Some(e);
                break;
            }
        }
    }
    bar.finish_and_clear();
    if let Some(e) = end {
        stream_ended(e, allow_truncated)?;
    }
    imu.sort_by_key(|s| s.stamp_ns);
    Ok(ImuChannel { samples: imu, non_finite, first_non_finite_seq: first_seq })
}
