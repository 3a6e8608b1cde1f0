//! The participant flow, CONSORT style, by condition: who consented, was screened out by the
//! comprehension check, went on, started each round, dropped out, finished, was excluded
//! (under the first rule that excluded them, and in a second table under every rule they
//! broke) and was analysed; and differential attrition: dropouts per condition tested by
//! chi-square, or by Fisher's exact test when an expected count is below 5.

use crate::study::Stage;
use serde::Serialize;
use statrs::distribution::{ChiSquared, ContinuousCDF};
use statrs::function::factorial::ln_factorial;

/// What the flow needs of one participant.
#[derive(Debug, Clone, PartialEq)]
pub struct FlowParticipant {
    pub condition: String,
    pub stage: Stage,
    /// The round of a round's stage.
    pub round: u32,
    /// Not finished and seen within the active window: neither a dropout nor finished yet.
    pub active: bool,
    /// The rules they broke, in the study file's order, then `manual` when the experimenter
    /// excluded them.
    pub exclusions: Vec<String>,
}

impl FlowParticipant {
    fn finished(&self) -> bool {
        matches!(self.stage, Stage::Completion | Stage::Done)
    }
    fn screened_out(&self) -> bool {
        self.stage == Stage::ScreenedOut
    }
    fn started_round(&self, r: u32) -> bool {
        match self.stage {
            Stage::Teaching | Stage::Game | Stage::Strategy => self.round >= r,
            Stage::Survey | Stage::Completion | Stage::Done => true,
            _ => false,
        }
    }
    /// Still in the instructions, the practice or the check.
    fn before_rounds(&self) -> bool {
        matches!(self.stage, Stage::Instructions | Stage::Practice | Stage::Comprehension)
    }
    /// Past the comprehension check (where there is one), in the rounds or after them.
    fn went_on(&self) -> bool {
        !self.screened_out() && !self.before_rounds()
    }
    fn analysed(&self) -> bool {
        self.finished() && self.exclusions.is_empty()
    }
}

/// One line of the flow: its counts by condition (in the study's order) and in all.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FlowRow {
    /// A stable name for scripts: `consented`, `screened_out`, `assigned`, `started_round_1`,
    /// `in_progress`, `dropped_out`, `finished`, `excluded_<rule>`, `excluded_manual`,
    /// `analysed`.
    pub step: String,
    pub label: String,
    pub by_condition: Vec<usize>,
    pub total: usize,
}

/// Dropouts against finishers, by condition, among those who went on to the rounds and are
/// not in progress.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Attrition {
    pub conditions: Vec<String>,
    pub dropped: Vec<usize>,
    pub finished: Vec<usize>,
    /// `chi_square`, `fisher_exact`, or `none` when there is nothing to compare.
    pub test: &'static str,
    pub statistic: Option<f64>,
    pub df: Option<f64>,
    pub p: Option<f64>,
    /// p < .05: the conditions lose participants at different rates, which can bias the
    /// comparison of those who stay.
    pub flagged: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Flow {
    pub conditions: Vec<String>,
    /// Each participant once.
    pub rows: Vec<FlowRow>,
    /// Every rule each finished participant broke (a participant under every rule).
    pub broken: Vec<FlowRow>,
    pub attrition: Attrition,
}

