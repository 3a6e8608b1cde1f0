//! The study's results by condition (the paper's Fig. 4-6), the tests of H1-H3 and the
//! mixed model, from one plain record per participant. Figures and tests use completers
//! (participants who finished every round and the questionnaire); the attrition table
//! says who stopped where, and the partial participants are listed apart.

use super::descriptive::{Descriptive, describe};
use super::inference::{DirectionalTest, ManyGroupTest, TwoGroupTest, contrast, holm, many_groups, two_groups};
use super::mixed::{MixedFit, Observation};
use crate::study::Study;
use serde::Serialize;
use std::collections::BTreeMap;

/// Below this many participants in any group, results are labelled exploratory.
pub const EXPLORATORY_BELOW: usize = 10;

/// What the analysis needs of one participant.
#[derive(Debug, Clone, PartialEq)]
pub struct ParticipantResult {
    /// The participant's storage id (ties the record to its row).
    pub id: i64,
    /// The participant's public code (the admin pages' address of the participant).
    pub code: String,
    pub condition: String,
    /// Left out of every statistic: by a declared rule or by the experimenter.
    pub excluded: bool,
    /// Why: the rules broken, in the study file's order, then `manual`.
    pub exclusions: Vec<String>,
    pub simulated: bool,
    /// Where the participant is, or stopped: the stage and round.
    pub stage: String,
    pub round: i64,
    /// Seen within the active window: still in progress, not a dropout.
    pub active: bool,
    /// Each finished round game (practice left out), in the order played.
    pub rounds: Vec<RoundResult>,
    /// Whether each strategy answer named the round's configuration.
    pub strategy_correct: Vec<bool>,
    /// Mean scored answer per questionnaire scale (reverse items already reversed).
    pub scales: BTreeMap<String, f64>,
}

/// One finished round game.
#[derive(Debug, Clone, PartialEq)]
pub struct RoundResult {
    /// 0 for the first round played.
    pub position: usize,
    pub configuration: String,
    pub performance_ratio: f64,
}

/// Stages after every round and the questionnaire.
const FINISHED_STAGES: [&str; 2] = ["completion", "done"];

impl ParticipantResult {
    pub fn mean_ratio(&self) -> Option<f64> {
        (!self.rounds.is_empty()).then(|| self.rounds.iter().map(|r| r.performance_ratio).sum::<f64>() / self.rounds.len() as f64)
    }
    /// Finished every round and the questionnaire: the participants the analysis uses.
    pub fn finished(&self) -> bool {
        FINISHED_STAGES.contains(&self.stage.as_str())
    }
    pub fn accuracy(&self) -> Option<f64> {
        (!self.strategy_correct.is_empty()).then(|| self.strategy_correct.iter().filter(|c| **c).count() as f64 / self.strategy_correct.len() as f64)
    }
}

pub use crate::study::selection::SimulatedFilter;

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
    /// The test in the hypothesis's direction, e.g. "demonstrations - explicit > 0".
    pub test: &'static str,
    pub groups: Vec<(String, Descriptive)>,
    /// The primary, one-sided test (Welch's t, or the Welch-type planned contrast for H2),
    /// with the Holm-adjusted p over H1-H3.
    pub primary: Option<DirectionalTest>,
    /// Robustness checks, two-sided: Welch and Mann-Whitney, or ANOVA and Kruskal-Wallis.
    pub two_groups: Option<TwoGroupTest>,
    pub many_groups: Option<ManyGroupTest>,
    /// True when any group has fewer than `EXPLORATORY_BELOW` participants.
    pub exploratory: bool,
}

impl Hypothesis {
    /// How a reader should take the primary test.
    pub fn verdict(&self) -> &'static str {
        match &self.primary {
            None => "not enough data",
            Some(t) if !t.as_predicted => "opposite to the prediction",
            Some(t) if t.p_holm.unwrap_or(t.p_one_sided) < 0.05 => "supported (Holm-adjusted p < .05)",
            Some(_) => "in the predicted direction, not significant",
        }
    }
}

/// Who started in a condition, where those who did not finish stopped, and who finished.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AttritionRow {
    pub condition: String,
    pub started: usize,
    /// Not finished and seen within the active window.
    pub in_progress: usize,
    /// Not finished and gone, by the stage they stopped at, in stage order.
    pub stopped: Vec<(String, usize)>,
    pub finished: usize,
}

