//! Power-law fits `y = A x^(-beta)` by ordinary least squares in log-log (nalgebra), with
//! the standard error of the exponent, and [`fit`]: those of every ratio of a
//! [`ScatterTable`] against impurity depth.

use nalgebra::{DMatrix, DVector};

use crate::experiment::scatter::ScatterRow;
use crate::experiment::sweep::ScatterTable;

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

/// (d, v_i, m_imp, n_imp, exponent, method) of a scatter row, floats by their bits.
type GroupKey = (usize, u64, u64, usize, u64, String);

/// Which ratio of scatter.csv a fit is about.
pub const RATIOS: [&str; 3] = ["r11", "r22", "r21"];

/// One fitted power law of a table (a row of fit.csv, under its published column names):
/// ratio ~ d_imp^-beta for one (d, v_i, ...) group.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct FitRow {
    pub ratio: &'static str,
    pub d: usize,
    pub v_i: f64,
    pub m_imp: f64,
    pub n_imp: usize,
    pub exponent: f64,
    pub method: String,
    pub beta: f64,
    pub beta_error: f64,
    pub points: usize,
    pub d_imp_min: f64,
    pub d_imp_max: f64,
}

/// The fits of a table (fit.csv's rows), sorted by ratio, d, v_i.
#[derive(Clone, Debug, Default)]
pub struct Fits {
    pub rows: Vec<FitRow>,
}

impl Fits {
    /// The fit of `ratio` at probe distance `d` and impulse `v_i`, if there is one.
    pub fn find(&self, ratio: &str, d: usize, v_i: f64) -> Option<&FitRow> {
        self.rows.iter().find(|f| f.ratio == ratio && f.d == d && f.v_i == v_i)
    }
}

/// The measured value of `ratio` ("r11", "r22" or "r21") of a row.
pub fn ratio_of(r: &ScatterRow, ratio: &str) -> Option<f64> {
    match ratio {
        "r11" => r.r11,
        "r22" => r.r22,
        _ => r.r21,
    }
}

/// Fits every ratio of every (d, v_i, m_imp, n_imp, exponent, method) group of
/// `table`, over rows with `min_depth <= d_imp` whose ratio was measured and whose
/// windows did not overlap.
pub fn fit(table: &ScatterTable, min_depth: usize) -> Fits {
    use std::collections::BTreeMap;
    let mut groups: BTreeMap<GroupKey, Vec<&ScatterRow>> = BTreeMap::new();
    for r in &table.rows {
        let key = (r.d, r.v_i.to_bits(), r.m_imp.to_bits(), r.n_imp, r.exponent.to_bits(), r.method.clone());
        groups.entry(key).or_default().push(r);
    }
    let mut out = Vec::new();
    for ratio in RATIOS {
        for rows in groups.values() {
            let usable: Vec<(f64, f64)> = rows
                .iter()
                .filter(|r| r.d_imp >= min_depth && !r.flags.contains("overlap"))
                .filter_map(|r| ratio_of(r, ratio).map(|y| (r.d_imp as f64, y)))
                .collect();
            let (x, y): (Vec<f64>, Vec<f64>) = usable.into_iter().unzip();
            if let Some(law) = power_law(&x, &y) {
                let r = rows[0];
                out.push(FitRow {
                    ratio,
                    d: r.d,
                    v_i: r.v_i,
                    m_imp: r.m_imp,
                    n_imp: r.n_imp,
                    exponent: r.exponent,
                    method: r.method.clone(),
                    beta: law.beta,
                    beta_error: law.beta_error,
                    points: law.points,
                    d_imp_min: law.x_min,
                    d_imp_max: law.x_max,
                });
            }
        }
    }
    out.sort_by(|a, b| (a.ratio, a.d).cmp(&(b.ratio, b.d)).then(a.v_i.total_cmp(&b.v_i)));
    Fits { rows: out }
}

#[cfg(test)]
mod synthetic {
    use super::*;

    #[test]
    fn known_exponent_and_its_standard_error_are_recovered_from_noisy_data() {
        // y = 2 x^-0.2 e^(eps), eps alternating +-s: the slope's standard error is known in
        // closed form for this design, sigma_beta = s sqrt(n/(n-2)) / sqrt(sum (ln x - mean)^2).
        let x: Vec<f64> = (3..=12).map(|k| 100.0 * k as f64).collect();
        let s = 0.01;
        let eps: Vec<f64> = (0..x.len()).map(|i| if i % 2 == 0 { s } else { -s }).collect();
        let y: Vec<f64> = x.iter().zip(&eps).map(|(x, e)| 2.0 * x.powf(-0.2) * e.exp()).collect();
        let fit = power_law(&x, &y).unwrap();
        let lx: Vec<f64> = x.iter().map(|x| x.ln()).collect();
        let n = x.len() as f64;
        let mean = lx.iter().sum::<f64>() / n;
        let sxx: f64 = lx.iter().map(|l| (l - mean) * (l - mean)).sum();
        let sxy: f64 = lx.iter().zip(&eps).map(|(l, e)| (l - mean) * e).sum();
        let slope_shift = sxy / sxx;
        assert!((fit.beta - (0.2 - slope_shift)).abs() < 1e-12, "beta {}", fit.beta);
        let resid: f64 =
            lx.iter().zip(&eps).map(|(l, e)| e - slope_shift * (l - mean)).map(|r| r * r).sum::<f64>()
                - (eps.iter().sum::<f64>() / n).powi(2) * n;
        let expected = (resid / (n - 2.0) / sxx).sqrt();
        assert!((fit.beta_error / expected - 1.0).abs() < 1e-9, "{} vs {}", fit.beta_error, expected);
        assert!((fit.beta - 0.2).abs() < 3.0 * fit.beta_error + 1e-3);
    }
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
