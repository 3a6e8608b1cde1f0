//! Bayesian inverse reinforcement learning (Ramachandran and Amir, 2007) over the game's
//! linear rewards, as the demonstration learner of a simulated participant.
//!
//! - **Likelihood**: each demonstrated joint action `a` in state `s` is Boltzmann-rational,
//!   `P(a | s, w) = exp(beta Q_w(s, a)) / sum_b exp(beta Q_w(s, b))`, over every legal joint
//!   action `b` of `s`; steps are independent. `Q_w` is the optimal joint action value under
//!   `w` (backward induction over a precomputed [`Graph`]: the same values `Solver::solve`
//!   gives).
//! - **Prior**: uniform on the unit sphere of the `2K+1` feature weights. A positive
//!   rescaling of `w` leaves the optimal policy unchanged, so the sphere loses nothing and
//!   makes `beta` mean the same thing for every sample.
//! - **Sampler**: random-walk Metropolis on the sphere (`w' = normalise(w + sigma * z)`, `z`
//!   standard normal: a symmetric proposal, so the acceptance ratio is the likelihood
//!   ratio), seeded `ChaCha8Rng`. It starts from the likeliest of 64 prior draws, adapts
//!   `sigma` towards a 30 % acceptance during burn-in only, then keeps every `thin`-th state.
//!   The acceptance rate reported is that of the sampling phase.

use super::model::Graph;
use crate::game::{JointAction, State};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::time::{Duration, Instant};

/// One demonstration as the learner sees it: the states and the joint actions shown.
#[derive(Debug, Clone, PartialEq)]
pub struct Demonstration {
    pub steps: Vec<(State, JointAction)>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IrlParams {
    /// Rationality the learner assumes of the demonstrator (unit-norm weights).
    pub beta: f64,
    pub burn_in: usize,
    pub samples: usize,
    pub thin: usize,
    /// Initial random-walk step size (adapted during burn-in).
    pub step: f64,
}

impl Default for IrlParams {
    fn default() -> Self {
        IrlParams { beta: 10.0, burn_in: 1000, samples: 4000, thin: 4, step: 0.3 }
    }
}

/// The sampled posterior over unit weight vectors.
#[derive(Debug, Clone)]
pub struct Posterior {
    pub dim: usize,
    /// Kept samples, `dim` numbers each.
    pub samples: Vec<f64>,
    /// Mean of the kept unit samples (its length is the concentration).
    pub mean: Vec<f64>,
    /// Acceptance rate of the sampling phase (after burn-in).
    pub acceptance: f64,
    pub burn_in_acceptance: f64,
    pub step: f64,
    /// Demonstrated steps the likelihood used.
    pub steps: usize,
    pub elapsed: Duration,
}

impl Posterior {
    pub fn len(&self) -> usize {
        self.samples.len() / self.dim
    }

    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    pub fn sample(&self, i: usize) -> &[f64] {
        &self.samples[i * self.dim..(i + 1) * self.dim]
    }

    /// Mean resultant length of the unit samples: 1 when they all agree, near 0 when they
    /// spread over the sphere. The learner's confidence.
    pub fn concentration(&self) -> f64 {
        norm(&self.mean)
    }

    /// The posterior mean direction (unit vector; the mean itself when it is ~0).
    pub fn mean_direction(&self) -> Vec<f64> {
        normalised(&self.mean).unwrap_or_else(|| self.mean.clone())
    }

