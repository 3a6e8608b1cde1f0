//! Set Cover Optimal Teaching over game contexts (SPEC section 2).
//!
//! Takes a reward configuration and a complexity and returns the teaching set with the
//! figures that verify it. Pure computation: no I/O.

pub mod optim;

use crate::game::{Context, Gamma, JointAction, Kinds, PolicyTable, RolloutStep, Solver, State, TIE_TOLERANCE, Weights, dot, joint_actions, step};
use std::collections::BTreeSet;

/// Constraint vectors shorter than this carry no information.
const ZERO_NORM: f64 = 1e-9;
/// Two unit constraints closer than this in every component are the same constraint.
const SAME_CONSTRAINT: f64 = 1e-6;
/// An LP minimum at or above this means the constraint follows from the others.
const REDUNDANT_AT: f64 = -1e-7;
/// Tie window for the learner's policy: its weights come from a numerical solver.
pub const LEARNER_TIE_TOLERANCE: f64 = 1e-6;
/// A learner direction shorter than this is solver noise around `w = 0`.
const ZERO_LEARNER: f64 = 1e-9;
/// Past this many subsets the exact minimum cover is not searched.
const EXACT_SEARCH_LIMIT: u64 = 20_000_000;

/// Everything that fixes a teaching problem.
#[derive(Debug, Clone)]
pub struct TeachingProblem {
    pub kinds: Kinds,
    pub weights: Weights,
    pub gamma: Gamma,
    /// Loss tolerance of Eq. 1.
    pub epsilon: f64,
    /// The contexts the interactive game is played on (loss is reported on them too).
    pub game_contexts: Vec<Context>,
}

/// Work counters for the benchmark.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Effort {
    pub lps: u64,
    pub qps: u64,
    pub states_solved: u64,
    /// Redundancy LPs that failed with both methods; SPEC keeps those constraints.
    pub lp_failures: u64,
}

impl std::ops::AddAssign for Effort {
    fn add_assign(&mut self, o: Self) {
        self.lps += o.lps;
        self.qps += o.qps;
        self.states_solved += o.states_solved;
        self.lp_failures += o.lp_failures;
    }
}

/// What the learner of Eq. 1 and 2 inferred from a set of demonstrations.
#[derive(Debug, Clone, PartialEq)]
pub struct Learner {
    /// Unit vector `w_hat`, or 0 when the constraints cancel out.
    pub weights: Vec<f64>,
    /// Total slack of the soft margin: 0 where a hard margin exists, positive when the
    /// demonstrations show tied optimal actions that no `w` separates strictly.
    pub slack: f64,
    /// The learner's program at its certified optimum: `|w|^2 + 1000 * slack`, before `w`
    /// is scaled to a unit vector.
    pub objective: f64,
    /// How many distinct constraints the demonstrations gave the program.
    pub constraints: usize,
}

/// Policy loss of a learner over a family of contexts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LossFigures {
    pub mean: f64,
    pub max: f64,
}

/// One demonstration: a context and the rollout of `pi*` from its start.
#[derive(Debug, Clone, PartialEq)]
pub struct Demonstration {
    pub context: Context,
    pub steps: Vec<RolloutStep>,
}

/// The result for one configuration at one complexity.
#[derive(Debug, Clone)]
pub struct TeachingSet {
    pub k: u8,
    pub target: usize,
    pub uncovered: usize,
    pub greedy: usize,
    pub added: usize,
    pub exact_minimum: Option<usize>,
    pub learner: Learner,
    /// Loss over `C(k)` of the greedy cover alone, before completion.
    pub greedy_loss: LossFigures,
    pub loss: LossFigures,
    pub game_loss: LossFigures,
    /// In the order shown: fewest objects first, then smallest count vector.
    pub demonstrations: Vec<Demonstration>,
    pub effort: Effort,
}

impl TeachingSet {
    pub fn demonstrated_steps(&self) -> usize {
        self.demonstrations.iter().map(|d| d.steps.len()).sum()
    }
}

