//! Reading IMU data from files for the offline commands: the kestrel IMU CSV
//! (`t_s,gx,gy,gz,ax,ay,az`, header optional) and the two-file ASCII format of imu_tk
//! (`t_s x y z` per line, one file per sensor). Parsing happens here, once; the method
//! crate only sees typed samples.

use std::path::Path;

use anyhow::{Context, Result, bail};
use clap::ValueEnum;
use kestrel_types::ImuSample;

/// Unit of the gyro columns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum GyroUnit {
    /// From the header (`deg/s` in a column name means degrees), else rad/s.
    Auto,
    /// Radians per second.
    RadS,
    /// Degrees per second.
    DegS,
}

/// Unit of the accelerometer columns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum AccelUnit {
    /// From the header (`(g)` in a column name means g), else m/s².
    Auto,
    /// Metres per second squared.
    MS2,
    /// Standard gravities (9.80665 m/s²).
    G,
    /// Centimetres per second squared (gal).
    CmS2,
}

impl GyroUnit {
    /// rad/s per unit; `None` for `Auto` (the file decides).
    pub fn rad_s(self) -> Option<f64> {
        match self {
            Self::Auto => None,
            Self::RadS => Some(1.0),
            Self::DegS => Some(1f64.to_radians()),
        }
    }
}

impl AccelUnit {
    /// m/s² per unit; `None` for `Auto` (the file decides).
    pub fn m_s2(self) -> Option<f64> {
        match self {
            Self::Auto => None,
            Self::MS2 => Some(1.0),
            Self::G => Some(STANDARD_GRAVITY),
            Self::CmS2 => Some(0.01),
        }
    }
}

/// Standard gravity, for files in g.
pub const STANDARD_GRAVITY: f64 = 9.80665;

/// One row of an IMU CSV in the file's own units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuRow {
    /// Time, s.
    pub t_s: f64,
    /// Gyro x, y, z.
    pub gyro: [f64; 3],
    /// Accelerometer x, y, z.
    pub accel: [f64; 3],
}

/// Rows skipped because a value is NaN or infinite (`nan`, `inf` parse as numbers): counted,
/// with the first one's line, and told to the user, never used.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NonFinite {
    /// Rows skipped.
    pub rows: u64,
    /// Line number (1-based) of the first.
    pub first_line: Option<usize>,
}

impl NonFinite {
    fn note(&mut self, line: usize) {
        self.rows += 1;
        self.first_line.get_or_insert(line);
    }

    /// Prints a warning on stderr when rows were skipped.
    pub fn warn(&self, path: &Path) {
        if let Some(line) = self.first_line {
            eprintln!(
                "kestrel: warning: {}: {} rows skipped because a value is not a finite number (first: line {line})",
                path.display(),
                self.rows
            );
        }
    }
}

/// An IMU CSV: its rows and the units its header names, if any.
#[derive(Debug, Clone)]
pub struct ImuCsv {
    /// The rows, in file order (without the skipped ones).
    pub rows: Vec<ImuRow>,
    /// Rows skipped for a NaN or infinite value.
    pub non_finite: NonFinite,
    /// The header said degrees per second.
    pub header_deg_s: bool,
    /// The header said g.
    pub header_g: bool,
}

fn fields(line: &str) -> impl Iterator<Item = &str> {
    line.split(|c: char| c == ',' || c == ';' || c.is_whitespace()).filter(|f| !f.is_empty())
}

/// Reads an IMU CSV: 7 numeric columns `t, gx, gy, gz, ax, ay, az` (more are ignored),
/// comma or whitespace separated, an optional header line, `#` comments.
pub fn read_imu_csv(path: &Path) -> Result<ImuCsv> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = ImuCsv { rows: Vec::new(), non_finite: NonFinite::default(), header_deg_s: false, header_g: false };
    for (number, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let values: Result<Vec<f64>, _> = fields(line).take(7).map(str::parse::<f64>).collect();
        match values {
            Ok(v) if v.len() == 7 && !v.iter().all(|x| x.is_finite()) => out.non_finite.note(number + 1),
            Ok(v) if v.len() == 7 => {
                out.rows.push(ImuRow { t_s: v[0], gyro: [v[1], v[2], v[3]], accel: [v[4], v[5], v[6]] })
            }
            Ok(v) => bail!(
                "{}:{}: expected 7 columns (t_s,gx,gy,gz,ax,ay,az), found {}",
                path.display(),
                number + 1,
                v.len()
            ),
            Err(_) if out.rows.is_empty() => {
                let lower = line.to_ascii_lowercase();
                out.header_deg_s = lower.contains("deg/s") || lower.contains("dps");
                out.header_g = lower.contains("(g)");
            }
            Err(e) => bail!("{}:{}: not a number: {e}", path.display(), number + 1),
        }
    }
    if out.rows.is_empty() {
        bail!("{}: no IMU rows with finite values ({} skipped)", path.display(), out.non_finite.rows);
    }
    Ok(out)
}

impl ImuCsv {
    /// The rows as kestrel samples in SI units, stamped `t_s` after time zero; `seq` is the
    /// row index.
    pub fn samples(&self, gyro: GyroUnit, accel: AccelUnit) -> Result<Vec<ImuSample>> {
        let gyro_scale = gyro.rad_s().unwrap_or(if self.header_deg_s { 1f64.to_radians() } else { 1.0 });
        let accel_scale = accel.m_s2().unwrap_or(if self.header_g { STANDARD_GRAVITY } else { 1.0 });
        self.rows
            .iter()
            .enumerate()
            .map(|(i, r)| {
                if !(r.t_s.is_finite() && r.t_s >= 0.0) {
                    bail!("row {}: time {} s is not a non-negative number", i + 1, r.t_s);
                }
                let g = r.gyro.map(|v| v * gyro_scale);
                let a = r.accel.map(|v| v * accel_scale);
                Ok(ImuSample::new(kestrel_types::clock::s_to_ns(r.t_s), i as u64, g, a))
            })
            .collect()
    }
}

