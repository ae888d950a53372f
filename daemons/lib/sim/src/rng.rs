//! Seeded random streams. Each source of randomness has its own ChaCha stream, so the IMU's
//! noise does not change when the LiDAR model draws one number more, a live IMU process and
//! a live LiDAR process given the same seed produce what an offline run produces, and the
//! device's systematic errors (`--device`) are independent of the noise (`--seed`).

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Which stream of a seed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Stream {
    /// IMU white noise and bias random walk.
    ImuNoise = 1,
    /// LiDAR range/angle noise, dropouts and motor jitter.
    LidarNoise = 2,
    /// The systematic errors of one simulated IMU (seeded by the device number).
    Device = 3,
    /// Placement of the ground-truth cloud's samples (fixed seed: the truth does not vary).
    TruthCloud = 4,
    /// Rangefinder distance noise.
    RangeNoise = 5,
}

/// A random source: uniform and normal draws from one ChaCha8 stream.
#[derive(Debug, Clone)]
pub(crate) struct Rand {
    rng: ChaCha8Rng,
}

impl Rand {
    pub(crate) fn new(seed: u64, stream: Stream) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream as u64);
        Self { rng }
    }

    /// Uniform in [0, 1).
    pub(crate) fn uniform(&mut self) -> f64 {
        self.rng.random::<f64>()
    }

    /// Standard normal.
    pub(crate) fn normal(&mut self) -> f64 {
        StandardNormal.sample(&mut self.rng)
    }

    /// Normal with standard deviation `sigma`, cut at ±3σ (a device outside that would be
    /// rejected by the factory).
    pub(crate) fn normal_clipped(&mut self, sigma: f64) -> f64 {
        sigma * self.normal().clamp(-3.0, 3.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<f64> = {
            let mut r = Rand::new(7, Stream::ImuNoise);
            (0..4).map(|_| r.normal()).collect()
        };
        let b: Vec<f64> = {
            let mut r = Rand::new(7, Stream::ImuNoise);
            (0..4).map(|_| r.normal()).collect()
        };
        let c: Vec<f64> = {
            let mut r = Rand::new(7, Stream::LidarNoise);
            (0..4).map(|_| r.normal()).collect()
        };
        assert_eq!(a, b);
        assert_ne!(a, c);
    }
}
