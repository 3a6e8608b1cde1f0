//! How a simulated participant plays, answers the strategy question and the questionnaire.
//! Pure: values in, choices out; the randomness comes from the caller's seeded generator.
//!
//! **Playing.** A learner holds joint action values `Q(s, a_h, a_r)` for the round's game
//! (the posterior mean for the demonstration learner, the score sheet's for the score-sheet
//! learner; both in units of the unit-norm weight vector, so one rationality means the same
//! for both). The human chooses only its own action, so it turns joint values into its own
//! by assuming the robot plays its half of the joint action the human believes optimal
//! (the argmax of `Q`, ties as SPEC's rule), and then chooses
//! `P(a_h) ∝ exp(rationality * Q(s, a_h, a_r_hat))` over its legal actions. (Marginalising
//! over a belief about the robot would be the other reading; the argmax is what a person who
//! "got the strategy" does, and it is what the robot actually plays when the estimate is right.)
//!
//! **Strategy question.** The ideal learner names the configuration (option) whose weights are
//! closest in cosine to its estimate (the posterior mean direction or the score sheet's
//! weights). A bounded learner answers from the policy it believes in: the option whose
//! configuration's optimal joint policy agrees best with its believed joint actions, along
//! the game it expects and then over every state ([`closest_policy`]), so that a planner who misreads the robot
//! can name the wrong strategy although it read the right weights.
//!
//! **Questionnaire** (`survey_answers`): each item gets a latent level in 0..1, mapped to the
//! scale, plus normal noise (sd 0.8 points on a 7-point scale), rounded and clamped; reverse
//! items get `min + max - x`. Items of the paper's teaching scales (`learning`,
//! `communication`, `application`) follow the learner's confidence (0.15 + 0.7 c; c = the
//! posterior concentration, 1 for a score sheet); every other scale is neutral-ish and
//! follows the round's performance (0.35 + 0.3 p, p = mean performance ratio clamped to 0..1).
//! The random bot answers uniformly.

use super::irl::{Posterior, cosine, normalised, standard_normal};
use super::model::{Graph, believed_and_human_values};
use crate::game::{Action, JointAction, PolicyTable, State};
use crate::study::SurveyItem;
use rand::Rng;
use std::collections::BTreeMap;

/// What a learner holds about one game: per state, its own actions' values and the joint
/// action it believes will happen (its policy, for the strategy answer and for predicting
/// the robot).
#[derive(Debug, Clone)]
pub struct GameValues {
    pub graph: Graph,
    human: Vec<Vec<(Action, f64)>>,
    believed: Vec<Option<JointAction>>,
}

impl GameValues {
    /// Values under known weights (scaled to unit norm).
    pub fn from_weights(graph: Graph, w: &[f64]) -> GameValues {
        let unit = normalised(w).unwrap_or_else(|| w.to_vec());
        let values = graph.values(&unit);
        Self::build(graph, &unit, &values)
    }

    /// Posterior-mean values: `E[Q] = R_{mean w} + gamma E[V(s')]`.
    pub fn from_posterior(graph: Graph, p: &Posterior) -> GameValues {
        let values = p.mean_values(&graph);
        let mean = p.mean.clone();
        Self::build(graph, &mean, &values)
    }

    /// Values a caller computed otherwise (the limited-depth planner).
    pub fn from_parts(graph: Graph, human: Vec<Vec<(Action, f64)>>, believed: Vec<Option<JointAction>>) -> GameValues {
        assert!(human.len() == graph.len() && believed.len() == graph.len(), "one entry per state");
        GameValues { graph, human, believed }
    }

    fn build(graph: Graph, w: &[f64], values: &[f64]) -> GameValues {
        let wx = graph.padded(w);
        let mut human = Vec::with_capacity(graph.len());
        let mut believed = Vec::with_capacity(graph.len());
        for i in 0..graph.len() {
            let edges = graph.edges(i);
            if edges.is_empty() {
                human.push(Vec::new());
                believed.push(None);
                continue;
            }
            let reward: Vec<f64> = edges.iter().map(|e| graph.reward(&wx, e)).collect();
            let q: Vec<f64> = edges.iter().map(|e| graph.q(&wx, values, e)).collect();
            let (joint, hv) = believed_and_human_values(edges, &q, &reward);
            human.push(hv);
            believed.push(Some(joint));
        }
        GameValues { graph, human, believed }
    }

    /// The human's own action values in `s` (see the module text).
    pub fn human_values(&self, s: &State) -> Option<Vec<(Action, f64)>> {
        let hv = &self.human[self.graph.state_index(s)?];
        (!hv.is_empty()).then(|| hv.clone())
    }

    /// The joint action the learner believes will be played in `s`.
    pub fn believed(&self, s: &State) -> Option<JointAction> {
        self.believed[self.graph.state_index(s)?]
    }

    /// A softmax choice of the human's action.
    pub fn choose(&self, s: &State, rationality: f64, rng: &mut impl Rng) -> Option<Action> {
        let hv = &self.human[self.graph.state_index(s)?];
        (!hv.is_empty()).then(|| softmax_choice(hv, rationality, rng))
    }

    /// Share of the steps of the game the learner expects (its believed joint actions rolled
    /// out from `start`) where `table` has the same joint action.
    pub fn agreement_on_path(&self, table: &PolicyTable, start: &State) -> f64 {
        let (mut same, mut all) = (0usize, 0usize);
        let mut s = start.clone();
        while let Some(mine) = self.believed(&s) {
            all += 1;
            same += (table.policy(&s) == Some(mine)) as usize;
            s = crate::game::step(&s, mine).next;
        }
        if all == 0 { 0.0 } else { same as f64 / all as f64 }
    }

