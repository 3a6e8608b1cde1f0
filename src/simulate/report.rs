//! The prediction table `simulate` ends with, and the posterior figures.

use super::driver::{ParticipantOutcome, RunReport};
use crate::analysis::descriptive::{Descriptive, describe, mean, percentile};
use crate::analysis::inference::{cohens_d, contrast};
use crate::analysis::power::{n_per_condition, n_per_group};
use crate::study::Study;
use crate::study::plan::{Hypothesis as Declared, Measure};
use std::fmt::Write as _;

fn interval(d: &Descriptive) -> String {
    match (d.mean, d.ci_low, d.ci_high) {
        (Some(m), Some(lo), Some(hi)) => format!("{m:.3} [{lo:.3}, {hi:.3}]"),
        (Some(m), ..) if d.n == 1 => format!("{m:.3} [n = 1]"),
        _ => "-".into(),
    }
}

/// Per-participant means (over the participant's rounds) by condition, in study order.
pub fn by_condition<'a>(study: &Study, outcomes: &'a [ParticipantOutcome]) -> Vec<(String, Vec<&'a ParticipantOutcome>)> {
    let mut names: Vec<String> = study.conditions.iter().map(|c| c.name.clone()).collect();
    for o in outcomes {
        if !names.contains(&o.condition) {
            names.push(o.condition.clone());
        }
    }
    names
        .into_iter()
        .map(|n| {
            let members = outcomes.iter().filter(|o| o.condition == n).collect();
            (n, members)
        })
        .collect()
}

fn power_line(label: &str, a_name: &str, a: &[f64], b_name: &str, b: &[f64]) -> String {
    let (ma, mb) = (mean(a).unwrap_or(0.0), mean(b).unwrap_or(0.0));
    match cohens_d(a, b) {
        None if a.len() < 2 || b.len() < 2 => format!("  {label:<18} needs at least 2 participants in {a_name} and {b_name}\n"),
        None => format!("  {label:<18} {a_name} {ma:.3} = {b_name} {mb:.3}, no variance: no difference to detect\n"),
        Some(d) if d.is_infinite() => format!("  {label:<18} {a_name} {ma:.3} vs {b_name} {mb:.3}, no variance within conditions: 2 per condition\n"),
        Some(d) => {
            let n = match n_per_group(d, 0.05, 0.8, 1_000_000) {
                Some(n) => format!("{n} per condition"),
                None => "more than 1000000 per condition".into(),
            };
            format!("  {label:<18} {a_name} {ma:.3} vs {b_name} {mb:.3}, Cohen's d = {d:.2}: {n}\n")
        }
    }
}

/// The prediction table: performance ratio and strategy accuracy by condition with 95 %
/// t intervals, and the participants per condition a two-sample t test would need to tell
/// `easy` (the first demonstration condition) from `explicit` at 80 % power.
/// The width of the condition column: the longest name, and at least the header's.
fn name_width(study: &Study) -> usize {
    study.conditions.iter().map(|c| c.name.len()).chain([12]).max().unwrap_or(12)
}