/// The flow of `people` over the study's `conditions`, `rounds` rounds and exclusion
/// `rules` (id, reason).
pub fn flow(conditions: &[String], rounds: usize, rules: &[(String, String)], people: &[FlowParticipant]) -> Flow {
    let row = |step: String, label: String, keep: &dyn Fn(&FlowParticipant) -> bool| {
        let by_condition: Vec<usize> = conditions.iter().map(|c| people.iter().filter(|p| &p.condition == c && keep(p)).count()).collect();
        FlowRow { step, label, total: people.iter().filter(|p| keep(p)).count(), by_condition }
    };
    let mut rows = vec![
        row("consented".into(), "Consented and assigned a condition".into(), &|_| true),
        row("screened_out".into(), "Screened out by the comprehension check".into(), &|p| p.screened_out()),
        row("assigned".into(), "Went on to the rounds (passed the check, where there is one)".into(), &|p| p.went_on()),
    ];
    for r in 0..rounds as u32 {
        rows.push(row(format!("started_round_{}", r + 1), format!("Started round {}", r + 1), &move |p| p.started_round(r)));
    }
    rows.push(row("in_progress".into(), "Still in progress".into(), &|p| !p.finished() && !p.screened_out() && p.active));
    rows.push(row("left_before_check".into(), "Left before the rounds (instructions, practice or check)".into(), &|p| p.before_rounds() && !p.active));
    rows.push(row("dropped_out".into(), "Dropped out during the rounds or the questionnaire".into(), &|p| p.went_on() && !p.finished() && !p.active));
    rows.push(row("finished".into(), "Finished the study".into(), &|p| p.finished()));
    let first = |p: &FlowParticipant| p.exclusions.first().cloned();
    for (id, reason) in rules.iter().map(|(i, r)| (i.clone(), r.clone())).chain(std::iter::once(("manual".to_string(), "Excluded by the experimenter".to_string()))) {
        let step = format!("excluded_{id}");
        let label = if id == "manual" { reason } else { format!("Excluded: {reason}") };
        let id2 = id.clone();
        rows.push(row(step, label, &move |p| p.finished() && first(p).as_deref() == Some(id2.as_str())));
    }
    rows.push(row("analysed".into(), "Analysed".into(), &|p| p.analysed()));
    let broken = rules
        .iter()
        .map(|(id, reason)| {
            let id2 = id.clone();
            row(format!("broke_{id}"), format!("Broke: {reason}"), &move |p| p.finished() && p.exclusions.contains(&id2))
        })
        .collect();
    Flow { conditions: conditions.to_vec(), rows, broken, attrition: attrition(conditions, people) }
}

fn attrition(conditions: &[String], people: &[FlowParticipant]) -> Attrition {
    // Among those who went on to the rounds, as allocated: whoever is still in progress is
    // neither yet.
    let gone = |c: &String, finished: bool| people.iter().filter(|p| &p.condition == c && p.went_on() && (p.finished() || !p.active) && p.finished() == finished).count();
    let dropped: Vec<usize> = conditions.iter().map(|c| gone(c, false)).collect();
    let finished: Vec<usize> = conditions.iter().map(|c| gone(c, true)).collect();
    // Conditions with nobody to compare leave the table.
    let columns: Vec<(usize, usize)> = dropped.iter().zip(&finished).map(|(&d, &f)| (d, f)).filter(|(d, f)| d + f > 0).collect();
    let none =
        Attrition { conditions: conditions.to_vec(), dropped: dropped.clone(), finished: finished.clone(), test: "none", statistic: None, df: None, p: None, flagged: false };
    let total_dropped: usize = columns.iter().map(|c| c.0).sum();
    let total: usize = columns.iter().map(|c| c.0 + c.1).sum();
    if columns.len() < 2 || total_dropped == 0 || total_dropped == total {
        return Attrition { p: (columns.len() >= 2).then_some(1.0), ..none };
    }
    let (all, gone) = (total as f64, total_dropped as f64);
    let expected_small = columns.iter().any(|&(d, f)| {
        let n = (d + f) as f64;
        n * gone / all < 5.0 || n * (all - gone) / all < 5.0
    });
    let (chi2, df) = chi_square(&columns);
    if expected_small && let Some(p) = fisher_exact(&columns) {
        return Attrition { test: "fisher_exact", statistic: None, df: None, p: Some(p), flagged: p < 0.05, ..none };
    }
    let p = ChiSquared::new(df).map(|d| d.sf(chi2)).unwrap_or(f64::NAN);
    Attrition { test: "chi_square", statistic: Some(chi2), df: Some(df), p: Some(p), flagged: p < 0.05, ..none }
}

