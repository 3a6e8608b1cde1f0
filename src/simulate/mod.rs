//! Simulated participants: bots that take part in the study through the real
//! HTTP JSON API, so that the data they leave is exactly the data a person would leave, and a
//! pilot prediction of the study's results from them.
//!
//! - [`model`]: a precomputed game graph for fast repeated backward induction.
//! - [`irl`]: Bayesian IRL (Ramachandran and Amir, 2007), the demonstration learner.
//! - [`bounded`]: the bounded learners (complexity noise, memory, limited-depth planning).
//! - [`learner`]: teaching material in, game values, weight estimate and confidence out.
//! - [`player`]: softmax play, the strategy answer, the questionnaire rule.
//! - [`population`]: how the bots differ: each draws its own parameters.
//! - [`power`]: power of the declared hypotheses from replications of simulated studies.
//! - [`report`]: the prediction table (its statistics are `crate::analysis`'s).
//! - [`driver`]: the only module that speaks HTTP.
//!
//! Reproducibility: every choice a bot makes comes from a `ChaCha8Rng` seeded by the run's
//! seed with the participant's index as its stream; participants are enrolled one after the
//! other in index order (so a seeded server assigns the same conditions and option orders),
//! then run concurrently.

pub mod bounded;
pub mod driver;
pub mod irl;
pub mod learner;
pub mod model;
pub mod player;
pub mod population;
pub mod power;
pub mod report;

#[cfg(test)]
mod tests;

use std::fmt;
use std::str::FromStr;

/// Which kind of simulated participant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BotKind {
    /// The demonstration learner (Bayesian IRL) in demonstration conditions, the score-sheet
    /// learner in the explicit condition.
    Learner,
    /// Uniform random actions, strategy choices and answers.
    Random,
    /// Plays the human half of `pi*` of the true configuration and names it: a test oracle.
    Optimal,
}

impl FromStr for BotKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "learner" => Ok(BotKind::Learner),
            "random" => Ok(BotKind::Random),
            "optimal" => Ok(BotKind::Optimal),
            _ => Err(format!("unknown bot {s:?}: use learner, random or optimal")),
        }
    }
}

impl fmt::Display for BotKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            BotKind::Learner => "learner",
            BotKind::Random => "random",
            BotKind::Optimal => "optimal",
        })
    }
}

/// How a run's bots behave.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    pub participants: usize,
    pub seed: u64,
    pub concurrency: usize,
    pub bot: BotKind,
    pub irl: irl::IrlParams,
    /// The learners' mind. A bounded learner's complexity noise, memory and planning depth
    /// are each bot's own draw from `population`; only `episodic` is taken from here.
    pub model: learner::LearnerModel,
    /// Where each bot's parameters come from (play rationality, bounds, reading errors,
    /// decision time, carelessness).
    pub population: population::Population,
}

impl SimConfig {
    /// The parameters of the bot of `index`: drawn from the population. The ideal learner
    /// and the test oracles take the population as given, so a run of them asks for a fixed
    /// one ([`population::Population::fixed`]) to stay the run it was.
    pub fn parameters(&self, index: usize) -> population::BotParameters {
        self.population.draw(self.seed, index)
    }

    /// The mind of a bot with parameters `p`.
    pub fn model_of(&self, p: &population::BotParameters) -> learner::LearnerModel {
        match self.model {
            learner::LearnerModel::Ideal => learner::LearnerModel::Ideal,
            learner::LearnerModel::Bounded(b) => learner::LearnerModel::Bounded(bounded::Bounds {
                complexity_noise: p.complexity_noise,
                memory: p.memory.map(|m| m as usize),
                plan_depth: p.plan_depth,
                episodic: b.episodic,
            }),
        }
    }
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            participants: 40,
            seed: 1,
            concurrency: 16,
            bot: BotKind::Learner,
            irl: irl::IrlParams::default(),
            model: learner::LearnerModel::default(),
            population: population::Population::default(),
        }
    }
}
