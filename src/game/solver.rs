//! Backward induction over a dense table of states.
//!
//! Values depend only on (counts, steps left), never on the context a state came from, so
//! one table serves every context whose counts and horizon fit inside its bounds.

use super::{Action, Context, Counts, Gamma, JointAction, State, Weights, dot, joint_actions, step};

/// The bounds of a table: the largest count per kind and the largest number of steps left.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Solver {
    bound: Vec<u8>,
    max_steps: u32,
}

/// `pi*`, `V` and `mu(s, pi*(s))` for every state within the bounds.
#[derive(Debug, Clone)]
pub struct PolicyTable {
    bound: Vec<u8>,
    max_steps: u32,
    dim: usize,
    gamma: f64,
    weights: Vec<f64>,
    value: Vec<f64>,
    policy: Vec<Option<JointAction>>,
    mu: Vec<f64>,
}

/// One step of a rollout, as a demonstration shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct RolloutStep {
    pub state: State,
    pub action: JointAction,
    pub collision: bool,
    pub reward: f64,
    /// Plain (undiscounted) running sum of rewards: the score a participant sees.
    pub score: f64,
}

impl Solver {
    pub fn new(bound: Vec<u8>, max_steps: u32) -> Self {
        Solver { bound, max_steps }
    }

    /// The smallest table that holds every context given.
    pub fn covering<'a>(contexts: impl IntoIterator<Item = &'a Context>) -> Self {
        let mut bound: Vec<u8> = Vec::new();
        let mut max_steps = 0;
        for c in contexts {
            if bound.is_empty() {
                bound = vec![0; c.counts.0.len()];
            }
            for (b, &x) in bound.iter_mut().zip(&c.counts.0) {
                *b = (*b).max(x);
            }
            max_steps = max_steps.max(c.horizon);
        }
        Solver { bound, max_steps }
    }

    pub fn state_count(&self) -> usize {
        self.bound.iter().map(|&b| b as usize + 1).product::<usize>() * (self.max_steps as usize + 1)
    }

    /// Solves the game for `weights`. `tolerance` is the tie window for `pi*` (1e-9 for the
    /// robot's own weights, 1e-6 for a learner's numerically estimated ones).
    pub fn solve(&self, weights: &Weights, gamma: Gamma, tolerance: f64) -> PolicyTable {
        let dim = 2 * self.bound.len() + 1;
        assert_eq!(weights.as_slice().len(), dim, "weights checked against kinds at construction");
        let n = self.state_count();
        let mut t = PolicyTable {
            bound: self.bound.clone(),
            max_steps: self.max_steps,
            dim,
            gamma: gamma.value(),
            weights: weights.as_slice().to_vec(),
            value: vec![0.0; n],
            policy: vec![None; n],
            mu: vec![0.0; n * dim],
        };
        let per_layer = n / (self.max_steps as usize + 1);
        // Layer by layer in steps left: every successor lives in the layer below.
        for steps_left in 1..=self.max_steps {
            for ci in 0..per_layer {
                let counts = t.decode_counts(ci);
                let state = State { counts, steps_left };
                if state.is_terminal() {
                    continue;
                }
                let idx = steps_left as usize * per_layer + ci;
                let (best, q) = t.best_action(&state, tolerance);
                let out = step(&state, best);
                let next = t.index(&out.next).expect("successor inside the table");
                t.value[idx] = q;
                t.policy[idx] = Some(best);
                for d in 0..dim {
                    t.mu[idx * dim + d] = out.features[d] + t.gamma * t.mu[next * dim + d];
                }
            }
        }
        t
    }
}

impl PolicyTable {
    fn per_layer(&self) -> usize {
        self.bound.iter().map(|&b| b as usize + 1).product()
    }

    fn decode_counts(&self, mut ci: usize) -> Counts {
        // Mixed radix, last kind fastest, so that index order is lexicographic count order.
        let mut c = vec![0u8; self.bound.len()];
        for k in (0..self.bound.len()).rev() {
            let base = self.bound[k] as usize + 1;
            c[k] = (ci % base) as u8;
            ci /= base;
        }
        Counts(c)
    }

    /// The table index of a state, or `None` when it is outside the bounds.
    pub fn index(&self, s: &State) -> Option<usize> {
        if s.counts.0.len() != self.bound.len() || s.steps_left > self.max_steps {
            return None;
        }
        let mut ci = 0usize;
        for (k, &c) in s.counts.0.iter().enumerate() {
            if c > self.bound[k] {
                return None;
            }
            ci = ci * (self.bound[k] as usize + 1) + c as usize;
        }
        Some(s.steps_left as usize * self.per_layer() + ci)
    }