/// Every context of complexity `k`: counts `0..=k` per kind, not all zero, default horizon,
/// in lexicographic count order.
pub fn contexts_of_complexity(kinds: &Kinds, k: u8) -> Vec<Context> {
    let n = kinds.len();
    let mut out = Vec::new();
    let mut c = vec![0u8; n];
    loop {
        if c.iter().any(|&x| x > 0) {
            out.push(Context::new(kinds, c.clone()).expect("non-empty context"));
        }
        // Odometer, last kind fastest.
        let mut i = n;
        loop {
            if i == 0 {
                return out;
            }
            i -= 1;
            if c[i] < k {
                c[i] += 1;
                break;
            }
            c[i] = 0;
        }
    }
}

/// The demonstration of `pi*` from every context of complexity `k`, in the order of
/// `contexts_of_complexity`: the pool a control condition draws its random demonstrations
/// from, each played as the robot would play it.
pub fn demonstration_pool(problem: &TeachingProblem, k: u8) -> Vec<Demonstration> {
    let contexts = contexts_of_complexity(&problem.kinds, k);
    let table = Solver::covering(contexts.iter()).solve(&problem.weights, problem.gamma, TIE_TOLERANCE);
    contexts.into_iter().map(|c| Demonstration { steps: table.rollout(&c), context: c }).collect()
}

/// The order a set of demonstrations is shown in: fewest objects first, then the smallest
/// count vector (the order of every teaching set).
pub fn shown_order(a: &Context, b: &Context) -> std::cmp::Ordering {
    count_key(a).cmp(&count_key(b))
}

/// Unit constraint vectors `mu(s, pi*(s)) - mu(s, b)` of one state, in joint-action order.
fn state_constraints(table: &PolicyTable, s: &State) -> Vec<Vec<f64>> {
    let Some(best) = table.policy(s) else {
        return Vec::new();
    };
    let mu_best = table.mu_policy(s).to_vec();
    joint_actions(s)
        .into_iter()
        .filter(|&b| b != best)
        .filter_map(|b| {
            let mu_b = table.mu(s, b);
            let d: Vec<f64> = mu_best.iter().zip(&mu_b).map(|(x, y)| x - y).collect();
            let n = optim::norm(&d);
            (n >= ZERO_NORM).then(|| d.iter().map(|x| x / n).collect())
        })
        .collect()
}

fn same(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() < SAME_CONSTRAINT)
}

fn push_unique(set: &mut Vec<Vec<f64>>, d: Vec<f64>) {
    if !set.iter().any(|e| same(e, &d)) {
        set.push(d);
    }
}

/// Non-terminal states reachable by any joint actions from the given start states, in
/// SPEC's processing order.
fn reachable_states(starts: impl IntoIterator<Item = State>) -> Vec<State> {
    let mut seen: BTreeSet<State> = BTreeSet::new();
    let mut frontier: Vec<State> = starts.into_iter().collect();
    while let Some(s) = frontier.pop() {
        if s.is_terminal() || !seen.insert(s.clone()) {
            continue;
        }
        for a in joint_actions(&s) {
            let next = step(&s, a).next;
            if !next.is_terminal() && !seen.contains(&next) {
                frontier.push(next);
            }
        }
    }
    seen.into_iter().collect()
}

/// The BEC target: deduplicated unit constraints with the redundant ones removed by LP.
fn target_constraints(table: &PolicyTable, states: &[State], effort: &mut Effort) -> Vec<Vec<f64>> {
    let mut all: Vec<Vec<f64>> = Vec::new();
    for s in states {
        for d in state_constraints(table, s) {
            push_unique(&mut all, d);
        }
    }
    let mut kept = vec![true; all.len()];
    for i in 0..all.len() {
        let others: Vec<&[f64]> = (0..all.len()).filter(|&j| j != i && kept[j]).map(|j| all[j].as_slice()).collect();
        effort.lps += 1;
        // A failure of both methods keeps the constraint (SPEC 2.1): a larger target can
        // only cost a demonstration, never a wrong learner, and the count is reported.
        match optim::min_over_cone(&all[i], &others) {
            Ok(min) if min >= REDUNDANT_AT => kept[i] = false,
            Ok(_) => {}
            Err(_) => effort.lp_failures += 1,
        }
    }
    all.into_iter().zip(kept).filter_map(|(d, k)| k.then_some(d)).collect()
}

