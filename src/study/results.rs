//! The study's results by condition (the paper's Fig. 4-6) and the tests of H1-H3, from
//! one plain record per participant.

use super::analysis::{Descriptive, EXPLORATORY_BELOW, ManyGroupTest, TwoGroupTest, describe, many_groups, two_groups};
use super::file::Study;
use serde::Serialize;
use std::collections::BTreeMap;

/// What the analysis needs of one participant.
#[derive(Debug, Clone, PartialEq)]
pub struct ParticipantResult {
    /// The participant's storage id (ties the record to its row).
    pub id: i64,
    pub condition: String,
    pub excluded: bool,
    pub simulated: bool,
    /// Performance ratio of each finished round game (practice left out).
    pub ratios: Vec<f64>,
    /// Whether each strategy answer named the round's configuration.
    pub strategy_correct: Vec<bool>,
    /// Mean scored answer per questionnaire scale (reverse items already reversed).
    pub scales: BTreeMap<String, f64>,
}

impl ParticipantResult {
    pub fn mean_ratio(&self) -> Option<f64> {
        (!self.ratios.is_empty()).then(|| self.ratios.iter().sum::<f64>() / self.ratios.len() as f64)
    }
    pub fn accuracy(&self) -> Option<f64> {
        (!self.strategy_correct.is_empty()).then(|| self.strategy_correct.iter().filter(|c| **c).count() as f64 / self.strategy_correct.len() as f64)
    }
}

/// Which participants count: never the excluded; simulated ones as asked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SimulatedFilter {
    /// People only (the default for the paper's figures).
    #[default]
    Exclude,
    Include,
    Only,
}

impl SimulatedFilter {
    pub fn parse(s: Option<&str>) -> SimulatedFilter {
        match s {
            Some("include") => SimulatedFilter::Include,
            Some("only") => SimulatedFilter::Only,
            _ => SimulatedFilter::Exclude,
        }
    }
    pub fn keeps(self, simulated: bool) -> bool {
        match self {
            SimulatedFilter::Exclude => !simulated,
            SimulatedFilter::Include => true,
            SimulatedFilter::Only => simulated,
        }
    }
    pub fn as_str(self) -> &'static str {
        match self {
            SimulatedFilter::Exclude => "exclude",
            SimulatedFilter::Include => "include",
            SimulatedFilter::Only => "only",
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct ConditionResult {
    pub condition: String,
    pub complexity: Option<u8>,
    /// Participant means of the performance ratio (Fig. 4).
    pub performance_ratio: Descriptive,
    /// Participant shares of correct strategy answers (Fig. 5).
    pub strategy_accuracy: Descriptive,
    /// Scale means (Fig. 6), in the study file's scale order.
    pub scales: Vec<(String, Descriptive)>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Hypothesis {
    pub id: &'static str,
    pub claim: &'static str,
    pub measure: &'static str,
    pub groups: Vec<(String, Descriptive)>,
    pub two_groups: Option<TwoGroupTest>,
    pub many_groups: Option<ManyGroupTest>,
    /// True when any group has fewer than `EXPLORATORY_BELOW` participants.
    pub exploratory: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct Results {
    pub filter: SimulatedFilter,
    pub n: usize,
    pub conditions: Vec<ConditionResult>,
    pub hypotheses: Vec<Hypothesis>,
}

pub fn results(study: &Study, people: &[ParticipantResult], filter: SimulatedFilter) -> Results {
    let kept: Vec<&ParticipantResult> = people.iter().filter(|p| !p.excluded && filter.keeps(p.simulated)).collect();
    let scales = study.survey.scales();
    let of = |cond: &dyn Fn(&str) -> bool, f: &dyn Fn(&ParticipantResult) -> Option<f64>| -> Vec<f64> {
        kept.iter().filter(|p| cond(&p.condition)).filter_map(|p| f(p)).collect()
    };
    let conditions = study
        .conditions
        .iter()
        .map(|c| {
            let here = |n: &str| n == c.name;
            ConditionResult {
                condition: c.name.clone(),
                complexity: c.complexity,
                performance_ratio: describe(&of(&here, &|p| p.mean_ratio())),
                strategy_accuracy: describe(&of(&here, &|p| p.accuracy())),
                scales: scales.iter().map(|s| (s.clone(), describe(&of(&here, &|p| p.scales.get(s).copied())))).collect(),
            }
        })
        .collect();

    let is_demo = |n: &str| study.condition(n).is_some_and(|c| !c.is_explicit());
    let is_explicit = |n: &str| study.condition(n).is_some_and(|c| c.is_explicit());
    let ratio = |p: &ParticipantResult| p.mean_ratio();
    let learning = |p: &ParticipantResult| p.scales.get("learning").copied();

    let demo_vs_explicit = |id, claim, measure, f: &dyn Fn(&ParticipantResult) -> Option<f64>| {
        let a = of(&is_demo, f);
        let b = of(&is_explicit, f);
        Hypothesis {
            id,
            claim,
            measure,
            groups: vec![("demonstrations".into(), describe(&a)), ("explicit".into(), describe(&b))],
            two_groups: two_groups(&a, &b),
            many_groups: None,
            exploratory: a.len().min(b.len()) < EXPLORATORY_BELOW,
        }
    };
    let h1 = demo_vs_explicit("H1", "Participants collaborate more optimally after demonstrations than after explicit rewards.", "performance ratio", &ratio);
    let demo_groups: Vec<(String, Vec<f64>)> =
        study.conditions.iter().filter(|c| !c.is_explicit()).map(|c| (c.name.clone(), of(&|n: &str| n == c.name, &ratio))).collect();
    let refs: Vec<&[f64]> = demo_groups.iter().map(|(_, v)| v.as_slice()).collect();
    let h2 = Hypothesis {
        id: "H2",
        claim: "Participants who see easy demonstrations perform better than those who see medium or hard ones.",
        measure: "performance ratio",
        groups: demo_groups.iter().map(|(n, v)| (n.clone(), describe(v))).collect(),
        two_groups: None,
        many_groups: many_groups(&refs),
        exploratory: demo_groups.iter().any(|(_, v)| v.len() < EXPLORATORY_BELOW),
    };
    let h3 = demo_vs_explicit("H3", "Participants are more confident in a robot teacher after demonstrations than after explicit rewards.", "learning scale", &learning);
    Results { filter, n: kept.len(), conditions, hypotheses: vec![h1, h2, h3] }
}
