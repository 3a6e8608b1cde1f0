use coteach::game::*;
use coteach::teaching::*;
fn main() {
    let kinds = Kinds::new(["duck", "lego"]).unwrap();
    let cfgs: Vec<(&str, Vec<f64>)> = vec![
        ("divide_by_kind", vec![3., 1., 1., 3., -1.]),
        ("robot_leads", vec![-1., 1., 3., 2., -1.]),
        ("human_solo", vec![2., 2., -2., -2., -0.5]),
        ("robot_solo", vec![-2., -2., 2., 2., -0.5]),
        ("completion", vec![-0.7, 1.2, -2.5, -2.0, -1.1]),
    ];
    for (name, w) in cfgs {
        let p = TeachingProblem { kinds: kinds.clone(), weights: Weights::new(&kinds, w).unwrap(), gamma: Gamma::default(), epsilon: 1e-6,
            game_contexts: vec![Context::new(&kinds, vec![3, 3]).unwrap()] };
        for k in 1..=4 {
            let t = teach(&p, k);
            println!("{name} k={k} gl={:?} target={} unc={} greedy={} added={} exact={:?} loss={:?} game={:?} demos={:?} fb={}", t.greedy_loss, t.target, t.uncovered, t.greedy, t.added, t.exact_minimum, t.loss, t.game_loss,
              t.demonstrations.iter().map(|d| d.context.counts.0.clone()).collect::<Vec<_>>(), t.learner.lp_fallback);
        }
    }
}
