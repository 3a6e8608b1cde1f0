//! The study's results by condition (the paper's Fig. 4-6), the tests of H1-H3 and the
//! mixed model, from one plain record per participant. Figures and tests use completers
//! (participants who finished every round and the questionnaire); the attrition table
//! says who stopped where, and the partial participants are listed apart.

use super::descriptive::{Descriptive, describe};
use super::inference::{DirectionalTest, ManyGroupTest, StandardisedEffect, TwoGroupTest, adjust, contrast, many_groups, standardised_contrast, two_groups};
use super::mixed::{LikelihoodRatio, MixedFit, Observation};
use crate::study::Study;
use crate::study::plan::{Correction, Hypothesis as Declared, Measure};
use serde::Serialize;
use std::collections::BTreeMap;

/// The primary model's formula, as the analysis fits it and the pre-registration states it.
pub const PRIMARY_FORMULA: &str = "performance_ratio ~ condition + configuration + position + (1 | participant)";
/// The secondary model's formula (the condition x configuration interaction).
pub const INTERACTION_FORMULA: &str = "performance_ratio ~ condition * configuration + position + (1 | participant)";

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
    /// Scored answer per questionnaire item (reverse items reversed): the reliability's data.
    pub items: BTreeMap<String, f64>,
}

/// One finished round game.
#[derive(Debug, Clone, PartialEq)]
pub struct RoundResult {
    /// 0 for the first round played.
    pub position: usize,
    pub configuration: String,
    pub performance_ratio: f64,
}

/// A round at or above this performance ratio is at the ceiling: the team scored the optimum
/// (the ratio is a quotient of sums of rewards, which can miss 1 in the last bits).
pub const CEILING: f64 = 1.0 - 1e-9;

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
    /// Finished round games of the condition's completers, and the share at the ceiling
    /// (performance ratio 1): a measure that piles up there hides differences.
    pub rounds: usize,
    pub ceiling_share: Option<f64>,
}

/// A scale's internal consistency over the completers who answered all its items.
#[derive(Debug, Clone, Serialize)]
pub struct Reliability {
    pub scale: String,
    pub items: usize,
    pub n: usize,
    pub alpha: Option<super::inference::CronbachAlpha>,
}

/// One directional comparison of a hypothesis: the equally weighted mean of the `better`
/// conditions' means against that of one group's conditions.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    /// e.g. "easy > medium" or "mean(easy, medium, hard) > explicit".
    pub test: String,
    /// The contrast's weight per condition: +1/|better| each, -1/|group| each.
    pub weights: Vec<(String, f64)>,
    /// The one-sided Welch-type contrast with Satterthwaite df.
    pub contrast: Option<DirectionalTest>,
    /// Hedges' g (one condition a side) or the standardised contrast, with its 95% interval.
    pub effect: Option<StandardisedEffect>,
    /// Robustness, two-sided: Welch and Mann-Whitney on the participants of each side pooled.
    pub two_groups: Option<TwoGroupTest>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Hypothesis {
    pub id: String,
    pub claim: String,
    pub measure: String,
    /// The test in the hypothesis's direction, from the study file's declaration.
    pub test: String,
    /// Each condition the hypothesis names, in the declaration's order.
    pub groups: Vec<(String, Descriptive)>,
    pub comparisons: Vec<Comparison>,
    /// The hypothesis's test: its one comparison, or of several (an intersection-union test)
    /// the one with the largest one-sided p; `p_adjusted` by the study's correction.
    pub primary: Option<DirectionalTest>,
    /// Robustness over three or more conditions, two-sided: ANOVA and Kruskal-Wallis.
    pub many_groups: Option<ManyGroupTest>,
    /// True when any group has fewer than `EXPLORATORY_BELOW` participants.
    pub exploratory: bool,
    /// Whether the adjusted p is below alpha (and the estimate has the predicted sign).
    pub supported: bool,
}

