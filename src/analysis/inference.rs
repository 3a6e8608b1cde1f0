//! The tests of the paper's hypotheses, on plain numbers: one-sided tests in their stated
//! direction (Welch's t, a Welch-type planned contrast) with Holm's adjustment, and as
//! robustness checks Mann-Whitney U, one-way ANOVA and Kruskal-Wallis with effect sizes;
//! Cohen's d and Welch's interval of a difference for the simulated prediction.
//! Distributions come from statrs.

use super::descriptive::{mean, mean_sd};
use crate::study::plan::Correction;
use serde::Serialize;
use statrs::distribution::{ChiSquared, ContinuousCDF, FisherSnedecor, Normal, StudentsT};

/// Two values closer than this are tied: participant means summed in different orders
/// differ in the last bits, and a rank test must not split them.
pub const TIE_TOLERANCE: f64 = 1e-9;

/// A hypothesis "the first is larger" tested one-sided, with the estimate and its 95%
/// two-sided interval so that a reader sees the size and the sign of the effect.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DirectionalTest {
    /// The estimated difference (first minus second, or the contrast).
    pub estimate: f64,
    pub ci_low: f64,
    pub ci_high: f64,
    pub t: f64,
    pub df: f64,
    /// One-sided p of "the estimate is positive".
    pub p_one_sided: f64,
    /// Adjusted over the study's hypotheses by its declared correction; set by `adjust`.
    pub p_adjusted: Option<f64>,
    /// Whether the estimate has the predicted sign.
    pub as_predicted: bool,
}

/// A Welch-type test of the contrast `sum c_i mean_i > 0` over independent groups, with
/// Satterthwaite degrees of freedom. Two groups with c = (1, -1) is Welch's t-test.
pub fn contrast(groups: &[&[f64]], c: &[f64]) -> Option<DirectionalTest> {
    if groups.len() != c.len() || groups.iter().any(|g| g.len() < 2) {
        return None;
    }
    let mut estimate = 0.0;
    let mut var = 0.0;
    let mut df_den = 0.0;
    for (g, &ci) in groups.iter().zip(c) {
        let (m, sd) = mean_sd(g)?;
        let sd = sd?;
        let n = g.len() as f64;
        let v = ci * ci * sd * sd / n;
        estimate += ci * m;
        var += v;
        df_den += v * v / (n - 1.0);
    }
    // NaN as well as 0: no spread, no test. Values within the tie tolerance of their mean
    // (scores summed in another order) are no spread either, as the shipped scripts take it.
    if var.is_nan() || var <= 0.0 || groups.iter().all(|g| spread_free(g)) {
        return None;
    }
    let se = var.sqrt();
    let df = var * var / df_den;
    let t = estimate / se;
    let dist = StudentsT::new(0.0, 1.0, df).ok()?;
    let half = se * dist.inverse_cdf(0.975);
    Some(DirectionalTest {
        estimate,
        ci_low: estimate - half,
        ci_high: estimate + half,
        t,
        df,
        p_one_sided: dist.sf(t).clamp(0.0, 1.0),
        p_adjusted: None,
        as_predicted: estimate > 0.0,
    })
}

/// Every value within the tie tolerance of the group's mean.
fn spread_free(g: &[f64]) -> bool {
    mean(g).is_some_and(|m| g.iter().all(|x| (x - m).abs() <= TIE_TOLERANCE))
}

/// A family of p values adjusted by the study's correction, in the given order.
pub fn adjust(correction: Correction, p: &[f64]) -> Vec<f64> {
    match correction {
        Correction::Holm => holm(p),
        Correction::Bonferroni => p.iter().map(|x| (x * p.len() as f64).min(1.0)).collect(),
        Correction::None => p.to_vec(),
    }
}

/// A standardised effect with its 95% interval: Hedges' g for one condition against one, the
/// standardised contrast for a contrast of condition means (its estimate over the pooled
/// within-condition SD of the conditions it weighs), both with Hedges' small-sample factor
/// `J = 1 - 3 / (4 df - 1)`, df = N - k. The interval is the normal approximation of
/// Hedges and Olkin: `se = J sqrt(sum c_i^2 / n_i + delta^2 / (2 df))`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StandardisedEffect {
    /// `hedges_g` or `standardised_contrast`.
    pub kind: &'static str,
    pub estimate: f64,
    pub se: f64,
    pub ci_low: f64,
    pub ci_high: f64,
    /// Degrees of freedom of the pooled SD.
    pub df: f64,
}

