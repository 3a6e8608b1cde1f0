//! The teaching bundle: every teaching set of a study, with full step-by-step
//! demonstrations and the Pareto front, as the server serves it and `teach --json` prints it.
//! Deterministic: the same study file gives the same bytes.

use super::file::{Configuration, Study};
use crate::game::{Context, Kinds, RolloutStep};
use crate::teaching::{Effort, TeachingProblem, TeachingSet, teach};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Bundle {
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
    pub learner_lp_fallback: bool,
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
    TeachingProblem {
        kinds: study.kinds.clone(),
        weights: cfg.weights.clone(),
        gamma: study.gamma,
        epsilon: study.epsilon,
        game_contexts: vec![cfg.game.clone()],
    }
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
        learner_lp_fallback: t.learner.lp_fallback,
        demonstrated_steps: t.demonstrated_steps(),
        demonstrations: t.demonstrations.iter().map(|d| demonstration_json(kinds, &d.context, &d.steps)).collect(),
    }
}

pub fn demonstration_json(kinds: &Kinds, context: &Context, steps: &[RolloutStep]) -> DemonstrationJson {
    DemonstrationJson {
        counts: counts_json(kinds, &context.counts.0),
        horizon: context.horizon,
        steps: steps.iter().map(|s| step_json(kinds, s)).collect(),
    }
}

/// Computes every configuration at every complexity `1..=k_max`. `progress(done, total)` is
/// called after each teaching set.
pub fn compute(study: &Study, k_max: u8, mut progress: impl FnMut(usize, usize)) -> (Bundle, Effort) {
    let total = study.configurations.len() * k_max as usize;
    let mut done = 0;
    let mut effort = Effort::default();
    let mut configurations = Vec::new();
    for cfg in &study.configurations {
        let problem = problem_for(study, cfg);
        let mut levels = Vec::new();
        for k in 1..=k_max {
            let t = teach(&problem, k);
            effort += t.effort;
            levels.push(level(&study.kinds, &t));
            done += 1;
            progress(done, total);
        }
        let pareto = levels
            .iter()
            .map(|l| ParetoPoint {
                k: l.k,
                length: l.demonstrations.len(),
                steps: l.demonstrated_steps,
                target: l.target,
                uncovered: l.uncovered,
                loss_max: l.loss_max,
            })
            .collect();
        configurations.push(ConfigurationTeaching { name: cfg.name.clone(), weights: cfg.weights.as_slice().to_vec(), levels, pareto });
    }
    (Bundle { study_hash: study.hash.clone(), configurations }, effort)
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
        if self.study_hash != study.hash {
            return Err(format!("it was computed for study hash {}, the study file has {}", self.study_hash, study.hash));
        }
        for cfg in &study.configurations {
            for cond in &study.conditions {
                if let Some(k) = cond.complexity {
                    if self.level(&cfg.name, k).is_none() {
                        return Err(format!("it has no teaching set for {} at k = {k}", cfg.name));
                    }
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
        let (a, _) = compute(&study, study.k_max, |_, _| {});
        let (b, _) = compute(&study, study.k_max, |_, _| {});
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
        let (b, _) = compute(&study, 4, |_, _| {});
        let lengths = |name: &str| b.configurations.iter().find(|c| c.name == name).unwrap().pareto.iter().map(|p| (p.k, p.length, p.steps)).collect::<Vec<_>>();
        assert_eq!(lengths("divide_by_kind"), [(1, 3, 3), (2, 3, 6), (3, 3, 9), (4, 3, 12)]);
        assert_eq!(lengths("robot_leads"), [(1, 2, 2), (2, 1, 2), (3, 1, 3), (4, 1, 4)]);
        assert_eq!(lengths("human_solo"), [(1, 1, 2), (2, 1, 4), (3, 1, 6), (4, 1, 8)]);
    }
}
