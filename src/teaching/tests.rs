use super::*;
use crate::game::{Gamma, Kinds, Weights, dot};

fn problem(w: &[f64]) -> TeachingProblem {
    let kinds = Kinds::new(["duck", "lego"]).unwrap();
    TeachingProblem {
        weights: Weights::new(&kinds, w.to_vec()).unwrap(),
        game_contexts: vec![Context::with_horizon(&kinds, vec![3, 3], 6).unwrap()],
        kinds,
        gamma: Gamma::default(),
        epsilon: 1e-6,
    }
}

fn shown(t: &TeachingSet) -> Vec<Vec<u8>> {
    t.demonstrations.iter().map(|d| d.context.counts.0.clone()).collect()
}

/// SPEC section 2's expected figures: (k, demonstrations, target, uncovered).
#[test]
fn shipped_study_reproduces_spec_figures() {
    type Levels = [(usize, usize, usize); 4];
    let cases: [(&str, [f64; 5], Levels); 4] = [
        ("divide_by_kind", [3., 1., 1., 3., -1.], [(3, 5, 0), (3, 5, 0), (3, 5, 0), (3, 5, 0)]),
        ("robot_leads", [-1., 1., 3., 2., -1.], [(2, 5, 2), (1, 5, 2), (1, 5, 2), (1, 5, 2)]),
        ("human_solo", [2., 2., -2., -2., -0.5], [(1, 6, 3), (1, 7, 4), (1, 7, 4), (1, 7, 4)]),
        ("robot_solo", [-2., -2., 2., 2., -0.5], [(1, 6, 3), (1, 7, 4), (1, 7, 4), (1, 7, 4)]),
    ];
    for (name, w, levels) in cases {
        let p = problem(&w);
        for (i, (demos, target, uncovered)) in levels.into_iter().enumerate() {
            let k = i as u8 + 1;
            let t = teach(&p, k).unwrap();
            assert_eq!((t.demonstrations.len(), t.target, t.uncovered), (demos, target, uncovered), "{name} k={k}");
            assert_eq!((t.greedy, t.added), (demos, 0), "{name} k={k}");
            assert_eq!((t.loss.max, t.loss.mean, t.game_loss.max), (0.0, 0.0, 0.0), "{name} k={k}");
            assert_eq!(t.exact_minimum, Some(demos), "{name} k={k}: greedy is optimal here");
            assert_eq!(t.learner.slack, 0.0, "{name} k={k}: a hard margin exists");
        }
    }
}

#[test]
fn divide_by_kind_shows_simple_to_complex() {
    let p = problem(&[3., 1., 1., 3., -1.]);
    assert_eq!(shown(&teach(&p, 1).unwrap()), vec![vec![0, 1], vec![1, 0], vec![1, 1]]);
    assert_eq!(shown(&teach(&p, 4).unwrap()), vec![vec![0, 4], vec![4, 0], vec![3, 4]]);
    let t = teach(&p, 1).unwrap();
    let first = &t.demonstrations[0].steps;
    assert_eq!(first.len(), 1);
    assert_eq!(first[0].reward, 2.0);
    assert_eq!(first[0].score, 2.0);
}

#[test]
fn completion_example_from_spec() {
    let p = problem(&[-0.7, 1.2, -2.5, -2.0, -1.1]);
    let t = teach(&p, 3).unwrap();
    assert_eq!(t.greedy, 1);
    assert_eq!(t.added, 1);
    assert_eq!((t.target, t.uncovered), (5, 4));
    assert!((t.greedy_loss.max - 5.0).abs() < 1e-9, "{:?}", t.greedy_loss);
    assert!((t.greedy_loss.mean - 1.6).abs() < 1e-9, "{:?}", t.greedy_loss);
    assert_eq!(shown(&t), vec![vec![0, 3], vec![3, 3]]);
    assert_eq!(t.loss.max, 0.0);
    assert_eq!(t.loss.mean, 0.0);
}

