//! Test encoders: the byte streams each sensor sends, for tests, fuzz seeds and pseudo-
//! terminal runs. They build frames from values (with valid checksums unless asked
//! otherwise); [`Corrupt`] then mixes in what real links do: garbage, cut frames, flipped
//! checksums. Not used on live data.

use crate::{ld06, tfmini, witmotion, ydlidar};

/// YDLIDAR angle field (check bit set) of `deg`.
pub fn ydlidar_angle_field(deg: f64) -> u16 {
    let q6 = (deg.rem_euclid(360.0) * 64.0).round() as u16 & 0x7FFF;
    (q6 << 1) | 1
}

/// A YDLIDAR packet. `samples` are `(intensity, distance word)`; the intensity is sent
/// only for [`ydlidar::SampleFormat::IntensityDistance`]. `start` sets CT bit 0.
pub fn ydlidar_packet(
    start: bool,
    fsa_deg: f64,
    lsa_deg: f64,
    samples: &[(u8, u16)],
    format: ydlidar::SampleFormat,
) -> Vec<u8> {
    assert!(!samples.is_empty() && samples.len() <= 255, "1..=255 samples");
    let mut p = vec![0xAA, 0x55, u8::from(start), samples.len() as u8];
    p.extend_from_slice(&ydlidar_angle_field(fsa_deg).to_le_bytes());
    p.extend_from_slice(&ydlidar_angle_field(lsa_deg).to_le_bytes());
    p.extend_from_slice(&[0, 0]);
    for &(intensity, word) in samples {
        if format == ydlidar::SampleFormat::IntensityDistance {
            p.push(intensity);
        }
        p.extend_from_slice(&word.to_le_bytes());
    }
    let cs = ydlidar::checksum(&p, format);
    p[8..10].copy_from_slice(&cs.to_le_bytes());
    p
}

/// One YDLIDAR revolution as the X2 sends it: a zero packet, then packets of `per_packet`
/// samples covering 0..360° evenly. `range_mm(angle_deg)` gives each sample's distance
/// (at the sensor's uncorrected angle); 0 is no return.
pub fn ydlidar_revolution(
    points: usize,
    per_packet: usize,
    format: ydlidar::SampleFormat,
    range_mm: impl Fn(f64) -> f64,
) -> Vec<u8> {
    let word = |d_mm: f64| -> u16 {
        match format {
            ydlidar::SampleFormat::Distance => (d_mm * 4.0).round().clamp(0.0, 65535.0) as u16,
            ydlidar::SampleFormat::IntensityDistance => (d_mm.round().clamp(0.0, 16383.0) as u16) << 2,
        }
    };
    let step = 360.0 / points as f64;
    let mut out = ydlidar_packet(true, 0.0, 0.0, &[(0, 0)], format);
    let mut i = 0;
    while i < points {
        let n = per_packet.min(points - i);
        let samples: Vec<(u8, u16)> = (i..i + n).map(|k| (100, word(range_mm(k as f64 * step)))).collect();
        out.extend(ydlidar_packet(false, i as f64 * step, (i + n - 1) as f64 * step, &samples, format));
        i += n;
    }
    out
}

/// An LD06/LD19 frame: angles in 0.01°, points `(distance mm, intensity)`.
pub fn ld06_frame(
    speed_deg_s: u16,
    start_cdeg: u16,
    points: &[(u16, u8); ld06::POINTS],
    end_cdeg: u16,
    timestamp_ms: u16,
) -> [u8; ld06::FRAME_LEN] {
    let mut f = [0u8; ld06::FRAME_LEN];
    f[0] = 0x54;
    f[1] = 0x2C;
    f[2..4].copy_from_slice(&speed_deg_s.to_le_bytes());
    f[4..6].copy_from_slice(&start_cdeg.to_le_bytes());
    for (i, &(d, intensity)) in points.iter().enumerate() {
        f[6 + 3 * i..8 + 3 * i].copy_from_slice(&d.to_le_bytes());
        f[8 + 3 * i] = intensity;
    }
    f[42..44].copy_from_slice(&end_cdeg.to_le_bytes());
    f[44..46].copy_from_slice(&timestamp_ms.to_le_bytes());
    f[46] = ld06::crc8(&f[..46]);
    f
}

