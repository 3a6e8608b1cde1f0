//! The table clean-up game as a two-player Markov game (SPEC section 1).
//!
//! Plain values in, plain values out: nothing here knows about HTTP, SQL or files.

mod solver;

pub use solver::{PolicyTable, RolloutStep, Solver, robot_reply};

use serde::{Deserialize, Serialize};
use std::fmt;

/// Ties in values closer than this are treated as equal when choosing `pi*`.
pub const TIE_TOLERANCE: f64 = 1e-9;

/// Errors a researcher can act on: each says which value is wrong and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GameError {
    #[error("the study needs at least one object kind")]
    NoKinds,
    #[error("object kind {0:?} is listed twice")]
    DuplicateKind(String),
    #[error("object kind names must be non-empty words of letters, digits, '_' or '-', got {0:?}")]
    BadKindName(String),
    #[error("unknown object kind {0:?} (the study's kinds are {1})")]
    UnknownKind(String, String),
    #[error("count for {kind:?} is {count}; counts must be between 0 and 255")]
    BadCount { kind: String, count: i64 },
    #[error("a context needs at least one object")]
    EmptyContext,
    #[error("expected {expected} counts (one per kind), got {got}")]
    WrongCountLength { expected: usize, got: usize },
    #[error("the horizon must be at least 1 step, got {0}")]
    BadHorizon(i64),
    #[error("weight vector has {got} entries, the features need {expected} (human per kind, robot per kind, step)")]
    WrongWeightLength { expected: usize, got: usize },
    #[error("weight {index} is not a finite number")]
    NonFiniteWeight { index: usize },
    #[error("discount gamma must be in (0, 1], got {0}")]
    BadGamma(f64),
    #[error("{agent} cannot pick a {kind}: none is left on the table")]
    NothingLeft { agent: &'static str, kind: String },
    #[error("unknown action {0:?}: use \"none\" or a kind name")]
    UnknownAction(String),
    #[error("the game is over: no action can be taken")]
    Terminal,
    #[error("state has {got} counts, the study has {expected} kinds")]
    StateShape { expected: usize, got: usize },
}

/// The ordered list of object kinds. Order matters: it fixes feature indices and tie-breaking.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Kinds(Vec<String>);

impl Kinds {
    pub fn new<S: Into<String>>(names: impl IntoIterator<Item = S>) -> Result<Self, GameError> {
        let names: Vec<String> = names.into_iter().map(Into::into).collect();
        if names.is_empty() {
            return Err(GameError::NoKinds);
        }
        for (i, n) in names.iter().enumerate() {
            let ok = !n.is_empty() && n != "none" && n.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
            if !ok {
                return Err(GameError::BadKindName(n.clone()));
            }
            if names[..i].contains(n) {
                return Err(GameError::DuplicateKind(n.clone()));
            }
        }
        Ok(Kinds(names))
    }
    pub fn len(&self) -> usize {
        self.0.len()
    }
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
    pub fn names(&self) -> &[String] {
        &self.0
    }
    pub fn name(&self, i: usize) -> &str {
        &self.0[i]
    }
    pub fn index(&self, name: &str) -> Result<usize, GameError> {
        self.0.iter().position(|n| n == name).ok_or_else(|| GameError::UnknownKind(name.to_string(), self.0.join(", ")))
    }
    /// Feature dimension `2K + 1`.
    pub fn feature_dim(&self) -> usize {
        2 * self.0.len() + 1
    }
    /// Parses `"none"` or a kind name.
    pub fn parse_action(&self, word: &str) -> Result<Action, GameError> {
        if word == "none" {
            return Ok(Action::None);
        }
        self.0.iter().position(|n| n == word).map(Action::Pick).ok_or_else(|| GameError::UnknownAction(word.to_string()))
    }
    pub fn action_name(&self, a: Action) -> &str {
        match a {
            Action::None => "none",
            Action::Pick(i) => &self.0[i],
        }
    }
    /// Counts from `(kind, count)` pairs; kinds not named are 0.
    pub fn counts_from_pairs<'a>(&self, pairs: impl IntoIterator<Item = (&'a str, i64)>) -> Result<Counts, GameError> {
        let mut c = vec![0u8; self.len()];
        for (k, n) in pairs {
            let i = self.index(k)?;
            if !(0..=255).contains(&n) {
                return Err(GameError::BadCount { kind: k.to_string(), count: n });
            }
            c[i] = n as u8;
        }
        Ok(Counts(c))
    }
}

/// Objects left per kind.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Counts(pub Vec<u8>);

impl Counts {
    pub fn total(&self) -> u32 {
        self.0.iter().map(|&c| c as u32).sum()
    }
    pub fn is_empty(&self) -> bool {
        self.0.iter().all(|&c| c == 0)
    }
    pub fn get(&self, i: usize) -> u8 {
        self.0[i]
    }
}

/// One Markov game instance: start counts and a horizon.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Context {
    pub counts: Counts,
    pub horizon: u32,
}

impl Context {
    /// A context with SPEC's default horizon: the total number of objects.
    pub fn new(kinds: &Kinds, counts: Vec<u8>) -> Result<Self, GameError> {
        let h = counts.iter().map(|&c| c as u32).sum::<u32>();
        Self::with_horizon(kinds, counts, h as i64)
    }
    pub fn with_horizon(kinds: &Kinds, counts: Vec<u8>, horizon: i64) -> Result<Self, GameError> {
        if counts.len() != kinds.len() {
            return Err(GameError::WrongCountLength { expected: kinds.len(), got: counts.len() });
        }
        if counts.iter().all(|&c| c == 0) {
            return Err(GameError::EmptyContext);
        }
        if !(1..=u16::MAX as i64).contains(&horizon) {
            return Err(GameError::BadHorizon(horizon));
        }
        Ok(Context { counts: Counts(counts), horizon: horizon as u32 })
    }
    pub fn start(&self) -> State {
        State { counts: self.counts.clone(), steps_left: self.horizon }
    }
}