#[test]
fn complexity_contexts_are_every_count_vector() {
    let k = Kinds::new(["a", "b", "c"]).unwrap();
    let c = contexts_of_complexity(&k, 2);
    assert_eq!(c.len(), 26);
    assert_eq!(c[0].counts.0, vec![0, 0, 1]);
    assert_eq!(c[25].counts.0, vec![2, 2, 2]);
    assert!(c.iter().all(|x| x.horizon == x.counts.total()));
}

#[test]
fn reachable_states_are_sorted_and_non_terminal() {
    let k = Kinds::new(["duck", "lego"]).unwrap();
    let starts = contexts_of_complexity(&k, 1).into_iter().map(|c| c.start());
    let s = reachable_states(starts);
    assert!(s.windows(2).all(|w| w[0] < w[1]));
    assert!(s.iter().all(|x| !x.is_terminal()));
    // (0,1,1) (1,0,1) (1,1,1) (1,1,2) plus (0,1,?) etc: from (1,1) with 2 steps, a collision
    // or idle step reaches (1,1,1), (0,1,1) and (1,0,1).
    let as_tuples: Vec<(Vec<u8>, u32)> = s.iter().map(|x| (x.counts.0.clone(), x.steps_left)).collect();
    assert_eq!(as_tuples, vec![(vec![0, 1], 1), (vec![1, 0], 1), (vec![1, 1], 1), (vec![1, 1], 2)]);
}

#[test]
fn learner_recovers_direction_from_full_constraints() {
    let mut e = Effort::default();
    let l = learn(&[vec![1.0, 0.0, 0.0], vec![0.0, 1.0, 0.0]], 3, &mut e).unwrap();
    let s = 0.5f64.sqrt();
    assert!((l.weights[0] - s).abs() < 1e-9 && (l.weights[1] - s).abs() < 1e-9 && l.weights[2].abs() < 1e-9);
    assert_eq!(l.slack, 0.0);
    // Contradicting constraints: the soft margin gives w = 0 with slack, never a guess.
    let l = learn(&[vec![1.0, 0.0], vec![-1.0, 0.0]], 2, &mut e).unwrap();
    assert_eq!(l.weights, vec![0.0, 0.0]);
    assert!((l.slack - 2.0).abs() < 1e-9);
    assert_eq!(e.qps, 2);
}

#[test]
fn teaching_is_deterministic() {
    let p = problem(&[-1., 1., 3., 2., -1.]);
    let a = teach(&p, 3).unwrap();
    let b = teach(&p, 3).unwrap();
    assert_eq!(a.demonstrations, b.demonstrations);
    assert_eq!(a.learner, b.learner);
}

#[test]
fn exact_minimum_beats_greedy_on_a_crafted_cover() {
    // Universe {0..5}: greedy takes the big middle set first and needs 3; two suffice.
    let sets: Vec<BTreeSet<usize>> = vec![[0, 1, 2].into(), [3, 4, 5].into(), [1, 2, 3, 4].into(), [0].into(), [5].into()];
    assert_eq!(exact_minimum_cover(&sets, &BTreeSet::new(), 6, 3), Some(2));
}

fn four_kind_problem(w: &[f64]) -> TeachingProblem {
    let kinds = Kinds::new(["duck", "lego", "cup", "ball"]).unwrap();
    TeachingProblem {
        weights: Weights::new(&kinds, w.to_vec()).unwrap(),
        game_contexts: vec![Context::new(&kinds, vec![2, 2, 2, 2]).unwrap()],
        kinds,
        gamma: Gamma::default(),
        epsilon: 1e-6,
    }
}

