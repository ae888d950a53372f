//! `kestrel decode --format NAME FILE`: decodes a raw byte capture of a sensor (what
//! `cat /dev/ttyUSB0 > capture.bin` gives) with the live drivers' parsers and prints one
//! JSON object per line — per revolution for LiDARs, per sample for IMUs, per distance for
//! rangefinders — then a summary
//! line with the packet, checksum-error and resync counts. Garbage is counted, never fatal.

use std::io::{BufWriter, Read, Write};
use std::path::PathBuf;

use anyhow::{Context, Result};
use kestrel_drivers::ld06::{Ld06Config, Ld06Decoder};
use kestrel_drivers::mavlink_imu::{ImuMessage, MavlinkConfig, MavlinkImuDecoder};
use kestrel_drivers::tfmini::{TfminiConfig, TfminiDecoder};
use kestrel_drivers::tlog::TlogDecoder;
use kestrel_drivers::witmotion::{WitmotionConfig, WitmotionDecoder};
use kestrel_drivers::ydlidar::{SampleFormat, YdlidarConfig, YdlidarDecoder};
use kestrel_drivers::{ArrivalClock, ParseStats, StreamDecoder};
use kestrel_types::{ImuFlags, ImuSample, LidarScan, RangeSample};
use serde::Serialize;

/// The protocols `decode` reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// YDLIDAR X2/X4 family (2-byte samples; `--sample-bytes 3` for intensity models).
    Ydlidar,
    /// LDROBOT LD06/LD19.
    Ld06,
    /// WitMotion WT901 family.
    Witmotion,
    /// MAVLink IMU messages (HIGHRES_IMU, SCALED_IMU*, RAW_IMU).
    Mavlink,
    /// A MAVLink telemetry log (.tlog of QGroundControl, Mission Planner, MAVProxy): each
    /// frame after its 8-byte receive time, which stamps the samples.
    Tlog,
    /// Benewake TFmini / TFmini Plus / TFmini-S / TF-Luna rangefinder frames.
    Tfmini,
}

/// MAVLink message choice on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Message {
    Auto,
    HighresImu,
    ScaledImu,
    ScaledImu2,
    ScaledImu3,
    RawImu,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The sensor protocol of the capture.
    #[arg(long, value_enum)]
    format: Format,
    /// The capture file (`-` for standard input).
    file: PathBuf,
    /// YDLIDAR: bytes per sample, 2 or 3 (intensity byte first).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(2..=3))]
    sample_bytes: u8,
    /// YDLIDAR: skip the triangulation angle correction (time-of-flight models).
    #[arg(long)]
    no_angle_correction: bool,
    /// WitMotion: accelerometer full scale, g.
    #[arg(long, default_value_t = 16.0)]
    accel_range_g: f64,
    /// WitMotion: gyro full scale, °/s.
    #[arg(long, default_value_t = 2000.0)]
    gyro_range_dps: f64,
    /// MAVLink: which message the samples come from.
    #[arg(long, value_enum, default_value_t = Message::Auto)]
    message: Message,
}

/// One revolution's line.
#[derive(Serialize)]
struct ScanLine {
    seq: u64,
    points: usize,
    valid: usize,
    min_range_m: Option<f32>,
    max_range_m: Option<f32>,
    incomplete: bool,
    duration_ms: f64,
    device_stamp_ns: u64,
    first_angle_rad: Option<f32>,
    last_angle_rad: Option<f32>,
}

fn scan_json(seq: u64, s: &LidarScan) -> String {
    let n = s.len();
    let valid = s.range_m[..n].iter().copied().filter(|&r| r > 0.0);
    let (count, min, max) = valid.fold((0usize, f32::INFINITY, 0.0f32), |(c, lo, hi), r| (c + 1, lo.min(r), hi.max(r)));
    let line = ScanLine {
        seq,
        points: n,
        valid: count,
        min_range_m: (count > 0).then_some(min),
        max_range_m: (count > 0).then_some(max),
        incomplete: s.flags & LidarScan::FLAG_INCOMPLETE != 0,
        duration_ms: s.duration_ns as f64 * 1e-6,
        device_stamp_ns: s.device_stamp_ns,
        first_angle_rad: (n > 0).then(|| s.angle_rad[0]),
        last_angle_rad: (n > 0).then(|| s.angle_rad[n - 1]),
    };
    serde_json::to_string(&line).unwrap_or_default()
}

