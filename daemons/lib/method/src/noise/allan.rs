//! The overlapping Allan deviation of a rate series (a gyro's rad/s, an accelerometer's
//! m/s²), from its cumulative sum, at a log-spaced set of averaging times.
//!
//! With `τ₀` the sample period and `x` the integrated series (`x₀ = 0`,
//! `x_{k+1} = x_k + τ₀ y_k`, so `x` has `N + 1` entries for `N` samples), the overlapping
//! Allan variance at `τ = m τ₀` is
//!
//! `σ²(τ) = Σ_{i=0}^{N−2m} (x_{i+2m} − 2 x_{i+m} + x_i)² / (2 τ² (N + 1 − 2m))`,
//!
//! IEEE Std 1139 / 952 and `allantools.oadev(data_type="freq")` alike. Each `τ` costs one
//! pass over `x`, so `P` averaging times cost `O(P N)`; with `P ≈ 10 log₁₀ N` an hour at
//! 1 kHz is a few hundred million multiply-adds per axis.

/// Averaging times per decade of [`averaging_factors`].
pub const POINTS_PER_DECADE: u32 = 10;

/// The longest averaging time is `N / MIN_INTERVALS` samples: every point of the curve
/// averages at least this many back-to-back intervals of its `τ`. Beyond it the estimate
/// scatters so much (allantools goes on to `N / 2`, a single interval) that the ends of the
/// curve would decide the fits by chance.
pub const MIN_INTERVALS: usize = 9;

/// Averaging factors `m` (τ = m τ₀) for `samples` samples: `round(10^(k / 10))` for
/// k = 0, 1, …, distinct, from 1 up to `samples / MIN_INTERVALS` (allantools' `"log10"`
/// grid, cut where [`MIN_INTERVALS`] says). Empty when `samples < MIN_INTERVALS`.
pub fn averaging_factors(samples: usize) -> Vec<usize> {
    let m_max = samples / MIN_INTERVALS;
    let mut factors: Vec<usize> = Vec::new();
    for k in 0.. {
        let m = 10f64.powf(f64::from(k) / f64::from(POINTS_PER_DECADE)).round() as usize;
        if m > m_max {
            break;
        }
        if factors.last() != Some(&m) {
            factors.push(m);
        }
    }
    factors
}

/// The integrated series `x` of `rate` (length `rate.len() + 1`, `x₀ = 0`) after its mean
/// is removed: the Allan variance ignores a constant rate (it cancels in the second
/// difference), and without it an accelerometer's 9.8 m/s² would grow `x` to ~10⁴ after an
/// hour, so the second differences of 10⁻⁶ would be computed from numbers 10¹⁰ larger.
fn phase(rate: impl ExactSizeIterator<Item = f64> + Clone, tau0_s: f64) -> Vec<f64> {
    let n = rate.len();
    let mean = rate.clone().sum::<f64>() / n.max(1) as f64;
    let mut x = Vec::with_capacity(n + 1);
    let mut acc = 0.0;
    x.push(acc);
    for y in rate {
        acc += (y - mean) * tau0_s;
        x.push(acc);
    }
    x
}

/// `Σ (x_{i+2m} − 2 x_{i+m} + x_i)²` over all `i`, with eight partial sums so that the loop
/// vectorises (one sum would chain every addition on the previous one).
fn second_difference_energy(x: &[f64], m: usize) -> (f64, usize) {
    let n = x.len() - 2 * m;
    let (a, b, c) = (&x[..n], &x[m..m + n], &x[2 * m..2 * m + n]);
    const LANES: usize = 8;
    let mut acc = [0.0f64; LANES];
    let (ac, bc, cc) = (a.chunks_exact(LANES), b.chunks_exact(LANES), c.chunks_exact(LANES));
    let (ar, br, cr) = (ac.remainder(), bc.remainder(), cc.remainder());
    for ((a, b), c) in ac.zip(bc).zip(cc) {
        for j in 0..LANES {
            let d = c[j] - 2.0 * b[j] + a[j];
            acc[j] += d * d;
        }
    }
    let mut sum: f64 = acc.iter().sum();
    for ((a, b), c) in ar.iter().zip(br).zip(cr) {
        let d = c - 2.0 * b + a;
        sum += d * d;
    }
    (sum, n)
}

