//! Standstill from LiDAR scans (paper, section 6.1, eq. 8–9).
//!
//! Each revolution is binned into fixed angular bins (the mean range of the returns in a
//! bin), so sensors whose points are not evenly spaced, or differ in count per revolution
//! (YDLIDAR X2), compare bin by bin. A bin is unchanged when its range stayed within `ε`
//! over the last `i` revolutions (the `i + 1` newest); it counts into `j_ε`. A bin with fewer
//! than two returns in the window is faulty. Then `m = j_ε / (j − j_faulty)`, and the device
//! stands still while `m > threshold`.
//!
//! "Within ε" is the spread (largest minus smallest range) over the window: every change
//! between any two revolutions of the window, which includes the paper's eq. 8 sums of
//! consecutive changes (they telescope to the change between the window's ends). Unlike a
//! sum of absolute changes it does not add up the sensor's noise, so slow motion (a few
//! cm/s, as in the real demo scans) still leaves the window, while a bin that went away and
//! came back does not count as unchanged.
//!
//! Times: a standstill is decided when the window is full of unchanged revolutions, but the
//! device had stopped by the end of the oldest revolution in the window, and that is the
//! reported stop time. Motion is reported from the start of the last unchanged revolution.

use kestrel_config::{Invalid, Validate, positive};
use kestrel_types::LidarScan;
use serde::{Deserialize, Serialize};

/// Settings of the LiDAR detector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LidarStandstillConfig {
    /// Angular bins per revolution.
    pub bins: usize,
    /// `i`: revolutions whose changes are summed.
    pub revolutions: usize,
    /// `ε`: a bin whose summed change stays below this is unchanged, m.
    pub epsilon_m: f64,
    /// Standstill while `m` is above this.
    pub threshold: f64,
    /// A standstill of the scans is refused while the specific force's magnitude, averaged
    /// over 0.1 s, differs by more than this from its 5 s average, m/s² (0: never refused).
    /// A horizontal scan does not see vertical motion: a drone's take-off and landing, an
    /// elevator starting. Walking and hovering stay below it (the corridor walk's stops and a
    /// hover's 1.5 cm wander: < 0.15), a take-off at 1 m/s² peak exceeds it 0.2 s in.
    pub imu_veto_m_s2: f64,
}

impl Default for LidarStandstillConfig {
    fn default() -> Self {
        Self { bins: 360, revolutions: 10, epsilon_m: 0.1, threshold: 0.8, imu_veto_m_s2: 0.2 }
    }
}

impl Validate for LidarStandstillConfig {
    /// The first key that is out of range, with the reason.
    fn validate(&self) -> Result<(), Invalid> {
        if !(8..=100_000).contains(&self.bins) {
            return Err(Invalid::new("bins", "must be between 8 and 100000"));
        }
        if !(1..=1000).contains(&self.revolutions) {
            return Err(Invalid::new("revolutions", "must be between 1 and 1000"));
        }
        positive(&[("epsilon_m", self.epsilon_m)])?;
        if !(0.0..1.0).contains(&self.threshold) {
            return Err(Invalid::new("threshold", "must be in [0, 1)"));
        }
        if !(self.imu_veto_m_s2.is_finite() && self.imu_veto_m_s2 >= 0.0) {
            return Err(Invalid::new("imu_veto_m_s2", "must be a non-negative number (0: off)"));
        }
        Ok(())
    }
}

/// What one revolution showed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LidarVerdict {
    /// `m` of eq. 9; `None` until `i + 1` revolutions were seen or when no bin is usable.
    pub m: Option<f64>,
    /// Standstill according to this revolution.
    pub still: bool,
    /// When the device stopped (for a new standstill) or started to move (for a new
    /// motion), ns.
    pub since_ns: u64,
}

/// The eq. 8–9 detector. Allocates its ring of binned revolutions once, at construction.
#[derive(Debug, Clone)]
pub struct LidarStandstill {
    config: LidarStandstillConfig,
    /// `(revolutions + 1) × bins` mean ranges, 0 for no return; a ring of rows.
    ring: Vec<f32>,
    /// Start and end time of each row, ns.
    times: Vec<(u64, u64)>,
    newest: usize,
    filled: usize,
    sum: Vec<f32>,
    count: Vec<u16>,
    still: bool,
}

impl LidarStandstill {
    /// A detector with nothing seen yet.
    pub fn new(config: LidarStandstillConfig) -> Self {
        let rows = config.revolutions + 1;
        Self {
            ring: vec![0.0; rows * config.bins],
            times: vec![(0, 0); rows],
            newest: rows - 1,
            filled: 0,
            sum: vec![0.0; config.bins],
            count: vec![0; config.bins],
            still: false,
            config,
        }
    }

    /// The current decision.
    pub fn is_still(&self) -> bool {
        self.still
    }

    fn row(&self, age: usize) -> &[f32] {
        let rows = self.times.len();
        let r = (self.newest + rows - age) % rows;
        &self.ring[r * self.config.bins..(r + 1) * self.config.bins]
    }