/// The standardised effect of `sum c_i mean_i` (weights of each side summing to 1 and -1, so
/// that the contrast is a difference of group means); `None` without spread or below two
/// values a condition.
pub fn standardised_contrast(groups: &[&[f64]], c: &[f64]) -> Option<StandardisedEffect> {
    if groups.len() != c.len() || groups.iter().any(|g| g.len() < 2) {
        return None;
    }
    let (mut psi, mut ss, mut n, mut sum_c2_n) = (0.0, 0.0, 0.0, 0.0);
    for (g, &ci) in groups.iter().zip(c) {
        let (m, sd) = mean_sd(g)?;
        let k = g.len() as f64;
        psi += ci * m;
        ss += (k - 1.0) * sd? * sd?;
        n += k;
        sum_c2_n += ci * ci / k;
    }
    let df = n - groups.len() as f64;
    let sd = (ss / df).sqrt();
    if sd.is_nan() || sd <= 0.0 {
        return None;
    }
    let delta = psi / sd;
    let j = 1.0 - 3.0 / (4.0 * df - 1.0);
    let se = j * (sum_c2_n + delta * delta / (2.0 * df)).sqrt();
    let z = Normal::new(0.0, 1.0).ok()?.inverse_cdf(0.975);
    let g = j * delta;
    let two = groups.len() == 2 && c[0] == 1.0 && c[1] == -1.0;
    Some(StandardisedEffect { kind: if two { "hedges_g" } else { "standardised_contrast" }, estimate: g, se, ci_low: g - z * se, ci_high: g + z * se, df })
}

/// Cronbach's alpha with Feldt's 95% interval: with n respondents and k items,
/// `(1 - alpha) / (1 - alpha_true)` follows F(n - 1, (n - 1)(k - 1)).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CronbachAlpha {
    pub alpha: f64,
    pub ci_low: f64,
    pub ci_high: f64,
}

/// Alpha of rows of item scores (one row a respondent, every row the same items); `None`
/// below two items or three respondents, or without variance in the total.
pub fn cronbach_alpha(rows: &[Vec<f64>]) -> Option<CronbachAlpha> {
    let k = rows.first()?.len();
    let n = rows.len();
    if k < 2 || n < 3 || rows.iter().any(|r| r.len() != k) {
        return None;
    }
    let variance = |v: &[f64]| mean_sd(v).and_then(|(_, sd)| sd).map(|sd| sd * sd);
    let item_variances: f64 = (0..k).map(|j| variance(&rows.iter().map(|r| r[j]).collect::<Vec<_>>())).sum::<Option<f64>>()?;
    let total = variance(&rows.iter().map(|r| r.iter().sum()).collect::<Vec<f64>>())?;
    if total.is_nan() || total <= 0.0 {
        return None;
    }
    let kf = k as f64;
    let alpha = kf / (kf - 1.0) * (1.0 - item_variances / total);
    let (df1, df2) = (n as f64 - 1.0, (n as f64 - 1.0) * (kf - 1.0));
    let f = FisherSnedecor::new(df1, df2).ok()?;
    Some(CronbachAlpha { alpha, ci_low: 1.0 - (1.0 - alpha) * f.inverse_cdf(0.975), ci_high: 1.0 - (1.0 - alpha) * f.inverse_cdf(0.025) })
}

/// Holm's step-down adjustment of a family of p values, in the given order.
pub fn holm(p: &[f64]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..p.len()).collect();
    order.sort_by(|&a, &b| p[a].total_cmp(&p[b]).then(a.cmp(&b)));
    let m = p.len();
    let mut adjusted = vec![0.0; m];
    let mut running: f64 = 0.0;
    for (rank, &i) in order.iter().enumerate() {
        running = running.max(((m - rank) as f64 * p[i]).min(1.0));
        adjusted[i] = running;
    }
    adjusted
}

