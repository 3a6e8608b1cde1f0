use super::*;
use crate::game::{Gamma, Kinds, Weights};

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
    let cases: [(&str, [f64; 5], [(usize, usize, usize); 4]); 4] = [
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