    pub fn contains(&self, s: &State) -> bool {
        self.index(s).is_some()
    }

    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    pub fn gamma(&self) -> f64 {
        self.gamma
    }

    fn idx(&self, s: &State) -> usize {
        self.index(s).unwrap_or_else(|| panic!("state {s:?} outside the solved table"))
    }

    /// Optimal value `V*(s)`; 0 in a terminal state.
    pub fn value(&self, s: &State) -> f64 {
        self.value[self.idx(s)]
    }

    /// `pi*(s)`, or `None` in a terminal state.
    pub fn policy(&self, s: &State) -> Option<JointAction> {
        self.policy[self.idx(s)]
    }

    /// `mu(s, pi*(s))`: discounted feature counts from `s` under `pi*`.
    pub fn mu_policy(&self, s: &State) -> &[f64] {
        let i = self.idx(s);
        &self.mu[i * self.dim..(i + 1) * self.dim]
    }

    /// `mu(s, a)`: take `a`, then follow `pi*`.
    pub fn mu(&self, s: &State, a: JointAction) -> Vec<f64> {
        let out = step(s, a);
        let next = self.mu_policy(&out.next);
        out.features.iter().zip(next).map(|(f, m)| f + self.gamma * m).collect()
    }

    /// `Q(s, a) = R(s, a) + gamma V(s')`.
    pub fn q(&self, s: &State, a: JointAction) -> f64 {
        let out = step(s, a);
        dot(&self.weights, &out.features) + self.gamma * self.value(&out.next)
    }

    pub fn reward(&self, s: &State, a: JointAction) -> f64 {
        dot(&self.weights, &step(s, a).features)
    }

    /// SPEC's choice: the best Q; within `tolerance`, the larger immediate reward, then fewer
    /// idle agents, then the first in enumeration order.
    fn best_action(&self, s: &State, tolerance: f64) -> (JointAction, f64) {
        let scored: Vec<(JointAction, f64, f64)> = joint_actions(s)
            .into_iter()
            .map(|a| {
                let out = step(s, a);
                let r = dot(&self.weights, &out.features);
                let q = r + self.gamma * self.value[self.idx(&out.next)];
                (a, q, r)
            })
            .collect();
        let best_q = scored.iter().map(|x| x.1).fold(f64::NEG_INFINITY, f64::max);
        let mut best: Option<&(JointAction, f64, f64)> = None;
        for cand in scored.iter().filter(|x| x.1 >= best_q - tolerance) {
            best = match best {
                None => Some(cand),
                Some(b) => {
                    let better = if cand.2 > b.2 + tolerance {
                        true
                    } else if cand.2 < b.2 - tolerance {
                        false
                    } else {
                        cand.0.idle_agents() < b.0.idle_agents()
                    };
                    Some(if better { cand } else { b })
                }
            };
        }
        let b = best.expect("a non-terminal state has at least one joint action");
        (b.0, b.1)
    }

    /// The full noiseless rollout of `pi*` from a context's start state.
    pub fn rollout(&self, context: &Context) -> Vec<RolloutStep> {
        let mut s = context.start();
        let mut score = 0.0;
        let mut steps = Vec::new();
        while let Some(a) = self.policy(&s) {
            let out = step(&s, a);
            let reward = dot(&self.weights, &out.features);
            score += reward;
            steps.push(RolloutStep { state: s.clone(), action: a, collision: out.collision, reward, score });
            s = out.next;
        }
        steps
    }

    /// Value under `weights` of following this table's policy from `s` (policy evaluation
    /// through the stored feature counts, so no second solve is needed).
    pub fn value_under(&self, weights: &[f64], s: &State) -> f64 {
        dot(weights, self.mu_policy(s))
    }

    /// Every state of the table in SPEC's processing order: (counts, steps left) ascending.
    pub fn states_in_order(&self) -> Vec<State> {
        let per_layer = self.per_layer();
        let mut v = Vec::with_capacity(self.value.len());
        for ci in 0..per_layer {
            let counts = self.decode_counts(ci);
            for steps_left in 0..=self.max_steps {
                v.push(State { counts: counts.clone(), steps_left });
            }
        }
        v
    }
}

/// The robot's half of the optimal joint action: what it plays in a live game.
pub fn robot_reply(table: &PolicyTable, s: &State) -> Option<Action> {
    table.policy(s).map(|a| a.robot)
}
