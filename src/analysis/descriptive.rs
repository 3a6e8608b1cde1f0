//! Descriptive figures over participants (or over any list of numbers): the mean, the
//! sample standard deviation, the standard error, the median, the 95% t interval of the
//! mean and a percentile. Every other figure of the crate is built on these.

use serde::Serialize;
use statrs::distribution::{ContinuousCDF, StudentsT};

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Descriptive {
    pub n: usize,
    pub mean: Option<f64>,
    pub sd: Option<f64>,
    pub se: Option<f64>,
    pub median: Option<f64>,
    /// 95% confidence interval of the mean (t with n - 1 degrees of freedom).
    pub ci_low: Option<f64>,
    pub ci_high: Option<f64>,
}

/// The arithmetic mean; `None` for no values.
pub fn mean(values: &[f64]) -> Option<f64> {
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

/// The mean and the sample standard deviation (divisor n - 1); `None` for no values, the
/// standard deviation `None` below two.
pub fn mean_sd(values: &[f64]) -> Option<(f64, Option<f64>)> {
    let mean = mean(values)?;
    let n = values.len() as f64;
    let sd = (values.len() > 1).then(|| (values.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt());
    Some((mean, sd))
}

/// The mean and the standard error of the mean (`None` for the error below two values).
pub fn mean_se(values: &[f64]) -> Option<(f64, Option<f64>)> {
    let (mean, sd) = mean_sd(values)?;
    Some((mean, sd.map(|d| standard_error(d, values.len()))))
}

fn standard_error(sd: f64, n: usize) -> f64 {
    sd / (n as f64).sqrt()
}

/// The two-sided 95% quantile of Student's t.
pub fn t975(df: f64) -> Option<f64> {
    Some(StudentsT::new(0.0, 1.0, df).ok()?.inverse_cdf(0.975))
}

pub fn describe(v: &[f64]) -> Descriptive {
    let n = v.len();
    let Some((mean, sd)) = mean_sd(v) else {
        return Descriptive { n, mean: None, sd: None, se: None, median: None, ci_low: None, ci_high: None };
    };
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let median = if n % 2 == 1 { s[n / 2] } else { (s[n / 2 - 1] + s[n / 2]) / 2.0 };
    let se = sd.map(|d| standard_error(d, n));
    let half = se.and_then(|se| Some(se * t975(n as f64 - 1.0)?));
    Descriptive { n, mean: Some(mean), sd, se, median: Some(median), ci_low: half.map(|h| mean - h), ci_high: half.map(|h| mean + h) }
}

/// The value at `p` (0..=1) of sorted values, the nearest rank rounded; NaN for no values.
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_and_standard_error() {
        let (m, se) = mean_se(&[1.0, 2.0, 3.0, 4.0]).unwrap();
        assert_eq!(m, 2.5);
        assert!((se.unwrap() - (1.6666666666666667f64 / 4.0).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn t_interval_of_known_values() {
        let i = describe(&[1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!(i.mean, Some(3.0));
        let (lo, hi) = (i.ci_low.unwrap(), i.ci_high.unwrap());
        // sd = 1.5811, t(0.975, 4) = 2.7764: half width 1.9632.
        assert!((hi - 3.0 - 1.96324).abs() < 1e-4 && (3.0 - lo - 1.96324).abs() < 1e-4);
        assert!(describe(&[1.0]).ci_low.is_none() && describe(&[1.0]).ci_high.is_none());
    }
}