/// One LD06 revolution of `frames` frames (12 points each) covering 0..360°, starting at
/// device time `t0_ms`, 100 ms per revolution.
pub fn ld06_revolution(frames: usize, t0_ms: u64, range_mm: impl Fn(f64) -> f64) -> Vec<u8> {
    let points = frames * ld06::POINTS;
    let step = 36000.0 / points as f64;
    let mut out = Vec::with_capacity(frames * ld06::FRAME_LEN);
    for k in 0..frames {
        let first = k * ld06::POINTS;
        let pts: [(u16, u8); ld06::POINTS] = core::array::from_fn(|i| {
            let a = (first + i) as f64 * step / 100.0;
            (range_mm(a).round().clamp(0.0, 65535.0) as u16, 200)
        });
        let start = (first as f64 * step).round() as u16;
        let end = ((first + ld06::POINTS - 1) as f64 * step).round() as u16;
        let t = ((t0_ms + (k as u64 * 100) / frames as u64) % ld06::TIMESTAMP_WRAP_MS) as u16;
        out.extend_from_slice(&ld06_frame(3600, start, &pts, end, t));
    }
    out
}

/// A TFmini-family frame: distance in cm, signal strength, raw temperature word.
pub fn tfmini_frame(distance_cm: u16, strength: u16, temperature: u16) -> [u8; tfmini::FRAME_LEN] {
    let mut f = [0u8; tfmini::FRAME_LEN];
    f[0] = 0x59;
    f[1] = 0x59;
    f[2..4].copy_from_slice(&distance_cm.to_le_bytes());
    f[4..6].copy_from_slice(&strength.to_le_bytes());
    f[6..8].copy_from_slice(&temperature.to_le_bytes());
    f[8] = tfmini::checksum(&f[..8]);
    f
}

/// A WitMotion frame of `kind` with four words.
pub fn witmotion_frame(kind: u8, words: [i16; 4]) -> [u8; witmotion::FRAME_LEN] {
    let mut f = [0u8; witmotion::FRAME_LEN];
    f[0] = 0x55;
    f[1] = kind;
    for (i, w) in words.iter().enumerate() {
        f[2 + 2 * i..4 + 2 * i].copy_from_slice(&w.to_le_bytes());
    }
    f[10] = witmotion::sum(&f[..10]);
    f
}

/// The acceleration and angular-rate frames of one WitMotion sample in counts.
pub fn witmotion_sample(accel: [i16; 3], temp_cdeg: i16, gyro: [i16; 3]) -> Vec<u8> {
    let mut v = witmotion_frame(witmotion::ACCEL, [accel[0], accel[1], accel[2], temp_cdeg]).to_vec();
    v.extend_from_slice(&witmotion_frame(witmotion::GYRO, [gyro[0], gyro[1], gyro[2], 0]));
    v
}

/// A MAVLink 2 frame of `msg` from system 1, component 1.
pub fn mavlink_v2(msg: &mavlink::dialects::ardupilotmega::MavMessage, sequence: u8) -> Vec<u8> {
    let header = mavlink::MavHeader { system_id: 1, component_id: 1, sequence };
    let mut raw = mavlink::MAVLinkV2MessageRaw::new();
    raw.serialize_message(header, msg);
    raw.raw_bytes().to_vec()
}

/// A MAVLink 1 frame of `msg` from system 1, component 1.
pub fn mavlink_v1(msg: &mavlink::dialects::ardupilotmega::MavMessage, sequence: u8) -> Vec<u8> {
    let header = mavlink::MavHeader { system_id: 1, component_id: 1, sequence };
    let mut raw = mavlink::MAVLinkV1MessageRaw::new();
    raw.serialize_message(header, msg);
    raw.raw_bytes().to_vec()
}