impl Hypothesis {
    /// How a reader should take the primary test.
    pub fn verdict(&self) -> &'static str {
        match &self.primary {
            None => "not enough data",
            Some(t) if !t.as_predicted => "opposite to the prediction",
            Some(_) if self.supported => "supported (adjusted p below alpha)",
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
    /// The study's family-wise level and correction (`[analysis]`).
    pub alpha: f64,
    pub correction: Correction,
    /// Completers: the participants every figure and test uses.
    pub n: usize,
    pub conditions: Vec<ConditionResult>,
    pub hypotheses: Vec<Hypothesis>,
    /// Cronbach's alpha of each scale, in the study file's scale order.
    pub reliability: Vec<Reliability>,
    /// The primary model: `ratio ~ condition + configuration + position + (1 | participant)`.
    pub model: Option<MixedFit>,
    /// The secondary model with the condition x configuration interaction, and its
    /// likelihood-ratio test against the primary model.
    pub interaction: Option<InteractionTest>,
    pub attrition: Vec<AttritionRow>,
    pub partial: Vec<PartialParticipant>,
}

/// The secondary model, `ratio ~ condition * configuration + position + (1 | participant)`
/// fitted by REML, and the likelihood-ratio test of the interaction: both models refitted
/// by ML, as lme4's `anova(primary, secondary)` does (a REML criterion is not comparable
/// across fixed-effects designs).
#[derive(Debug, Clone, Serialize)]
pub struct InteractionTest {
    pub model: MixedFit,
    pub likelihood_ratio: LikelihoodRatio,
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
            let rounds: Vec<f64> = kept.iter().filter(|p| p.condition == c.name).flat_map(|p| p.rounds.iter().map(|r| r.performance_ratio)).collect();
            ConditionResult {
                condition: c.name.clone(),
                complexity: c.complexity(),
                performance_ratio: describe(&of(&here, &|p| p.mean_ratio())),
                strategy_accuracy: describe(&of(&here, &|p| p.accuracy())),
                scales: scales.iter().map(|s| (s.clone(), describe(&of(&here, &|p| p.scales.get(s).copied())))).collect(),
                rounds: rounds.len(),
                ceiling_share: (!rounds.is_empty()).then(|| rounds.iter().filter(|r| **r >= CEILING).count() as f64 / rounds.len() as f64),
            }
        })
        .collect();

    let hypotheses = decide_hypotheses(study, &kept);
    let reliability = scales
        .iter()
        .map(|scale| {
            let items: Vec<&str> = study.survey.items.iter().filter(|i| !i.is_attention() && &i.scale == scale).map(|i| i.id.as_str()).collect();
            let rows: Vec<Vec<f64>> = kept.iter().filter_map(|p| items.iter().map(|i| p.items.get(*i).copied()).collect::<Option<Vec<f64>>>()).collect();
            Reliability { scale: scale.clone(), items: items.len(), n: rows.len(), alpha: super::inference::cronbach_alpha(&rows) }
        })
        .collect();
    let model = ratio_model(study, &kept);
    let interaction = model.as_ref().and_then(|m| interaction_test(study, &kept, m));
    Results {
        filter,
        reliability,
        alpha: study.analysis.alpha,
        correction: study.analysis.correction,
        n: kept.len(),
        conditions,
        hypotheses,
        model,
        interaction,
        attrition,
        partial,
    }
}

/// The study's hypotheses tested on the completers, their p adjusted by the declared
/// correction and each judged supported or not at the declared alpha: what the dashboard
/// shows and `simulate --power` counts.
pub fn decide_hypotheses(study: &Study, kept: &[&ParticipantResult]) -> Vec<Hypothesis> {
    let mut hypotheses: Vec<Hypothesis> = study.hypotheses.iter().map(|h| test_hypothesis(h, kept)).collect();
    let tested: Vec<usize> = (0..hypotheses.len()).filter(|&i| hypotheses[i].primary.is_some()).collect();
    let adjusted = adjust(study.analysis.correction, &tested.iter().map(|&i| hypotheses[i].primary.map_or(1.0, |t| t.p_one_sided)).collect::<Vec<_>>());
    for (&i, p) in tested.iter().zip(adjusted) {
        let h = &mut hypotheses[i];
        if let Some(t) = h.primary.as_mut() {
            t.p_adjusted = Some(p);
            h.supported = t.as_predicted && p < study.analysis.alpha;
        }
    }
    hypotheses
}

