//! The three coefficients read off one Allan deviation curve, the IEEE Std 952 way: a line of
//! the noise's own slope laid through the part of the curve that has that slope.
//!
//! - White noise `N` (angle / velocity random walk): `σ(τ) = N / √τ`, slope −½; `N` is the
//!   line's value at τ = 1 s. Fitted to the longest run (at least [`MIN_RUN`] points) before
//!   the curve's minimum whose local slope is within [`SLOPE_TOLERANCE`] of −½.
//! - Bias instability `B`: the flat minimum of the curve is `√(2 ln 2 / π) B ≈ 0.664 B`, so
//!   `B = σ_min / 0.664`, reported with the τ of the minimum. Not reached when the minimum is
//!   the longest τ or the longest point is within the scatter of the −½ line (the curve
//!   still falls: record longer), or when the minimum is the shortest τ (it only rises).
//! - Random walk `K` (rate / acceleration random walk): `σ(τ) = K √(τ / 3)`, slope +½; `K`
//!   is the line's value at τ = 3 s. Fitted to the longest run (at least [`MIN_RUN`] points)
//!   after the minimum whose local slope is within [`SLOPE_TOLERANCE`] of +½. Not reached
//!   when nothing rises.
//!
//! The local slope at a point is the least-squares slope of `log σ` over `log τ` across the
//! point and [`SLOPE_HALF_WINDOW`] neighbours on each side (half a decade in all at ten
//! points per decade), so that one scattered point does not make or break a region. The
//! line through a run has the noise's fixed slope and the weighted mean offset of the run's
//! points in log-log, each weighted by `1 − |slope − ±½| / tolerance`: the points at the
//! run's ends, where the neighbouring noise already bends the curve, count least (with
//! equal weights a random walk next to a bias-instability floor read 4 % high).

use std::fmt;

/// `√(2 ln 2 / π)`: the Allan deviation's floor over the bias instability (IEEE Std 952).
pub const BIAS_INSTABILITY_FACTOR: f64 = 0.664_282_470_267_960_1;

/// How far a point's local slope may be from the noise's ±½ to count as its region.
pub const SLOPE_TOLERANCE: f64 = 0.15;

/// Neighbours on each side of a point in its local slope.
pub const SLOPE_HALF_WINDOW: usize = 2;

/// Fewest points (0.2 decade) a region must span: a curve that bends from one slope to
/// another passes ±½ for a point or two without any noise of that kind.
pub const MIN_RUN: usize = 3;

/// A coefficient and where on the curve it was read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    /// The coefficient, in its unit (see the field that holds it).
    pub value: f64,
    /// First and last τ of the points it was read from, s (one point for `B`).
    pub tau_s: [f64; 2],
}

/// Why a coefficient could not be read off the curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NotReached {
    /// The curve still falls at its longest averaging time: the recording is too short to
    /// show the minimum (and anything beyond it).
    StillFalling {
        /// The longest τ of the curve, s.
        longest_tau_s: f64,
    },
    /// The curve rises from its shortest averaging time: no falling part to read.
    RisesFromStart {
        /// The shortest τ, s.
        shortest_tau_s: f64,
    },
    /// The curve falls, but never at −½ for a point and its neighbours.
    NoWhiteRegion {
        /// Shallowest and steepest local slope before the minimum.
        slopes: [f64; 2],
    },
    /// The curve rises after its minimum, but never at +½ for a point and its neighbours.
    NoRandomWalkRegion {
        /// The τ of the minimum, s.
        from_tau_s: f64,
        /// Smallest and largest local slope after the minimum.
        slopes: [f64; 2],
    },
    /// The curve has fewer than two points.
    TooFewPoints,
    /// The readings never change (an axis stuck at one value): the deviation is zero.
    NoVariation,
}

impl fmt::Display for NotReached {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::StillFalling { longest_tau_s } => {
                write!(f, "not reached (the curve still falls at the longest τ = {longest_tau_s:.3} s)")
            }
            Self::RisesFromStart { shortest_tau_s } => {
                write!(f, "not reached (the curve rises from the shortest τ = {shortest_tau_s:.3} s)")
            }
            Self::NoWhiteRegion { slopes: [lo, hi] } => write!(
                f,
                "not reached (the curve never falls at −½: its local slopes before the minimum are {lo:+.2} to {hi:+.2})"
            ),
            Self::NoRandomWalkRegion { from_tau_s, slopes: [lo, hi] } => write!(
                f,
                "not reached (the curve rises after τ = {from_tau_s:.3} s but never at +½: local slopes {lo:+.2} to {hi:+.2})"
            ),
            Self::TooFewPoints => write!(f, "not reached (the curve has fewer than two points)"),
            Self::NoVariation => write!(f, "not reached (the readings never change: the deviation is zero)"),
        }
    }
}

/// `N`, `B` and `K` of one axis, each read or said why not.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisFit {
    /// White noise density (unit·/√Hz), at τ = 1 s on the −½ line.
    pub white: Result<Reading, NotReached>,
    /// Bias instability (unit), the minimum over 0.664.
    pub bias_instability: Result<Reading, NotReached>,
    /// Random walk (unit·√Hz, i.e. unit/√s), at τ = 3 s on the +½ line.
    pub random_walk: Result<Reading, NotReached>,
}

