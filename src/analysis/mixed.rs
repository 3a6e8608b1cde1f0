//! The primary model of the study: a linear mixed model with a random intercept per
//! participant, fitted by REML, on plain numbers. `ratio ~ condition + configuration +
//! position + (1 | participant)` is one use; the fit takes any fixed-effects design.
//!
//! With one random intercept the covariance of a participant's rows is
//! `sigma^2 (I + theta J)`, whose inverse and determinant have closed forms, so REML is a
//! one-dimensional optimisation over `theta = tau^2 / sigma^2` (as lme4 profiles it).
//! Fixed effects come with Wald standard errors, z, two-sided p and 95% intervals, as
//! statsmodels' `MixedLM` reports them.

use serde::Serialize;
use statrs::distribution::{ChiSquared, ContinuousCDF, Normal, StudentsT};

/// One observation: its participant (group), its design row and its response.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    pub group: i64,
    pub x: Vec<f64>,
    pub y: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FixedEffect {
    pub term: String,
    pub estimate: f64,
    pub se: f64,
    pub z: f64,
    pub p: f64,
    pub ci_low: f64,
    pub ci_high: f64,
    /// Satterthwaite's degrees of freedom (as lmerTest computes them) and the two-sided t
    /// test's p; `None` when the participant variance is on its boundary (0), where the
    /// approximation is undefined.
    pub df: Option<f64>,
    pub p_satterthwaite: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MixedFit {
    pub formula: String,
    pub n_observations: usize,
    pub n_groups: usize,
    pub fixed: Vec<FixedEffect>,
    /// Variance of the participant intercepts.
    pub tau2: f64,
    /// Residual variance.
    pub sigma2: f64,
    /// Intraclass correlation `tau2 / (tau2 + sigma2)`.
    pub icc: f64,
    /// The REML criterion `-2 log L_R` at the optimum (lme4's "REML criterion at convergence").
    pub reml_criterion: f64,
    /// The ML fit's deviance `-2 log L` and participant variance: the likelihood-ratio test's.
    pub ml_deviance: f64,
    pub ml_tau2: f64,
    /// (fitted, residual) per observation, the fitted value with the participant's predicted
    /// intercept: the residual-vs-fitted figure's points.
    #[serde(skip)]
    pub residuals: Vec<(f64, f64)>,
}

/// Sufficient statistics of one participant's rows.
struct Group {
    n: f64,
    xtx: Vec<Vec<f64>>,
    xty: Vec<f64>,
    yty: f64,
    sx: Vec<f64>,
    sy: f64,
}

impl Group {
    /// The statistics of `y - X beta`: the fit is the same but for `beta` added to the fixed
    /// effects, and near the estimate the residual sum of squares is no longer the small
    /// difference of two large numbers (`y'Wy - b'A^-1 b`), whose rounding a second difference
    /// of the deviance would divide by `h^2`.
    #[allow(clippy::needless_range_loop, reason = "matrix code: rows and columns are indexed together")]
    fn shifted(&self, beta: &[f64]) -> Group {
        let p = beta.len();
        let xtx_beta: Vec<f64> = (0..p).map(|i| (0..p).map(|j| self.xtx[i][j] * beta[j]).sum()).collect();
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        Group {
            n: self.n,
            xtx: self.xtx.clone(),
            xty: (0..p).map(|i| self.xty[i] - xtx_beta[i]).collect(),
            yty: self.yty - 2.0 * dot(beta, &self.xty) + dot(beta, &xtx_beta),
            sx: self.sx.clone(),
            sy: self.sy - dot(&self.sx, beta),
        }
    }
}

/// `X'WX`, `X'Wy`, `y'Wy` for `W = blockdiag(I - theta/(1 + n theta) J)` and `sum log(1 + n theta)`.
#[allow(clippy::needless_range_loop, reason = "matrix code: rows and columns are indexed together")]
fn weighted(groups: &[Group], p: usize, theta: f64) -> (Vec<Vec<f64>>, Vec<f64>, f64, f64) {
    let mut a = vec![vec![0.0; p]; p];
    let mut b = vec![0.0; p];
    let mut c = 0.0;
    let mut logdet = 0.0;
    for g in groups {
        let f = theta / (1.0 + g.n * theta);
        for i in 0..p {
            for j in 0..p {
                a[i][j] += g.xtx[i][j] - f * g.sx[i] * g.sx[j];
            }
            b[i] += g.xty[i] - f * g.sx[i] * g.sy;
        }
        c += g.yty - f * g.sy * g.sy;
        logdet += (1.0 + g.n * theta).ln();
    }
    (a, b, c, logdet)
}

/// Cholesky factor of a symmetric positive definite matrix; `None` when it is not.
fn cholesky(a: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
    let n = a.len();
    let mut l = vec![vec![0.0; n]; n];
    for i in 0..n {
        for j in 0..=i {
            let s: f64 = a[i][j] - (0..j).map(|k| l[i][k] * l[j][k]).sum::<f64>();
            if i == j {
                if s <= 1e-12 * a[i][i].abs().max(1.0) {
                    return None;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    Some(l)
}

fn cholesky_solve(l: &[Vec<f64>], b: &[f64]) -> Vec<f64> {
    let n = b.len();
    let mut z = vec![0.0; n];
    for i in 0..n {
        z[i] = (b[i] - (0..i).map(|k| l[i][k] * z[k]).sum::<f64>()) / l[i][i];
    }
    let mut x = vec![0.0; n];
    for i in (0..n).rev() {
        x[i] = (z[i] - (i + 1..n).map(|k| l[k][i] * x[k]).sum::<f64>()) / l[i][i];
    }
    x
}

struct Profile {
    criterion: f64,
    beta: Vec<f64>,
    sigma2: f64,
    chol: Vec<Vec<f64>>,
}

/// The REML criterion `-2 log L_R` (or with `reml` false the ML deviance `-2 log L`) at
/// `theta`, sigma^2 and the fixed effects profiled out.
fn profile(groups: &[Group], p: usize, n_obs: usize, theta: f64, reml: bool) -> Option<Profile> {
    let (a, b, c, logdet_v) = weighted(groups, p, theta);
    let chol = cholesky(&a)?;
    let beta = cholesky_solve(&chol, &b);
    let rss = c - beta.iter().zip(&b).map(|(x, y)| x * y).sum::<f64>();
    let dof = if reml { (n_obs - p) as f64 } else { n_obs as f64 };
    let sigma2 = rss / dof;
    if sigma2.is_nan() || sigma2 <= 0.0 {
        return None;
    }
    let logdet_a: f64 = if reml { 2.0 * chol.iter().enumerate().map(|(i, r)| r[i].ln()).sum::<f64>() } else { 0.0 };
    let criterion = dof * (2.0 * std::f64::consts::PI * sigma2).ln() + dof + logdet_v + logdet_a;
    Some(Profile { criterion, beta, sigma2, chol })
}

/// Fits the model by REML. `terms` names the columns of every `x`. `None` when the design
/// is rank-deficient, there are no residual degrees of freedom, or the data have no variance.
pub fn fit(formula: &str, terms: &[String], data: &[Observation]) -> Option<MixedFit> {
    let p = terms.len();
    let n_obs = data.len();
    if p == 0 || n_obs <= p || data.iter().any(|o| o.x.len() != p) {
        return None;
    }
    let mut by_group: std::collections::BTreeMap<i64, Group> = std::collections::BTreeMap::new();
    for o in data {
        let g = by_group.entry(o.group).or_insert_with(|| Group { n: 0.0, xtx: vec![vec![0.0; p]; p], xty: vec![0.0; p], yty: 0.0, sx: vec![0.0; p], sy: 0.0 });
        g.n += 1.0;
        for i in 0..p {
            for j in 0..p {
                g.xtx[i][j] += o.x[i] * o.x[j];
            }
            g.xty[i] += o.x[i] * o.y;
            g.sx[i] += o.x[i];
        }
        g.yty += o.y * o.y;
        g.sy += o.y;
    }
    let groups: Vec<Group> = by_group.into_values().collect();
    let (theta, pr) = optimum(&groups, p, n_obs, true)?;
    let sat = if theta > 0.0 { satterthwaite(&groups, p, n_obs, pr.sigma2, theta * pr.sigma2, &pr.beta) } else { None };

    let normal = Normal::new(0.0, 1.0).ok()?;
    let z975 = normal.inverse_cdf(0.975);
    let fixed = (0..p)
        .map(|i| {
            let mut e = vec![0.0; p];
            e[i] = 1.0;
            let var = pr.sigma2 * cholesky_solve(&pr.chol, &e)[i];
            let se = var.sqrt();
            let est = pr.beta[i];
            let z = est / se;
            let df = sat.as_ref().map(|d| d[i]);
            let p_satterthwaite = df.and_then(|df| StudentsT::new(0.0, 1.0, df).ok()).map(|t| (2.0 * t.sf(z.abs())).clamp(0.0, 1.0));
            FixedEffect {
                term: terms[i].clone(),
                estimate: est,
                se,
                z,
                p: (2.0 * normal.sf(z.abs())).clamp(0.0, 1.0),
                ci_low: est - z975 * se,
                ci_high: est + z975 * se,
                df,
                p_satterthwaite,
            }
        })
        .collect();
    let tau2 = theta * pr.sigma2;
    let (ml_theta, ml) = optimum(&groups, p, n_obs, false)?;
    Some(MixedFit {
        formula: formula.into(),
        n_observations: n_obs,
        n_groups: groups.len(),
        fixed,
        tau2,
        sigma2: pr.sigma2,
        icc: tau2 / (tau2 + pr.sigma2),
        reml_criterion: pr.criterion,
        ml_deviance: ml.criterion,
        ml_tau2: ml_theta * ml.sigma2,
        residuals: residuals(data, &by_index(data), &pr.beta, theta),
    })
}

/// The participants' indices in `groups` order (`BTreeMap` order of their ids).
fn by_index(data: &[Observation]) -> std::collections::BTreeMap<i64, usize> {
    let ids: std::collections::BTreeSet<i64> = data.iter().map(|o| o.group).collect();
    ids.into_iter().enumerate().map(|(i, g)| (g, i)).collect()
}

/// Fitted values (fixed part plus the participant's predicted intercept) and residuals.
fn residuals(data: &[Observation], index: &std::collections::BTreeMap<i64, usize>, beta: &[f64], theta: f64) -> Vec<(f64, f64)> {
    let mut sum = vec![0.0; index.len()];
    let mut n = vec![0.0; index.len()];
    let fixed = |o: &Observation| o.x.iter().zip(beta).map(|(x, b)| x * b).sum::<f64>();
    for o in data {
        sum[index[&o.group]] += o.y - fixed(o);
        n[index[&o.group]] += 1.0;
    }
    data.iter()
        .map(|o| {
            let g = index[&o.group];
            let u = theta / (1.0 + n[g] * theta) * sum[g];
            let fitted = fixed(o) + u;
            (fitted, o.y - fitted)
        })
        .collect()
}

/// REML's (or ML's) deviance at the variances `exp(ls2)` (residual) and `exp(lt2)`
/// (participant), with the variance of each fixed effect there.
fn deviance_at(groups: &[Group], p: usize, n_obs: usize, ls2: f64, lt2: f64) -> Option<(f64, Vec<f64>)> {
    let (s2, t2) = (ls2.exp(), lt2.exp());
    let (a, b, c, logdet_v) = weighted(groups, p, t2 / s2);
    let chol = cholesky(&a)?;
    let beta = cholesky_solve(&chol, &b);
    let rss = c - beta.iter().zip(&b).map(|(x, y)| x * y).sum::<f64>();
    let logdet_a: f64 = 2.0 * chol.iter().enumerate().map(|(i, r)| r[i].ln()).sum::<f64>();
    let dof = (n_obs - p) as f64;
    let dev = dof * (2.0 * std::f64::consts::PI).ln() + dof * ls2 + logdet_v + logdet_a + rss / s2;
    let var = (0..p)
        .map(|i| {
            let mut e = vec![0.0; p];
            e[i] = 1.0;
            s2 * cholesky_solve(&chol, &e)[i]
        })
        .collect();
    Some((dev, var))
}

/// Satterthwaite's degrees of freedom of each fixed effect: `2 V^2 / (g' A g)`, `V` the
/// effect's variance, `g` its gradient in the variance parameters and `A = 2 H^-1` their
/// covariance from the Hessian `H` of the REML deviance. The derivatives are taken in the
/// logarithms of the variances (the result does not depend on the parametrisation away from
/// the boundary), by central differences with one Richardson step.
fn satterthwaite(groups: &[Group], p: usize, n_obs: usize, sigma2: f64, tau2: f64, beta: &[f64]) -> Option<Vec<f64>> {
    let shifted: Vec<Group> = groups.iter().map(|g| g.shifted(beta)).collect();
    let groups = &shifted[..];
    let x0 = [sigma2.ln(), tau2.ln()];
    let at = |dx: [f64; 2]| deviance_at(groups, p, n_obs, x0[0] + dx[0], x0[1] + dx[1]);
    let second = |i: usize, j: usize, h: f64| -> Option<f64> {
        let shift = |si: f64, sj: f64| {
            let mut d = [0.0; 2];
            d[i] += si * h;
            d[j] += sj * h;
            at(d).map(|r| r.0)
        };
        Some((shift(1.0, 1.0)? - shift(1.0, -1.0)? - shift(-1.0, 1.0)? + shift(-1.0, -1.0)?) / (4.0 * h * h))
    };
    let h = 1e-3;
    let mut hess = [[0.0; 2]; 2];
    for (i, row) in hess.iter_mut().enumerate() {
        for (j, cell) in row.iter_mut().enumerate() {
            // Richardson extrapolation of the central second difference.
            *cell = (4.0 * second(i, j, h / 2.0)? - second(i, j, h)?) / 3.0;
        }
    }
    let det = hess[0][0] * hess[1][1] - hess[0][1] * hess[1][0];
    if !(det.is_finite() && det > 0.0) {
        return None;
    }
    let cov = [[2.0 * hess[1][1] / det, -2.0 * hess[0][1] / det], [-2.0 * hess[1][0] / det, 2.0 * hess[0][0] / det]];
    let first = |k: usize, h: f64| -> Option<Vec<f64>> {
        let mut up = [0.0; 2];
        up[k] = h;
        let mut down = [0.0; 2];
        down[k] = -h;
        let (a, b) = (at(up)?.1, at(down)?.1);
        Some(a.iter().zip(&b).map(|(a, b)| (a - b) / (2.0 * h)).collect())
    };
    let grad: Vec<Vec<f64>> = (0..2)
        .map(|k| {
            let (fine, coarse) = (first(k, h / 2.0)?, first(k, h)?);
            Some(fine.iter().zip(&coarse).map(|(f, c)| (4.0 * f - c) / 3.0).collect())
        })
        .collect::<Option<_>>()?;
    let (_, var) = at([0.0, 0.0])?;
    Some(
        (0..p)
            .map(|i| {
                let g = [grad[0][i], grad[1][i]];
                let q = g[0] * (cov[0][0] * g[0] + cov[0][1] * g[1]) + g[1] * (cov[1][0] * g[0] + cov[1][1] * g[1]);
                2.0 * var[i] * var[i] / q
            })
            .collect(),
    )
}

/// The likelihood-ratio test of a model against a larger one that contains it, from their
/// ML fits (as lme4's `anova` refits REML models).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LikelihoodRatio {
    pub chi2: f64,
    pub df: f64,
    pub p: f64,
}

pub fn likelihood_ratio(smaller: &MixedFit, larger: &MixedFit) -> Option<LikelihoodRatio> {
    let df = larger.fixed.len() as f64 - smaller.fixed.len() as f64;
    if df <= 0.0 || smaller.n_observations != larger.n_observations {
        return None;
    }
    let chi2 = (smaller.ml_deviance - larger.ml_deviance).max(0.0);
    Some(LikelihoodRatio { chi2, df, p: ChiSquared::new(df).ok()?.sf(chi2).clamp(0.0, 1.0) })
}

/// The optimum of REML (`reml`) or ML over theta = tau2 / sigma2: a coarse grid over
/// log(theta), then golden-section refinement, against the boundary theta = 0.
fn optimum(groups: &[Group], p: usize, n_obs: usize, reml: bool) -> Option<(f64, Profile)> {
    let at = |log_theta: f64| profile(groups, p, n_obs, log_theta.exp(), reml);
    // A coarse grid over log(theta), then golden-section refinement around its best point;
    // theta = 0 (no participant variance) is the boundary lme4 also allows.
    let grid: Vec<f64> = (0..=60).map(|i| -15.0 + 0.5 * i as f64).collect();
    let mut best: Option<(f64, f64)> = None;
    for &lt in &grid {
        if let Some(pr) = at(lt)
            && best.is_none_or(|(_, c)| pr.criterion < c)
        {
            best = Some((lt, pr.criterion));
        }
    }
    let boundary = profile(groups, p, n_obs, 0.0, reml)?;
    let (mut lo, mut hi) = {
        let (lt, _) = best?;
        (lt - 0.5, lt + 0.5)
    };
    let phi = (5f64.sqrt() - 1.0) / 2.0;
    let crit = |lt: f64| at(lt).map_or(f64::INFINITY, |p| p.criterion);
    let (mut x1, mut x2) = (hi - phi * (hi - lo), lo + phi * (hi - lo));
    let (mut f1, mut f2) = (crit(x1), crit(x2));
    while hi - lo > 1e-10 {
        if f1 < f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - phi * (hi - lo);
            f1 = crit(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + phi * (hi - lo);
            f2 = crit(x2);
        }
    }
    let interior_theta = ((lo + hi) / 2.0).exp();
    let interior = profile(groups, p, n_obs, interior_theta, reml)?;
    Some(if boundary.criterion <= interior.criterion { (0.0, boundary) } else { (interior_theta, interior) })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Treatment-coded design of a small two-factor data set with a random intercept.
    fn example() -> (Vec<String>, Vec<Observation>) {
        // group, condition (0/1), position (0..3), y
        let rows: [(i64, f64, [f64; 4]); 8] = [
            (1, 0.0, [0.62, 0.70, 0.55, 0.81]),
            (2, 0.0, [0.91, 0.88, 0.95, 0.99]),
            (3, 0.0, [0.40, 0.52, 0.47, 0.60]),
            (4, 0.0, [0.75, 0.69, 0.80, 0.77]),
            (5, 1.0, [0.85, 0.93, 0.90, 1.00]),
            (6, 1.0, [0.66, 0.74, 0.70, 0.83]),
            (7, 1.0, [0.97, 0.95, 1.00, 0.98]),
            (8, 1.0, [0.58, 0.71, 0.69, 0.75]),
        ];
        let terms = vec!["(Intercept)".into(), "treated".into(), "position".into()];
        let data = rows.iter().flat_map(|(g, c, ys)| ys.iter().enumerate().map(move |(i, &y)| Observation { group: *g, x: vec![1.0, *c, i as f64], y })).collect();
        (terms, data)
    }

    #[test]
    fn reml_fit_matches_lme4_and_statsmodels() {
        let (terms, data) = example();
        let f = fit("y ~ treated + position + (1 | g)", &terms, &data).unwrap();
        // lme4 1.1-31 lmer(REML = TRUE): fixef, sqrt(diag(vcov)), VarCorr, REMLcrit.
        let lme4 = [(0.6585625, 0.0821953309320), (0.114375, 0.1148884197747), (0.036375, 0.0083372771432)];
        for (fe, (est, se)) in f.fixed.iter().zip(lme4) {
            assert!((fe.estimate - est).abs() < 1e-9, "{fe:?}");
            assert!((fe.se - se).abs() < 1e-9, "{fe:?}");
            assert!((fe.ci_low - (est - 1.959963984540054 * fe.se)).abs() < 1e-9);
        }
        assert!((f.tau2 - 0.0257035960950).abs() < 1e-9, "{f:?}");
        assert!((f.sigma2 - 0.0027804076065).abs() < 1e-10, "{f:?}");
        assert!((f.reml_criterion - -57.3150135816).abs() < 1e-8, "{f:?}");
        // statsmodels 0.14 MixedLM(reml=True) stops its optimiser earlier: within 1e-5.
        for (fe, se) in f.fixed.iter().zip([0.08219303, 0.11488511, 0.00833734]) {
            assert!((fe.se - se).abs() < 1e-5, "{fe:?}");
        }
        assert!((-f.reml_criterion / 2.0 - 28.65750678452958).abs() < 1e-5, "{f:?}");
        assert!((f.icc - f.tau2 / (f.tau2 + f.sigma2)).abs() < 1e-15);
        assert_eq!((f.n_observations, f.n_groups), (32, 8));
        assert!(fit("y ~ treated", &terms[..1], &data[..1]).is_none(), "no residual degrees of freedom");
    }

    /// Eight participants in two conditions (a, b), each playing configurations x, y, z once;
    /// the conditions differ in which configuration goes worst.
    fn crossed() -> Vec<(i64, usize, usize, f64)> {
        let y = [[0.62, 0.70, 0.55], [0.91, 0.88, 0.80], [0.40, 0.52, 0.37], [0.75, 0.69, 0.60], [0.85, 0.73, 0.90], [0.66, 0.54, 0.83], [0.97, 0.85, 1.00], [0.58, 0.51, 0.79]];
        y.iter().enumerate().flat_map(|(g, ys)| ys.iter().enumerate().map(move |(k, &v)| (g as i64 + 1, g / 4, k, v))).collect()
    }

    #[test]
    fn the_interaction_test_is_lme4s_likelihood_ratio_of_the_ml_refits() {
        let rows = crossed();
        let main = |c: usize, k: usize| vec![1.0, c as f64, (k == 1) as u8 as f64, (k == 2) as u8 as f64];
        let smaller: Vec<Observation> = rows.iter().map(|&(g, c, k, y)| Observation { group: g, x: main(c, k), y }).collect();
        let larger: Vec<Observation> = rows
            .iter()
            .map(|&(g, c, k, y)| {
                let mut x = main(c, k);
                x.extend([x[1] * x[2], x[1] * x[3]]);
                Observation { group: g, x, y }
            })
            .collect();
        let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let m0 = fit("y ~ condition + configuration + (1 | g)", &names(&["(Intercept)", "conditionb", "configurationy", "configurationz"]), &smaller).unwrap();
        let terms = names(&["(Intercept)", "conditionb", "configurationy", "configurationz", "conditionb:configurationy", "conditionb:configurationz"]);
        let m1 = fit("y ~ condition * configuration + (1 | g)", &terms, &larger).unwrap();
        // R 4, lme4 1.1-31:
        //   d <- data.frame(g = factor(rep(1:8, each = 3)), condition = factor(rep(c("a", "b"), each = 12)),
        //                   configuration = factor(rep(c("x", "y", "z"), 8)), y = y)   # y: crossed()'s, row by row
        //   m0 <- lmer(y ~ condition + configuration + (1 | g), d); m1 <- lmer(y ~ condition * configuration + (1 | g), d)
        //   a <- anova(m0, m1); sprintf("%.12g", c(a$deviance, a$Chisq[2], a$Df[2], a[["Pr(>Chisq)"]][2]))
        //   -30.0927725166 -57.7704684483 27.6776959317 2 9.76932803348e-07
        //   sprintf("%.12g", c(fixef(m1), as.data.frame(VarCorr(m1))$vcov))
        //   0.67 0.095 0.0275 -0.09 -0.135 0.205 0.025441666871 0.00210555554744
        assert!((m0.ml_deviance - -30.0927725166).abs() < 1e-8, "{}", m0.ml_deviance);
        assert!((m1.ml_deviance - -57.7704684483).abs() < 1e-8, "{}", m1.ml_deviance);
        let lr = likelihood_ratio(&m0, &m1).unwrap();
        assert!((lr.chi2 - 27.6776959317).abs() < 1e-8, "{lr:?}");
        assert_eq!(lr.df, 2.0);
        assert!((lr.p - 9.76932803348e-07).abs() < 1e-15, "{lr:?}");
        for (fe, want) in m1.fixed.iter().zip([0.67, 0.095, 0.0275, -0.09, -0.135, 0.205]) {
            assert!((fe.estimate - want).abs() < 1e-9, "{fe:?}");
        }
        // Balanced, so REML's variances are the ANOVA estimates: sigma2 = 0.025267 / 12 and
        // tau2 = (MS between participants - sigma2) / 3 = 0.0254416667; lme4's optimiser
        // and this one's stop within 1e-9 of them.
        assert!((m1.tau2 - 0.025441666871).abs() < 1e-9 && (m1.sigma2 - 0.00210555554744).abs() < 1e-10, "{m1:?}");
        // Satterthwaite's df, as lmerTest 3.1-3 reports them:
        //   sprintf("%.10g", summary(lmerTest::lmer(y ~ condition * configuration + (1 | g), d))$coefficients[, "df"])
        //   6.652015353 6.652015356 12.00000003 12.00000002 12.00000003 12.00000002
        // In this balanced design a within-participant effect's df is exactly the within
        // stratum's, 24 - 8 - 4 = 12.
        for (fe, want) in m1.fixed.iter().zip([6.652015353, 6.652015356, 12.0, 12.0, 12.0, 12.0]) {
            assert!((fe.df.unwrap() - want).abs() < 1e-6, "{fe:?}");
        }
        // Not nested the other way round, nor on other rows.
        assert!(likelihood_ratio(&m1, &m0).is_none());
        assert!(
            likelihood_ratio(&fit("y ~ condition + configuration + (1 | g)", &m0.fixed.iter().map(|f| f.term.clone()).collect::<Vec<_>>(), &smaller[3..]).unwrap(), &m1).is_none()
        );
    }
}