/// A Phidgets 1044 firmware-4xx report (64 bytes): `samples` of nine big-endian counts
/// (accel, gyro, mag), the flags byte, and the millisecond counter of the newest sample.
pub fn phidgets_v4_report(flags: u8, time_ms: u16, samples: &[[i16; 9]]) -> [u8; 64] {
    assert!(samples.len() <= 2, "at most 2 samples");
    let mut r = [0u8; 64];
    r[0] = samples.len() as u8;
    r[1] = flags;
    r[2..4].copy_from_slice(&time_ms.to_be_bytes());
    for (i, s) in samples.iter().enumerate() {
        for (k, v) in s.iter().enumerate() {
            r[4 + 18 * i + 2 * k..6 + 18 * i + 2 * k].copy_from_slice(&v.to_be_bytes());
        }
    }
    r
}

/// A Phidgets 1044 firmware-5xx report (64 bytes): g, °/s, gauss.
pub fn phidgets_v5_report(time_ms: u32, accel_g: [f32; 3], gyro_dps: [f32; 3], mag_gauss: [f32; 3]) -> [u8; 64] {
    let mut r = [0u8; 64];
    r[1..5].copy_from_slice(&time_ms.to_le_bytes());
    for k in 0..3 {
        r[5 + 4 * k..9 + 4 * k].copy_from_slice(&accel_g[k].to_le_bytes());
        r[17 + 4 * k..21 + 4 * k].copy_from_slice(&gyro_dps[k].to_le_bytes());
        r[29 + 4 * k..33 + 4 * k].copy_from_slice(&mag_gauss[k].to_le_bytes());
    }
    r
}

/// Mixes link faults into a stream of frames, and counts what it did, so a test can
/// predict the parser's counters.
#[derive(Debug, Default)]
pub struct Corrupt {
    /// The stream so far.
    pub bytes: Vec<u8>,
    /// Frames appended intact.
    pub intact: u64,
    /// Frames appended with their last (checksum) byte flipped.
    pub bad_checksum: u64,
    /// Runs of garbage appended.
    pub garbage_runs: u64,
    /// Frames cut short (only a prefix appended).
    pub truncated: u64,
}

impl Corrupt {
    /// An empty stream.
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends a frame unchanged.
    pub fn frame(&mut self, frame: &[u8]) -> &mut Self {
        self.bytes.extend_from_slice(frame);
        self.intact += 1;
        self
    }

    /// Appends a frame with its last byte inverted (for every kestrel protocol, part of the
    /// checksum, so the frame must fail it).
    pub fn bad_checksum(&mut self, frame: &[u8]) -> &mut Self {
        let mut f = frame.to_vec();
        if let Some(last) = f.last_mut() {
            *last ^= 0xFF;
        }
        self.bytes.extend_from_slice(&f);
        self.bad_checksum += 1;
        self
    }

    /// Appends `bytes` of garbage, none of which equals a byte in `avoid` (give the
    /// protocol's sync bytes, so the garbage cannot start a frame).
    pub fn garbage(&mut self, len: usize, seed: u64, avoid: &[u8]) -> &mut Self {
        let mut x = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        for _ in 0..len {
            loop {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                let b = (x >> 24) as u8;
                if !avoid.contains(&b) {
                    self.bytes.push(b);
                    break;
                }
            }
        }
        if len > 0 {
            self.garbage_runs += 1;
        }
        self
    }

    /// Appends the first `keep` bytes of a frame only (a cut-off frame).
    pub fn truncated(&mut self, frame: &[u8], keep: usize) -> &mut Self {
        self.bytes.extend_from_slice(&frame[..keep.min(frame.len())]);
        self.truncated += 1;
        self
    }
}