    /// Bins one revolution into the ring.
    fn push_binned(&mut self, scan: &LidarScan) {
        let bins = self.config.bins;
        self.sum.fill(0.0);
        self.count.fill(0);
        let per_bin = bins as f32 / std::f32::consts::TAU;
        for (_, angle, range, _) in scan.returns() {
            if !(range.is_finite() && angle.is_finite()) {
                continue;
            }
            let a = angle.rem_euclid(std::f32::consts::TAU);
            let b = ((a * per_bin) as usize).min(bins - 1);
            self.sum[b] += range;
            self.count[b] = self.count[b].saturating_add(1);
        }
        let rows = self.times.len();
        self.newest = (self.newest + 1) % rows;
        let r = self.newest;
        let row = &mut self.ring[r * bins..(r + 1) * bins];
        for b in 0..bins {
            row[b] = if self.count[b] > 0 { self.sum[b] / f32::from(self.count[b]) } else { 0.0 };
        }
        let start = scan.stamp_ns;
        self.times[r] = (start, start + scan.duration_ns);
        self.filled = (self.filled + 1).min(rows);
    }

    /// `m` over the window, `None` when the window is not full or no bin is usable.
    fn m(&self) -> Option<f64> {
        let rows = self.times.len();
        if self.filled < rows {
            return None;
        }
        let eps = self.config.epsilon_m as f32;
        let (mut unchanged, mut usable) = (0usize, 0usize);
        for b in 0..self.config.bins {
            let (mut lo, mut hi, mut returns) = (f32::INFINITY, f32::NEG_INFINITY, 0);
            for age in 0..rows {
                let r = self.row(age)[b];
                if r > 0.0 {
                    lo = lo.min(r);
                    hi = hi.max(r);
                    returns += 1;
                }
            }
            if returns >= 2 {
                usable += 1;
                if hi - lo < eps {
                    unchanged += 1;
                }
            }
        }
        (usable > 0).then(|| unchanged as f64 / usable as f64)
    }

    /// Feeds one revolution. Allocation-free.
    pub fn push(&mut self, scan: &LidarScan) -> LidarVerdict {
        self.push_binned(scan);
        let m = self.m();
        let still = m.is_some_and(|m| m > self.config.threshold);
        let rows = self.times.len();
        let since_ns = if still && !self.still {
            // End of the oldest revolution in the window: unchanged ever since.
            self.times[(self.newest + 1) % rows].1
        } else if !still && self.still {
            // Start of the previous revolution, the last one that matched.
            self.times[(self.newest + rows - 1) % rows].0
        } else {
            scan.stamp_ns
        };
        self.still = still;
        LidarVerdict { m, still, since_ns }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn room_scan(stamp_ns: u64, shift_m: f32) -> Box<LidarScan> {
        let mut s = LidarScan::boxed();
        s.stamp_ns = stamp_ns;
        s.duration_ns = 100_000_000;
        for i in 0..720u32 {
            let a = i as f32 * std::f32::consts::TAU / 720.0;
            // A 10 × 6 m room seen from a point that moves diagonally by `shift_m`.
            let (c, sn) = (a.cos(), a.sin());
            let rx = if c > 0.0 {
                (5.0 - shift_m) / c
            } else if c < 0.0 {
                (-5.0 - shift_m) / c
            } else {
                f32::INFINITY
            };
            let ry = if sn > 0.0 {
                (3.0 - shift_m) / sn
            } else if sn < 0.0 {
                (-3.0 - shift_m) / sn
            } else {
                f32::INFINITY
            };
            let r = if i % 50 == 7 { 0.0 } else { rx.min(ry) };
            s.push(i * 100_000_000 / 720, a, r, 0);
        }
        s
    }

    #[test]
    fn still_after_the_window_fills_with_the_stop_time_at_its_start() {
        let mut d = LidarStandstill::new(LidarStandstillConfig { revolutions: 5, ..LidarStandstillConfig::default() });
        let period = 100_000_000;
        let mut verdicts = Vec::new();
        // Moving 15 cm per revolution, then still from revolution 10 on.
        for k in 0..20u64 {
            let shift = if k < 10 { k as f32 * 0.15 } else { 1.35 };
            verdicts.push(d.push(&room_scan(k * period, shift)));
        }
        let first_still = verdicts.iter().position(|v| v.still).expect("becomes still");
        assert_eq!(first_still, 14, "i = 5 unchanged revolutions 9..14");
        // Revolution 9 (shift 1.35) equals the still ones, so the device was still at its end.
        assert_eq!(verdicts[first_still].since_ns, 9 * period + 100_000_000);
        assert!(verdicts[first_still].m.expect("defined") > 0.99);
        assert!(verdicts[..first_still].iter().all(|v| !v.still));

        // It moves again at revolution 20.
        let v = d.push(&room_scan(20 * period, 1.55));
        assert!(!v.still);
        assert_eq!(v.since_ns, 19 * period);
    }

    #[test]
    fn bins_without_returns_are_not_counted() {
        let mut d = LidarStandstill::new(LidarStandstillConfig { revolutions: 2, ..LidarStandstillConfig::default() });
        let mut last = None;
        for k in 0..4u64 {
            let mut s = LidarScan::boxed();
            s.stamp_ns = k * 100;
            // Only a quarter of the circle has returns; the rest are faulty bins.
            for i in 0..360u32 {
                let a = (i as f32).to_radians();
                s.push(0, a, if i < 90 { 2.0 } else { 0.0 }, 0);
            }
            last = Some(d.push(&s));
        }
        let v = last.expect("pushed");
        assert_eq!(v.m, Some(1.0));
        assert!(v.still);
    }
}