/// One IMU sample's line; fields the sample does not have are left out.
#[derive(Serialize)]
struct SampleLine {
    seq: u64,
    /// The receive time a telemetry log gives, ns since the epoch (0 for a raw capture).
    #[serde(skip_serializing_if = "is_zero")]
    stamp_ns: u64,
    device_stamp_ns: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    gyro_rad_s: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    accel_m_s2: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    mag_ut: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    temperature_c: Option<f64>,
    flags: u32,
}

/// One rangefinder distance's line.
#[derive(Serialize)]
struct RangeLine {
    seq: u64,
    distance_m: f32,
    strength: f32,
    valid: bool,
}

fn range_json(seq: u64, s: &RangeSample) -> String {
    let line = RangeLine { seq, distance_m: s.distance_m, strength: s.strength, valid: s.is_valid() };
    serde_json::to_string(&line).unwrap_or_default()
}

fn is_zero(v: &u64) -> bool {
    *v == 0
}

fn sample_json(seq: u64, s: &ImuSample) -> String {
    let line = SampleLine {
        seq,
        stamp_ns: s.stamp_ns,
        device_stamp_ns: s.device_stamp_ns,
        gyro_rad_s: s.has(ImuFlags::GYRO_VALID).then_some(s.gyro_rad_s),
        accel_m_s2: s.has(ImuFlags::ACCEL_VALID).then_some(s.accel_m_s2),
        mag_ut: s.has(ImuFlags::MAG_VALID).then_some(s.mag_ut),
        temperature_c: s.has(ImuFlags::TEMPERATURE_VALID).then_some(s.temperature_c),
        flags: s.flags,
    };
    serde_json::to_string(&line).unwrap_or_default()
}

/// The last line.
#[derive(Serialize)]
struct Summary {
    summary: bool,
    bytes: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    revolutions: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    samples: Option<u64>,
    packets: u64,
    other_frames: u64,
    checksum_errors: u64,
    resyncs: u64,
    bytes_skipped: u64,
    malformed: u64,
    /// Telemetry logs: records with a valid frame.
    #[serde(skip_serializing_if = "Option::is_none")]
    records: Option<u64>,
    /// Telemetry logs: records whose time went back.
    #[serde(skip_serializing_if = "Option::is_none")]
    stamps_back: Option<u64>,
}

/// Feeds `input` through `decoder`, printing each item with `to_json`; returns the
/// counters, the items and the bytes read.
fn decode_all<D: StreamDecoder>(
    decoder: &mut D,
    input: &mut dyn Read,
    out: &mut dyn Write,
    to_json: fn(u64, &D::Item) -> String,
) -> Result<(ParseStats, u64, u64)> {
    let mut buf = vec![0u8; 64 * 1024];
    let mut seq = 0u64;
    let mut bytes = 0u64;
    let mut write_error = None;
    let mut emit = |item: &D::Item| {
        if write_error.is_none()
            && let Err(e) = writeln!(out, "{}", to_json(seq, item))
        {
            write_error = Some(e);
        }
        seq += 1;
    };
    loop {
        let n = match input.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e).context("reading the capture"),
        };
        bytes += n as u64;
        decoder.push(&buf[..n], 0, &mut emit);
    }
    decoder.finish(&mut emit);
    if let Some(e) = write_error {
        return Err(e).context("writing the output");
    }
    Ok((decoder.stats(), seq, bytes))
}

