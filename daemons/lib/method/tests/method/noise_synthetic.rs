//! The noise model recovers the coefficients of simulated noise: white noise of a known
//! density plus a random walk of a known `K` on every axis (seeded, so reproducible), and
//! says "not reached" where a recording is too short to show them.

use kestrel_method::noise::fit::BIAS_INSTABILITY_FACTOR;
use kestrel_method::noise::{NoiseInput, NoiseReport, NotReached, analyse};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Per axis: white noise density `n` (unit/√Hz) and random walk `k` (unit·√Hz).
#[derive(Debug, Clone, Copy)]
struct Axis {
    n: f64,
    k: f64,
}

/// `samples` at `rate_hz`: per axis a white sample of σ = n·√rate (so that n is the density)
/// plus a bias that walks by k·√τ₀ each sample (so that σ(τ) = k·√(τ/3)).
fn simulate(seed: u64, rate_hz: f64, samples: usize, axes: [Axis; 6]) -> NoiseReport {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut normal = move || -> f64 { StandardNormal.sample(&mut rng) };
    let tau0 = 1.0 / rate_hz;
    let mut bias = [0.0f64; 6];
    let t: Vec<f64> = (0..samples).map(|i| i as f64 * tau0).collect();
    let (mut g, mut a) = (Vec::with_capacity(samples), Vec::with_capacity(samples));
    for _ in 0..samples {
        let mut v = [0.0; 6];
        for j in 0..6 {
            bias[j] += axes[j].k * tau0.sqrt() * normal();
            v[j] = bias[j] + axes[j].n * rate_hz.sqrt() * normal();
        }
        g.push(Vector3::new(v[0], v[1], v[2]));
        a.push(Vector3::new(v[3], v[4], 9.81 + v[5]));
    }
    analyse(NoiseInput { t_s: &t, gyro_rad_s: &g, accel_m_s2: &a }).expect("analyses")
}

/// Gyro-like then accelerometer-like axes; the white and random-walk lines cross near
/// τ = √3 n / k ≈ 0.3–0.9 s, so each has two decades or more of its own.
const AXES: [Axis; 6] = [
    Axis { n: 1e-3, k: 3e-3 },
    Axis { n: 2e-3, k: 5e-3 },
    Axis { n: 5e-4, k: 2e-3 },
    Axis { n: 2e-2, k: 6e-2 },
    Axis { n: 1e-2, k: 3e-2 },
    Axis { n: 3e-2, k: 1e-1 },
];

#[test]
fn white_noise_and_random_walk_of_known_density_are_recovered() {
    // 10 000 s at 100 Hz.
    let r = simulate(1, 100.0, 1_000_000, AXES);
    assert!((r.sample_period_s - 0.01).abs() < 1e-15);
    let model = r.model();
    for (i, (axis, truth)) in r.gyro.iter().chain(&r.accel).zip(AXES).enumerate() {
        let white = axis.fit.white.unwrap_or_else(|e| panic!("axis {i}: white noise {e}"));
        let walk = axis.fit.random_walk.unwrap_or_else(|e| panic!("axis {i}: random walk {e}"));
        // The white line has thousands of intervals per point: within 1 %. The random
        // walk's points, at τ of seconds to 1000 s, average far fewer: within 6 %.
        assert!((white.value / truth.n - 1.0).abs() < 0.01, "axis {i}: N {} against {}", white.value, truth.n);
        assert!((walk.value / truth.k - 1.0).abs() < 0.06, "axis {i}: K {} against {}", walk.value, truth.k);
        assert_eq!(white.tau_s[0], r.tau_s[0], "axis {i}: the −½ region starts at τ₀");
        let crossing_s = 3f64.sqrt() * truth.n / truth.k;
        assert!(walk.tau_s[0] > crossing_s, "axis {i}: {walk:?}");
        // Without a flicker floor the minimum is where the two lines cross, and B is it / 0.664.
        let b = axis.fit.bias_instability.unwrap_or_else(|e| panic!("axis {i}: bias instability {e}"));
        let min = axis.adev.iter().copied().fold(f64::INFINITY, f64::min);
        assert_eq!(b.value, min / BIAS_INSTABILITY_FACTOR);
        assert!(b.tau_s[0] > crossing_s / 3.0 && b.tau_s[0] < crossing_s * 3.0, "axis {i}: {b:?} ({crossing_s} s)");
    }
    let k = model.gyro_random_walk_rad_s2_sqrt_hz.expect("every gyro axis reached K");
    assert!((k[1] / AXES[1].k - 1.0).abs() < 0.06, "{k:?}");
    let n = model.accel_white_m_s2_sqrt_hz.expect("every accelerometer axis reached N");
    assert!((n[2] / AXES[5].n - 1.0).abs() < 0.01, "{n:?}");
}

#[test]
fn a_short_recording_of_white_noise_reaches_neither_bias_instability_nor_random_walk() {
    // 60 s of white noise only: the curve falls to the end.
    let white = [Axis { n: 1e-3, k: 0.0 }; 6];
    let r = simulate(2, 200.0, 12_000, white);
    let longest = *r.tau_s.last().expect("points");
    // m = 1259 (10^3.1) is the last of the grid below 12 000 / 9.
    assert!((longest - 1259.0 / 200.0).abs() < 1e-9, "{longest}");
    for (i, axis) in r.gyro.iter().chain(&r.accel).enumerate() {
        let n = axis.fit.white.unwrap_or_else(|e| panic!("axis {i}: {e}")).value;
        assert!((n / 1e-3 - 1.0).abs() < 0.03, "axis {i}: {n}");
        assert_eq!(axis.fit.random_walk, Err(NotReached::StillFalling { longest_tau_s: longest }), "axis {i}");
        assert_eq!(axis.fit.bias_instability, Err(NotReached::StillFalling { longest_tau_s: longest }), "axis {i}");
    }
    let model = r.model();
    assert!(model.gyro_white_rad_s_sqrt_hz.is_some() && model.accel_white_m_s2_sqrt_hz.is_some());
    assert_eq!(model.gyro_random_walk_rad_s2_sqrt_hz, None);
    assert_eq!(model.accel_bias_instability_m_s2, None);
}

#[test]
fn the_estimator_keeps_the_noise_model_of_its_calibration() {
    use kestrel_method::{Calibration, Estimator, EstimatorConfig};
    let plain = Estimator::new(EstimatorConfig::default(), &Calibration::identity()).expect("defaults");
    assert_eq!(plain.noise_model(), None);
    let text = format!(
        "{}[noise]\ngyro_white_rad_s_sqrt_hz = [1e-4, 2e-4, 3e-4]\naccel_random_walk_m_s3_sqrt_hz = [1e-3, 1e-3, 2e-3]\n",
        Calibration::identity().to_toml()
    );
    let calibration = Calibration::from_toml(&text).expect("parses");
    let e = Estimator::new(EstimatorConfig::default(), &calibration).expect("defaults");
    let noise = e.noise_model().expect("kept");
    assert_eq!(noise.gyro_white_rad_s_sqrt_hz, Some([1e-4, 2e-4, 3e-4]));
    assert_eq!(noise.accel_random_walk_m_s3_sqrt_hz, Some([1e-3, 1e-3, 2e-3]));
    assert_eq!(noise.gyro_bias_instability_rad_s, None);
}