    /// Share of the game's non-terminal states where `table`'s joint action is the one this
    /// learner believes in.
    pub fn agreement(&self, table: &PolicyTable) -> f64 {
        let (mut same, mut all) = (0usize, 0usize);
        for i in 0..self.graph.len() {
            let Some(mine) = self.believed[i] else { continue };
            all += 1;
            same += (table.policy(self.graph.state(i)) == Some(mine)) as usize;
        }
        if all == 0 { 0.0 } else { same as f64 / all as f64 }
    }
}

/// One option of the strategy question as a belief-based learner weighs it: its id, its
/// configuration's weights and that configuration's `pi*` over the round's game.
pub struct PolicyOption<'a> {
    pub id: &'a str,
    pub weights: &'a [f64],
    pub policy: &'a PolicyTable,
}

/// The option whose configuration's optimal joint policy agrees best with the learner's
/// believed policy: first along the game the learner expects from `start` (a strategy is
/// about the play that unfolds, and off that path most states are short of time, where
/// strategies look alike), then over every state of the game, then by the weights closest
/// in cosine to `estimate`, then the first.
pub fn closest_policy<'a>(values: &GameValues, start: &State, estimate: &[f64], options: &[PolicyOption<'a>]) -> &'a str {
    let key = |o: &PolicyOption| [values.agreement_on_path(o.policy, start), values.agreement(o.policy), cosine(estimate, o.weights)];
    let mut best: Option<(usize, [f64; 3])> = None;
    for (i, o) in options.iter().enumerate() {
        let k = key(o);
        let better = match &best {
            None => true,
            Some((_, b)) => {
                let mut r = false;
                for j in 0..3 {
                    if k[j] > b[j] + 1e-12 {
                        r = true;
                        break;
                    }
                    if k[j] < b[j] - 1e-12 {
                        break;
                    }
                }
                r
            }
        };
        if better {
            best = Some((i, k));
        }
    }
    options[best.expect("at least one option").0].id
}

/// Draws from `P(a) ∝ exp(beta * value(a))`.
pub fn softmax_choice(options: &[(Action, f64)], beta: f64, rng: &mut impl Rng) -> Action {
    let max = options.iter().map(|o| o.1).fold(f64::NEG_INFINITY, f64::max);
    let weights: Vec<f64> = options.iter().map(|o| (beta * (o.1 - max)).exp()).collect();
    let total: f64 = weights.iter().sum();
    let mut u = rng.random::<f64>() * total;
    for (o, w) in options.iter().zip(&weights) {
        if u < *w {
            return o.0;
        }
        u -= w;
    }
    options.last().expect("at least one option").0
}

/// The option whose weights are closest in cosine to `estimate`; ties to the first.
pub fn closest<'a>(estimate: &[f64], options: &'a [(String, Vec<f64>)]) -> &'a str {
    let mut best = 0;
    let mut best_c = f64::NEG_INFINITY;
    for (i, (_, w)) in options.iter().enumerate() {
        let c = cosine(estimate, w);
        if c > best_c + 1e-12 {
            best = i;
            best_c = c;
        }
    }
    &options[best].0
}

/// Scales whose items follow the learner's confidence rather than its performance.
pub const CONFIDENCE_SCALES: [&str; 3] = ["learning", "communication", "application"];

/// What the questionnaire rule needs to know of a participant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SurveySignal {
    /// Uniform answers (the random bot).
    Random,
    /// Confidence 0..1 and mean performance ratio.
    Learner { confidence: f64, performance: f64 },
}

pub fn survey_answers(items: &[SurveyItem], min: i64, max: i64, signal: SurveySignal, rng: &mut impl Rng) -> BTreeMap<String, i64> {
    let span = (max - min) as f64;
    items
        .iter()
        .map(|item| {
            if let Some(pass) = item.attention.as_ref().and_then(|p| p.first()) {
                return (item.id.clone(), *pass);
            }
            let x = match signal {
                SurveySignal::Random => rng.random_range(min..=max),
                SurveySignal::Learner { confidence, performance } => {
                    let level = if CONFIDENCE_SCALES.contains(&item.scale.as_str()) { 0.15 + 0.7 * confidence.clamp(0.0, 1.0) } else { 0.35 + 0.3 * performance.clamp(0.0, 1.0) };
                    let noisy = min as f64 + level * span + standard_normal(rng) * 0.8 * span / 6.0;
                    let v = (noisy.round() as i64).clamp(min, max);
                    if item.reverse { min + max - v } else { v }
                }
            };
            (item.id.clone(), x)
        })
        .collect()
}

/// A careless participant's questionnaire: each answer, with chance `careless`, replaced by
/// one drawn uniformly from the scale without reading the item (attention checks too, which
/// then mostly fail). From its own generator, so the careful answers stay as they were.
pub fn careless_answers(answers: BTreeMap<String, i64>, min: i64, max: i64, careless: f64, rng: &mut impl Rng) -> BTreeMap<String, i64> {
    if careless <= 0.0 {
        return answers;
    }
    answers.into_iter().map(|(id, v)| if rng.random::<f64>() < careless { (id, rng.random_range(min..=max)) } else { (id, v) }).collect()
}