/// The constraints one demonstration reveals: those of every state it visits.
fn demonstration_constraints(table: &PolicyTable, steps: &[RolloutStep]) -> Vec<Vec<f64>> {
    let mut out = Vec::new();
    for st in steps {
        for d in state_constraints(table, &st.state) {
            push_unique(&mut out, d);
        }
    }
    out
}

/// The learner of Eq. 1 and SPEC 2.5: the soft-margin maximum-margin direction of the
/// demonstrations' constraints, each distinct constraint once (merged as SPEC 2.1 merges
/// the target's: a constraint shown by two demonstrations, or twice by one, is one
/// constraint; counted twice, its slack would weigh double and move the optimum).
pub fn learn(constraints: &[Vec<f64>], dim: usize, effort: &mut Effort) -> Result<Learner, optim::SolverFailure> {
    learn_distinct(distinct(constraints), dim, effort)
}

fn learn_distinct(constraints: Vec<Vec<f64>>, dim: usize, effort: &mut Effort) -> Result<Learner, optim::SolverFailure> {
    effort.qps += 1;
    let optim::SoftMargin { w, slack, objective } = optim::soft_margin_qp(&constraints, dim)?;
    let n = optim::norm(&w);
    let weights = if n > ZERO_LEARNER { w.iter().map(|x| x / n).collect() } else { vec![0.0; dim] };
    Ok(Learner { weights, slack, objective, constraints: constraints.len() })
}

/// Each constraint once, in first-seen order.
fn distinct<'a>(constraints: impl IntoIterator<Item = &'a Vec<f64>>) -> Vec<Vec<f64>> {
    let mut out = Vec::new();
    for d in constraints {
        push_unique(&mut out, d.clone());
    }
    out
}

fn count_key(c: &Context) -> (u32, &[u8]) {
    (c.counts.total(), &c.counts.0)
}

/// The contexts of one complexity with what the teaching set is chosen from: the robot's
/// policy, each context's demonstration and its constraints.
struct Candidates<'a> {
    problem: &'a TeachingProblem,
    contexts: Vec<Context>,
    solver: Solver,
    table: PolicyTable,
    rollouts: Vec<Vec<RolloutStep>>,
    constraints: Vec<Vec<Vec<f64>>>,
}

impl<'a> Candidates<'a> {
    fn new(problem: &'a TeachingProblem, k: u8, effort: &mut Effort) -> Self {
        let contexts = contexts_of_complexity(&problem.kinds, k);
        let solver = Solver::covering(contexts.iter().chain(&problem.game_contexts));
        let table = solver.solve(&problem.weights, problem.gamma, TIE_TOLERANCE);
        effort.states_solved += solver.state_count() as u64;
        let rollouts: Vec<Vec<RolloutStep>> = contexts.iter().map(|c| table.rollout(c)).collect();
        let constraints = rollouts.iter().map(|r| demonstration_constraints(&table, r)).collect();
        Candidates { problem, contexts, solver, table, rollouts, constraints }
    }

    /// The constraints a set of demonstrations gives the learner, each distinct one once.
    fn constraints_of(&self, set: &[usize]) -> Vec<Vec<f64>> {
        distinct(set.iter().flat_map(|&i| &self.constraints[i]))
    }

