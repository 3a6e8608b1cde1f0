//! The prediction table `simulate` ends with, and the posterior figures.

use super::driver::{ParticipantOutcome, RunReport};
use super::stats::{Interval, cohens_d, n_per_group, t_interval};
use crate::study::Study;
use std::fmt::Write as _;

fn interval(i: &Interval) -> String {
    match i.ci {
        Some((lo, hi)) => format!("{:.3} [{:.3}, {:.3}]", i.mean, lo, hi),
        None if i.n == 1 => format!("{:.3} [n = 1]", i.mean),
        None => "-".into(),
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
    names.into_iter().map(|n| {
        let members = outcomes.iter().filter(|o| o.condition == n).collect();
        (n, members)
    }).collect()
}

fn power_line(label: &str, a_name: &str, a: &[f64], b_name: &str, b: &[f64]) -> String {
    let ma = a.iter().sum::<f64>() / a.len().max(1) as f64;
    let mb = b.iter().sum::<f64>() / b.len().max(1) as f64;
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
pub fn prediction_table(study: &Study, run: &RunReport, seed: u64) -> String {
    let mut out = String::new();
    let groups = by_condition(study, &run.outcomes);
    let _ = writeln!(out, "prediction from {} simulated participants (seed {seed})", run.outcomes.len());
    let _ = writeln!(out, "per participant: mean over the rounds; 95 % intervals: t-based, mean ± t(0.975, n-1)·sd/√n");
    let _ = writeln!(out, "{:<12} {:>4}  {:<26} {:<26}", "condition", "n", "performance ratio", "strategy accuracy");
    for (name, members) in &groups {
        let ratio: Vec<f64> = members.iter().map(|o| o.mean_ratio()).collect();
        let acc: Vec<f64> = members.iter().map(|o| o.accuracy()).collect();
        let _ = writeln!(out, "{:<12} {:>4}  {:<26} {:<26}", name, members.len(), interval(&t_interval(&ratio, 0.95)), interval(&t_interval(&acc, 0.95)));
    }
    // Which configurations are hard to teach: round-level means, configuration by condition.
    let _ = write!(out, "{:<16}", "ratio by round");
    for (name, _) in &groups {
        let _ = write!(out, " {name:>9}");
    }
    out.push('\n');
    for cfg in &study.configurations {
        let _ = write!(out, "{:<16}", cfg.name);
        for (_, members) in &groups {
            let v: Vec<f64> = members.iter().flat_map(|o| &o.rounds).filter(|r| r.configuration == cfg.name).map(|r| r.performance_ratio).collect();
            if v.is_empty() {
                let _ = write!(out, " {:>9}", "-");
            } else {
                let _ = write!(out, " {:>9.3}", v.iter().sum::<f64>() / v.len() as f64);
            }
        }
        out.push('\n');
    }
    let first_demo = study.conditions.iter().find(|c| !c.is_explicit()).map(|c| c.name.clone());
    let explicit = study.conditions.iter().find(|c| c.is_explicit()).map(|c| c.name.clone());
    if let (Some(a), Some(b)) = (first_demo, explicit) {
        let get = |n: &str, f: fn(&ParticipantOutcome) -> f64| -> Vec<f64> {
            groups.iter().find(|g| g.0 == n).map(|g| g.1.iter().map(|o| f(o)).collect()).unwrap_or_default()
        };
        let _ = writeln!(out, "participants per condition to tell {a} from {b} (two-sided two-sample t test, alpha 0.05, power 0.80, effect size as observed):");
        out += &power_line("performance ratio", &a, &get(&a, ParticipantOutcome::mean_ratio), &b, &get(&b, ParticipantOutcome::mean_ratio));
        out += &power_line("strategy accuracy", &a, &get(&a, ParticipantOutcome::accuracy), &b, &get(&b, ParticipantOutcome::accuracy));
    }
    out
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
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
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let _ = writeln!(
            out,
            "posterior (Bayesian IRL, {} samples kept each): {} posteriors, time per posterior mean {:.1} ms, median {:.1}, p95 {:.1}, max {:.1} ms",
            posts[0].samples,
            posts.len(),
            mean(&ms),
            percentile(&ms, 0.5),
            percentile(&ms, 0.95),
            ms[ms.len() - 1]
        );
        let _ = writeln!(out, "MCMC acceptance rate (after burn-in): mean {:.3}, min {:.3}, max {:.3}", mean(&acc), acc[0], acc[acc.len() - 1]);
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
