//! The simulated participant's mind between teaching and game: from the round's teaching
//! material (exactly what the condition shows) to joint action values for the game, an
//! estimate of the weights (for the strategy question) and a confidence (for the
//! questionnaire). No HTTP here; the driver parses the API's JSON into these types.

use super::bounded::{Bounds, evidence, plan_values};
use super::irl::{Demonstration, IrlParams, Posterior, normalised, posterior, posterior_of};
use super::model::Graph;
use super::player::GameValues;
use crate::game::State;
use rand_chacha::ChaCha8Rng;

/// Which mind the learner bots have.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LearnerModel {
    /// Every demonstrated step is evidence at the same rationality, every demonstration is
    /// remembered, the score sheet is planned exactly, the strategy is named by cosine: the
    /// ideal learner, an upper bound.
    Ideal,
    /// The learners of [`super::bounded`].
    Bounded(Bounds),
}

impl Default for LearnerModel {
    fn default() -> Self {
        LearnerModel::Bounded(Bounds::default())
    }
}

/// What a round's teaching showed.
#[derive(Debug, Clone, PartialEq)]
pub enum Teaching {
    Demonstrations(Vec<Demonstration>),
    /// The score sheet's weights, in feature order (human per kind, robot per kind, step).
    ScoreSheet(Vec<f64>),
}

/// Figures of one posterior, as reports need them.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PosteriorStats {
    pub ms: f64,
    pub acceptance: f64,
    pub burn_in_acceptance: f64,
    pub concentration: f64,
    pub steps: usize,
    pub samples: usize,
}

impl PosteriorStats {
    pub fn of(p: &Posterior) -> PosteriorStats {
        PosteriorStats {
            ms: p.elapsed.as_secs_f64() * 1e3,
            acceptance: p.acceptance,
            burn_in_acceptance: p.burn_in_acceptance,
            concentration: p.concentration(),
            steps: p.steps,
            samples: p.len(),
        }
    }
}

/// What the learner takes into the game.
#[derive(Debug, Clone)]
pub struct Learned {
    pub values: GameValues,
    /// Unit-norm weight estimate: the posterior mean direction or the score sheet.
    pub estimate: Vec<f64>,
    /// 0..1: posterior concentration, 1 for a score sheet.
    pub confidence: f64,
    pub posterior: Option<PosteriorStats>,
}

/// Learns from the teaching material and prepares values over the game that starts at `start`.
pub fn learn(teaching: &Teaching, start: &State, kinds: usize, gamma: f64, params: &IrlParams, model: &LearnerModel, rng: &mut ChaCha8Rng) -> Learned {
    let graph = Graph::reachable(kinds, gamma, [start.clone()]);
    match teaching {
        Teaching::ScoreSheet(w) => Learned {
            values: match model {
                LearnerModel::Bounded(Bounds { plan_depth: Some(d), .. }) => plan_values(graph, w, *d),
                _ => GameValues::from_weights(graph, w),
            },
            estimate: normalised(w).unwrap_or_else(|| w.clone()),
            // The weights are read, not inferred: no uncertainty about them to report.
            confidence: 1.0,
            posterior: None,
        },
        Teaching::Demonstrations(demos) => {
            let p = match model {
                LearnerModel::Ideal => posterior(demos, kinds, gamma, params, rng),
                LearnerModel::Bounded(b) => posterior_of(&evidence(demos, params.beta, b), kinds, gamma, params, rng),
            };
            Learned { values: GameValues::from_posterior(graph, &p), estimate: p.mean_direction(), confidence: p.concentration(), posterior: Some(PosteriorStats::of(&p)) }
        }
    }
}
