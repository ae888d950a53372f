//! Second-order jets: a value with its first and second time derivative, carried through
//! arithmetic by the chain rule.
//!
//! The simulated IMU must read exactly the derivatives of the simulated trajectory, so the
//! trajectory is built from functions of time whose derivatives are known in closed form
//! rather than differentiated numerically (which would leave noise that the integrator test
//! could not tell from a modelling error).

use std::ops::{Add, Mul, Neg, Sub};

/// `f(t)`, `f'(t)`, `f''(t)` at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Jet {
    /// The value.
    pub v: f64,
    /// First derivative with respect to time.
    pub d1: f64,
    /// Second derivative with respect to time.
    pub d2: f64,
}

impl Jet {
    /// A jet from its three parts.
    pub const fn new(v: f64, d1: f64, d2: f64) -> Self {
        Self { v, d1, d2 }
    }

    /// A constant: both derivatives zero.
    pub const fn constant(v: f64) -> Self {
        Self { v, d1: 0.0, d2: 0.0 }
    }

    /// `t` itself at time `t`.
    pub const fn time(t: f64) -> Self {
        Self { v: t, d1: 1.0, d2: 0.0 }
    }

    /// `sin(f)`.
    pub fn sin(self) -> Self {
        let (s, c) = self.v.sin_cos();
        Self { v: s, d1: c * self.d1, d2: c * self.d2 - s * self.d1 * self.d1 }
    }

    /// `cos(f)`.
    pub fn cos(self) -> Self {
        let (s, c) = self.v.sin_cos();
        Self { v: c, d1: -s * self.d1, d2: -s * self.d2 - c * self.d1 * self.d1 }
    }

    /// `k f` for a constant `k`.
    pub fn scale(self, k: f64) -> Self {
        Self { v: k * self.v, d1: k * self.d1, d2: k * self.d2 }
    }

    /// `f + k` for a constant `k`.
    pub fn offset(self, k: f64) -> Self {
        Self { v: self.v + k, ..self }
    }

    /// `p(f)` for a polynomial `p` with coefficients `c[0] + c[1] x + c[2] x² + ...`.
    pub fn poly(self, c: &[f64]) -> Self {
        // Horner on value, first and second derivative of p at x = f.v.
        let x = self.v;
        let (mut p, mut dp, mut ddp) = (0.0, 0.0, 0.0);
        for &ci in c.iter().rev() {
            ddp = ddp * x + 2.0 * dp;
            dp = dp * x + p;
            p = p * x + ci;
        }
        Self { v: p, d1: dp * self.d1, d2: ddp * self.d1 * self.d1 + dp * self.d2 }
    }
}

impl Add for Jet {
    type Output = Jet;
    fn add(self, o: Jet) -> Jet {
        Jet { v: self.v + o.v, d1: self.d1 + o.d1, d2: self.d2 + o.d2 }
    }
}

impl Sub for Jet {
    type Output = Jet;
    fn sub(self, o: Jet) -> Jet {
        Jet { v: self.v - o.v, d1: self.d1 - o.d1, d2: self.d2 - o.d2 }
    }
}

impl Neg for Jet {
    type Output = Jet;
    fn neg(self) -> Jet {
        self.scale(-1.0)
    }
}

impl Mul for Jet {
    type Output = Jet;
    fn mul(self, o: Jet) -> Jet {
        Jet {
            v: self.v * o.v,
            d1: self.d1 * o.v + self.v * o.d1,
            d2: self.d2 * o.v + 2.0 * self.d1 * o.d1 + self.v * o.d2,
        }
    }
}

/// The quintic smoothstep `6x⁵ − 15x⁴ + 10x³`: 0 → 1 on [0, 1] with zero first and second
/// derivative at both ends, so motions built from it have continuous acceleration.
pub const SMOOTHSTEP5: [f64; 6] = [0.0, 0.0, 0.0, 10.0, -15.0, 6.0];

/// The integral of [`SMOOTHSTEP5`] from 0: `x⁶ − 3x⁵ + 2.5x⁴`, 0.5 at x = 1.
pub const SMOOTHSTEP5_INTEGRAL: [f64; 7] = [0.0, 0.0, 0.0, 0.0, 2.5, -3.0, 1.0];

/// `64 x³ (1 − x)³`: a bump 0 → 1 → 0 on [0, 1] with zero first and second derivative at
/// both ends.
pub const BUMP6: [f64; 7] = [0.0, 0.0, 0.0, 64.0, -192.0, 192.0, -64.0];

#[cfg(test)]
mod tests {
    use super::*;

    /// Central differences of `f` at `t` as a jet, for checking the closed forms.
    fn numeric(f: impl Fn(f64) -> f64, t: f64) -> Jet {
        let h = 1e-4;
        Jet::new(f(t), (f(t + h) - f(t - h)) / (2.0 * h), (f(t + h) - 2.0 * f(t) + f(t - h)) / (h * h))
    }

    fn close(a: Jet, b: Jet) {
        assert!((a.v - b.v).abs() < 1e-9, "{a:?} vs {b:?}");
        assert!((a.d1 - b.d1).abs() < 1e-6, "{a:?} vs {b:?}");
        assert!((a.d2 - b.d2).abs() < 1e-4, "{a:?} vs {b:?}");
    }

    #[test]
    fn chain_rule_matches_finite_differences() {
        let f = |t: f64| (0.3 * t * t).sin() * (1.0 + t).cos() + 2.0 * t;
        let jet = |t: f64| {
            let x = Jet::time(t);
            (x * x).scale(0.3).sin() * x.offset(1.0).cos() + x.scale(2.0)
        };
        for t in [0.1, 0.7, 2.3] {
            close(jet(t), numeric(f, t));
        }
    }

    #[test]
    fn polynomials_and_smoothstep() {
        let p = |x: f64| 6.0 * x.powi(5) - 15.0 * x.powi(4) + 10.0 * x.powi(3);
        for t in [0.2, 0.5, 0.9] {
            close(Jet::time(t).poly(&SMOOTHSTEP5), numeric(p, t));
        }
        let end = Jet::time(1.0).poly(&SMOOTHSTEP5);
        assert!((end.v - 1.0).abs() < 1e-12 && end.d1.abs() < 1e-12 && end.d2.abs() < 1e-12);
        assert!((Jet::time(1.0).poly(&SMOOTHSTEP5_INTEGRAL).v - 0.5).abs() < 1e-12);
        let b = Jet::time(1.0).poly(&BUMP6);
        assert!(b.v.abs() < 1e-12 && b.d1.abs() < 1e-12 && b.d2.abs() < 1e-12);
        assert!((Jet::time(0.5).poly(&BUMP6).v - 1.0).abs() < 1e-12);
    }
}
