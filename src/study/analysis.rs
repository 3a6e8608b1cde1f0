//! The statistics of the paper's hypotheses, on plain numbers: descriptive figures by
//! condition, Welch's t, Mann-Whitney U, one-way ANOVA and Kruskal-Wallis with effect
//! sizes. Distributions come from statrs.

use serde::Serialize;
use statrs::distribution::{ChiSquared, ContinuousCDF, FisherSnedecor, Normal, StudentsT};

/// Below this many participants in any group, results are labelled exploratory.
pub const EXPLORATORY_BELOW: usize = 10;

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Descriptive {
    pub n: usize,
    pub mean: Option<f64>,
    pub sd: Option<f64>,
    pub se: Option<f64>,
    pub median: Option<f64>,
}

pub fn describe(v: &[f64]) -> Descriptive {
    let n = v.len();
    if n == 0 {
        return Descriptive { n, mean: None, sd: None, se: None, median: None };
    }
    let mean = v.iter().sum::<f64>() / n as f64;
    let sd = (n > 1).then(|| (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n as f64 - 1.0)).sqrt());
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let median = if n % 2 == 1 { s[n / 2] } else { (s[n / 2 - 1] + s[n / 2]) / 2.0 };
    Descriptive { n, mean: Some(mean), sd, se: sd.map(|d| d / (n as f64).sqrt()), median: Some(median) }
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
    let (da, db) = (describe(a), describe(b));
    if da.n < 2 || db.n < 2 {
        return None;
    }
    let (ma, mb, sa, sb) = (da.mean?, db.mean?, da.sd?, db.sd?);
    let (na, nb) = (da.n as f64, db.n as f64);
    let va = sa * sa / na;
    let vb = sb * sb / nb;
    let (welch_t, welch_df, welch_p) = if va + vb > 0.0 {
        let t = (ma - mb) / (va + vb).sqrt();
        let df = (va + vb).powi(2) / (va * va / (na - 1.0) + vb * vb / (nb - 1.0));
        let p = 2.0 * (1.0 - StudentsT::new(0.0, 1.0, df).ok()?.cdf(t.abs()));
        (t, df, p)
    } else {
        (0.0, na + nb - 2.0, if ma == mb { 1.0 } else { 0.0 })
    };
    let pooled = (((na - 1.0) * sa * sa + (nb - 1.0) * sb * sb) / (na + nb - 2.0)).sqrt();
    let d = if pooled > 0.0 { (ma - mb) / pooled } else { 0.0 };
    let hedges_g = d * (1.0 - 3.0 / (4.0 * (na + nb) - 9.0));

    let (ranks, tie_term) = rank(&[a, b].concat());
    let r1: f64 = ranks[..a.len()].iter().sum();
    let u = r1 - na * (na + 1.0) / 2.0;
    let n = na + nb;
    let mu = na * nb / 2.0;
    let sigma = (na * nb / 12.0 * ((n + 1.0) - tie_term / (n * (n - 1.0)))).sqrt();
    let mann_whitney_p = if sigma > 0.0 {
        let z = ((u - mu).abs() - 0.5).max(0.0) / sigma;
        2.0 * (1.0 - Normal::new(0.0, 1.0).ok()?.cdf(z))
    } else {
        1.0
    };
    Some(TwoGroupTest { welch_t, welch_df, welch_p: welch_p.clamp(0.0, 1.0), hedges_g, mann_whitney_u: u, mann_whitney_p: mann_whitney_p.clamp(0.0, 1.0), rank_biserial: 2.0 * u / (na * nb) - 1.0 })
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
    let grand = all.iter().sum::<f64>() / n;
    let mut ss_between = 0.0;
    let mut ss_within = 0.0;
    for g in groups {
        let m = g.iter().sum::<f64>() / g.len() as f64;
        ss_between += g.len() as f64 * (m - grand).powi(2);
        ss_within += g.iter().map(|x| (x - m).powi(2)).sum::<f64>();
    }
    let df_b = k as f64 - 1.0;
    let df_w = n - k as f64;
    let (f, p) = if ss_within > 0.0 {
        let f = (ss_between / df_b) / (ss_within / df_w);
        (f, 1.0 - FisherSnedecor::new(df_b, df_w).ok()?.cdf(f))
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
    let kp = if h > 0.0 { 1.0 - ChiSquared::new(df_b).ok()?.cdf(h) } else { 1.0 };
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
        while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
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
}