/// Pearson's chi-square of a 2 x k table given as (dropped, finished) columns.
fn chi_square(columns: &[(usize, usize)]) -> (f64, f64) {
    let total: f64 = columns.iter().map(|c| (c.0 + c.1) as f64).sum();
    let rows = [columns.iter().map(|c| c.0 as f64).sum::<f64>(), columns.iter().map(|c| c.1 as f64).sum::<f64>()];
    let mut chi2 = 0.0;
    for &(d, f) in columns {
        let n = (d + f) as f64;
        for (obs, row) in [(d as f64, rows[0]), (f as f64, rows[1])] {
            let e = n * row / total;
            chi2 += (obs - e).powi(2) / e;
        }
    }
    (chi2, columns.len() as f64 - 1.0)
}

/// Fisher's exact test of a 2 x k table (Freeman-Halton): the probability, under fixed
/// margins, of every table no more likely than the one observed. `None` when there are too
/// many tables to count (then the chi-square stands, its expected counts large enough).
fn fisher_exact(columns: &[(usize, usize)]) -> Option<f64> {
    let n: Vec<u64> = columns.iter().map(|c| (c.0 + c.1) as u64).collect();
    let d_total: u64 = columns.iter().map(|c| c.0 as u64).sum();
    let total: u64 = n.iter().sum();
    let tables: f64 = n.iter().map(|&x| (x + 1) as f64).product();
    if tables > 2e7 {
        return None;
    }
    let ln_choose = |a: u64, b: u64| ln_factorial(a) - ln_factorial(b) - ln_factorial(a - b);
    let ln_denominator = ln_choose(total, d_total);
    let ln_p = |ds: &[u64]| ds.iter().zip(&n).map(|(&d, &m)| ln_choose(m, d)).sum::<f64>() - ln_denominator;
    let observed: Vec<u64> = columns.iter().map(|c| c.0 as u64).collect();
    let p_observed = ln_p(&observed);
    // Every split of the dropouts over the columns within their sizes.
    fn walk(i: usize, left: u64, n: &[u64], ds: &mut Vec<u64>, visit: &mut dyn FnMut(&[u64])) {
        if i == n.len() {
            if left == 0 {
                visit(ds);
            }
            return;
        }
        let rest: u64 = n[i + 1..].iter().sum();
        let lo = left.saturating_sub(rest);
        for d in lo..=left.min(n[i]) {
            ds.push(d);
            walk(i + 1, left - d, n, ds, visit);
            ds.pop();
        }
    }
    let mut p = 0.0;
    walk(0, d_total, &n, &mut Vec::new(), &mut |ds| {
        let lp = ln_p(ds);
        // Ties with the observed table count, within rounding.
        if lp <= p_observed + 1e-7 {
            p += lp.exp();
        }
    });
    Some(p.min(1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn person(condition: &str, stage: Stage, round: u32, active: bool, exclusions: &[&str]) -> FlowParticipant {
        FlowParticipant { condition: condition.into(), stage, round, active, exclusions: exclusions.iter().map(|s| s.to_string()).collect() }
    }

    #[test]
    fn each_participant_is_counted_once_and_the_broken_rules_all() {
        let conditions = vec!["a".to_string(), "b".to_string()];
        let rules = vec![("attention".to_string(), "Failed both attention checks.".to_string()), ("too_fast".to_string(), "Too fast.".to_string())];
        let people = vec![
            person("a", Stage::Done, 0, false, &[]),
            person("a", Stage::Done, 0, false, &["attention", "too_fast"]),
            person("a", Stage::ScreenedOut, 0, false, &[]),
            person("a", Stage::Game, 1, false, &[]),
            person("b", Stage::Completion, 0, true, &["too_fast"]),
            person("b", Stage::Done, 0, false, &["manual"]),
            person("b", Stage::Teaching, 0, true, &[]),
            person("b", Stage::Practice, 0, false, &[]),
        ];
        let f = flow(&conditions, 2, &rules, &people);
        let get = |step: &str| f.rows.iter().find(|r| r.step == step).map(|r| (r.by_condition.clone(), r.total)).unwrap();
        assert_eq!(get("consented"), (vec![4, 4], 8));
        assert_eq!(get("screened_out"), (vec![1, 0], 1));
        assert_eq!(get("assigned"), (vec![3, 3], 6));
        assert_eq!(get("started_round_1"), (vec![3, 3], 6));
        assert_eq!(get("started_round_2"), (vec![3, 2], 5));
        assert_eq!(get("in_progress"), (vec![0, 1], 1));
        assert_eq!(get("left_before_check"), (vec![0, 1], 1));
        assert_eq!(get("dropped_out"), (vec![1, 0], 1));
        assert_eq!(get("finished"), (vec![2, 2], 4));
        assert_eq!(get("excluded_attention"), (vec![1, 0], 1));
        assert_eq!(get("excluded_too_fast"), (vec![0, 1], 1), "counted under the first rule only");
        assert_eq!(get("excluded_manual"), (vec![0, 1], 1));
        assert_eq!(get("analysed"), (vec![1, 0], 1));
        let broke = |step: &str| f.broken.iter().find(|r| r.step == step).map(|r| r.total).unwrap();
        assert_eq!((broke("broke_attention"), broke("broke_too_fast")), (1, 2));
        // Finished = analysed + excluded, each row by condition.
        for c in 0..2 {
            let excluded: usize = f.rows.iter().filter(|r| r.step.starts_with("excluded_")).map(|r| r.by_condition[c]).sum();
            assert_eq!(get("finished").0[c], get("analysed").0[c] + excluded);
        }
        assert_eq!((f.attrition.dropped.clone(), f.attrition.finished.clone()), (vec![1, 0], vec![2, 2]));
    }

    #[test]
    fn attrition_is_tested_by_chi_square_or_fisher_as_scipy_does() {
        let table = |dropped: &[usize], finished: &[usize]| {
            let conditions: Vec<String> = (0..dropped.len()).map(|i| format!("c{i}")).collect();
            let mut people = Vec::new();
            for (i, c) in conditions.iter().enumerate() {
                people.extend((0..dropped[i]).map(|_| person(c, Stage::Game, 0, false, &[])));
                people.extend((0..finished[i]).map(|_| person(c, Stage::Done, 0, false, &[])));
            }
            attrition(&conditions, &people)
        };
        // scipy.stats.chi2_contingency([[30, 10, 25], [70, 90, 75]], correction=False):
        // chi2 = 12.765957446808512, p = 0.0016900811669755727, dof = 2.
        let a = table(&[30, 10, 25], &[70, 90, 75]);
        assert_eq!(a.test, "chi_square");
        assert!((a.statistic.unwrap() - 12.765957446808512).abs() < 1e-9, "{a:?}");
        assert!((a.p.unwrap() - 0.0016900811669755727).abs() < 1e-12, "{a:?}");
        assert_eq!(a.df, Some(2.0));
        assert!(a.flagged);
        // An expected count below 5: scipy.stats.fisher_exact([[1, 9], [6, 3]]) (two-sided).
        let f = table(&[1, 6], &[9, 3]);
        assert_eq!(f.test, "fisher_exact");
        assert!((f.p.unwrap() - 0.01976661109788045).abs() < 1e-12, "{f:?}");
        // Three conditions (Freeman-Halton): R's fisher.test(matrix(c(1, 9, 4, 6, 7, 3), nrow = 2)).
        let f = table(&[1, 4, 7], &[9, 6, 3]);
        assert_eq!(f.test, "fisher_exact");
        assert!((f.p.unwrap() - 0.029072623896264922).abs() < 1e-12, "{f:?}");
        // No dropouts: nothing differs.
        let none = table(&[0, 0], &[5, 6]);
        assert_eq!((none.test, none.p, none.flagged), ("none", Some(1.0), false));
    }
}
