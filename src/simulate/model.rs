//! A compact, precomputed view of the game for learners that solve it thousands of times.
//!
//! [`crate::game::Solver`] builds a full policy table (with tie-breaking and feature counts)
//! for one weight vector. Bayesian IRL needs only values, for a few thousand weight vectors,
//! over the few states reachable from the contexts at hand. A [`Graph`] enumerates those
//! states once, with every joint action's successor and which features it switches on, so
//! that one backward-induction pass is a tight loop of additions. Values do not depend on
//! how ties are broken, so `V` and `Q` agree with `Solver::solve` exactly (tested).

use crate::game::{Action, JointAction, State, joint_actions, step};
use std::collections::{HashMap, HashSet};

/// One joint action out of a state: the human and robot feature that fire (index `dim` is
/// "no feature": an idle agent or a collision) and the successor's index.
#[derive(Debug, Clone, Copy)]
pub struct Edge {
    pub joint: JointAction,
    pub human_feature: u8,
    pub robot_feature: u8,
    pub next: u32,
}

/// Every state reachable from some start states, successors before predecessors.
#[derive(Debug, Clone)]
pub struct Graph {
    kinds: usize,
    dim: usize,
    gamma: f64,
    states: Vec<State>,
    index: HashMap<State, u32>,
    /// Edges of state `i` are `edges[first[i]..first[i + 1]]`, in SPEC's enumeration order.
    first: Vec<u32>,
    edges: Vec<Edge>,
}

impl Graph {
    /// The states reachable (by any joint actions) from `starts`.
    pub fn reachable(kinds: usize, gamma: f64, starts: impl IntoIterator<Item = State>) -> Graph {
        let mut seen: HashSet<State> = HashSet::new();
        let mut stack: Vec<State> = Vec::new();
        for s in starts {
            if seen.insert(s.clone()) {
                stack.push(s);
            }
        }
        while let Some(s) = stack.pop() {
            for a in joint_actions(&s) {
                let n = step(&s, a).next;
                if seen.insert(n.clone()) {
                    stack.push(n);
                }
            }
        }
        let mut states: Vec<State> = seen.into_iter().collect();
        // Steps left ascending: every successor comes before its predecessors.
        states.sort_by(|a, b| (a.steps_left, &a.counts).cmp(&(b.steps_left, &b.counts)));
        let index: HashMap<State, u32> = states.iter().enumerate().map(|(i, s)| (s.clone(), i as u32)).collect();
        let dim = 2 * kinds + 1;
        let mut first = Vec::with_capacity(states.len() + 1);
        let mut edges = Vec::new();
        for s in &states {
            first.push(edges.len() as u32);
            for a in joint_actions(s) {
                let out = step(s, a);
                let (mut hf, mut rf) = (dim as u8, dim as u8);
                if !out.collision {
                    if let Action::Pick(i) = a.human {
                        hf = i as u8;
                    }
                    if let Action::Pick(i) = a.robot {
                        rf = (kinds + i) as u8;
                    }
                }
                edges.push(Edge { joint: a, human_feature: hf, robot_feature: rf, next: index[&out.next] });
            }
        }
        first.push(edges.len() as u32);
        Graph { kinds, dim, gamma, states, index, first, edges }
    }

    pub fn len(&self) -> usize {
        self.states.len()
    }

    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    pub fn kinds(&self) -> usize {
        self.kinds
    }

    pub fn dim(&self) -> usize {
        self.dim
    }

    pub fn gamma(&self) -> f64 {
        self.gamma
    }

    pub fn edge_count(&self) -> usize {
        self.edges.len()
    }

    pub fn state_index(&self, s: &State) -> Option<usize> {
        self.index.get(s).map(|&i| i as usize)
    }

    pub fn state(&self, i: usize) -> &State {
        &self.states[i]
    }

    /// Global indices of the edges of state `i`.
    pub fn edge_range(&self, i: usize) -> std::ops::Range<usize> {
        self.first[i] as usize..self.first[i + 1] as usize
    }