    /// The learner of a set of demonstrations and its loss over `C(k)` and the game contexts.
    fn evaluate(&self, set: &[usize], effort: &mut Effort) -> Result<(Learner, LossFigures, LossFigures), optim::SolverFailure> {
        let dim = self.problem.kinds.feature_dim();
        let learner = learn_distinct(self.constraints_of(set), dim, effort)?;
        let w_hat = Weights::with_dim(dim, learner.weights.clone()).expect("learner keeps dimension");
        let hat = self.solver.solve(&w_hat, self.problem.gamma, LEARNER_TIE_TOLERANCE);
        effort.states_solved += self.solver.state_count() as u64;
        let loss_of = |c: &Context| {
            let s = c.start();
            self.table.value(&s) - hat.value_under(self.table.weights(), &s)
        };
        let loss = figures(self.contexts.iter().map(loss_of));
        let game = figures(self.problem.game_contexts.iter().map(loss_of));
        Ok((learner, loss, game))
    }

    #[cfg(test)]
    fn index_of(&self, counts: &[u8]) -> Option<usize> {
        self.contexts.iter().position(|c| c.counts.0 == counts)
    }
}

/// Solves and verifies the teaching problem for complexity `k`. A learner whose QP no
/// method could solve is an error, never a quietly different `w_hat`.
pub fn teach(problem: &TeachingProblem, k: u8) -> Result<TeachingSet, optim::SolverFailure> {
    let mut effort = Effort::default();
    let candidates = Candidates::new(problem, k, &mut effort);
    let Candidates { contexts, table, rollouts, .. } = &candidates;

    let states = reachable_states(contexts.iter().map(Context::start));
    let target = target_constraints(table, &states, &mut effort);
    let covers: Vec<BTreeSet<usize>> = candidates.constraints.iter().map(|dc| (0..target.len()).filter(|&t| dc.iter().any(|d| same(d, &target[t]))).collect()).collect();

    // Greedy set cover. Every pick covers at least one new constraint, so it ends.
    let mut chosen: Vec<usize> = Vec::new();
    let mut uncovered: BTreeSet<usize> = (0..target.len()).collect();
    while !uncovered.is_empty() {
        let best = (0..contexts.len())
            .filter(|i| !chosen.contains(i))
            .map(|i| (i, covers[i].intersection(&uncovered).count()))
            .filter(|&(_, n)| n > 0)
            .min_by(|a, b| b.1.cmp(&a.1).then(contexts[b.0].counts.total().cmp(&contexts[a.0].counts.total())).then(contexts[a.0].counts.0.cmp(&contexts[b.0].counts.0)));
        let Some((i, _)) = best else { break };
        for t in &covers[i] {
            uncovered.remove(t);
        }
        chosen.push(i);
    }
    let greedy = chosen.len();

    let (mut learner, mut loss, mut game_loss) = candidates.evaluate(&chosen, &mut effort)?;
    let greedy_loss = loss;
    // Completion to Loss <= epsilon: plain SCOT can leave uncoverable constraints untaught.
    let mut added = 0;
    while loss.max > problem.epsilon {
        let mut best: Option<(usize, Learner, LossFigures, LossFigures)> = None;
        for i in 0..contexts.len() {
            if chosen.contains(&i) {
                continue;
            }
            let mut trial = chosen.clone();
            trial.push(i);
            let (l, lf, gf) = candidates.evaluate(&trial, &mut effort)?;
            let better = match &best {
                None => true,
                Some((bi, _, bl, _)) => {
                    let (a, b) = (&contexts[i], &contexts[*bi]);
                    lf.mean < bl.mean - 1e-12
                        || ((lf.mean - bl.mean).abs() <= 1e-12
                            && (lf.max < bl.max - 1e-12
                                || ((lf.max - bl.max).abs() <= 1e-12
                                    && (a.counts.total() > b.counts.total() || (a.counts.total() == b.counts.total() && a.counts.0 < b.counts.0)))))
                }
            };
            if better {
                best = Some((i, l, lf, gf));
            }
        }
        match best {
            Some((i, l, lf, gf)) if lf.mean < loss.mean - 1e-12 => {
                chosen.push(i);
                learner = l;
                loss = lf;
                game_loss = gf;
                added += 1;
            }
            _ => break,
        }
    }

    let exact_minimum = exact_minimum_cover(&covers, &uncovered, target.len(), greedy);

    chosen.sort_by(|&a, &b| shown_order(&contexts[a], &contexts[b]));
    let demonstrations = chosen.iter().map(|&i| Demonstration { context: contexts[i].clone(), steps: rollouts[i].clone() }).collect();

    Ok(TeachingSet { k, target: target.len(), uncovered: uncovered.len(), greedy, added, exact_minimum, learner, greedy_loss, loss, game_loss, demonstrations, effort })
}