/// A participant the analysis leaves out because they did not finish.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PartialParticipant {
    pub id: i64,
    pub code: String,
    pub condition: String,
    pub stage: String,
    pub round: i64,
    pub active: bool,
    pub rounds_finished: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct Results {
    pub filter: SimulatedFilter,
    /// Completers: the participants every figure and test uses.
    pub n: usize,
    pub conditions: Vec<ConditionResult>,
    pub hypotheses: Vec<Hypothesis>,
    /// The primary model: `ratio ~ condition + configuration + position + (1 | participant)`.
    pub model: Option<MixedFit>,
    pub attrition: Vec<AttritionRow>,
    pub partial: Vec<PartialParticipant>,
}

/// The stages a participant can stop at, in the order they meet them.
const STOPPING_STAGES: [&str; 5] = ["practice", "teaching", "game", "strategy", "survey"];

pub fn results(study: &Study, people: &[ParticipantResult], filter: SimulatedFilter) -> Results {
    let counted: Vec<&ParticipantResult> = people.iter().filter(|p| !p.excluded && filter.keeps(p.simulated)).collect();
    let attrition = attrition(study, &counted);
    let partial = counted
        .iter()
        .filter(|p| !p.finished())
        .map(|p| PartialParticipant {
            id: p.id,
            code: p.code.clone(),
            condition: p.condition.clone(),
            stage: p.stage.clone(),
            round: p.round,
            active: p.active,
            rounds_finished: p.rounds.len(),
        })
        .collect();
    let kept: Vec<&ParticipantResult> = counted.into_iter().filter(|p| p.finished()).collect();
    let scales = study.survey.scales();
    let of = |cond: &dyn Fn(&str) -> bool, f: &dyn Fn(&ParticipantResult) -> Option<f64>| -> Vec<f64> { kept.iter().filter(|p| cond(&p.condition)).filter_map(|p| f(p)).collect() };
    let conditions = study
        .conditions
        .iter()
        .map(|c| {
            let here = |n: &str| n == c.name;
            ConditionResult {
                condition: c.name.clone(),
                complexity: c.complexity(),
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
            test: "demonstrations - explicit > 0 (Welch, one-sided)",
            groups: vec![("demonstrations".into(), describe(&a)), ("explicit".into(), describe(&b))],
            primary: contrast(&[&a, &b], &[1.0, -1.0]),
            two_groups: two_groups(&a, &b),
            many_groups: None,
            exploratory: a.len().min(b.len()) < EXPLORATORY_BELOW,
        }
    };
    let h1 = demo_vs_explicit("H1", "Participants collaborate more optimally after demonstrations than after explicit rewards.", "performance ratio", &ratio);
    let demo_groups: Vec<(String, Vec<f64>)> = study.conditions.iter().filter(|c| !c.is_explicit()).map(|c| (c.name.clone(), of(&|n: &str| n == c.name, &ratio))).collect();
    let refs: Vec<&[f64]> = demo_groups.iter().map(|(_, v)| v.as_slice()).collect();
    // The planned contrast: the simplest demonstrations against the mean of the others.
    let weights: Vec<f64> = (0..refs.len()).map(|i| if i == 0 { 1.0 } else { -1.0 / (refs.len() as f64 - 1.0) }).collect();
    let h2 = Hypothesis {
        id: "H2",
        claim: "Participants who see easy demonstrations perform better than those who see medium or hard ones.",
        measure: "performance ratio",
        test: "easy - mean(medium, hard) > 0 (Welch-type planned contrast, one-sided)",
        groups: demo_groups.iter().map(|(n, v)| (n.clone(), describe(v))).collect(),
        primary: if refs.len() >= 2 { contrast(&refs, &weights) } else { None },
        two_groups: None,
        many_groups: many_groups(&refs),
        exploratory: demo_groups.iter().any(|(_, v)| v.len() < EXPLORATORY_BELOW),
    };
    let h3 = demo_vs_explicit("H3", "Participants are more confident in a robot teacher after demonstrations than after explicit rewards.", "learning scale", &learning);
    let mut hypotheses = vec![h1, h2, h3];
    let tested: Vec<usize> = (0..hypotheses.len()).filter(|&i| hypotheses[i].primary.is_some()).collect();
    let adjusted = holm(&tested.iter().map(|&i| hypotheses[i].primary.map_or(1.0, |t| t.p_one_sided)).collect::<Vec<_>>());
    for (&i, p) in tested.iter().zip(adjusted) {
        if let Some(t) = hypotheses[i].primary.as_mut() {
            t.p_holm = Some(p);
        }
    }
    Results { filter, n: kept.len(), conditions, hypotheses, model: ratio_model(study, &kept), attrition, partial }
}

fn attrition(study: &Study, counted: &[&ParticipantResult]) -> Vec<AttritionRow> {
    study
        .conditions
        .iter()
        .map(|c| {
            let here: Vec<&&ParticipantResult> = counted.iter().filter(|p| p.condition == c.name).collect();
            let gone = |stage: &str| here.iter().filter(|p| !p.finished() && !p.active && p.stage == stage).count();
            AttritionRow {
                condition: c.name.clone(),
                started: here.len(),
                in_progress: here.iter().filter(|p| !p.finished() && p.active).count(),
                stopped: STOPPING_STAGES.iter().map(|s| (s.to_string(), gone(s))).collect(),
                finished: here.iter().filter(|p| p.finished()).count(),
            }
        })
        .collect()
}

/// Treatment coding of one factor over the levels present, the first level as reference.
fn dummies(levels: &[String], value: &str) -> Vec<f64> {
    levels.iter().skip(1).map(|l| if l == value { 1.0 } else { 0.0 }).collect()
}

/// The primary model on every finished round of the completers. References: `explicit`
/// (the control; the other conditions follow by complexity), the configuration first in
/// byte order of its name, the first position; levels without data are left out so that
/// the design stays of full rank.
pub fn ratio_model(study: &Study, completers: &[&ParticipantResult]) -> Option<MixedFit> {
    let present = |name: &str| completers.iter().any(|p| p.condition == name && !p.rounds.is_empty());
    let mut conditions: Vec<String> = study.conditions.iter().filter(|c| c.is_explicit() && present(&c.name)).map(|c| c.name.clone()).collect();
    conditions.extend(study.conditions.iter().filter(|c| !c.is_explicit() && present(&c.name)).map(|c| c.name.clone()));
    // Byte order of the names, as R (method = "radix") and pandas sort them, so that the
    // analysis scripts shipped with the exports pick the same reference level.
    let mut configurations: Vec<String> =
        study.configurations.iter().map(|c| c.name.clone()).filter(|n| completers.iter().any(|p| p.rounds.iter().any(|r| &r.configuration == n))).collect();
    configurations.sort();
    let max_position = completers.iter().flat_map(|p| p.rounds.iter().map(|r| r.position)).max()?;
    let positions: Vec<String> = (0..=max_position).filter(|i| completers.iter().any(|p| p.rounds.iter().any(|r| r.position == *i))).map(|i| (i + 1).to_string()).collect();
    let mut terms = vec!["(Intercept)".to_string()];
    terms.extend(conditions.iter().skip(1).map(|l| format!("condition{l}")));
    terms.extend(configurations.iter().skip(1).map(|l| format!("configuration{l}")));
    terms.extend(positions.iter().skip(1).map(|l| format!("position{l}")));
    let data: Vec<Observation> = completers
        .iter()
        .flat_map(|p| {
            let (conditions, configurations, positions) = (&conditions, &configurations, &positions);
            p.rounds.iter().filter(|r| r.performance_ratio.is_finite()).map(move |r| {
                let mut x = vec![1.0];
                x.extend(dummies(conditions, &p.condition));
                x.extend(dummies(configurations, &r.configuration));
                x.extend(dummies(positions, &(r.position + 1).to_string()));
                Observation { group: p.id, x, y: r.performance_ratio }
            })
        })
        .collect();
    super::mixed::fit("performance_ratio ~ condition + configuration + position + (1 | participant)", &terms, &data)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn person(id: i64, condition: &str, stage: &str, active: bool, ratios: &[f64]) -> ParticipantResult {
        let configurations = ["divide_by_kind", "robot_leads", "human_solo", "robot_solo"];
        ParticipantResult {
            id,
            code: format!("P{id}"),
            condition: condition.into(),
            excluded: false,
            exclusions: vec![],
            simulated: false,
            stage: stage.into(),
            round: ratios.len() as i64,
            active,
            rounds: ratios
                .iter()
                .enumerate()
                .map(|(i, &r)| RoundResult { position: i, configuration: configurations[(i + id as usize) % 4].into(), performance_ratio: r })
                .collect(),
            strategy_correct: vec![true; ratios.len()],
            scales: if FINISHED_STAGES.contains(&stage) { [("learning".to_string(), 5.0 + id as f64 % 3.0)].into() } else { BTreeMap::new() },
        }
    }

    #[test]
    fn figures_use_completers_and_attrition_says_who_stopped_where() {
        let study = Study::parse(include_str!("../../study.toml")).unwrap();
        let people = vec![
            person(1, "easy", "done", false, &[1.0, 0.9, 0.8, 0.9]),
            person(2, "easy", "completion", true, &[0.7, 0.8, 0.9, 1.0]),
            // Stopped after two rounds: high ratios that would lift the mean if counted.
            person(3, "easy", "game", false, &[1.0, 1.0]),
            person(4, "explicit", "teaching", true, &[]),
            person(5, "explicit", "done", false, &[0.5, 0.6, 0.7, 0.6]),
        ];
        let r = results(&study, &people, SimulatedFilter::Exclude);
        assert_eq!(r.n, 3);
        let easy = r.conditions.iter().find(|c| c.condition == "easy").unwrap();
        assert_eq!(easy.performance_ratio.n, 2);
        assert!((easy.performance_ratio.mean.unwrap() - (0.9 + 0.85) / 2.0).abs() < 1e-12);
        let row = |c: &str| r.attrition.iter().find(|a| a.condition == c).unwrap().clone();
        let easy = row("easy");
        assert_eq!((easy.started, easy.in_progress, easy.finished), (3, 0, 2));
        assert_eq!(easy.stopped, [("practice", 0), ("teaching", 0), ("game", 1), ("strategy", 0), ("survey", 0)].map(|(s, n)| (s.to_string(), n)));
        let explicit = row("explicit");
        assert_eq!((explicit.started, explicit.in_progress, explicit.finished), (2, 1, 1));
        assert_eq!(r.partial.iter().map(|p| (p.code.as_str(), p.rounds_finished, p.active)).collect::<Vec<_>>(), [("P3", 2, false), ("P4", 0, true)]);
        // H1 and H3 count the same people.
        assert_eq!(r.hypotheses[0].groups.iter().map(|g| g.1.n).collect::<Vec<_>>(), [2, 1]);
        assert_eq!(r.hypotheses[2].groups.iter().map(|g| g.1.n).collect::<Vec<_>>(), [2, 1]);
    }

    #[test]
    fn hypotheses_are_one_sided_with_holm_and_the_model_has_the_designed_terms() {
        let study = Study::parse(include_str!("../../study.toml")).unwrap();
        let mut people = Vec::new();
        let mut id = 0;
        for (condition, base) in [("easy", 0.9), ("medium", 0.8), ("hard", 0.75), ("explicit", 0.95)] {
            for j in 0..6 {
                id += 1;
                let wobble = (j as f64 - 2.5) * 0.02;
                people.push(person(id, condition, "done", false, &[base + wobble, base - 0.05 + wobble, base + 0.03, base - wobble]));
            }
        }
        let r = results(&study, &people, SimulatedFilter::Exclude);
        let h1 = r.hypotheses[0].primary.unwrap();
        // Explicit is better here: the wrong direction for H1, and said so.
        assert!(!h1.as_predicted && h1.p_one_sided > 0.5);
        assert_eq!(r.hypotheses[0].verdict(), "opposite to the prediction");
        let h2 = r.hypotheses[1].primary.unwrap();
        assert!(h2.as_predicted && h2.estimate > 0.0);
        let ps: Vec<f64> = r.hypotheses.iter().filter_map(|h| h.primary).map(|t| t.p_one_sided).collect();
        let adjusted = holm(&ps);
        let got: Vec<f64> = r.hypotheses.iter().filter_map(|h| h.primary).map(|t| t.p_holm.unwrap()).collect();
        assert_eq!(got, adjusted);
        let m = r.model.unwrap();
        let terms: Vec<&str> = m.fixed.iter().map(|f| f.term.as_str()).collect();
        assert_eq!(
            terms,
            [
                "(Intercept)",
                "conditioneasy",
                "conditionmedium",
                "conditionhard",
                "configurationhuman_solo",
                "configurationrobot_leads",
                "configurationrobot_solo",
                "position2",
                "position3",
                "position4"
            ]
        );
        assert_eq!((m.n_observations, m.n_groups), (96, 24));
        // The condition effects against explicit recover the built-in differences.
        let effect = |t: &str| m.fixed.iter().find(|f| f.term == t).unwrap().estimate;
        assert!((effect("conditioneasy") - (0.9 - 0.95)).abs() < 1e-9, "{}", effect("conditioneasy"));
        assert!((effect("conditionhard") - (0.75 - 0.95)).abs() < 1e-9);
    }
}
