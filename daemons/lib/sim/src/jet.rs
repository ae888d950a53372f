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

/// The septic smoothstep `35x⁴ − 84x⁵ + 70x⁶ − 20x⁷`: 0 → 1 on [0, 1] with zero first,
/// second and third derivative at both ends. A multirotor's tilt follows its acceleration and
/// its angular rate follows the jerk, so its moves are built from this one: the gyro then
/// reads a continuous rate.
pub const SMOOTHSTEP7: [f64; 8] = [0.0, 0.0, 0.0, 0.0, 35.0, -84.0, 70.0, -20.0];

/// The derivative of [`SMOOTHSTEP7`]: `140x³ − 420x⁴ + 420x⁵ − 140x⁶`.
pub const SMOOTHSTEP7_DERIVATIVE: [f64; 7] = [0.0, 0.0, 0.0, 140.0, -420.0, 420.0, -140.0];

/// The integral of [`SMOOTHSTEP7`] from 0: `7x⁵ − 14x⁶ + 10x⁷ − 2.5x⁸`, 0.5 at x = 1.
pub const SMOOTHSTEP7_INTEGRAL: [f64; 9] = [0.0, 0.0, 0.0, 0.0, 0.0, 7.0, -14.0, 10.0, -2.5];

/// A value with three time derivatives, held as two jets: of the value and of its rate
/// (`rate.v == value.d1`, `rate.d1 == value.d2`, `rate.d2` the third derivative). A
/// multirotor needs the third: its tilt follows the acceleration, so its angular rate follows
/// the jerk.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Jet3 {
    /// The value with its first and second derivative.
    pub value: Jet,
    /// The first derivative with its first and second derivative.
    pub rate: Jet,
}

impl Jet3 {
    /// A constant.
    pub const fn constant(v: f64) -> Self {
        Self { value: Jet::constant(v), rate: Jet::constant(0.0) }
    }

    /// `p(τ)` for a `τ` linear in time (`tau.d2 == 0`), given `p`'s coefficients and those of
    /// its derivative `p'`.
    pub fn poly(tau: Jet, p: &[f64], dp: &[f64]) -> Self {
        debug_assert!(tau.d2 == 0.0, "τ must be linear in time");
        Self { value: tau.poly(p), rate: tau.poly(dp).scale(tau.d1) }
    }

    /// `sin(ω t + φ)` at time `t`.
    pub fn sin_of_time(t: f64, omega: f64, phase: f64) -> Self {
        let arg = Jet::time(t).scale(omega).offset(phase);
        Self { value: arg.sin(), rate: arg.cos().scale(omega) }
    }

    /// `k f` for a constant `k`.
    pub fn scale(self, k: f64) -> Self {
        Self { value: self.value.scale(k), rate: self.rate.scale(k) }
    }

    /// `f + k` for a constant `k`.
    pub fn offset(self, k: f64) -> Self {
        Self { value: self.value.offset(k), ..self }
    }

    /// The third derivative.
    pub fn d3(&self) -> f64 {
        self.rate.d2
    }
}

impl Add for Jet3 {
    type Output = Jet3;
    fn add(self, o: Jet3) -> Jet3 {
        Jet3 { value: self.value + o.value, rate: self.rate + o.rate }
    }
}

impl Mul for Jet3 {
    type Output = Jet3;
    /// The product rule: `(f g)' = f' g + f g'`, each term carried as a jet.
    fn mul(self, o: Jet3) -> Jet3 {
        Jet3 { value: self.value * o.value, rate: self.rate * o.value + self.value * o.rate }
    }
}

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

    #[test]
    fn jet3_products_carry_the_third_derivative() {
        // f(t) = 3 S7(t / 2) sin(1.7 t + 0.4) + 0.5.
        let p = |x: f64| 35.0 * x.powi(4) - 84.0 * x.powi(5) + 70.0 * x.powi(6) - 20.0 * x.powi(7);
        let f = |t: f64| 3.0 * p(t / 2.0) * (1.7 * t + 0.4).sin() + 0.5;
        let jet = |t: f64| {
            let s = Jet3::poly(Jet::new(t / 2.0, 0.5, 0.0), &SMOOTHSTEP7, &SMOOTHSTEP7_DERIVATIVE);
            (s * Jet3::sin_of_time(t, 1.7, 0.4)).scale(3.0).offset(0.5)
        };
        let h = 1e-3;
        for t in [0.3, 0.9, 1.6] {
            let j = jet(t);
            close(j.value, numeric(f, t));
            assert!((j.rate.v - j.value.d1).abs() < 1e-12 && (j.rate.d1 - j.value.d2).abs() < 1e-12, "{j:?}");
            let d3 = (f(t + 2.0 * h) - 2.0 * f(t + h) + 2.0 * f(t - h) - f(t - 2.0 * h)) / (2.0 * h * h * h);
            assert!((j.d3() - d3).abs() < 1e-3 * (1.0 + d3.abs()), "t = {t}: {} vs {d3}", j.d3());
        }
        let end = Jet3::poly(Jet::time(1.0), &SMOOTHSTEP7, &SMOOTHSTEP7_DERIVATIVE);
        assert!((end.value.v - 1.0).abs() < 1e-12 && end.value.d1.abs() < 1e-12);
        assert!(end.value.d2.abs() < 1e-12 && end.d3().abs() < 1e-12);
        assert!((Jet::time(1.0).poly(&SMOOTHSTEP7_INTEGRAL).v - 0.5).abs() < 1e-12);
    }
}