    /// Posterior-mean optimal values `E[V_w(s)]` over `g`'s states. With the mean weights
    /// `w_bar`, `E[Q_w(s, a)] = R_{w_bar}(s, a) + gamma E[V_w(s')]`, since `R` is linear in `w`.
    pub fn mean_values(&self, g: &Graph) -> Vec<f64> {
        let mut sum = vec![0.0; g.len()];
        let mut v = vec![0.0; g.len()];
        for i in 0..self.len() {
            g.values_into(&g.padded(self.sample(i)), &mut v);
            for (s, x) in sum.iter_mut().zip(&v) {
                *s += x;
            }
        }
        let n = self.len().max(1) as f64;
        sum.iter().map(|s| s / n).collect()
    }
}

pub fn norm(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum::<f64>().sqrt()
}

pub fn normalised(x: &[f64]) -> Option<Vec<f64>> {
    let n = norm(x);
    (n > 1e-12).then(|| x.iter().map(|v| v / n).collect())
}

pub fn cosine(a: &[f64], b: &[f64]) -> f64 {
    let d: f64 = a.iter().zip(b).map(|(x, y)| x * y).sum();
    let n = norm(a) * norm(b);
    if n > 0.0 { d / n } else { 0.0 }
}

/// A standard normal draw (Box-Muller; `rand_distr` is not a dependency).
pub fn standard_normal(rng: &mut impl Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

fn random_unit(dim: usize, rng: &mut impl Rng) -> Vec<f64> {
    loop {
        let z: Vec<f64> = (0..dim).map(|_| standard_normal(rng)).collect();
        if let Some(u) = normalised(&z) {
            return u;
        }
    }
}

/// One demonstration's part in the likelihood: the rationality the learner attributes to it
/// and the weight each of its steps carries (1 for the ideal learner, who counts every step
/// as independent evidence).
#[derive(Debug, Clone, Copy)]
pub struct Evidence<'a> {
    pub demonstration: &'a Demonstration,
    pub beta: f64,
    pub step_weight: f64,
}

/// The demonstrations turned into likelihood terms over a precomputed graph: per distinct
/// demonstrated state and rationality, the weight each of its joint actions was shown with.
/// One demonstrated state: (state index, beta, [(edge offset within the state, weight)]).
type Term = (usize, f64, Vec<(usize, f64)>);

pub struct Likelihood {
    graph: Graph,
    terms: Vec<Term>,
    steps: usize,
    values: Vec<f64>,
    scratch: Vec<f64>,
}

impl Likelihood {
    /// Every step of every demonstration, Boltzmann-rational with the same `beta`.
    pub fn new(demos: &[Demonstration], kinds: usize, gamma: f64, beta: f64) -> Likelihood {
        let parts: Vec<Evidence> = demos.iter().map(|d| Evidence { demonstration: d, beta, step_weight: 1.0 }).collect();
        Likelihood::weighted(&parts, kinds, gamma)
    }

    pub fn weighted(parts: &[Evidence], kinds: usize, gamma: f64) -> Likelihood {
        let starts: Vec<State> = parts.iter().flat_map(|p| p.demonstration.steps.iter().map(|(s, _)| s.clone())).collect();
        let graph = Graph::reachable(kinds, gamma, starts);
        let mut terms: Vec<Term> = Vec::new();
        let mut steps = 0;
        for p in parts {
            for (s, a) in &p.demonstration.steps {
                let i = graph.state_index(s).expect("demonstrated states are in the graph");
                let Some(off) = graph.edges(i).iter().position(|e| e.joint == *a) else {
                    continue; // an impossible demonstrated action carries no information here
                };
                steps += 1;
                let slot = match terms.iter().position(|t| t.0 == i && t.1 == p.beta) {
                    Some(q) => q,
                    None => {
                        terms.push((i, p.beta, Vec::new()));
                        terms.len() - 1
                    }
                };
                match terms[slot].2.iter_mut().find(|(o, _)| *o == off) {
                    Some(t) => t.1 += p.step_weight,
                    None => terms[slot].2.push((off, p.step_weight)),
                }
            }
        }
        let n = graph.len();
        Likelihood { graph, terms, steps, values: vec![0.0; n], scratch: Vec::with_capacity(16) }
    }

    pub fn graph(&self) -> &Graph {
        &self.graph
    }

    pub fn steps(&self) -> usize {
        self.steps
    }