/// Issue 17's configuration: equal weights for different agents and kinds make the
/// demonstrations show tied optimal actions, which no hard margin can take.
#[test]
fn four_kinds_with_tied_actions_teach_without_loss() {
    let p = four_kind_problem(&[3., -1., 1., 2., -1., 2., 1., 1., -1.]);
    let t = teach(&p, 1).unwrap();
    assert_eq!((t.greedy, t.added, t.target, t.uncovered), (4, 0, 12, 6));
    assert_eq!(shown(&t), vec![vec![0, 1, 1, 0], vec![1, 0, 0, 1], vec![0, 1, 1, 1], vec![1, 0, 1, 1]]);
    assert_eq!((t.loss.max, t.loss.mean, t.game_loss.max), (0.0, 0.0, 0.0));
    assert_eq!(t.learner.slack, 0.0);
    let t = teach(&p, 2).unwrap();
    assert_eq!((t.greedy, t.added, t.target, t.uncovered), (3, 0, 12, 6));
    assert_eq!(shown(&t), vec![vec![0, 2, 2, 1], vec![2, 0, 1, 2], vec![2, 0, 2, 2]]);
    assert_eq!((t.loss.max, t.loss.mean, t.game_loss.max), (0.0, 0.0, 0.0));
    // The tie is in the demonstrations: two constraints that cancel, paid for with slack.
    assert!((t.learner.slack - 2.0).abs() < 1e-9, "{}", t.learner.slack);
    assert!((optim::norm(&t.learner.weights) - 1.0).abs() < 1e-12);
}

/// Issue 26's configuration: tied optimal actions make the learner pay slack, so what the
/// program minimises decides which demonstration completion adds. Figures of an independent
/// reference (SLSQP and quadprog on the merged constraints).
#[test]
fn the_learner_is_the_programs_optimum_on_issue_26s_case() {
    let p = four_kind_problem(&[-2., -1., -2., 1., 0.5, -2., 3., 1., -1.]);
    let t = teach(&p, 1).unwrap();
    assert_eq!((t.target, t.uncovered, t.greedy, t.added), (12, 6, 4, 0));
    assert_eq!(shown(&t), vec![vec![0, 1, 0, 1], vec![1, 0, 1, 0], vec![0, 1, 1, 1], vec![1, 1, 1, 1]]);
    assert_eq!((t.loss.max, t.game_loss.max), (0.0, 0.0));
    assert!((t.learner.slack - 2.0).abs() < 1e-9, "{:?}", t.learner);
    assert!((t.learner.objective - 2107.00328).abs() < 1e-4, "{:?}", t.learner);

    let t = teach(&p, 2).unwrap();
    assert_eq!((t.target, t.uncovered, t.greedy, t.added), (12, 5, 4, 1));
    assert_eq!(t.greedy_loss.max, 2.0);
    // The greedy cover (0,2,1,2) (2,0,2,2) (2,2,2,1) (0,2,2,2), then (0,1,1,1) by completion.
    assert_eq!(shown(&t), vec![vec![0, 1, 1, 1], vec![0, 2, 1, 2], vec![0, 2, 2, 2], vec![2, 0, 2, 2], vec![2, 2, 2, 1]]);
    assert_eq!((t.loss.max, t.loss.mean, t.game_loss.max), (0.0, 0.0, 0.0));
    assert!((t.learner.objective - 2337.74).abs() < 5e-3, "{:?}", t.learner);
    assert!((t.learner.slack - 2.0).abs() < 1e-9, "{:?}", t.learner);

    // What the issue saw shipped: the greedy cover with (1,2,2,2). At its optimum
    // (objective 2313.31) that learner still loses 2.0, so completion must not take it.
    let mut effort = Effort::default();
    let c = Candidates::new(&p, 2, &mut effort);
    let set: Vec<usize> = [[0, 2, 1, 2], [2, 0, 2, 2], [2, 2, 2, 1], [0, 2, 2, 2], [1, 2, 2, 2]].iter().map(|x| c.index_of(x).unwrap()).collect();
    assert_eq!(c.constraints_of(&set).len(), 30);
    let (learner, loss, _) = c.evaluate(&set, &mut effort).unwrap();
    assert!((learner.objective - 2313.31).abs() < 5e-3, "{learner:?}");
    assert_eq!(loss.max, 2.0);
}