pub fn prediction_table(study: &Study, run: &RunReport, seed: u64) -> String {
    let mut out = String::new();
    let groups = by_condition(study, &run.outcomes);
    let _ = writeln!(out, "prediction from {} simulated participants (seed {seed})", run.outcomes.len());
    let _ = writeln!(out, "per participant: mean over the rounds; 95 % intervals: t-based, mean ± t(0.975, n-1)·sd/√n");
    let w = name_width(study);
    let _ = writeln!(out, "{:<w$} {:>4}  {:<26} {:<26}", "condition", "n", "performance ratio", "strategy accuracy");
    for (name, members) in &groups {
        let ratio: Vec<f64> = members.iter().map(|o| o.mean_ratio()).collect();
        let acc: Vec<f64> = members.iter().map(|o| o.accuracy()).collect();
        let _ = writeln!(out, "{:<w$} {:>4}  {:<26} {:<26}", name, members.len(), interval(&describe(&ratio)), interval(&describe(&acc)));
    }
    // Which configurations are hard to teach: round-level means, configuration by condition.
    let _ = write!(out, "{:<16}", "ratio by round");
    for (name, _) in &groups {
        let _ = write!(out, " {name:>9}");
    }
    out.push('\n');
    for cfg in &study.configurations {
        let _ = write!(out, "{:<16}", cfg.name);
        for (name, members) in &groups {
            let cw = name.len().max(9);
            let v: Vec<f64> = members.iter().flat_map(|o| &o.rounds).filter(|r| r.configuration == cfg.name).map(|r| r.performance_ratio).collect();
            match mean(&v) {
                Some(m) => {
                    let _ = write!(out, " {m:>cw$.3}");
                }
                None => {
                    let _ = write!(out, " {:>cw$}", "-");
                }
            }
        }
        out.push('\n');
    }
    let first_demo = study.conditions.iter().find(|c| !c.is_explicit()).map(|c| c.name.clone());
    let explicit = study.conditions.iter().find(|c| c.is_explicit()).map(|c| c.name.clone());
    if let (Some(a), Some(b)) = (first_demo, explicit) {
        let get = |n: &str, f: fn(&ParticipantOutcome) -> f64| -> Vec<f64> { groups.iter().find(|g| g.0 == n).map(|g| g.1.iter().map(|o| f(o)).collect()).unwrap_or_default() };
        let _ = writeln!(out, "participants per condition to tell {a} from {b} (two-sided two-sample t test, alpha 0.05, power 0.80, effect size as observed):");
        out += &power_line("performance ratio", &a, &get(&a, ParticipantOutcome::mean_ratio), &b, &get(&b, ParticipantOutcome::mean_ratio));
        out += &power_line("strategy accuracy", &a, &get(&a, ParticipantOutcome::accuracy), &b, &get(&b, ParticipantOutcome::accuracy));
    }
    let _ = writeln!(
        out,
        "hypotheses (sign: + as hypothesised, - opposite, ? interval includes 0; difference of condition means with its 95 % Welch-type interval; n per condition for 80 % power):"
    );
    for (h, (_, p)) in study.hypotheses.iter().zip(hypotheses(study, &run.outcomes)) {
        let _ = writeln!(out, "  {} {}, {}: {}", h.id, h.test_text(), h.measure.describe(), prediction_cell(&p));
    }
    out
}

/// Posterior timing and acceptance over every round of the run, and the run's wall time.
pub fn timing(run: &RunReport) -> String {
    let mut out = String::new();
    let posts: Vec<_> = run.outcomes.iter().flat_map(|o| o.rounds.iter().filter_map(|r| r.posterior)).collect();
    if posts.is_empty() {
        let _ = writeln!(out, "posterior: none computed (no demonstration learner in this run)");
    } else {
        let mut ms: Vec<f64> = posts.iter().map(|p| p.ms).collect();
        ms.sort_by(f64::total_cmp);
        let mut acc: Vec<f64> = posts.iter().map(|p| p.acceptance).collect();
        acc.sort_by(f64::total_cmp);
        let avg = |v: &[f64]| mean(v).unwrap_or(f64::NAN);
        let _ = writeln!(
            out,
            "posterior (Bayesian IRL, {} samples kept each): {} posteriors, time per posterior mean {:.1} ms, median {:.1}, p95 {:.1}, max {:.1} ms",
            posts[0].samples,
            posts.len(),
            avg(&ms),
            percentile(&ms, 0.5),
            percentile(&ms, 0.95),
            ms[ms.len() - 1]
        );
        let _ = writeln!(out, "MCMC acceptance rate (after burn-in): mean {:.3}, min {:.3}, max {:.3}", avg(&acc), acc[0], acc[acc.len() - 1]);
    }
    let n = run.outcomes.len();
    let _ = writeln!(
        out,
        "wall time: {n} participants through the whole study in {:.2} s (enrolment {:.2} s), {:.1} participants/s",
        run.wall.as_secs_f64(),
        run.enrol_time.as_secs_f64(),
        n as f64 / run.wall.as_secs_f64().max(1e-9)
    );
    out
}

/// A participant's score on the `learning` scale (reverse items turned), the scale the
/// dashboard's H3 test uses; `None` when the study has no such items.
pub fn learning_score(study: &Study, o: &ParticipantOutcome) -> Option<f64> {
    scale_score(study, "learning", o)
}