/// Local slopes of `log σ` over `log τ` (see the module documentation).
pub fn local_slopes(tau_s: &[f64], adev: &[f64]) -> Vec<f64> {
    let lx: Vec<f64> = tau_s.iter().map(|t| t.log10()).collect();
    let ly: Vec<f64> = adev.iter().map(|s| s.log10()).collect();
    (0..lx.len())
        .map(|i| {
            let lo = i.saturating_sub(SLOPE_HALF_WINDOW);
            let hi = (i + SLOPE_HALF_WINDOW + 1).min(lx.len());
            let n = (hi - lo) as f64;
            let mx = lx[lo..hi].iter().sum::<f64>() / n;
            let my = ly[lo..hi].iter().sum::<f64>() / n;
            let sxy: f64 = (lo..hi).map(|j| (lx[j] - mx) * (ly[j] - my)).sum();
            let sxx: f64 = (lo..hi).map(|j| (lx[j] - mx).powi(2)).sum();
            if sxx > 0.0 { sxy / sxx } else { f64::NAN }
        })
        .collect()
}

/// The longest run (of at least [`MIN_RUN`]) of consecutive indices in `range` whose slope
/// is within the tolerance of `target` (the earliest of equally long runs).
fn longest_run(slopes: &[f64], range: std::ops::Range<usize>, target: f64) -> Option<std::ops::Range<usize>> {
    let mut best: Option<std::ops::Range<usize>> = None;
    let mut start = None;
    for i in range.clone().chain(std::iter::once(range.end)) {
        let inside = i < range.end && (slopes[i] - target).abs() <= SLOPE_TOLERANCE;
        match (inside, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                if i - s >= MIN_RUN && best.as_ref().is_none_or(|b| i - s > b.len()) {
                    best = Some(s..i);
                }
                start = None;
            }
            _ => {}
        }
    }
    best
}

/// The line of slope `slope` through the points `run` (weighted mean offset in log-log, see
/// the module documentation), read at `tau_read_s`.
fn line_at(fit: &Curve<'_>, run: std::ops::Range<usize>, slope: f64, tau_read_s: f64) -> Reading {
    // A floor keeps a run whose points all sit at the tolerance's edge defined.
    let weight = |i: usize| (1.0 - (fit.slopes[i] - slope).abs() / SLOPE_TOLERANCE).max(1e-3).powi(2) / fit.tau_s[i];
    let total: f64 = run.clone().map(weight).sum();
    let offset = run.clone().map(|i| weight(i) * (fit.adev[i].ln() - slope * fit.tau_s[i].ln())).sum::<f64>() / total;
    Reading { value: (offset + slope * tau_read_s.ln()).exp(), tau_s: [fit.tau_s[run.start], fit.tau_s[run.end - 1]] }
}

/// A curve and its local slopes.
struct Curve<'a> {
    tau_s: &'a [f64],
    adev: &'a [f64],
    slopes: Vec<f64>,
}

fn slope_span(slopes: &[f64]) -> [f64; 2] {
    let finite = slopes.iter().copied().filter(|s| s.is_finite());
    [finite.clone().fold(f64::INFINITY, f64::min), finite.fold(f64::NEG_INFINITY, f64::max)]
}

/// Does the curve still fall at its longest τ? When it has the minimum there, yes. Else,
/// when a −½ line was found, while the longest point is within two standard errors of
/// that line extrapolated: a pure white noise's curve scatters about its line at long τ,
/// and its lowest point is then a minimum by chance, not a floor. The standard error of a
/// point that averages `n` back-to-back intervals is taken as `1/√n` (a little above the
/// overlapping estimate's, so a floor is claimed only when it is plain).
fn still_falls(curve: &Curve<'_>, white: &Result<Reading, NotReached>, i_min: usize, duration_s: f64) -> bool {
    let last = curve.tau_s.len() - 1;
    if i_min == last {
        return true;
    }
    let Ok(white) = white else { return false };
    let tau = curve.tau_s[last];
    let line = white.value / tau.sqrt();
    let standard_error = (tau / duration_s).sqrt();
    curve.adev[last] <= line * (1.0 + 2.0 * standard_error)
}