/// A participant's value of a hypothesis's measure; `None` when they have none (no round, no
/// strategy answer, or a scale of the mean unanswered).
pub fn measure_of(measure: &Measure, p: &ParticipantResult) -> Option<f64> {
    match measure {
        Measure::PerformanceRatio => p.mean_ratio(),
        Measure::StrategyAccuracy => p.accuracy(),
        Measure::Scales(scales) => {
            let values: Option<Vec<f64>> = scales.iter().map(|s| p.scales.get(s).copied()).collect();
            values.and_then(|v| super::descriptive::mean(&v))
        }
    }
}

fn group_text(g: &[String]) -> String {
    if g.len() == 1 { g[0].clone() } else { format!("mean({})", g.join(", ")) }
}

/// A declared hypothesis tested on the completers: each comparison a one-sided contrast of
/// equally weighted condition means, the hypothesis's p the largest of them.
pub fn test_hypothesis(h: &Declared, kept: &[&ParticipantResult]) -> Hypothesis {
    let values = |condition: &str| -> Vec<f64> { kept.iter().filter(|p| p.condition == condition).filter_map(|p| measure_of(&h.measure, p)).collect() };
    let mut names: Vec<String> = h.better.clone();
    for g in &h.than {
        names.extend(g.iter().filter(|c| !names.contains(c)).cloned().collect::<Vec<_>>());
    }
    let data: Vec<(String, Vec<f64>)> = names.iter().map(|c| (c.clone(), values(c))).collect();
    let of = |c: &str| data.iter().find(|(n, _)| n == c).map(|(_, v)| v.as_slice()).unwrap_or(&[]);
    let comparisons: Vec<Comparison> = h
        .than
        .iter()
        .map(|group| {
            let mut weights: Vec<(String, f64)> = h.better.iter().map(|c| (c.clone(), 1.0 / h.better.len() as f64)).collect();
            weights.extend(group.iter().map(|c| (c.clone(), -1.0 / group.len() as f64)));
            let groups: Vec<&[f64]> = weights.iter().map(|(c, _)| of(c)).collect();
            let c: Vec<f64> = weights.iter().map(|(_, w)| *w).collect();
            let pooled = |side: &[String]| -> Vec<f64> { side.iter().flat_map(|c| of(c).iter().copied()).collect() };
            Comparison {
                test: format!("{} > {}", group_text(&h.better), group_text(group)),
                contrast: contrast(&groups, &c),
                effect: standardised_contrast(&groups, &c),
                two_groups: two_groups(&pooled(&h.better), &pooled(group)),
                weights,
            }
        })
        .collect();
    // Intersection-union: the hypothesis holds only if every comparison does, so its p is the
    // largest; a comparison without a test leaves the hypothesis untested.
    let primary =
        if comparisons.iter().all(|c| c.contrast.is_some()) { comparisons.iter().filter_map(|c| c.contrast).max_by(|a, b| a.p_one_sided.total_cmp(&b.p_one_sided)) } else { None };
    let refs: Vec<&[f64]> = data.iter().map(|(_, v)| v.as_slice()).collect();
    Hypothesis {
        id: h.id.clone(),
        claim: h.claim.clone(),
        measure: h.measure.describe(),
        test: h.test_text(),
        groups: data.iter().map(|(n, v)| (n.clone(), describe(v))).collect(),
        primary,
        many_groups: if refs.len() >= 3 { many_groups(&refs) } else { None },
        exploratory: data.iter().any(|(_, v)| v.len() < EXPLORATORY_BELOW),
        supported: false,
        comparisons,
    }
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
    let (terms, data) = ratio_design(study, completers, false)?;
    super::mixed::fit(PRIMARY_FORMULA, &terms, &data)
}

/// The conditions in the models' level order: those that show no demonstrations first (the
/// score sheet, no teaching), so that the reference is a condition without demonstrations
/// when the study has one, then the others in the study's order. The data package names
/// this order, and the shipped scripts take their reference from it.
pub fn model_conditions(study: &Study) -> Vec<String> {
    let (controls, taught): (Vec<_>, Vec<_>) = study.conditions.iter().partition(|c| !c.method.shows_demonstrations());
    controls.into_iter().chain(taught).map(|c| c.name.clone()).collect()
}

