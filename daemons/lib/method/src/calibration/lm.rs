//! A small dense Levenberg–Marquardt least-squares solver over nalgebra, with a
//! finite-difference Jacobian. The calibration fits have 9 to 12 parameters and at most a few
//! thousand residuals, so a dense normal-equation step is the right size; no crate needed.

use nalgebra::{DMatrix, DVector};

/// Stopping rules and damping start.
#[derive(Debug, Clone, Copy)]
pub struct LmOptions {
    /// Most iterations (accepted or rejected steps).
    pub max_iterations: usize,
    /// Stop when the step is below this relative to the parameters.
    pub step_tolerance: f64,
    /// Stop when the relative decrease of the cost is below this.
    pub cost_tolerance: f64,
    /// Initial damping, relative to the largest diagonal entry of JᵀJ.
    pub initial_damping: f64,
}

impl Default for LmOptions {
    fn default() -> Self {
        Self { max_iterations: 200, step_tolerance: 1e-12, cost_tolerance: 1e-15, initial_damping: 1e-3 }
    }
}

/// What the solver found.
#[derive(Debug, Clone)]
pub struct LmResult {
    /// Parameters at the minimum.
    pub params: DVector<f64>,
    /// ½‖r‖² at the minimum.
    pub cost: f64,
    /// Iterations used.
    pub iterations: usize,
}

/// Minimises ½‖r(x)‖². `residuals(x, r)` writes `r` (its length is fixed by `n_residuals`);
/// `typical` gives each parameter's magnitude for the finite-difference step.
pub fn minimize<F>(
    x0: DVector<f64>,
    typical: &DVector<f64>,
    n_residuals: usize,
    mut residuals: F,
    options: LmOptions,
) -> LmResult
where
    F: FnMut(&DVector<f64>, &mut DVector<f64>),
{
    let n = x0.len();
    let mut x = x0;
    let mut r = DVector::zeros(n_residuals);
    residuals(&x, &mut r);
    let mut cost = 0.5 * r.norm_squared();
    let mut jac = DMatrix::zeros(n_residuals, n);
    let mut scratch = DVector::zeros(n_residuals);
    jacobian(&x, typical, &mut residuals, &mut jac, &mut scratch);

    let mut a = jac.transpose() * &jac;
    let mut g = jac.transpose() * &r;
    let mut mu = options.initial_damping * a.diagonal().max().max(1e-300);
    let mut nu = 2.0;
    let mut r_new = DVector::zeros(n_residuals);
    let mut iterations = 0;
    while iterations < options.max_iterations {
        iterations += 1;
        if !cost.is_finite() || cost == 0.0 {
            break;
        }
        let mut damped = a.clone();
        for i in 0..n {
            damped[(i, i)] += mu * a[(i, i)].max(1e-12 * (1.0 + a.diagonal().max()));
        }
        let Some(step) = damped.cholesky().map(|c| c.solve(&(-&g))) else {
            mu *= nu;
            nu *= 2.0;
            continue;
        };
        if step.norm() <= options.step_tolerance * (x.norm() + options.step_tolerance) {
            break;
        }
        let x_new = &x + &step;
        residuals(&x_new, &mut r_new);
        let cost_new = 0.5 * r_new.norm_squared();
        let predicted = 0.5 * step.dot(&(mu * damped_diag(&a, &step) - &g));
        let rho = if predicted > 0.0 { (cost - cost_new) / predicted } else { -1.0 };
        if cost_new.is_finite() && rho > 0.0 {
            let relative_decrease = (cost - cost_new) / cost.max(1e-300);
            x = x_new;
            std::mem::swap(&mut r, &mut r_new);
            cost = cost_new;
            jacobian(&x, typical, &mut residuals, &mut jac, &mut scratch);
            a = jac.transpose() * &jac;
            g = jac.transpose() * &r;
            mu *= (1.0 - (2.0 * rho - 1.0).powi(3)).max(1.0 / 3.0);
            nu = 2.0;
            if relative_decrease < options.cost_tolerance {
                break;
            }
        } else {
            mu *= nu;
            nu *= 2.0;
            if !mu.is_finite() {
                break;
            }
        }
    }
    LmResult { params: x, cost, iterations }
}

/// diag(A) ⊙ h, the Marquardt-scaled damping term of the predicted decrease.
fn damped_diag(a: &DMatrix<f64>, h: &DVector<f64>) -> DVector<f64> {
    DVector::from_iterator(h.len(), (0..h.len()).map(|i| a[(i, i)] * h[i]))
}

/// Central-difference Jacobian.
fn jacobian<F>(
    x: &DVector<f64>,
    typical: &DVector<f64>,
    residuals: &mut F,
    jac: &mut DMatrix<f64>,
    scratch: &mut DVector<f64>,
) where
    F: FnMut(&DVector<f64>, &mut DVector<f64>),
{
    let mut xp = x.clone();
    let mut plus = DVector::zeros(scratch.len());
    for j in 0..x.len() {
        let h = 1e-6 * x[j].abs().max(typical[j].abs()).max(1e-12);
        xp[j] = x[j] + h;
        residuals(&xp, &mut plus);
        xp[j] = x[j] - h;
        residuals(&xp, scratch);
        xp[j] = x[j];
        for i in 0..plus.len() {
            jac[(i, j)] = (plus[i] - scratch[i]) / (2.0 * h);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fits_rosenbrock() {
        let res = minimize(
            DVector::from_vec(vec![-1.2, 1.0]),
            &DVector::from_vec(vec![1.0, 1.0]),
            2,
            |x, r| {
                r[0] = 10.0 * (x[1] - x[0] * x[0]);
                r[1] = 1.0 - x[0];
            },
            LmOptions::default(),
        );
        assert!((res.params[0] - 1.0).abs() < 1e-8, "{:?}", res.params);
        assert!((res.params[1] - 1.0).abs() < 1e-8);
    }

    #[test]
    fn fits_an_exponential_decay_from_samples() {
        // y = 3 exp(−0.7 t) + 0.5, sampled without noise.
        let t: Vec<f64> = (0..40).map(|i| i as f64 * 0.25).collect();
        let y: Vec<f64> = t.iter().map(|t| 3.0 * (-0.7 * t).exp() + 0.5).collect();
        let res = minimize(
            DVector::from_vec(vec![1.0, 0.1, 0.0]),
            &DVector::from_vec(vec![1.0, 1.0, 1.0]),
            t.len(),
            |p, r| {
                for i in 0..t.len() {
                    r[i] = p[0] * (-p[1] * t[i]).exp() + p[2] - y[i];
                }
            },
            LmOptions::default(),
        );
        let expected = [3.0, 0.7, 0.5];
        for i in 0..3 {
            assert!((res.params[i] - expected[i]).abs() < 1e-7, "{:?}", res.params);
        }
    }
}
