//! Power-law fits `y = A x^(-beta)` by ordinary least squares in log-log (nalgebra), with
//! the standard error of the exponent.

use nalgebra::{DMatrix, DVector};

/// Result of a power-law fit.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PowerLaw {
    /// Exponent beta of `y ~ x^-beta`.
    pub beta: f64,
    /// Standard error of beta from the residuals.
    pub beta_error: f64,
    /// Prefactor A.
    pub prefactor: f64,
    /// Number of points and the fitted x range.
    pub points: usize,
    pub x_min: f64,
    pub x_max: f64,
}

/// Fits `y = A x^(-beta)` to positive data; `None` with fewer than 3 usable points.
pub fn power_law(x: &[f64], y: &[f64]) -> Option<PowerLaw> {
    let pts: Vec<(f64, f64)> = x
        .iter()
        .zip(y)
        .filter(|(x, y)| **x > 0.0 && **y > 0.0 && x.is_finite() && y.is_finite())
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    let n = pts.len();
    if n < 3 {
        return None;
    }
    let a = DMatrix::from_fn(n, 2, |i, j| if j == 0 { 1.0 } else { pts[i].0 });
    let b = DVector::from_iterator(n, pts.iter().map(|p| p.1));
    let ata = a.transpose() * &a;
    let inv = ata.try_inverse()?;
    let coef = &inv * a.transpose() * &b;
    let residual = &b - &a * &coef;
    let sigma2 = residual.norm_squared() / (n as f64 - 2.0);
    let slope_var = sigma2 * inv[(1, 1)];
    let xs = x.iter().zip(y).filter(|(x, y)| **x > 0.0 && **y > 0.0).map(|(x, _)| *x);
    Some(PowerLaw {
        beta: -coef[1],
        beta_error: slope_var.sqrt(),
        prefactor: coef[0].exp(),
        points: n,
        x_min: xs.clone().fold(f64::INFINITY, f64::min),
        x_max: xs.fold(f64::NEG_INFINITY, f64::max),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_power_law_is_recovered_with_zero_error() {
        let x: Vec<f64> = (1..10).map(|i| 100.0 * i as f64).collect();
        let y: Vec<f64> = x.iter().map(|x| 3.0 * x.powf(-0.23)).collect();
        let fit = power_law(&x, &y).unwrap();
        assert!((fit.beta - 0.23).abs() < 1e-12);
        assert!(fit.beta_error < 1e-12);
        assert!((fit.prefactor - 3.0).abs() < 1e-10);
    }
}