/// The overlapping Allan deviation of `rate` (sampled every `tau0_s`) at `τ = m τ₀` for each
/// `m` of `factors`, in the unit of `rate`. The caller makes sure every value is finite;
/// factors with `2m > N` give NaN.
pub fn overlapping_adev(rate: &[f64], tau0_s: f64, factors: &[usize]) -> Vec<f64> {
    overlapping_adev_of(rate.iter().copied(), tau0_s, factors)
}

/// [`overlapping_adev`] of any series of rates (one axis of a vector series, say).
pub fn overlapping_adev_of(
    rate: impl ExactSizeIterator<Item = f64> + Clone,
    tau0_s: f64,
    factors: &[usize],
) -> Vec<f64> {
    let x = phase(rate, tau0_s);
    factors
        .iter()
        .map(|&m| {
            if m == 0 || 2 * m >= x.len() {
                return f64::NAN;
            }
            let (energy, terms) = second_difference_energy(&x, m);
            let tau = m as f64 * tau0_s;
            (energy / (2.0 * terms as f64)).sqrt() / tau
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The definition, term by term, with no mean removed and no partial sums.
    fn direct(rate: &[f64], tau0: f64, m: usize) -> f64 {
        let mut x = vec![0.0];
        for y in rate {
            x.push(x.last().copied().unwrap_or(0.0) + y * tau0);
        }
        let n = x.len() - 2 * m;
        let s: f64 = (0..n).map(|i| (x[i + 2 * m] - 2.0 * x[i + m] + x[i]).powi(2)).sum();
        (s / (2.0 * n as f64)).sqrt() / (m as f64 * tau0)
    }

    #[test]
    fn factors_are_log_spaced_distinct_and_end_at_n_over_9() {
        let f = averaging_factors(10_000);
        assert_eq!(&f[..10], &[1, 2, 3, 4, 5, 6, 8, 10, 13, 16]);
        assert!(f.windows(2).all(|w| w[1] > w[0]));
        assert_eq!(f.last(), Some(&1000), "10 000 / 9 = 1111: the grid's 1000 is the last below");
        assert_eq!(averaging_factors(8), Vec::<usize>::new());
        assert_eq!(averaging_factors(9), vec![1]);
    }

    #[test]
    fn matches_the_definition_with_an_offset_and_any_length() {
        // 1003 samples (not a multiple of the partial sums' 8 lanes), a large offset.
        let rate: Vec<f64> =
            (0..1003).map(|i| 9.8 + ((i * 7919 % 101) as f64 - 50.0) * 1e-3 + (i as f64 * 1e-4).sin()).collect();
        let factors = averaging_factors(rate.len());
        let fast = overlapping_adev(&rate, 0.01, &factors);
        for (&m, &dev) in factors.iter().zip(&fast) {
            let d = direct(&rate, 0.01, m);
            assert!((dev - d).abs() <= 1e-9 * d, "m = {m}: {dev} against {d}");
        }
    }

    #[test]
    fn a_constant_or_linear_phase_has_no_allan_deviation_and_a_step_has_a_known_one() {
        let constant = vec![0.3; 500];
        assert!(overlapping_adev(&constant, 0.1, &[1, 5, 50]).iter().all(|d| d.abs() < 1e-12));
        // Alternating ±a at m = 1: every second difference of x is ±2aτ₀, so σ = a·√2.
        let a = 0.25;
        let alternating: Vec<f64> = (0..1000).map(|i| if i % 2 == 0 { a } else { -a }).collect();
        let dev = overlapping_adev(&alternating, 0.5, &[1])[0];
        assert!((dev - a * 2f64.sqrt()).abs() < 1e-12, "{dev}");
    }

    #[test]
    fn factors_beyond_half_the_series_give_nan() {
        let rate = vec![1.0, 2.0, 3.0, 4.0];
        let d = overlapping_adev(&rate, 1.0, &[1, 2, 3]);
        assert!(d[0].is_finite() && d[1].is_finite() && d[2].is_nan(), "{d:?}");
    }
}
