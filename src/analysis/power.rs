//! Power and sample size of a two-sided two-sample t test at a given effect size (exact,
//! through the noncentral t distribution, integrated numerically: statrs has no noncentral
//! t), for the prediction `simulate` prints.

use statrs::distribution::{ContinuousCDF, Normal, StudentsT};
use statrs::function::gamma::ln_gamma;

/// Power of the two-sided two-sample t test with `n` per group at effect size `d`.
pub fn power_two_sample(n: usize, d: f64, alpha: f64) -> f64 {
    power_unequal(n, n, d, alpha)
}

/// Power of the two-sided two-sample t test with groups of `n1` and `n2` at effect size `d`.
pub fn power_unequal(n1: usize, n2: usize, d: f64, alpha: f64) -> f64 {
    assert!(n1 >= 1 && n2 >= 1 && n1 + n2 >= 4);
    if d.is_infinite() {
        return 1.0;
    }
    let df = (n1 + n2 - 2) as f64;
    let delta = d.abs() * ((n1 * n2) as f64 / (n1 + n2) as f64).sqrt();
    let tc = StudentsT::new(0.0, 1.0, df).expect("df >= 2").inverse_cdf(1.0 - alpha / 2.0);
    let z = Normal::new(0.0, 1.0).expect("standard normal");
    // The chi-square density in logs: statrs's own pdf overflows (x^(k/2-1)) for large k.
    let ln_norm = (df / 2.0) * std::f64::consts::LN_2 + ln_gamma(df / 2.0);
    let chi_pdf = |v: f64| ((df / 2.0 - 1.0) * v.ln() - v / 2.0 - ln_norm).exp();
    // E_V[ P(|Z + delta| > tc sqrt(V/df)) ], V ~ chi^2(df): Simpson's rule over V.
    let spread = 12.0 * (2.0 * df).sqrt();
    let (lo, hi) = ((df - spread).max(0.0), df + spread + 20.0);
    let m = 2000;
    let h = (hi - lo) / m as f64;
    let f = |v: f64| {
        let dens = if v <= 0.0 { if df == 2.0 { 0.5 } else { 0.0 } } else { chi_pdf(v) };
        let c = tc * (v / df).sqrt();
        dens * (z.cdf(delta - c) + z.cdf(-delta - c))
    };
    let mut s = f(lo) + f(hi);
    for i in 1..m {
        s += f(lo + i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
    }
    (s * h / 3.0).clamp(0.0, 1.0)
}

/// The smallest `n` per group reaching `power`; `None` above `cap` (or for `d` = 0).
pub fn n_per_group(d: f64, alpha: f64, power: f64, cap: usize) -> Option<usize> {
    n_per_condition(d, 1, alpha, power, cap)
}

/// The smallest `n` per condition reaching `power` when one group pools `pooled` conditions
/// (`pooled * n` participants) and the other is one condition (`n`); `None` above `cap`.
pub fn n_per_condition(d: f64, pooled: usize, alpha: f64, power: f64, cap: usize) -> Option<usize> {
    if d == 0.0 || d.is_nan() {
        return None;
    }
    let pooled = pooled.max(1);
    let power_at = |n: usize| power_unequal(pooled * n, n, d, alpha);
    if power_at(2) >= power {
        return Some(2);
    }
    let mut hi = 4;
    while power_at(hi) < power {
        if hi >= cap {
            return None;
        }
        hi = (hi * 2).min(cap);
    }
    let mut lo = hi / 2; // power(lo) < target
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if power_at(mid) >= power { hi = mid } else { lo = mid }
    }
    Some(hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_sizes_match_the_textbook() {
        // Cohen's tables (two-sided alpha .05, power .80): d = 0.5 -> 64, 0.8 -> 26, 0.2 -> 394.
        assert_eq!(n_per_group(0.5, 0.05, 0.8, 100_000), Some(64));
        assert_eq!(n_per_group(0.8, 0.05, 0.8, 100_000), Some(26));
        assert_eq!(n_per_group(0.2, 0.05, 0.8, 100_000), Some(394));
        assert_eq!(n_per_group(-0.5, 0.05, 0.8, 100_000), Some(64));
        assert_eq!(n_per_group(0.0, 0.05, 0.8, 100_000), None);
        let p = power_two_sample(64, 0.5, 0.05);
        assert!((p - 0.8015).abs() < 0.002, "{p}");
    }

    #[test]
    fn pooled_groups_need_fewer_per_condition() {
        // Three conditions pooled against one: the noncentrality is d sqrt(3n/4) instead of
        // d sqrt(n/2), so about 2/3 of the equal-groups n (64 at d = 0.5) per condition.
        let n = n_per_condition(0.5, 3, 0.05, 0.8, 100_000).unwrap();
        assert!((41..=44).contains(&n), "{n}");
        assert!((power_unequal(64, 64, 0.5, 0.05) - power_two_sample(64, 0.5, 0.05)).abs() < 1e-12);
    }
}