/// Reads `N`, `B` and `K` off a curve (`tau_s` increasing, `adev` positive and finite) of a
/// recording `duration_s` long.
pub fn fit_axis(tau_s: &[f64], adev: &[f64], duration_s: f64) -> AxisFit {
    let points = tau_s.len().min(adev.len());
    if points < 2 {
        let e = Err(NotReached::TooFewPoints);
        return AxisFit { white: e, bias_instability: e, random_walk: e };
    }
    let (tau_s, adev) = (&tau_s[..points], &adev[..points]);
    let curve = Curve { tau_s, adev, slopes: local_slopes(tau_s, adev) };
    let slopes = &curve.slopes;
    let i_min = (0..points).min_by(|&a, &b| adev[a].total_cmp(&adev[b])).unwrap_or(0);
    let last = points - 1;

    let white = match longest_run(slopes, 0..i_min + 1, -0.5) {
        Some(run) => Ok(line_at(&curve, run, -0.5, 1.0)),
        None if i_min == 0 => Err(NotReached::RisesFromStart { shortest_tau_s: tau_s[0] }),
        None => Err(NotReached::NoWhiteRegion { slopes: slope_span(&slopes[..=i_min]) }),
    };
    let falls = still_falls(&curve, &white, i_min, duration_s);
    let bias_instability = if falls {
        Err(NotReached::StillFalling { longest_tau_s: tau_s[last] })
    } else if i_min == 0 {
        Err(NotReached::RisesFromStart { shortest_tau_s: tau_s[0] })
    } else {
        Ok(Reading { value: adev[i_min] / BIAS_INSTABILITY_FACTOR, tau_s: [tau_s[i_min]; 2] })
    };
    let random_walk = if falls {
        Err(NotReached::StillFalling { longest_tau_s: tau_s[last] })
    } else {
        match longest_run(slopes, i_min..points, 0.5) {
            Some(run) => Ok(line_at(&curve, run, 0.5, 3.0)),
            None => Err(NotReached::NoRandomWalkRegion {
                from_tau_s: tau_s[i_min],
                slopes: slope_span(&slopes[i_min + 1..]),
            }),
        }
    };
    AxisFit { white, bias_instability, random_walk }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(from_s: f64, decades: u32) -> Vec<f64> {
        (0..=decades * 10).map(|k| from_s * 10f64.powf(f64::from(k) / 10.0)).collect()
    }

    #[test]
    fn the_factor_is_sqrt_2_ln2_over_pi() {
        assert!((BIAS_INSTABILITY_FACTOR - (2.0 * 2f64.ln() / std::f64::consts::PI).sqrt()).abs() < 1e-8);
    }

    #[test]
    fn an_ideal_curve_gives_back_its_coefficients() {
        // σ² = N²/τ + (0.664 B)² + K² τ / 3, with the three well apart.
        let (n, b, k) = (1e-3, 1e-4, 1e-7);
        let tau = grid(1e-3, 13);
        let adev: Vec<f64> =
            tau.iter().map(|&t| (n * n / t + (BIAS_INSTABILITY_FACTOR * b).powi(2) + k * k * t / 3.0).sqrt()).collect();
        let fit = fit_axis(&tau, &adev, 1e12);
        let white = fit.white.expect("white region");
        assert!((white.value / n - 1.0).abs() < 0.02, "{white:?}");
        assert_eq!(white.tau_s[0], tau[0]);
        let bi = fit.bias_instability.expect("minimum");
        // The floor is B·0.664 only where the other two vanish; here they add a little.
        assert!(bi.value >= b && bi.value / b - 1.0 < 0.1, "{bi:?}");
        // The floor B meets the +½ line without a gap and bends its first decade up (the
        // slope is still 0.4 where the walk's variance is 4 times the floor's): 4 % high.
        let rw = fit.random_walk.expect("random-walk region");
        assert!((rw.value / k - 1.0).abs() < 0.05, "{rw:?}");
        assert_eq!(rw.tau_s[1], *tau.last().expect("points"));
    }

    #[test]
    fn a_curve_that_still_falls_reaches_neither_b_nor_k_and_says_where_it_ends() {
        let tau = grid(0.01, 3);
        let adev: Vec<f64> = tau.iter().map(|t| 2e-3 / t.sqrt()).collect();
        let fit = fit_axis(&tau, &adev, 1e12);
        assert!((fit.white.expect("white").value - 2e-3).abs() < 1e-12);
        let longest = *tau.last().expect("points");
        assert_eq!(fit.bias_instability, Err(NotReached::StillFalling { longest_tau_s: longest }));
        assert_eq!(fit.random_walk, Err(NotReached::StillFalling { longest_tau_s: longest }));
        let said = fit.random_walk.expect_err("not reached").to_string();
        assert!(said.contains("still falls at the longest τ = 10.000 s"), "{said}");
    }

    #[test]
    fn a_curve_without_a_half_slope_names_the_slopes_it_has() {
        // Quantisation-like −1 slope, then a rate ramp's +1: neither ±½.
        let tau = grid(0.01, 4);
        let adev: Vec<f64> = tau.iter().map(|&t| 1e-3 / t + 1e-5 * t).collect();
        let fit = fit_axis(&tau, &adev, 1e12);
        match fit.white {
            Err(NotReached::NoWhiteRegion { slopes: [lo, _] }) => assert!(lo < -0.9, "{lo}"),
            other => panic!("{other:?}"),
        }
        assert!(matches!(fit.random_walk, Err(NotReached::NoRandomWalkRegion { .. })), "{:?}", fit.random_walk);
        assert!(fit.bias_instability.is_ok());
    }

    #[test]
    fn local_slopes_of_a_power_law_are_its_exponent() {
        let tau = grid(1.0, 2);
        let adev: Vec<f64> = tau.iter().map(|t| t.powf(0.5)).collect();
        assert!(local_slopes(&tau, &adev).iter().all(|s| (s - 0.5).abs() < 1e-12));
    }
}