    /// `log P(demonstrations | w)` for a unit weight vector `w`.
    pub fn log_likelihood(&mut self, w: &[f64]) -> f64 {
        let wx = self.graph.padded(w);
        self.graph.values_into(&wx, &mut self.values);
        let mut total = 0.0;
        for (i, beta, shown) in &self.terms {
            self.scratch.clear();
            let mut max = f64::NEG_INFINITY;
            for e in self.graph.edges(*i) {
                let q = beta * self.graph.q(&wx, &self.values, e);
                max = max.max(q);
                self.scratch.push(q);
            }
            let lse = max + self.scratch.iter().map(|q| (q - max).exp()).sum::<f64>().ln();
            for &(off, times) in shown {
                total += times * (self.scratch[off] - lse);
            }
        }
        total
    }
}

/// Samples the posterior over unit weight vectors given the demonstrations.
pub fn posterior(demos: &[Demonstration], kinds: usize, gamma: f64, params: &IrlParams, rng: &mut ChaCha8Rng) -> Posterior {
    let started = Instant::now();
    let lik = Likelihood::new(demos, kinds, gamma, params.beta);
    sample(lik, kinds, params, started, rng)
}

/// Samples the posterior of a likelihood built by the caller (`params.beta` is not used: the
/// rationalities are in the likelihood's terms).
pub fn posterior_of(parts: &[Evidence], kinds: usize, gamma: f64, params: &IrlParams, rng: &mut ChaCha8Rng) -> Posterior {
    let started = Instant::now();
    let lik = Likelihood::weighted(parts, kinds, gamma);
    sample(lik, kinds, params, started, rng)
}

fn sample(mut lik: Likelihood, kinds: usize, params: &IrlParams, started: Instant, rng: &mut ChaCha8Rng) -> Posterior {
    let dim = 2 * kinds + 1;
    // Start at the likeliest of a few prior draws: burn-in then has less to do.
    let mut w = random_unit(dim, rng);
    let mut ll = lik.log_likelihood(&w);
    for _ in 0..63 {
        let c = random_unit(dim, rng);
        let l = lik.log_likelihood(&c);
        if l > ll {
            w = c;
            ll = l;
        }
    }
    let mut sigma = params.step;
    let thin = params.thin.max(1);
    let mut samples = Vec::with_capacity(params.samples / thin * dim + dim);
    let (mut acc_burn, mut acc, mut window) = (0usize, 0usize, 0usize);
    let mut proposal = vec![0.0; dim];
    for it in 0..params.burn_in + params.samples {
        for (p, x) in proposal.iter_mut().zip(&w) {
            *p = x + sigma * standard_normal(rng);
        }
        let n = norm(&proposal);
        let accepted = if n > 1e-12 {
            proposal.iter_mut().for_each(|p| *p /= n);
            let l = lik.log_likelihood(&proposal);
            let u: f64 = rng.random();
            if l >= ll || u.ln() < l - ll {
                w.copy_from_slice(&proposal);
                ll = l;
                true
            } else {
                false
            }
        } else {
            false
        };
        if it < params.burn_in {
            acc_burn += accepted as usize;
            window += accepted as usize;
            if (it + 1).is_multiple_of(50) {
                let rate = window as f64 / 50.0;
                sigma = if rate > 0.3 { sigma * 1.25 } else { sigma / 1.25 };
                sigma = sigma.clamp(0.005, 2.0);
                window = 0;
            }
        } else {
            acc += accepted as usize;
            if (it - params.burn_in).is_multiple_of(thin) {
                samples.extend_from_slice(&w);
            }
        }
    }
    let kept = (samples.len() / dim).max(1) as f64;
    let mut mean = vec![0.0; dim];
    for chunk in samples.chunks(dim) {
        for (m, x) in mean.iter_mut().zip(chunk) {
            *m += x / kept;
        }
    }
    Posterior {
        dim,
        samples,
        mean,
        acceptance: acc as f64 / params.samples.max(1) as f64,
        burn_in_acceptance: acc_burn as f64 / params.burn_in.max(1) as f64,
        step: sigma,
        steps: lik.steps(),
        elapsed: started.elapsed(),
    }
}