/// `min_t t^2 |u|^2 + C sum max(0, 1 - t d.u)` over `t >= 0`: the program's value along
/// one direction at its best scale (a convex piecewise quadratic in `t`).
fn best_scaled_objective(constraints: &[Vec<f64>], u: &[f64]) -> f64 {
    let uu = dot(u, u);
    let a: Vec<f64> = constraints.iter().map(|d| dot(d, u)).collect();
    let f = |t: f64| t * t * uu + optim::SLACK_PENALTY * a.iter().map(|ai| (1.0 - t * ai).max(0.0)).sum::<f64>();
    let mut breaks: Vec<f64> = a.iter().filter(|&&ai| ai > 0.0).map(|ai| 1.0 / ai).collect();
    breaks.push(0.0);
    breaks.sort_by(f64::total_cmp);
    let mut best = breaks.iter().map(|&t| f(t)).fold(f64::INFINITY, f64::min);
    // Inside each piece the stationary point, where it falls in the piece.
    for (i, &lo) in breaks.iter().enumerate() {
        let hi = breaks.get(i + 1).copied().unwrap_or(f64::INFINITY);
        let mid = if hi.is_finite() { (lo + hi) / 2.0 } else { lo + 1.0 };
        let pull: f64 = a.iter().filter(|&&ai| mid * ai < 1.0).sum();
        let t = (optim::SLACK_PENALTY * pull / (2.0 * uu)).clamp(lo, hi);
        if t.is_finite() {
            best = best.min(f(t));
        }
    }
    best
}

mod optimum {
    use super::*;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};

    proptest! {
        #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]
        /// 4-kind weights from a few values, so ties are frequent: at every complexity's final
        /// set, no direction at its best scale beats the reported learner's objective, and the
        /// primal and dual methods agree.
        #[test]
        fn no_direction_beats_the_reported_learner(
            w in proptest::collection::vec(prop::sample::select(vec![-2.0, -1.0, -0.5, 0.0, 1.0, 2.0, 3.0]), 9),
            seed in 0u64..1000,
        ) {
            let p = four_kind_problem(&w);
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            for k in 1..=2u8 {
                let t = teach(&p, k).unwrap();
                let mut effort = Effort::default();
                let c = Candidates::new(&p, k, &mut effort);
                let set: Vec<usize> = t.demonstrations.iter().map(|d| c.index_of(&d.context.counts.0).unwrap()).collect();
                let cons = c.constraints_of(&set);
                let reported = best_scaled_objective(&cons, &t.learner.weights);
                prop_assert!((reported - t.learner.objective).abs() <= 1e-6 * t.learner.objective.max(1.0),
                    "{w:?} k={k}: the reported direction at its best scale gives {reported}, the learner says {}", t.learner.objective);
                for _ in 0..200 {
                    let u: Vec<f64> = (0..9).map(|_| rng.random_range(-1.0..1.0)).collect();
                    let other = best_scaled_objective(&cons, &u);
                    prop_assert!(t.learner.objective <= other + 1e-9 * other.max(1.0), "{w:?} k={k}: {u:?} gives {other} < {}", t.learner.objective);
                }
                let (primal, dual) = optim::both_methods(&cons, 9);
                let (primal, dual) = (primal.unwrap(), dual.unwrap());
                let apart = primal.w.iter().zip(&dual.w).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                prop_assert!(apart <= 1e-6 * primal.w.iter().fold(1.0f64, |m, x| m.max(x.abs())), "{w:?} k={k}: {primal:?} vs {dual:?}");
                prop_assert!((primal.objective - dual.objective).abs() <= 1e-6 * primal.objective.max(1.0));
            }
        }
    }
}
