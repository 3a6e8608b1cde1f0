//! Bounded learners: what makes a simulated participant differ from the ideal
//! Bayesian observer and the exact planner, so that the conditions can come out differently.
//! Pure functions; the parameters come from the command line and are assumptions, not
//! estimates (docs/researcher-guide.md, section 7, says where each comes from).
//!
//! - **Complexity noise and episodes** (demonstration conditions). The learner attributes to
//!   demonstration `d` the rationality `beta_d = beta / (1 + lambda (N_d - 1))`, `N_d` the
//!   objects on the table at its start, and weighs it as one episode: each of its `L_d` steps
//!   carries weight `1 / L_d`, so the demonstration's log-likelihood is the mean over its
//!   steps. A crowded demonstration is therefore weaker evidence, and a long one is not
//!   stronger because of its length.
//! - **Bounded memory**: only the last `M` demonstrations of the round (in the order shown)
//!   enter the likelihood.
//! - **Limited-depth planning** (explicit condition). The score-sheet learner does not solve
//!   the joint game. It assumes the robot takes, every step, the kind with the highest robot
//!   reward on the sheet (nothing when no robot reward is positive: a level-0 partner of
//!   level-k models) and chooses its own action by a `D`-step lookahead against that partner
//!   (its own later moves optimal within the lookahead, nothing counted beyond it).

use super::irl::{Demonstration, Evidence};
use super::model::Graph;
use super::player::GameValues;
use crate::game::{Action, JointAction, State};

/// The parameters of the bounded learners.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Bounds {
    /// `lambda` of `beta_d = beta / (1 + lambda (N_d - 1))`; 0: every demonstration alike.
    pub complexity_noise: f64,
    /// Demonstrations remembered, the last ones shown; `None`: all.
    pub memory: Option<usize>,
    /// Lookahead of the score-sheet learner against the level-0 partner; `None`: the exact
    /// joint solution (the ideal planner).
    pub plan_depth: Option<u32>,
    /// One episode per demonstration (its steps weigh `1 / L_d`); `false`: every step counts
    /// fully, as for the ideal learner.
    pub episodic: bool,
}

impl Default for Bounds {
    /// The assumptions of the default run (the guide gives the reasons): `beta` halves from
    /// a one-object table to a five-object one, three demonstrations fit in memory (the low
    /// end of the three to five chunks of working memory), and one step of lookahead beyond
    /// the current move.
    fn default() -> Self {
        Bounds { complexity_noise: 0.25, memory: Some(3), plan_depth: Some(2), episodic: true }
    }
}

/// The rationality a complexity-noise learner attributes to a demonstration that starts with
/// `objects` objects on the table.
pub fn demonstration_beta(beta: f64, complexity_noise: f64, objects: u32) -> f64 {
    beta / (1.0 + complexity_noise * (objects.max(1) - 1) as f64)
}

/// The remembered demonstrations, each with its rationality and step weight.
pub fn evidence<'a>(demos: &'a [Demonstration], beta: f64, b: &Bounds) -> Vec<Evidence<'a>> {
    let keep = b.memory.unwrap_or(demos.len()).min(demos.len());
    demos[demos.len() - keep..]
        .iter()
        .filter(|d| !d.steps.is_empty())
        .map(|d| Evidence {
            demonstration: d,
            beta: demonstration_beta(beta, b.complexity_noise, d.steps[0].0.counts.total()),
            step_weight: if b.episodic { 1.0 / d.steps.len() as f64 } else { 1.0 },
        })
        .collect()
}

/// The level-0 partner: the robot's kind with the highest positive weight still on the
/// table (the first such kind on a tie), else nothing.
pub fn level0_robot(w: &[f64], s: &State) -> Action {
    let kinds = s.counts.0.len();
    let mut best = Action::None;
    let mut best_w = 0.0;
    for k in 0..kinds {
        if s.counts.0[k] > 0 && w[kinds + k] > best_w {
            best = Action::Pick(k);
            best_w = w[kinds + k];
        }
    }
    best
}

/// The score-sheet learner's values over `graph`: for each state, its own actions' `depth`-step
/// lookahead values against the level-0 partner, and the joint action it believes will happen.
/// `w` is scaled to unit norm so that one play rationality means the same as for the others.
pub fn plan_values(graph: Graph, w: &[f64], depth: u32) -> GameValues {
    let unit = super::irl::normalised(w).unwrap_or_else(|| w.to_vec());
    let wx = graph.padded(&unit);
    let n = graph.len();
    // Each state's own-action options against the assumed robot move: (action, reward, next).
    let options: Vec<Vec<(Action, f64, usize)>> = (0..n)
        .map(|i| {
            let robot = level0_robot(&unit, graph.state(i));
            graph.edges(i).iter().filter(|e| e.joint.robot == robot).map(|e| (e.joint.human, graph.reward(&wx, e), e.next as usize)).collect()
        })
        .collect();
    // V_d for d = 0..depth - 1, one layer per extra step of lookahead.
    let mut v = vec![0.0; n];
    for _ in 1..depth.max(1) {
        let next: Vec<f64> = options.iter().map(|o| o.iter().map(|&(_, r, j)| r + graph.gamma() * v[j]).fold(f64::NEG_INFINITY, f64::max)).collect();
        v = next.into_iter().map(|x| if x.is_finite() { x } else { 0.0 }).collect();
    }
    let mut human = Vec::with_capacity(n);
    let mut believed = Vec::with_capacity(n);
    for (i, o) in options.iter().enumerate() {
        let hv: Vec<(Action, f64)> = o.iter().map(|&(a, r, j)| (a, r + graph.gamma() * v[j])).collect();
        // Ties: the larger immediate reward, then acting over waiting, then the first.
        let mut best: Option<usize> = None;
        for (k, &(a, r, _)) in o.iter().enumerate() {
            best = match best {
                None => Some(k),
                Some(b) => {
                    let (qb, qk) = (hv[b].1, hv[k].1);
                    let better = if qk > qb + 1e-9 {
                        true
                    } else if qk < qb - 1e-9 {
                        false
                    } else if r > o[b].1 + 1e-9 {
                        true
                    } else if r < o[b].1 - 1e-9 {
                        false
                    } else {
                        o[b].0.is_idle() && !a.is_idle()
                    };
                    Some(if better { k } else { b })
                }
            };
        }
        believed.push(best.map(|b| JointAction { human: o[b].0, robot: level0_robot(&unit, graph.state(i)) }));
        human.push(hv);
    }
    GameValues::from_parts(graph, human, believed)
}