/// The secondary model and the likelihood-ratio test of its interaction against `primary`.
pub fn interaction_test(study: &Study, completers: &[&ParticipantResult], primary: &MixedFit) -> Option<InteractionTest> {
    let (terms, data) = ratio_design(study, completers, true)?;
    let model = super::mixed::fit(INTERACTION_FORMULA, &terms, &data)?;
    let likelihood_ratio = super::mixed::likelihood_ratio(primary, &model)?;
    Some(InteractionTest { model, likelihood_ratio })
}

/// The design of the primary model (treatment coding, levels as `ratio_model` says), with
/// `interaction` the condition x configuration columns after the main effects, named and
/// ordered as R's `model.matrix` does (the condition varying fastest). A cell without rounds
/// would be a column of zeros: it is left out, as lme4 drops the columns that make the
/// design rank-deficient.
fn ratio_design(study: &Study, completers: &[&ParticipantResult], interaction: bool) -> Option<(Vec<String>, Vec<Observation>)> {
    let present = |name: &str| completers.iter().any(|p| p.condition == name && !p.rounds.is_empty());
    let conditions: Vec<String> = model_conditions(study).into_iter().filter(|c| present(c)).collect();
    // Byte order of the names, as R (method = "radix") and pandas sort them, so that the
    // analysis scripts shipped with the exports pick the same reference level.
    let mut configurations: Vec<String> =
        study.configurations.iter().map(|c| c.name.clone()).filter(|n| completers.iter().any(|p| p.rounds.iter().any(|r| &r.configuration == n))).collect();
    configurations.sort();
    let max_position = completers.iter().flat_map(|p| p.rounds.iter().map(|r| r.position)).max()?;
    let positions: Vec<String> = (0..=max_position).filter(|i| completers.iter().any(|p| p.rounds.iter().any(|r| r.position == *i))).map(|i| (i + 1).to_string()).collect();
    let rounds = || completers.iter().flat_map(|p| p.rounds.iter().filter(|r| r.performance_ratio.is_finite()).map(move |r| (*p, r)));
    let cells: Vec<(usize, usize)> = if interaction {
        (1..configurations.len())
            .flat_map(|k| (1..conditions.len()).map(move |c| (c, k)))
            .filter(|&(c, k)| rounds().any(|(p, r)| p.condition == conditions[c] && r.configuration == configurations[k]))
            .collect()
    } else {
        Vec::new()
    };
    let mut terms = vec!["(Intercept)".to_string()];
    terms.extend(conditions.iter().skip(1).map(|l| format!("condition{l}")));
    terms.extend(configurations.iter().skip(1).map(|l| format!("configuration{l}")));
    terms.extend(positions.iter().skip(1).map(|l| format!("position{l}")));
    terms.extend(cells.iter().map(|&(c, k)| format!("condition{}:configuration{}", conditions[c], configurations[k])));
    let data: Vec<Observation> = rounds()
        .map(|(p, r)| {
            let mut x = vec![1.0];
            x.extend(dummies(&conditions, &p.condition));
            x.extend(dummies(&configurations, &r.configuration));
            x.extend(dummies(&positions, &(r.position + 1).to_string()));
            x.extend(cells.iter().map(|&(c, k)| if p.condition == conditions[c] && r.configuration == configurations[k] { 1.0 } else { 0.0 }));
            Observation { group: p.id, x, y: r.performance_ratio }
        })
        .collect();
    Some((terms, data))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::inference::holm;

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
            scales: if FINISHED_STAGES.contains(&stage) { [("teacher_confidence".to_string(), 5.0 + id as f64 % 3.0)].into() } else { BTreeMap::new() },
            items: BTreeMap::new(),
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
        // H1 and H3 count the same people, by condition in the declaration's order.
        let groups = |h: &Hypothesis| h.groups.iter().map(|g| (g.0.clone(), g.1.n)).collect::<Vec<_>>();
        let want: Vec<(String, usize)> = [("easy", 2), ("medium", 0), ("hard", 0), ("explicit", 1)].map(|(c, n)| (c.to_string(), n)).into();
        assert_eq!(groups(&r.hypotheses[0]), want);
        assert_eq!(groups(&r.hypotheses[2]), want);
    }

    #[test]
    fn declared_hypotheses_are_one_sided_contrasts_with_the_declared_correction_and_the_model_has_the_designed_terms() {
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
        assert_eq!(r.hypotheses.iter().map(|h| h.id.as_str()).collect::<Vec<_>>(), ["H1", "H2", "H3"]);
        let h1 = r.hypotheses[0].primary.unwrap();
        // Explicit is better here: the wrong direction for H1, and said so.
        assert!(!h1.as_predicted && h1.p_one_sided > 0.5);
        assert_eq!(r.hypotheses[0].verdict(), "opposite to the prediction");
        // H1's estimate: the equally weighted mean of the three demonstration means minus explicit's.
        let cond_mean = |c: &str| r.conditions.iter().find(|x| x.condition == c).unwrap().performance_ratio.mean.unwrap();
        let want = (cond_mean("easy") + cond_mean("medium") + cond_mean("hard")) / 3.0 - cond_mean("explicit");
        assert!((h1.estimate - want).abs() < 1e-12, "{} vs {want}", h1.estimate);
        // H2 against each of medium and hard: two one-sided comparisons, p the larger.
        let h2 = &r.hypotheses[1];
        assert_eq!(h2.comparisons.iter().map(|c| c.test.as_str()).collect::<Vec<_>>(), ["easy > medium", "easy > hard"]);
        let ps: Vec<f64> = h2.comparisons.iter().map(|c| c.contrast.unwrap().p_one_sided).collect();
        assert_eq!(h2.primary.unwrap().p_one_sided, ps[0].max(ps[1]));
        assert!(h2.primary.unwrap().as_predicted && ps[0] > ps[1], "easy is nearer medium than hard");
        assert!((h2.comparisons[0].contrast.unwrap().estimate - (cond_mean("easy") - cond_mean("medium"))).abs() < 1e-12);
        assert_eq!(h2.comparisons[0].effect.unwrap().kind, "hedges_g");
        assert_eq!(r.hypotheses[0].comparisons[0].effect.unwrap().kind, "standardised_contrast");
        let ps: Vec<f64> = r.hypotheses.iter().filter_map(|h| h.primary).map(|t| t.p_one_sided).collect();
        let adjusted = holm(&ps);
        let got: Vec<f64> = r.hypotheses.iter().filter_map(|h| h.primary).map(|t| t.p_adjusted.unwrap()).collect();
        assert_eq!(got, adjusted);
        // Bonferroni when the study says so.
        let bonferroni = Study::parse(&include_str!("../../study.toml").replace("correction = \"holm\"", "correction = \"bonferroni\"")).unwrap();
        let b = results(&bonferroni, &people, SimulatedFilter::Exclude);
        let got: Vec<f64> = b.hypotheses.iter().filter_map(|h| h.primary).map(|t| t.p_adjusted.unwrap()).collect();
        assert_eq!(got, ps.iter().map(|p| (p * 3.0).min(1.0)).collect::<Vec<_>>());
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
        // The secondary model: the primary's terms, then condition x configuration, the
        // condition varying fastest as in R's model.matrix; its test has 3 x 3 df.
        let i = r.interaction.unwrap();
        let terms: Vec<&str> = i.model.fixed.iter().map(|f| f.term.as_str()).collect();
        assert_eq!(terms[..10], m.fixed.iter().map(|f| f.term.as_str()).collect::<Vec<_>>()[..]);
        assert_eq!(terms[10..13], ["conditioneasy:configurationhuman_solo", "conditionmedium:configurationhuman_solo", "conditionhard:configurationhuman_solo"]);
        assert_eq!((terms.len(), i.likelihood_ratio.df), (19, 9.0));
        assert!((i.likelihood_ratio.chi2 - (m.ml_deviance - i.model.ml_deviance)).abs() < 1e-12 && i.likelihood_ratio.chi2 >= 0.0);
    }
}
