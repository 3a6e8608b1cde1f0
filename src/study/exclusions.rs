//! The declared exclusion rules applied to one participant: what the server measured of
//! them, and which rules they break with the value and the bound. Plain values; the store
//! gathers the measures and keeps the result.

use super::plan::{Bound, ExclusionMeasure, ExclusionRule};
use serde::Serialize;

/// What the exclusion rules look at, of one participant who finished.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Measures {
    /// A bot's times are its own clock's, not a person's: the time measures do not apply.
    pub simulated: bool,
    /// Attention items answered outside their passing answers.
    pub attention_failed: u32,
    /// From consent to the end of the questionnaire.
    pub study_minutes: Option<f64>,
    /// The client-reported decision times of the round games' turns.
    pub decision_ms: Vec<f64>,
    /// The raw answers to the questionnaire's scale items (attention items left out).
    pub survey_answers: Vec<i64>,
    /// Demonstrations of the rounds with no complete play recorded.
    pub unwatched_demonstrations: u32,
    /// From each strategy question's page to its answer.
    pub strategy_ms: Vec<f64>,
}

/// A rule a participant breaks: the rule's id, what was measured and the bound.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Breach {
    pub rule: String,
    /// The rule's position in the study file: the first rule broken is the one a
    /// participant is counted under.
    pub rank: usize,
    pub value: f64,
    pub bound: String,
}

fn median(v: &[f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    Some(if n % 2 == 1 { s[n / 2] } else { (s[n / 2 - 1] + s[n / 2]) / 2.0 })
}

/// The value a rule looks at (a flag is 1.0 when true), or `None` when it does not apply:
/// a time measure of a simulated participant, a measure with nothing recorded.
pub fn value(measure: ExclusionMeasure, m: &Measures) -> Option<f64> {
    let timed = matches!(measure, ExclusionMeasure::StudyMinutes | ExclusionMeasure::MedianDecisionMs | ExclusionMeasure::FastestStrategyMs);
    if timed && m.simulated {
        return None;
    }
    match measure {
        ExclusionMeasure::AttentionFailed => Some(m.attention_failed as f64),
        ExclusionMeasure::StudyMinutes => m.study_minutes,
        ExclusionMeasure::MedianDecisionMs => median(&m.decision_ms),
        // One item cannot show straight-lining.
        ExclusionMeasure::Straightlining => (m.survey_answers.len() >= 2).then(|| if m.survey_answers.windows(2).all(|w| w[0] == w[1]) { 1.0 } else { 0.0 }),
        ExclusionMeasure::UnwatchedDemonstration => Some(if m.unwatched_demonstrations > 0 { 1.0 } else { 0.0 }),
        ExclusionMeasure::FastestStrategyMs => m.strategy_ms.iter().copied().reduce(f64::min),
    }
}

/// Every rule the participant breaks, in the study file's order.
pub fn breaches(rules: &[ExclusionRule], m: &Measures) -> Vec<Breach> {
    rules
        .iter()
        .enumerate()
        .filter_map(|(rank, r)| {
            let v = value(r.measure, m)?;
            r.breaks(v).then(|| Breach { rule: r.id.clone(), rank, value: if r.bound == Bound::Flag { 1.0 } else { v }, bound: r.bound_text() })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::Study;

    fn rules() -> Vec<ExclusionRule> {
        Study::parse(include_str!("../../study.toml")).unwrap().exclusions
    }

    fn careful() -> Measures {
        Measures {
            simulated: false,
            attention_failed: 0,
            study_minutes: Some(9.5),
            decision_ms: vec![900.0, 1200.0, 800.0, 2000.0],
            survey_answers: vec![5, 6, 2, 5],
            unwatched_demonstrations: 0,
            strategy_ms: vec![4000.0, 2500.0],
        }
    }

    fn broken(m: &Measures) -> Vec<(String, f64)> {
        breaches(&rules(), m).into_iter().map(|b| (b.rule, b.value)).collect()
    }

    #[test]
    fn each_shipped_rule_fires_at_its_bound_and_not_before() {
        assert_eq!(broken(&careful()), vec![]);
        // Attention: at least 2 failed.
        assert_eq!(broken(&Measures { attention_failed: 1, ..careful() }), vec![]);
        assert_eq!(broken(&Measures { attention_failed: 2, ..careful() }), vec![("attention".into(), 2.0)]);
        // Study time: below 3 minutes.
        assert_eq!(broken(&Measures { study_minutes: Some(3.0), ..careful() }), vec![]);
        assert_eq!(broken(&Measures { study_minutes: Some(2.99), ..careful() }), vec![("too_fast".into(), 2.99)]);
        // The median decision time: below 300 ms.
        assert_eq!(broken(&Measures { decision_ms: vec![100.0, 300.0, 900.0], ..careful() }), vec![]);
        assert_eq!(broken(&Measures { decision_ms: vec![100.0, 299.0, 900.0], ..careful() }), vec![("rushed_games".into(), 299.0)]);
        // The same answer everywhere, reversed items included.
        assert_eq!(broken(&Measures { survey_answers: vec![4, 4, 4, 5], ..careful() }), vec![]);
        assert_eq!(broken(&Measures { survey_answers: vec![4, 4, 4, 4], ..careful() }), vec![("straightlining".into(), 1.0)]);
        assert_eq!(broken(&Measures { unwatched_demonstrations: 1, ..careful() }), vec![("unwatched".into(), 1.0)]);
        // The fastest strategy answer: below 1.5 s.
        assert_eq!(broken(&Measures { strategy_ms: vec![1500.0, 9000.0], ..careful() }), vec![]);
        assert_eq!(broken(&Measures { strategy_ms: vec![1499.0, 9000.0], ..careful() }), vec![("rushed_strategy".into(), 1499.0)]);
    }

    #[test]
    fn time_rules_do_not_apply_to_bots_and_every_broken_rule_is_listed_in_order() {
        let hasty = Measures { study_minutes: Some(0.5), decision_ms: vec![10.0], strategy_ms: vec![5.0], ..careful() };
        assert_eq!(broken(&hasty).iter().map(|b| b.0.as_str()).collect::<Vec<_>>(), ["too_fast", "rushed_games", "rushed_strategy"]);
        assert_eq!(broken(&Measures { simulated: true, ..hasty.clone() }), vec![]);
        let bot = Measures { simulated: true, attention_failed: 2, survey_answers: vec![7, 7], ..hasty };
        let b = breaches(&rules(), &bot);
        assert_eq!(b.iter().map(|b| (b.rule.as_str(), b.rank, b.bound.as_str())).collect::<Vec<_>>(), [("attention", 0, "at least 2"), ("straightlining", 3, "true")]);
        // Nothing recorded: the rule does not apply.
        assert_eq!(broken(&Measures { study_minutes: None, decision_ms: vec![], strategy_ms: vec![], survey_answers: vec![3], ..careful() }), vec![]);
    }
}