/// Cohen's d with the pooled standard deviation; `None` when it is undefined (fewer than
/// two values in a group, or no variance and no difference).
pub fn cohens_d(a: &[f64], b: &[f64]) -> Option<f64> {
    let ((ma, Some(sa)), (mb, Some(sb))) = (mean_sd(a)?, mean_sd(b)?) else {
        return None;
    };
    let (na, nb) = (a.len() as f64, b.len() as f64);
    let pooled = (((na - 1.0) * sa * sa + (nb - 1.0) * sb * sb) / (na + nb - 2.0)).sqrt();
    let diff = ma - mb;
    if pooled > 0.0 {
        Some(diff / pooled)
    } else if diff != 0.0 {
        Some(f64::INFINITY.copysign(diff))
    } else {
        None
    }
}

/// `mean(a) - mean(b)` with its 95% Welch interval (Welch's t, two groups); `None` below two
/// values a group. Without variance in either group the difference is exact: its interval
/// is the point.
pub fn welch_difference(a: &[f64], b: &[f64]) -> Option<(f64, f64, f64)> {
    if a.len() < 2 || b.len() < 2 {
        return None;
    }
    match contrast(&[a, b], &[1.0, -1.0]) {
        Some(t) => Some((t.estimate, t.ci_low, t.ci_high)),
        None => {
            let diff = mean(a)? - mean(b)?;
            Some((diff, diff, diff))
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TwoGroupTest {
    pub welch_t: f64,
    pub welch_df: f64,
    pub welch_p: f64,
    /// Hedges' g (bias-corrected Cohen's d with the pooled SD).
    pub hedges_g: f64,
    /// U of the first group.
    pub mann_whitney_u: f64,
    pub mann_whitney_p: f64,
    /// Rank-biserial correlation: positive when the first group tends to be larger.
    pub rank_biserial: f64,
}

/// Welch's t-test and the Mann-Whitney U test (normal approximation with tie correction),
/// both two-sided. `None` when a group has fewer than two values or no variance at all.
pub fn two_groups(a: &[f64], b: &[f64]) -> Option<TwoGroupTest> {
    if a.len() < 2 || b.len() < 2 {
        return None;
    }
    let (ma, mb) = (mean(a)?, mean(b)?);
    let (na, nb) = (a.len() as f64, b.len() as f64);
    // Welch's t is the two-group case of the contrast; here tested two-sided.
    let (welch_t, welch_df, welch_p) = match contrast(&[a, b], &[1.0, -1.0]) {
        Some(c) => (c.t, c.df, 2.0 * StudentsT::new(0.0, 1.0, c.df).ok()?.sf(c.t.abs())),
        None => (0.0, na + nb - 2.0, if (ma - mb).abs() <= TIE_TOLERANCE { 1.0 } else { 0.0 }),
    };
    // Without spread in either group there is no standardised difference to report.
    let d = if spread_free(a) && spread_free(b) { 0.0 } else { cohens_d(a, b).filter(|d| d.is_finite()).unwrap_or(0.0) };
    let hedges_g = d * (1.0 - 3.0 / (4.0 * (na + nb) - 9.0));

    let (ranks, tie_term) = rank(&[a, b].concat());
    let r1: f64 = ranks[..a.len()].iter().sum();
    let u = r1 - na * (na + 1.0) / 2.0;
    let n = na + nb;
    let mu = na * nb / 2.0;
    let sigma = (na * nb / 12.0 * ((n + 1.0) - tie_term / (n * (n - 1.0)))).sqrt();
    let mann_whitney_p = if sigma > 0.0 {
        let z = ((u - mu).abs() - 0.5).max(0.0) / sigma;
        2.0 * Normal::new(0.0, 1.0).ok()?.sf(z)
    } else {
        1.0
    };
    Some(TwoGroupTest {
        welch_t,
        welch_df,
        welch_p: welch_p.clamp(0.0, 1.0),
        hedges_g,
        mann_whitney_u: u,
        mann_whitney_p: mann_whitney_p.clamp(0.0, 1.0),
        rank_biserial: 2.0 * u / (na * nb) - 1.0,
    })
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ManyGroupTest {
    pub anova_f: f64,
    pub anova_df_between: f64,
    pub anova_df_within: f64,
    pub anova_p: f64,
    pub eta_squared: f64,
    pub kruskal_h: f64,
    pub kruskal_df: f64,
    pub kruskal_p: f64,
    pub epsilon_squared: f64,
}

/// One-way ANOVA and Kruskal-Wallis (tie-corrected, chi-squared approximation).
pub fn many_groups(groups: &[&[f64]]) -> Option<ManyGroupTest> {
    let k = groups.len();
    if k < 2 || groups.iter().any(|g| g.is_empty()) {
        return None;
    }
    let all: Vec<f64> = groups.iter().flat_map(|g| g.iter().cloned()).collect();
    let n = all.len() as f64;
    if n <= k as f64 {
        return None;
    }
    let grand = mean(&all)?;
    let mut ss_between = 0.0;
    let mut ss_within = 0.0;
    for g in groups {
        let m = mean(g)?;
        ss_between += g.len() as f64 * (m - grand).powi(2);
        ss_within += g.iter().map(|x| (x - m).powi(2)).sum::<f64>();
    }
    // Means summed in different orders differ in the last bits: spread within the tie
    // tolerance is none, as the scripts shipped with the exports take it.
    if groups.iter().all(|g| mean(g).is_some_and(|m| (m - grand).abs() <= TIE_TOLERANCE)) {
        ss_between = 0.0;
    }
    if groups.iter().all(|g| mean(g).is_some_and(|m| g.iter().all(|x| (x - m).abs() <= TIE_TOLERANCE))) {
        ss_within = 0.0;
    }
    let df_b = k as f64 - 1.0;
    let df_w = n - k as f64;
    let (f, p) = if ss_within > 0.0 {
        let f = (ss_between / df_b) / (ss_within / df_w);
        (f, FisherSnedecor::new(df_b, df_w).ok()?.sf(f))
    } else {
        (if ss_between > 0.0 { f64::INFINITY } else { 0.0 }, if ss_between > 0.0 { 0.0 } else { 1.0 })
    };
    let ss_total = ss_between + ss_within;
    let eta_squared = if ss_total > 0.0 { ss_between / ss_total } else { 0.0 };

    let (ranks, tie_term) = rank(&all);
    let mut h = 0.0;
    let mut at = 0;
    for g in groups {
        let r: f64 = ranks[at..at + g.len()].iter().sum();
        h += r * r / g.len() as f64;
        at += g.len();
    }
    h = 12.0 / (n * (n + 1.0)) * h - 3.0 * (n + 1.0);
    let correction = 1.0 - tie_term / (n * n * n - n);
    let h = if correction > 0.0 { h / correction } else { 0.0 };
    let kp = if h > 0.0 { ChiSquared::new(df_b).ok()?.sf(h) } else { 1.0 };
    Some(ManyGroupTest {
        anova_f: f,
        anova_df_between: df_b,
        anova_df_within: df_w,
        anova_p: p.clamp(0.0, 1.0),
        eta_squared,
        kruskal_h: h,
        kruskal_df: df_b,
        kruskal_p: kp.clamp(0.0, 1.0),
        epsilon_squared: h / (n - 1.0),
    })
}

/// Average ranks (1-based, ties share their mean rank) and the tie term sum(t^3 - t).
fn rank(v: &[f64]) -> (Vec<f64>, f64) {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut ranks = vec![0.0; v.len()];
    let mut tie_term = 0.0;
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && (v[idx[j + 1]] - v[idx[i]]).abs() <= TIE_TOLERANCE {
            j += 1;
        }
        let r = (i + j) as f64 / 2.0 + 1.0;
        for &k in &idx[i..=j] {
            ranks[k] = r;
        }
        let t = (j - i + 1) as f64;
        tie_term += t * t * t - t;
        i = j + 1;
    }
    (ranks, tie_term)
}

#[cfg(test)]
mod tests {
    use super::super::descriptive::describe;
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() < tol
    }

    // Reference values from scipy 1.x: stats.ttest_ind(equal_var=False),
    // stats.mannwhitneyu(method="asymptotic", use_continuity=True), f_oneway, kruskal.
    #[test]
    fn welch_and_mann_whitney_match_scipy() {
        let t = two_groups(&[1.0, 2.0, 3.0, 4.0, 5.0], &[3.0, 5.0, 6.0, 7.0, 8.0]).unwrap();
        assert!(close(t.welch_t, -2.5144742283748482, 1e-12), "{t:?}");
        assert!(close(t.welch_df, 7.711133400200603, 1e-9), "{t:?}");
        assert!(close(t.welch_p, 0.03716164104091466, 1e-9), "{t:?}");
        assert_eq!(t.mann_whitney_u, 3.0);
        assert!(close(t.mann_whitney_p, 0.05855263015682658, 1e-9), "{t:?}");
        assert!(close(t.rank_biserial, -0.76, 1e-12));
        // With ties.
        let t = two_groups(&[0.5, 0.5, 1.0, 1.0, 1.0, 0.8], &[0.2, 0.5, 0.5, 0.9]).unwrap();
        assert_eq!(t.mann_whitney_u, 19.0);
        assert!(close(t.mann_whitney_p, 0.14744276547550897, 1e-9), "{t:?}");
    }

    #[test]
    fn anova_and_kruskal_match_scipy() {
        let g1 = [1.0, 2.0, 3.0, 4.0, 5.0];
        let g2 = [4.5, 5.5, 6.5, 7.5, 8.5];
        let g3 = [6.0, 7.0, 8.0, 9.0, 10.0];
        let m = many_groups(&[&g1, &g2, &g3]).unwrap();
        assert!(close(m.anova_f, 13.166666666666659, 1e-9), "{m:?}");
        assert_eq!((m.anova_df_between, m.anova_df_within), (2.0, 12.0));
        assert!(close(m.anova_p, 0.000941083074145624, 1e-9), "{m:?}");
        assert!(close(m.kruskal_h, 9.620000000000005, 1e-9), "{m:?}");
        assert!(close(m.kruskal_p, 0.008147859697679966, 1e-9), "{m:?}");
        let m = many_groups(&[&[0.5, 0.5, 1.0, 1.0, 1.0, 0.8], &[0.2, 0.5, 0.5, 0.9], &[0.5, 1.0, 1.0]]).unwrap();
        assert!(close(m.kruskal_h, 3.3024691358024754, 1e-9), "{m:?}");
        assert!(close(m.kruskal_p, 0.19181295626511755, 1e-9), "{m:?}");
    }

    #[test]
    fn descriptives() {
        let d = describe(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]);
        assert_eq!(d.mean, Some(5.0));
        assert!(close(d.sd.unwrap(), 2.138089935, 1e-8));
        assert_eq!(d.median, Some(4.5));
        assert!(two_groups(&[1.0], &[2.0, 3.0]).is_none());
    }

    // scipy: ttest_ind(a, b, equal_var=False, alternative="greater") and its
    // confidence_interval(0.95); t.interval(0.95, n - 1, mean, sem).
    #[test]
    fn one_sided_welch_and_intervals_match_scipy() {
        let a = [0.9, 0.85, 0.95, 0.7, 0.88, 0.92];
        let b = [0.8, 0.75, 0.9, 0.6, 0.7];
        let t = contrast(&[&a, &b], &[1.0, -1.0]).unwrap();
        assert!(close(t.t, 1.8914774426061367, 1e-12), "{t:?}");
        assert!(close(t.df, 7.606518269682567, 1e-9), "{t:?}");
        assert!(close(t.p_one_sided, 0.048555365585995075, 1e-9), "{t:?}");
        assert!(close(t.ci_low, -0.026859029959239666, 1e-9) && close(t.ci_high, 0.26019236329257306, 1e-9), "{t:?}");
        assert!(t.as_predicted);
        // The other way round: same size, opposite sign, labelled so.
        let r = contrast(&[&b, &a], &[1.0, -1.0]).unwrap();
        assert!(!r.as_predicted && close(r.p_one_sided, 1.0 - 0.048555365585995075, 1e-9));
        let d = describe(&a);
        assert!(close(d.ci_low.unwrap(), 0.7738247221041903, 1e-9) && close(d.ci_high.unwrap(), 0.9595086112291431, 1e-9), "{d:?}");
        assert_eq!(describe(&[1.0]).ci_low, None);
    }

    /// The planned contrast of H2 by hand: L = m1 - (m2 + m3) / 2, Var = sum c^2 s^2 / n,
    /// Satterthwaite df = Var^2 / sum (c^2 s^2 / n)^2 / (n - 1).
    #[test]
    fn planned_contrast_by_hand() {
        let g1 = [0.9, 1.0, 0.95, 0.85];
        let g2 = [0.8, 0.9, 0.7];
        let g3 = [0.6, 0.75, 0.8, 0.7, 0.65];
        let t = contrast(&[&g1, &g2, &g3], &[1.0, -0.5, -0.5]).unwrap();
        let (m1, m2, m3) = (0.925, 0.8, 0.7);
        let v = [0.004166666666666667 / 4.0, 0.25 * 0.01 / 3.0, 0.25 * 0.00625 / 5.0];
        let var: f64 = v.iter().sum();
        let df = var * var / (v[0] * v[0] / 3.0 + v[1] * v[1] / 2.0 + v[2] * v[2] / 4.0);
        assert!(close(t.estimate, m1 - (m2 + m3) / 2.0, 1e-12), "{t:?}");
        assert!(close(t.t, (m1 - (m2 + m3) / 2.0) / var.sqrt(), 1e-9), "{t:?}");
        assert!(close(t.df, df, 1e-9), "{t:?}");
    }

    // statsmodels: multipletests(p, method="holm").
    #[test]
    fn holm_matches_statsmodels() {
        let a = holm(&[0.01, 0.04, 0.03]);
        assert!(a.iter().zip([0.03, 0.06, 0.06]).all(|(x, y)| close(*x, y, 1e-12)), "{a:?}");
        let b = holm(&[0.2, 0.01, 0.6]);
        assert!(b.iter().zip([0.4, 0.03, 0.6]).all(|(x, y)| close(*x, y, 1e-12)), "{b:?}");
    }

    /// Means that differ only by summation order are ties, as scipy sees the exact values.
    #[test]
    fn rank_ties_within_tolerance() {
        let third = (0.1 + 0.2 + 0.3) / 3.0;
        let other = (0.3 + 0.2 + 0.1) / 3.0;
        assert_ne!(third, other, "the two sums really differ in the last bit");
        let noisy = two_groups(&[third, 0.5, 0.9], &[other, 0.1, 0.3]).unwrap();
        let exact = two_groups(&[0.2, 0.5, 0.9], &[0.2, 0.1, 0.3]).unwrap();
        assert_eq!(noisy.mann_whitney_u, exact.mann_whitney_u);
        assert!(close(noisy.mann_whitney_p, exact.mann_whitney_p, 1e-12));
    }

    #[test]
    fn welch_interval_of_known_values() {
        // Equal sizes and variances: Welch's df = 2n - 2 = 4, t(0.975, 4) = 2.7764, se = 1.
        let (d, lo, hi) = welch_difference(&[3.0, 4.0, 5.0], &[1.0, 2.0, 3.0]).unwrap();
        assert_eq!(d, 2.0);
        assert!((hi - 2.0 - 2.7764 * (2.0f64 / 3.0).sqrt()).abs() < 1e-3 && (2.0 - lo - (hi - 2.0)).abs() < 1e-12, "{lo} {hi}");
        assert!(welch_difference(&[1.0], &[1.0, 2.0]).is_none());
    }

    #[test]
    fn cohens_d_pooled() {
        let d = cohens_d(&[1.0, 2.0, 3.0], &[2.0, 3.0, 4.0]).unwrap();
        assert!((d + 1.0).abs() < 1e-12);
        assert_eq!(cohens_d(&[1.0, 1.0], &[1.0, 1.0]), None);
        assert_eq!(cohens_d(&[1.0, 1.0], &[0.0, 0.0]), Some(f64::INFINITY));
    }
}