    pub fn edges(&self, i: usize) -> &[Edge] {
        &self.edges[self.first[i] as usize..self.first[i + 1] as usize]
    }

    /// The edge of joint action `a` in state `i`.
    pub fn edge_of(&self, i: usize, a: JointAction) -> Option<usize> {
        let lo = self.first[i] as usize;
        self.edges(i).iter().position(|e| e.joint == a).map(|p| lo + p)
    }

    pub fn edge(&self, e: usize) -> &Edge {
        &self.edges[e]
    }

    /// The weights with a trailing 0 at index `dim`, the "no feature" slot of [`Edge`].
    pub fn padded(&self, w: &[f64]) -> Vec<f64> {
        assert_eq!(w.len(), self.dim, "weight vector of the feature dimension");
        let mut x = w.to_vec();
        x.push(0.0);
        x
    }

    /// Immediate reward of an edge under padded weights.
    #[inline]
    pub fn reward(&self, wx: &[f64], e: &Edge) -> f64 {
        wx[e.human_feature as usize] + wx[e.robot_feature as usize] + wx[self.dim - 1]
    }

    /// `Q(s, a) = R + gamma V(s')` of an edge, given the values.
    #[inline]
    pub fn q(&self, wx: &[f64], values: &[f64], e: &Edge) -> f64 {
        self.reward(wx, e) + self.gamma * values[e.next as usize]
    }

    /// Optimal values `V*` of every state under padded weights `wx`, into `out`.
    pub fn values_into(&self, wx: &[f64], out: &mut [f64]) {
        debug_assert_eq!(out.len(), self.states.len());
        let step_w = wx[self.dim - 1];
        for i in 0..self.states.len() {
            let (lo, hi) = (self.first[i] as usize, self.first[i + 1] as usize);
            if lo == hi {
                out[i] = 0.0;
                continue;
            }
            let mut best = f64::NEG_INFINITY;
            for e in &self.edges[lo..hi] {
                let q = wx[e.human_feature as usize] + wx[e.robot_feature as usize] + step_w + self.gamma * out[e.next as usize];
                if q > best {
                    best = q;
                }
            }
            out[i] = best;
        }
    }

    pub fn values(&self, w: &[f64]) -> Vec<f64> {
        let mut v = vec![0.0; self.states.len()];
        self.values_into(&self.padded(w), &mut v);
        v
    }
}

/// Action values of the human alone, from joint action values: the human assumes the robot
/// plays its half of the joint action the human believes optimal (the argmax of `q_joint`;
/// ties to the larger immediate reward, then fewer idle agents, then the first in order, as
/// SPEC's tie rule). Returns `(human action, value)` for each legal human action, in order.
pub fn human_values(edges: &[Edge], q_joint: &[f64], reward: &[f64]) -> Vec<(Action, f64)> {
    believed_and_human_values(edges, q_joint, reward).1
}

/// [`human_values`] and the joint action the human believes optimal.
pub fn believed_and_human_values(edges: &[Edge], q_joint: &[f64], reward: &[f64]) -> (JointAction, Vec<(Action, f64)>) {
    let tol = 1e-9;
    let mut best = 0usize;
    for i in 1..edges.len() {
        let (q, r, b) = (q_joint[i], reward[i], best);
        let better = if q > q_joint[b] + tol {
            true
        } else if q < q_joint[b] - tol {
            false
        } else if r > reward[b] + tol {
            true
        } else if r < reward[b] - tol {
            false
        } else {
            edges[i].joint.idle_agents() < edges[b].joint.idle_agents()
        };
        if better {
            best = i;
        }
    }
    let robot = edges[best].joint.robot;
    (edges[best].joint, edges.iter().zip(q_joint).filter(|(e, _)| e.joint.robot == robot).map(|(e, &q)| (e.joint.human, q)).collect())
}