/// Remaining counts plus steps left. Ordered by (counts, steps left), SPEC's processing order.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct State {
    pub counts: Counts,
    pub steps_left: u32,
}

impl State {
    pub fn is_terminal(&self) -> bool {
        self.steps_left == 0 || self.counts.is_empty()
    }
}

/// One agent's choice. `None` sorts before every kind, kinds in list order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Action {
    None,
    Pick(usize),
}

impl Action {
    pub fn is_idle(self) -> bool {
        matches!(self, Action::None)
    }
}

/// Human and robot choices taken together.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct JointAction {
    pub human: Action,
    pub robot: Action,
}

impl JointAction {
    pub fn collides(self) -> bool {
        matches!((self.human, self.robot), (Action::Pick(a), Action::Pick(b)) if a == b)
    }
    pub fn idle_agents(self) -> u8 {
        self.human.is_idle() as u8 + self.robot.is_idle() as u8
    }
}

/// Actions open to one agent in a state, in SPEC's order (`none` first, then kinds).
pub fn legal_actions(state: &State) -> Vec<Action> {
    let mut v = vec![Action::None];
    for (i, &c) in state.counts.0.iter().enumerate() {
        if c > 0 {
            v.push(Action::Pick(i));
        }
    }
    v
}

/// Every legal joint action, human outer, robot inner. Empty in a terminal state.
pub fn joint_actions(state: &State) -> Vec<JointAction> {
    if state.is_terminal() {
        return Vec::new();
    }
    let own = legal_actions(state);
    let mut v = Vec::with_capacity(own.len() * own.len());
    for &h in &own {
        for &r in &own {
            v.push(JointAction { human: h, robot: r });
        }
    }
    v
}

/// Checks that an action is possible in `state` (used for the human's move in a live game).
pub fn check_action(kinds: &Kinds, state: &State, agent: &'static str, a: Action) -> Result<(), GameError> {
    if state.counts.0.len() != kinds.len() {
        return Err(GameError::StateShape { expected: kinds.len(), got: state.counts.0.len() });
    }
    if state.is_terminal() {
        return Err(GameError::Terminal);
    }
    if let Action::Pick(i) = a {
        if i >= kinds.len() {
            return Err(GameError::UnknownAction(format!("kind #{i}")));
        }
        if state.counts.0[i] == 0 {
            return Err(GameError::NothingLeft { agent, kind: kinds.name(i).to_string() });
        }
    }
    Ok(())
}

/// What one step did: the next state and the feature vector `phi(s, a_h, a_r)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    pub next: State,
    pub collision: bool,
    pub features: Vec<f64>,
}

/// The transition and features. The caller guarantees legality (see [`check_action`]).
pub fn step(state: &State, a: JointAction) -> Outcome {
    let k = state.counts.0.len();
    let mut features = vec![0.0; 2 * k + 1];
    let mut counts = state.counts.clone();
    let collision = a.collides();
    if !collision {
        if let Action::Pick(i) = a.human {
            counts.0[i] -= 1;
            features[i] = 1.0;
        }
        if let Action::Pick(i) = a.robot {
            counts.0[i] -= 1;
            features[k + i] = 1.0;
        }
    }
    features[2 * k] = 1.0;
    Outcome { next: State { counts, steps_left: state.steps_left - 1 }, collision, features }
}

/// A weight vector over the `2K+1` features, checked against the kinds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Weights(Vec<f64>);

impl Weights {
    pub fn new(kinds: &Kinds, w: Vec<f64>) -> Result<Self, GameError> {
        Self::with_dim(kinds.feature_dim(), w)
    }
    pub fn with_dim(dim: usize, w: Vec<f64>) -> Result<Self, GameError> {
        if w.len() != dim {
            return Err(GameError::WrongWeightLength { expected: dim, got: w.len() });
        }
        if let Some(index) = w.iter().position(|x| !x.is_finite()) {
            return Err(GameError::NonFiniteWeight { index });
        }
        Ok(Weights(w))
    }
    pub fn as_slice(&self) -> &[f64] {
        &self.0
    }
    pub fn dot(&self, phi: &[f64]) -> f64 {
        dot(&self.0, phi)
    }
    /// Reward per kind for each agent and the step cost, as a score sheet shows it.
    pub fn human(&self, kind: usize) -> f64 {
        self.0[kind]
    }
    pub fn robot(&self, kind: usize) -> f64 {
        self.0[self.0.len() / 2 + kind]
    }
    pub fn step_cost(&self) -> f64 {
        self.0[self.0.len() - 1]
    }
}

/// Discount factor in (0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Gamma(f64);

impl Gamma {
    pub fn new(g: f64) -> Result<Self, GameError> {
        if g.is_finite() && g > 0.0 && g <= 1.0 { Ok(Gamma(g)) } else { Err(GameError::BadGamma(g)) }
    }
    pub fn value(self) -> f64 {
        self.0
    }
}

impl Default for Gamma {
    fn default() -> Self {
        Gamma(1.0)
    }
}

pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl fmt::Display for Counts {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let parts: Vec<String> = self.0.iter().map(|c| c.to_string()).collect();
        write!(f, "({})", parts.join(", "))
    }
}

#[cfg(test)]
mod tests;