pub fn run(args: Args) -> Result<()> {
    let mut input: Box<dyn Read> = if args.file.as_os_str() == "-" {
        Box::new(std::io::stdin().lock())
    } else {
        Box::new(std::fs::File::open(&args.file).with_context(|| format!("opening {}", args.file.display()))?)
    };
    let stdout = std::io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    // A capture has no arrival times: stamps stay 0, device stamps are kept.
    let clock = ArrivalClock::with_byte_ns(0);
    let (stats, items, bytes, unit) = match args.format {
        Format::Ydlidar => {
            let config = YdlidarConfig {
                format: if args.sample_bytes == 3 { SampleFormat::IntensityDistance } else { SampleFormat::Distance },
                angle_correction: !args.no_angle_correction,
                ..YdlidarConfig::default()
            };
            let (s, n, b) = decode_all(&mut YdlidarDecoder::new(config, clock), &mut input, &mut out, scan_json)?;
            (s, n, b, "revolutions")
        }
        Format::Ld06 => {
            let (s, n, b) =
                decode_all(&mut Ld06Decoder::new(Ld06Config::default(), clock), &mut input, &mut out, scan_json)?;
            (s, n, b, "revolutions")
        }
        Format::Witmotion => {
            let config = WitmotionConfig { accel_range_g: args.accel_range_g, gyro_range_dps: args.gyro_range_dps };
            let (s, n, b) = decode_all(&mut WitmotionDecoder::new(config, clock), &mut input, &mut out, sample_json)?;
            (s, n, b, "samples")
        }
        Format::Mavlink => {
            let config = MavlinkConfig { message: imu_message(args.message), ..MavlinkConfig::default() };
            let (s, n, b) = decode_all(&mut MavlinkImuDecoder::new(config, clock), &mut input, &mut out, sample_json)?;
            (s, n, b, "samples")
        }
        Format::Tlog => return decode_tlog(args.message, &mut input, &mut out),
        Format::Tfmini => {
            let (s, n, b) =
                decode_all(&mut TfminiDecoder::new(TfminiConfig::default(), clock), &mut input, &mut out, range_json)?;
            (s, n, b, "samples")
        }
    };
    let summary = Summary {
        summary: true,
        bytes,
        revolutions: (unit == "revolutions").then_some(items),
        samples: (unit == "samples").then_some(items),
        packets: stats.frames_ok,
        other_frames: stats.frames_other,
        checksum_errors: stats.checksum_errors,
        resyncs: stats.resyncs,
        bytes_skipped: stats.bytes_skipped,
        malformed: stats.malformed,
        records: None,
        stamps_back: None,
    };
    let summary = serde_json::to_string(&summary).context("formatting the summary")?;
    writeln!(out, "{summary}").context("writing the output")?;
    out.flush().context("writing the output")?;
    Ok(())
}

fn imu_message(m: Message) -> ImuMessage {
    match m {
        Message::Auto => ImuMessage::Auto,
        Message::HighresImu => ImuMessage::HighresImu,
        Message::ScaledImu => ImuMessage::ScaledImu,
        Message::ScaledImu2 => ImuMessage::ScaledImu2,
        Message::ScaledImu3 => ImuMessage::ScaledImu3,
        Message::RawImu => ImuMessage::RawImu,
    }
}

/// A telemetry log: its records' frames through the MAVLink decoder, stamped with their
/// receive times.
fn decode_tlog(message: Message, input: &mut dyn Read, out: &mut dyn Write) -> Result<()> {
    let mut decoder = TlogDecoder::new(MavlinkConfig { message: imu_message(message), ..MavlinkConfig::default() });
    let (frames, samples, bytes) = decode_all(&mut decoder, input, out, sample_json)?;
    let log = decoder.stats();
    let summary = Summary {
        summary: true,
        bytes,
        revolutions: None,
        samples: Some(samples),
        packets: frames.frames_ok,
        other_frames: frames.frames_other,
        checksum_errors: log.checksum_errors,
        resyncs: frames.resyncs,
        bytes_skipped: log.bytes_skipped,
        malformed: frames.malformed,
        records: Some(log.records),
        stamps_back: Some(log.stamps_back),
    };
    writeln!(out, "{}", serde_json::to_string(&summary).context("formatting the summary")?)
        .context("writing the output")?;
    out.flush().context("writing the output")
}