/// One hypothesis as a run predicts it.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// `+`: the hypothesis' direction, its 95 % Welch interval excluding 0; `-`: the opposite
    /// direction, excluding 0; `?`: the interval includes 0; `n/a`: not computable.
    pub sign: &'static str,
    /// The smallest difference of the comparisons (H2 has two), with its interval.
    pub difference: Option<(f64, f64, f64)>,
    /// Participants per condition for 80 % power (two-sided, alpha 0.05) at the observed effect.
    pub per_condition: Option<usize>,
}

fn sign_of(diff: Option<(f64, f64, f64)>) -> &'static str {
    match diff {
        None => "n/a",
        Some((_, lo, _)) if lo > 0.0 => "+",
        Some((_, _, hi)) if hi < 0.0 => "-",
        Some(_) => "?",
    }
}

/// A participant's value of a hypothesis's measure, as the server computes it from the same
/// answers (scale means of the scored items).
pub fn measure_of(study: &Study, measure: &Measure, o: &ParticipantOutcome) -> Option<f64> {
    match measure {
        Measure::PerformanceRatio => Some(o.mean_ratio()),
        Measure::StrategyAccuracy => Some(o.accuracy()),
        Measure::Scales(scales) => {
            let means: Option<Vec<f64>> = scales.iter().map(|s| scale_score(study, s, o)).collect();
            means.and_then(|m| mean(&m))
        }
    }
}

/// A participant's mean on one scale (reverse items turned); `None` when they answered none.
pub fn scale_score(study: &Study, scale: &str, o: &ParticipantOutcome) -> Option<f64> {
    let scored: Vec<f64> = study.survey.items.iter().filter(|i| i.scale == scale).filter_map(|i| o.survey.get(&i.id).map(|&raw| study.survey.scored(i, raw) as f64)).collect();
    mean(&scored)
}

/// One comparison of a declared hypothesis: the contrast of equally weighted condition means
/// with its 95 % Welch-type interval, and the participants per condition for 80 % power at
/// the effect of the two sides pooled.
fn compare(study: &Study, h: &Declared, group: &[String], outcomes: &[ParticipantOutcome]) -> Prediction {
    let values = |c: &str| -> Vec<f64> { outcomes.iter().filter(|o| o.condition == c).filter_map(|o| measure_of(study, &h.measure, o)).collect() };
    let mut weights: Vec<(&String, f64)> = h.better.iter().map(|c| (c, 1.0 / h.better.len() as f64)).collect();
    weights.extend(group.iter().map(|c| (c, -1.0 / group.len() as f64)));
    let groups: Vec<Vec<f64>> = weights.iter().map(|(c, _)| values(c)).collect();
    let refs: Vec<&[f64]> = groups.iter().map(|g| g.as_slice()).collect();
    let c: Vec<f64> = weights.iter().map(|(_, w)| *w).collect();
    let difference = if refs.iter().any(|g| g.len() < 2) {
        None
    } else {
        match contrast(&refs, &c) {
            Some(t) => Some((t.estimate, t.ci_low, t.ci_high)),
            // Without spread the difference is exact: its interval is the point.
            None => {
                let d: Option<f64> = refs.iter().zip(&c).map(|(g, w)| mean(g).map(|m| w * m)).sum();
                d.map(|d| (d, d, d))
            }
        }
    };
    let pooled = |side: &[String]| -> Vec<f64> { side.iter().flat_map(|c| values(c)).collect() };
    let (a, b) = (pooled(&h.better), pooled(group));
    let per_condition = cohens_d(&a, &b).and_then(|d| if d.is_infinite() { Some(2) } else { n_per_condition(d, h.better.len().max(group.len()), 0.05, 0.8, 1_000_000) });
    Prediction { sign: sign_of(difference), difference, per_condition }
}

