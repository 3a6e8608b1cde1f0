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
//! **Strategy question.** The configuration (option) whose weights are closest in cosine to
//! the learner's estimate: the posterior mean direction or the score sheet's weights.
//!
//! **Questionnaire** (`survey_answers`): each item gets a latent level in 0..1, mapped to the
//! scale, plus normal noise (sd 0.8 points on a 7-point scale), rounded and clamped; reverse
//! items get `min + max - x`. Items of the paper's teaching scales (`learning`,
//! `communication`, `application`) follow the learner's confidence (0.15 + 0.7 c; c = the
//! posterior concentration, 1 for a score sheet); every other scale is neutral-ish and
//! follows the round's performance (0.35 + 0.3 p, p = mean performance ratio clamped to 0..1).
//! The random bot answers uniformly.

use super::irl::{Posterior, cosine, normalised, standard_normal};
use super::model::{Graph, human_values};
use crate::game::{Action, State};
use crate::study::SurveyItem;
use rand::Rng;
use std::collections::BTreeMap;

/// Joint action values over one game's states, and the immediate rewards, per edge.
#[derive(Debug, Clone)]
pub struct GameValues {
    pub graph: Graph,
    q: Vec<f64>,
    reward: Vec<f64>,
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

    fn build(graph: Graph, w: &[f64], values: &[f64]) -> GameValues {
        let wx = graph.padded(w);
        let mut q = Vec::with_capacity(graph.edge_count());
        let mut reward = Vec::with_capacity(graph.edge_count());
        for i in 0..graph.len() {
            for e in graph.edges(i) {
                reward.push(graph.reward(&wx, e));
                q.push(graph.q(&wx, values, e));
            }
        }
        GameValues { graph, q, reward }
    }

    /// The human's own action values in `s` (see the module text).
    pub fn human_values(&self, s: &State) -> Option<Vec<(Action, f64)>> {
        let i = self.graph.state_index(s)?;
        let edges = self.graph.edges(i);
        if edges.is_empty() {
            return None;
        }
        let r = self.graph.edge_range(i);
        Some(human_values(edges, &self.q[r.clone()], &self.reward[r]))
    }

    /// A softmax choice of the human's action.
    pub fn choose(&self, s: &State, rationality: f64, rng: &mut impl Rng) -> Option<Action> {
        let hv = self.human_values(s)?;
        Some(softmax_choice(&hv, rationality, rng))
    }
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
            let x = match signal {
                SurveySignal::Random => rng.random_range(min..=max),
                SurveySignal::Learner { confidence, performance } => {
                    let level = if CONFIDENCE_SCALES.contains(&item.scale.as_str()) {
                        0.15 + 0.7 * confidence.clamp(0.0, 1.0)
                    } else {
                        0.35 + 0.3 * performance.clamp(0.0, 1.0)
                    };
                    let noisy = min as f64 + level * span + standard_normal(rng) * 0.8 * span / 6.0;
                    let v = (noisy.round() as i64).clamp(min, max);
                    if item.reverse { min + max - v } else { v }
                }
            };
            (item.id.clone(), x)
        })
        .collect()
}
