//! The teaching bundle: every teaching set of a study, with full step-by-step
//! demonstrations and the Pareto front, as the server serves it and `teach --json` prints it.
//! Deterministic: the same study file gives the same bytes.

use super::file::{Configuration, Study};
use crate::game::{Context, Kinds, RolloutStep};
use crate::teaching::optim::SolverFailure;
use crate::teaching::{Effort, TeachingProblem, TeachingSet, teach};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

/// The rules a bundle was computed by: a bundle of other rules is recomputed even for the
/// same study file (here: the soft-margin learner of SPEC 2.5 takes each distinct constraint
/// of a set once and is certified optimal by its KKT conditions and a second method).
pub const ENGINE: &str = "scot-soft-margin-2";

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Bundle {
    pub engine: String,
    pub study_hash: String,
    pub configurations: Vec<ConfigurationTeaching>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ConfigurationTeaching {
    pub name: String,
    pub weights: Vec<f64>,
    pub levels: Vec<Level>,
    /// Fig. 2: complexity against teaching-set length and demonstrated steps.
    pub pareto: Vec<ParetoPoint>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Level {
    pub k: u8,
    pub target: usize,
    pub uncovered: usize,
    pub greedy: usize,
    pub added: usize,
    pub exact_minimum: Option<usize>,
    pub loss_mean: f64,
    pub loss_max: f64,
    pub game_loss_max: f64,
    pub game_loss_mean: f64,
    pub greedy_loss_mean: f64,
    pub greedy_loss_max: f64,
    pub learner_weights: Vec<f64>,
    /// The soft-margin learner's total slack: 0 where a hard margin exists.
    pub learner_slack: f64,
    /// The learner's program at its certified optimum, `|w|^2 + 1000 * slack` (SPEC 2.5),
    /// over `learner_constraints` distinct constraints of the final set.
    pub learner_objective: f64,
    pub learner_constraints: usize,
    pub demonstrated_steps: usize,
    pub demonstrations: Vec<DemonstrationJson>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct DemonstrationJson {
    pub counts: Map<String, Value>,
    pub horizon: u32,
    pub steps: Vec<StepJson>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct StepJson {
    pub counts: Map<String, Value>,
    pub steps_left: u32,
    pub human: String,
    pub robot: String,
    pub collision: bool,
    pub reward: f64,
    pub score: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ParetoPoint {
    pub k: u8,
    pub length: usize,
    pub steps: usize,
    pub target: usize,
    pub uncovered: usize,
    pub loss_max: f64,
}

/// Counts as an object keyed by kind name, in kind order.
pub fn counts_json(kinds: &Kinds, counts: &[u8]) -> Map<String, Value> {
    kinds.names().iter().zip(counts).map(|(k, &c)| (k.clone(), Value::from(c))).collect()
}

pub fn step_json(kinds: &Kinds, s: &RolloutStep) -> StepJson {
    StepJson {
        counts: counts_json(kinds, &s.state.counts.0),
        steps_left: s.state.steps_left,
        human: kinds.action_name(s.action.human).to_string(),
        robot: kinds.action_name(s.action.robot).to_string(),
        collision: s.collision,
        reward: clean(s.reward),
        score: clean(s.score),
    }
}

/// Rounds away float noise (e.g. 0.30000000000000004) so the JSON reads as a person expects.
fn clean(x: f64) -> f64 {
    let r = (x * 1e9).round() / 1e9;
    if r == 0.0 { 0.0 } else { r }
}

pub fn problem_for(study: &Study, cfg: &Configuration) -> TeachingProblem {
    TeachingProblem { kinds: study.kinds.clone(), weights: cfg.weights.clone(), gamma: study.gamma, epsilon: study.epsilon, game_contexts: vec![cfg.game.clone()] }
}

fn level(kinds: &Kinds, t: &TeachingSet) -> Level {
    Level {
        k: t.k,
        target: t.target,
        uncovered: t.uncovered,
        greedy: t.greedy,
        added: t.added,
        exact_minimum: t.exact_minimum,
        loss_mean: clean(t.loss.mean),
        loss_max: clean(t.loss.max),
        game_loss_max: clean(t.game_loss.max),
        game_loss_mean: clean(t.game_loss.mean),
        greedy_loss_mean: clean(t.greedy_loss.mean),
        greedy_loss_max: clean(t.greedy_loss.max),
        learner_weights: t.learner.weights.iter().map(|&w| clean(w)).collect(),
        learner_slack: clean(t.learner.slack),
        learner_objective: clean(t.learner.objective),
        learner_constraints: t.learner.constraints,
        demonstrated_steps: t.demonstrated_steps(),
        demonstrations: t.demonstrations.iter().map(|d| demonstration_json(kinds, &d.context, &d.steps)).collect(),
    }
}

pub fn demonstration_json(kinds: &Kinds, context: &Context, steps: &[RolloutStep]) -> DemonstrationJson {
    DemonstrationJson { counts: counts_json(kinds, &context.counts.0), horizon: context.horizon, steps: steps.iter().map(|s| step_json(kinds, s)).collect() }
}

/// A teaching set the engine could not compute: its learner's QP failed with every method.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("no teaching set for configuration {configuration} at k = {k}: {source}")]
pub struct TeachingFailure {
    pub configuration: String,
    pub k: u8,
    pub source: SolverFailure,
}

/// Computes every configuration at every complexity `1..=k_max`. `progress(done, total)` is
/// called after each teaching set.
pub fn compute(study: &Study, k_max: u8, mut progress: impl FnMut(usize, usize)) -> Result<(Bundle, Effort), TeachingFailure> {
    let total = study.configurations.len() * k_max as usize;
    let mut done = 0;
    let mut effort = Effort::default();
    let mut configurations = Vec::new();
    for cfg in &study.configurations {
        let problem = problem_for(study, cfg);
        let mut levels = Vec::new();
        for k in 1..=k_max {
            let t = teach(&problem, k).map_err(|source| TeachingFailure { configuration: cfg.name.clone(), k, source })?;
            effort += t.effort;
            levels.push(level(&study.kinds, &t));
            done += 1;
            progress(done, total);
        }
        let pareto = levels
            .iter()
            .map(|l| ParetoPoint { k: l.k, length: l.demonstrations.len(), steps: l.demonstrated_steps, target: l.target, uncovered: l.uncovered, loss_max: l.loss_max })
            .collect();
        configurations.push(ConfigurationTeaching { name: cfg.name.clone(), weights: cfg.weights.as_slice().to_vec(), levels, pareto });
    }
    Ok((Bundle { engine: ENGINE.into(), study_hash: study.hash.clone(), configurations }, effort))
}

/// A teaching set whose learner still loses reward: SPEC 2.6 makes it an error.
#[derive(Debug, Clone, PartialEq)]
pub struct TeachingLoss {
    pub configuration: String,
    pub k: u8,
    pub loss_max: f64,
    pub game_loss_max: f64,
    /// Whether a condition of the study shows this teaching set to participants.
    pub shown: bool,
}

impl std::fmt::Display for TeachingLoss {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "configuration {} at k = {}: the learner taught by the final set loses up to {} over C({}) and {} on the game context",
            self.configuration, self.k, self.loss_max, self.k, self.game_loss_max
        )?;
        if !self.shown {
            write!(f, " (no condition shows this complexity)")?;
        }
        Ok(())
    }
}

/// The study's losses were not accepted: what `teach` and `serve` stop on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "{} teaching set(s) shown to participants do not teach the reward (loss above epsilon = {epsilon}):\n  {}\nChange the configuration, or set `accept_teaching_loss = true` under [study] to run the study with them anyway.",
    losses.len(),
    losses.iter().map(|l| l.to_string()).collect::<Vec<_>>().join("\n  ")
)]
pub struct LossRefused {
    pub epsilon: f64,
    pub losses: Vec<TeachingLoss>,
}

/// Checks the loss of every teaching set in the bundle against the study's epsilon. A lossy
/// set that a condition shows is an error unless the study accepts it; every lossy set
/// (accepted, or of a complexity no condition shows) comes back as a warning.
pub fn check_teaching_loss(study: &Study, bundle: &Bundle) -> Result<Vec<TeachingLoss>, LossRefused> {
    let shown: Vec<u8> = study.conditions.iter().filter_map(|c| c.complexity()).collect();
    let losses: Vec<TeachingLoss> = bundle
        .configurations
        .iter()
        .flat_map(|c| c.levels.iter().map(move |l| (c, l)))
        .filter(|(_, l)| l.loss_max > study.epsilon || l.game_loss_max > study.epsilon)
        .map(|(c, l)| TeachingLoss { configuration: c.name.clone(), k: l.k, loss_max: l.loss_max, game_loss_max: l.game_loss_max, shown: shown.contains(&l.k) })
        .collect();
    let refused: Vec<TeachingLoss> = losses.iter().filter(|l| l.shown).cloned().collect();
    if !refused.is_empty() && !study.accept_teaching_loss {
        return Err(LossRefused { epsilon: study.epsilon, losses: refused });
    }
    Ok(losses)
}

impl Bundle {
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("bundle serialises") + "\n"
    }

    pub fn level(&self, configuration: &str, k: u8) -> Option<&Level> {
        self.configurations.iter().find(|c| c.name == configuration)?.levels.iter().find(|l| l.k == k)
    }

    /// A bundle fits a study when it was computed from the same file and has every teaching
    /// set the study's conditions need.
    pub fn fits(&self, study: &Study) -> Result<(), String> {
        if self.engine != ENGINE {
            return Err(format!("it was computed by the engine {:?}, this server is {ENGINE:?}", self.engine));
        }
        if self.study_hash != study.hash {
            return Err(format!("it was computed for study hash {}, the study file has {}", self.study_hash, study.hash));
        }
        for cfg in &study.configurations {
            for cond in &study.conditions {
                if let Some(k) = cond.complexity()
                    && self.level(&cfg.name, k).is_none()
                {
                    return Err(format!("it has no teaching set for {} at k = {k}", cfg.name));
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_study_same_bundle_byte_for_byte() {
        let study = Study::parse(include_str!("../../study.toml")).unwrap();
        let (a, _) = compute(&study, study.k_max, |_, _| {}).unwrap();
        let (b, _) = compute(&study, study.k_max, |_, _| {}).unwrap();
        assert_eq!(a.to_json(), b.to_json());
        assert!(a.fits(&study).is_ok());
        // The JSON reads back to the same bundle, and names counts by kind.
        let back: Bundle = serde_json::from_str(&a.to_json()).unwrap();
        assert_eq!(back, a);
        let first = &a.configurations[0].levels[0].demonstrations[0];
        assert_eq!(first.counts.keys().collect::<Vec<_>>(), ["duck", "lego"]);
        assert_eq!(first.steps[0].robot, "lego");
        // Another study file (one changed byte) no longer fits.
        let other = Study::parse(&include_str!("../../study.toml").replacen("Cleaning up", "Clearing up", 1)).unwrap();
        assert!(a.fits(&other).unwrap_err().contains("study hash"));
    }

    #[test]
    fn pareto_front_of_the_shipped_study() {
        let study = Study::parse(include_str!("../../study.toml")).unwrap();
        let (b, _) = compute(&study, 4, |_, _| {}).unwrap();
        let lengths = |name: &str| b.configurations.iter().find(|c| c.name == name).unwrap().pareto.iter().map(|p| (p.k, p.length, p.steps)).collect::<Vec<_>>();
        assert_eq!(lengths("divide_by_kind"), [(1, 3, 3), (2, 3, 6), (3, 3, 9), (4, 3, 12)]);
        assert_eq!(lengths("robot_leads"), [(1, 2, 2), (2, 1, 2), (3, 1, 3), (4, 1, 4)]);
        assert_eq!(lengths("human_solo"), [(1, 1, 2), (2, 1, 4), (3, 1, 6), (4, 1, 8)]);
    }
}

#[cfg(test)]
mod loss_tests {
    use super::*;
    use crate::game::Weights;
    use proptest::prelude::*;

    const FOUR_KINDS: &str = r#"
[study]
title = "four kinds"
kinds = ["duck", "lego", "cup", "ball"]
k_max = 2
consent = "test"
[conditions]
easy = 1
medium = 2
[practice]
name = "practice"
weights = [1, 1, 1, 1, 1, 1, 1, 1, -0.5]
game = { duck = 1, lego = 1, cup = 1, ball = 1 }
strategy = "anything"
[[configurations]]
name = "four"
weights = [3, -1, 1, 2, -1, 2, 1, 1, -1.0]
strategy = "A mix."
game = { duck = 2, lego = 2, cup = 2, ball = 2 }
[survey]
min = 1
max = 7
[[survey.items]]
id = "a"
scale = "s"
text = "t"
"#;

    fn study_with(w: Vec<f64>, accept: bool) -> Study {
        let mut study = Study::parse(FOUR_KINDS).unwrap();
        // Set directly: the file's check that the game score is positive is not the point.
        study.configurations[0].weights = Weights::new(&study.kinds, w).unwrap();
        study.accept_teaching_loss = accept;
        study
    }

    fn lossy(l: &Level, epsilon: f64) -> bool {
        l.loss_max > epsilon || l.game_loss_max > epsilon
    }

    #[test]
    fn a_lossy_teaching_set_is_refused_with_its_configuration_k_and_loss() {
        // Found by search: the learner of the k = 1 set loses 1.0 on one context of C(1).
        let study = study_with(vec![3., 1., -2., 2., 1., 1., -2., 2., -1.], false);
        let (b, _) = compute(&study, 2, |_, _| {}).unwrap();
        let l = b.level("four", 1).unwrap();
        assert_eq!(l.loss_max, 1.0);
        let refused = check_teaching_loss(&study, &b).unwrap_err();
        assert_eq!(refused.losses.len(), 1);
        let text = refused.to_string();
        assert!(text.contains("configuration four at k = 1") && text.contains("loses up to 1 over C(1)"), "{text}");
        assert!(text.contains("accept_teaching_loss = true"), "{text}");
        // Accepted by the study file: the same loss comes back as a warning.
        let accepted = study_with(vec![3., 1., -2., 2., 1., 1., -2., 2., -1.], true);
        let warnings = check_teaching_loss(&accepted, &b).unwrap();
        assert_eq!(warnings, refused.losses);
        // Issue 17's configuration has none.
        let clean = study_with(vec![3., -1., 1., 2., -1., 2., 1., 1., -1.], false);
        let (b, _) = compute(&clean, 2, |_, _| {}).unwrap();
        assert_eq!(check_teaching_loss(&clean, &b).unwrap(), vec![]);
    }

    #[test]
    fn a_lossy_level_that_no_condition_shows_is_a_warning_only() {
        let mut study = study_with(vec![3., 1., -2., 2., 1., 1., -2., 2., -1.], false);
        study.conditions.retain(|c| c.complexity() != Some(1));
        let (b, _) = compute(&study, 2, |_, _| {}).unwrap();
        let warnings = check_teaching_loss(&study, &b).unwrap();
        assert_eq!(warnings.iter().map(|w| (w.k, w.shown)).collect::<Vec<_>>(), [(1, false)]);
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]
        /// Weights drawn from a few values, so equal entries (ties) are frequent: every final
        /// set either loses nothing or is named in the refusal; none is lossy and silent.
        #[test]
        fn four_kinds_with_ties_are_never_silently_lossy(w in proptest::collection::vec(
            prop::sample::select(vec![-2.0, -1.0, -0.5, 0.0, 1.0, 2.0, 3.0]), 9)) {
            let study = study_with(w.clone(), false);
            let (b, _) = compute(&study, 2, |_, _| {}).unwrap();
            let levels = &b.configurations[0].levels;
            let expected: Vec<u8> = levels.iter().filter(|l| lossy(l, study.epsilon)).map(|l| l.k).collect();
            match check_teaching_loss(&study, &b) {
                Ok(warnings) => prop_assert!(expected.is_empty() && warnings.is_empty(), "{w:?}: {expected:?} lossy but accepted"),
                Err(refused) => {
                    let named: Vec<u8> = refused.losses.iter().map(|l| l.k).collect();
                    prop_assert_eq!(named, expected, "{:?}", w);
                }
            }
            for l in levels {
                prop_assert!(l.learner_slack >= 0.0);
                let n: f64 = l.learner_weights.iter().map(|x| x * x).sum::<f64>().sqrt();
                prop_assert!(n == 0.0 || (n - 1.0).abs() < 1e-6, "w_hat is a unit vector or 0: {}", n);
            }
        }
    }
}