/// The study's declared hypotheses as a run predicts them, in the study file's order. With
/// several comparisons (`than_each`) all must agree on the sign, the difference shown is the
/// smallest and the participants needed are those of the hardest comparison.
pub fn hypotheses(study: &Study, outcomes: &[ParticipantOutcome]) -> Vec<(String, Prediction)> {
    study
        .hypotheses
        .iter()
        .map(|h| {
            let parts: Vec<Prediction> = h.than.iter().map(|g| compare(study, h, g, outcomes)).collect();
            let signs: Vec<&str> = parts.iter().map(|p| p.sign).collect();
            let sign = if signs.contains(&"n/a") || signs.is_empty() {
                "n/a"
            } else if signs.iter().all(|s| *s == "+") {
                "+"
            } else if signs.iter().all(|s| *s == "-") {
                "-"
            } else {
                "?"
            };
            let difference = parts.iter().filter_map(|p| p.difference).min_by(|a, b| a.0.total_cmp(&b.0));
            let per_condition = if parts.iter().all(|p| p.per_condition.is_some()) { parts.iter().filter_map(|p| p.per_condition).max() } else { None };
            (h.id.clone(), Prediction { sign, difference, per_condition })
        })
        .collect()
}

fn prediction_cell(p: &Prediction) -> String {
    let n = match p.per_condition {
        Some(n) => n.to_string(),
        None if p.difference.is_some() => ">1e6".into(),
        None => "-".into(),
    };
    match p.difference {
        Some((d, lo, hi)) => format!("{:<3} {:+.3} [{:+.3}, {:+.3}] n={n}", p.sign, d, lo, hi),
        None => format!("{:<3} n={n}", p.sign),
    }
}

/// One grid point of a sweep: its parameters and its run.
pub struct SweepPoint<'a> {
    pub label: String,
    pub run: &'a RunReport,
}

/// The sensitivity table: per grid point the condition means with 95 % intervals (performance
/// ratio, strategy accuracy, learning scale), then one line per grid point with the predicted
/// sign of each hypothesis, the difference with its Welch interval and the participants per
/// condition for 80 % power. No timing: the same seed prints the same table.
pub fn sweep_table(study: &Study, points: &[SweepPoint], seed: u64) -> String {
    let mut out = String::new();
    let n = points.first().map(|p| p.run.outcomes.len()).unwrap_or(0);
    let _ = writeln!(out, "sensitivity sweep: {} grid points x {n} simulated participants (seed {seed}, the same at every point)", points.len());
    let _ = writeln!(out, "per participant: mean over the rounds; 95 % intervals: t-based");
    for (i, p) in points.iter().enumerate() {
        let _ = writeln!(out, "[{}] {}", i + 1, p.label);
        let w = name_width(study);
        let _ = writeln!(out, "  {:<w$} {:>4}  {:<24} {:<24} {:<24}", "condition", "n", "performance ratio", "strategy accuracy", "learning scale");
        for (name, members) in by_condition(study, &p.run.outcomes) {
            let ratio: Vec<f64> = members.iter().map(|o| o.mean_ratio()).collect();
            let acc: Vec<f64> = members.iter().map(|o| o.accuracy()).collect();
            let learning: Vec<f64> = members.iter().filter_map(|o| learning_score(study, o)).collect();
            let _ =
                writeln!(out, "  {:<w$} {:>4}  {:<24} {:<24} {:<24}", name, members.len(), interval(&describe(&ratio)), interval(&describe(&acc)), interval(&describe(&learning)));
        }
    }
    let _ = writeln!(
        out,
        "hypotheses (sign: + as hypothesised, - opposite, ? interval includes 0; difference with its 95 % Welch interval; n = participants per condition for 80 % power, alpha 0.05 two-sided, at the observed effect):"
    );
    for h in &study.hypotheses {
        let _ = writeln!(out, "  {}: {}, {} (several comparisons: n of the hardest)", h.id, h.test_text(), h.measure.describe());
    }
    let _ = write!(out, "  {:<3} {:<32}", "#", "grid point");
    for h in &study.hypotheses {
        let _ = write!(out, " {:<36}", h.id);
    }
    out.push('\n');
    for (i, p) in points.iter().enumerate() {
        let _ = write!(out, "  {:<3} {:<32}", i + 1, p.label);
        for (_, h) in hypotheses(study, &p.run.outcomes) {
            let _ = write!(out, " {:<36}", prediction_cell(&h));
        }
        out.push('\n');
    }
    out
}