fn figures(losses: impl Iterator<Item = f64>) -> LossFigures {
    let v: Vec<f64> = losses.map(|l| if l.abs() < 1e-9 { 0.0 } else { l }).collect();
    if v.is_empty() {
        return LossFigures { mean: 0.0, max: 0.0 };
    }
    LossFigures { mean: v.iter().sum::<f64>() / v.len() as f64, max: v.iter().cloned().fold(f64::NEG_INFINITY, f64::max) }
}

/// The smallest number of contexts that cover every coverable target constraint, by search
/// over subsets of increasing size. `None` when that search would be too large.
fn exact_minimum_cover(covers: &[BTreeSet<usize>], uncovered: &BTreeSet<usize>, n_target: usize, greedy: usize) -> Option<usize> {
    if n_target > 128 {
        return None;
    }
    let mask = |s: &BTreeSet<usize>| s.iter().filter(|t| !uncovered.contains(t)).fold(0u128, |m, &t| m | 1 << t);
    let universe: u128 = (0..n_target).filter(|t| !uncovered.contains(t)).fold(0, |m, t| m | 1 << t);
    if universe == 0 {
        return Some(0);
    }
    // A context whose coverage is inside another's is never needed in a minimum cover.
    let mut sets: Vec<u128> = covers.iter().map(mask).filter(|&m| m != 0).collect();
    sets.sort_unstable_by(|a, b| b.count_ones().cmp(&a.count_ones()).then(a.cmp(b)));
    sets.dedup();
    let sets: Vec<u128> = sets.iter().enumerate().filter(|&(i, &s)| !sets.iter().enumerate().any(|(j, &o)| j != i && o != s && o & s == s)).map(|(_, &s)| s).collect();
    let mut work: u64 = 0;
    for size in 1..greedy {
        work = work.saturating_add(binomial(sets.len() as u64, size as u64));
        if work > EXACT_SEARCH_LIMIT {
            return None;
        }
        if covers_with(&sets, universe, size, 0, 0) {
            return Some(size);
        }
    }
    Some(greedy)
}

fn covers_with(sets: &[u128], universe: u128, left: usize, from: usize, acc: u128) -> bool {
    if acc == universe {
        return true;
    }
    if left == 0 {
        return false;
    }
    (from..sets.len()).any(|i| covers_with(sets, universe, left - 1, i + 1, acc | sets[i]))
}

fn binomial(n: u64, k: u64) -> u64 {
    if k > n {
        return 0;
    }
    (0..k).fold(1u64, |acc, i| acc.saturating_mul(n - i) / (i + 1))
}

/// The optimal joint action and its value for a state, as the replay and the admin show it.
pub fn optimal_action(table: &PolicyTable, s: &State) -> Option<(JointAction, f64)> {
    table.policy(s).map(|a| (a, table.q(s, a)))
}

/// `w . mu(s, a)` for checking the identity with `Q(s, a)`.
pub fn mu_value(table: &PolicyTable, s: &State, a: JointAction) -> f64 {
    dot(table.weights(), &table.mu(s, a))
}

#[cfg(test)]
mod tests;
