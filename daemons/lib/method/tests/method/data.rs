//! Readers for the shared real datasets. Paths resolve from the crate so that CI, which
//! clones the repository beside `shared/`, finds them too.

use std::path::PathBuf;

use kestrel_types::LidarScan;

/// `../shared/data/<rel>` seen from the repository root.
pub fn path(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../../shared/data").join(rel)
}

/// Rows of numbers of a CSV file; a first row that is not numeric (a header) and `#` lines
/// are skipped.
pub fn numeric_rows(rel: &str) -> Vec<Vec<f64>> {
    let p = path(rel);
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .comment(Some(b'#'))
        .flexible(true)
        .from_path(&p)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let mut rows = Vec::new();
    for record in reader.records() {
        let record = record.unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        let parsed: Result<Vec<f64>, _> = record.iter().map(|f| f.trim().parse::<f64>()).collect();
        match parsed {
            Ok(row) => rows.push(row),
            Err(_) if rows.is_empty() => {} // header
            Err(e) => panic!("{}: bad row {record:?}: {e}", p.display()),
        }
    }
    rows
}

/// The demo's scans as kestrel revolutions (angle per point from the header line, point
/// times from the time increment; 0, inf and NaN are no return).
pub fn demo_scans() -> Vec<Box<LidarScan>> {
    let path = path("scan_tools_demo/scan.csv");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header = text.lines().next().expect("header line");
    let values: Vec<f64> = header
        .split('=')
        .nth(1)
        .expect("values after =")
        .split(',')
        .map(|v| v.trim().parse().expect("number"))
        .collect();
    let (angle_min, increment, time_increment) = (values[0], values[2], values[3]);
    numeric_rows("scan_tools_demo/scan.csv")
        .iter()
        .enumerate()
        .map(|(k, row)| {
            let n = row[2] as usize;
            let mut scan = LidarScan::boxed();
            scan.stamp_ns = (row[0] * 1e9).round() as u64;
            scan.seq = k as u64;
            scan.duration_ns = ((n.saturating_sub(1)) as f64 * time_increment * 1e9) as u64;
            for (i, &r) in row[3..3 + n].iter().enumerate() {
                let range = if r.is_finite() && r > 0.0 { r as f32 } else { 0.0 };
                let t = (i as f64 * time_increment * 1e9) as u32;
                scan.push(t, (angle_min + i as f64 * increment) as f32, range, 0);
            }
            scan
        })
        .collect()
}

/// The real demo scans with a synthetic 400 Hz IMU on the same clock: at rest while the
/// scans are (0–30, 334–359), accelerating back and forth along x in between, with a little
/// deterministic noise. For pipeline tests that need both sensors.
pub fn lidar_scenario() -> (Vec<kestrel_types::ImuSample>, Vec<Box<LidarScan>>) {
    let scans = demo_scans();
    let start = scans[0].stamp_ns - 500_000_000;
    let end = scans[scans.len() - 1].stamp_ns + scans[scans.len() - 1].duration_ns + 500_000_000;
    let (move_from, move_to) = (scans[31].stamp_ns, scans[333].stamp_ns + scans[333].duration_ns);
    let mut lcg = 1u64;
    let mut noise = move || {
        lcg = lcg.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((lcg >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.02
    };
    let mut imu = Vec::new();
    let mut t = start;
    let mut seq = 0;
    while t <= end {
        let a = if t > move_from && t < move_to {
            let s = (t - move_from) as f64 * 1e-9;
            0.5 * (std::f64::consts::TAU * s / 4.0).sin()
        } else {
            0.0
        };
        let gyro = [noise() * 0.1, noise() * 0.1, noise() * 0.1];
        let accel = [a + noise(), noise(), 9.80665 + noise()];
        imu.push(kestrel_types::ImuSample::new(t, seq, gyro, accel));
        seq += 1;
        t += 2_500_000;
    }
    (imu, scans)
}