/// One imu_tk file: times and readings, in file order, without the skipped lines.
#[derive(Debug, Clone)]
pub struct ImuTkFile {
    /// Times, s.
    pub t_s: Vec<f64>,
    /// Readings, x y z.
    pub values: Vec<[f64; 3]>,
    /// Lines skipped for a NaN or infinite value.
    pub non_finite: NonFinite,
}

/// One imu_tk file: `t_s x y z` per line.
pub fn read_imu_tk(path: &Path) -> Result<ImuTkFile> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let (mut t, mut v) = (Vec::new(), Vec::new());
    let mut non_finite = NonFinite::default();
    for (number, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with('%') {
            continue;
        }
        let values: Vec<f64> = fields(line)
            .take(4)
            .map(str::parse::<f64>)
            .collect::<Result<_, _>>()
            .with_context(|| format!("{}:{}: not a number", path.display(), number + 1))?;
        if values.len() != 4 {
            bail!("{}:{}: expected `t x y z`, found {} values", path.display(), number + 1, values.len());
        }
        if !values.iter().all(|x| x.is_finite()) {
            non_finite.note(number + 1);
            continue;
        }
        t.push(values[0]);
        v.push([values[1], values[2], values[3]]);
    }
    if t.is_empty() {
        bail!("{}: no samples with finite values ({} skipped)", path.display(), non_finite.rows);
    }
    Ok(ImuTkFile { t_s: t, values: v, non_finite })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `text` in a file called `name` in a fresh directory, removed with the directory.
    fn temp(name: &str, text: &str) -> (tempfile::TempDir, std::path::PathBuf) {
        let dir = tempfile::tempdir().expect("temp dir");
        let p = dir.path().join(name);
        std::fs::write(&p, text).expect("write");
        (dir, p)
    }

    #[test]
    fn reads_si_csv_with_and_without_header() {
        let (_dir, p) = temp("a.csv", "t_s,gx,gy,gz,ax,ay,az\n0,0.1,0,0,0,0,9.8\n0.01,0.2,0,0,0,0,9.8\n");
        let csv = read_imu_csv(&p).expect("reads");
        assert_eq!(csv.rows.len(), 2);
        let s = csv.samples(GyroUnit::Auto, AccelUnit::Auto).expect("converts");
        assert_eq!(s[1].stamp_ns, 10_000_000);
        assert_eq!(s[1].gyro_rad_s[0], 0.2);
        let (_dir, p) = temp("b.csv", "0 0.1 0 0 0 0 9.8\n");
        assert_eq!(read_imu_csv(&p).expect("reads").rows.len(), 1);
    }

    #[test]
    fn converts_degrees_and_g_named_in_the_header() {
        let (_dir, p) = temp(
            "c.csv",
            "Time (s),Gyroscope X (deg/s),Gyroscope Y (deg/s),Gyroscope Z (deg/s),Accelerometer X (g),Accelerometer Y (g),Accelerometer Z (g)\n0,180,0,0,0,0,1\n",
        );
        let s = read_imu_csv(&p).expect("reads").samples(GyroUnit::Auto, AccelUnit::Auto).expect("converts");
        assert!((s[0].gyro_rad_s[0] - std::f64::consts::PI).abs() < 1e-12);
        assert_eq!(s[0].accel_m_s2[2], STANDARD_GRAVITY);
    }

    #[test]
    fn a_bad_row_names_its_line() {
        let (_dir, p) = temp("d.csv", "0,1,2,3,4,5,6\n0.1,1,2,x,4,5,6\n");
        let err = read_imu_csv(&p).expect_err("bad").to_string();
        assert!(err.contains(":2:"), "{err}");
    }

    #[test]
    fn reads_imu_tk_files() {
        let (_dir, p) = temp("acc.mat", "0.00 100 -20 16384\n0.01 101 -21 16380\n");
        let f = read_imu_tk(&p).expect("reads");
        assert_eq!(f.t_s, vec![0.0, 0.01]);
        assert_eq!(f.values[1], [101.0, -21.0, 16380.0]);
    }

    #[test]
    fn rows_with_nan_or_inf_are_skipped_counted_and_named() {
        // Regression: `NaN` parses as a number, and one made the calibration's bias NaN.
        let (_dir, p) = temp(
            "nan.csv",
            "t_s,gx,gy,gz,ax,ay,az\n0,0,0,0,0,0,9.8\n0.01,NaN,0,0,0,0,9.8\n0.02,0,0,0,inf,0,9.8\n0.03,0,0,0,0,0,9.8\n",
        );
        let csv = read_imu_csv(&p).expect("reads");
        assert_eq!(csv.rows.len(), 2);
        assert_eq!(csv.non_finite, NonFinite { rows: 2, first_line: Some(3) });
        let (_dir, p) = temp("nan.mat", "0.00 100 -20 16384\n0.01 nan -21 16380\n");
        let f = read_imu_tk(&p).expect("reads");
        assert_eq!((f.t_s.len(), f.non_finite.rows, f.non_finite.first_line), (1, 1, Some(2)));
        let (_dir, p) = temp("allnan.csv", "0,nan,0,0,0,0,9.8\n");
        assert!(read_imu_csv(&p).expect_err("nothing left").to_string().contains("1 skipped"));
    }
}
