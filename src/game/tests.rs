use super::*;

fn kinds() -> Kinds {
    Kinds::new(["duck", "lego"]).unwrap()
}

fn table(w: &[f64], counts: Vec<u8>, horizon: i64) -> (Context, PolicyTable) {
    let k = kinds();
    let c = Context::with_horizon(&k, counts, horizon).unwrap();
    let t = Solver::covering([&c]).solve(&Weights::new(&k, w.to_vec()).unwrap(), Gamma::default(), TIE_TOLERANCE);
    (c, t)
}

const DIVIDE: [f64; 5] = [3., 1., 1., 3., -1.];
const LEADS: [f64; 5] = [-1., 1., 3., 2., -1.];
const HUMAN_SOLO: [f64; 5] = [2., 2., -2., -2., -0.5];
const ROBOT_SOLO: [f64; 5] = [-2., -2., 2., 2., -0.5];

fn ja(k: &Kinds, h: &str, r: &str) -> JointAction {
    JointAction { human: k.parse_action(h).unwrap(), robot: k.parse_action(r).unwrap() }
}

#[test]
fn collision_removes_nothing_and_costs_a_step() {
    let k = kinds();
    let s = State { counts: Counts(vec![2, 1]), steps_left: 3 };
    let out = step(&s, ja(&k, "duck", "duck"));
    assert!(out.collision);
    assert_eq!(out.next, State { counts: Counts(vec![2, 1]), steps_left: 2 });
    assert_eq!(out.features, vec![0., 0., 0., 0., 1.]);
    let out = step(&s, ja(&k, "duck", "lego"));
    assert!(!out.collision);
    assert_eq!(out.next.counts, Counts(vec![1, 0]));
    assert_eq!(out.features, vec![1., 0., 0., 1., 1.]);
}

#[test]
fn joint_actions_follow_spec_order() {
    let k = kinds();
    let s = State { counts: Counts(vec![1, 1]), steps_left: 2 };
    let names: Vec<(String, String)> = joint_actions(&s).into_iter().map(|a| (k.action_name(a.human).to_string(), k.action_name(a.robot).to_string())).collect();
    let expect = [("none", "none"), ("none", "duck"), ("none", "lego"), ("duck", "none"), ("duck", "duck"), ("duck", "lego"), ("lego", "none"), ("lego", "duck"), ("lego", "lego")];
    assert_eq!(names, expect.map(|(a, b)| (a.to_string(), b.to_string())));
    // A kind with nothing left is not legal; a terminal state has no actions.
    assert_eq!(joint_actions(&State { counts: Counts(vec![0, 1]), steps_left: 1 }).len(), 4);
    assert!(joint_actions(&State { counts: Counts(vec![1, 1]), steps_left: 0 }).is_empty());
}

#[test]
fn one_duck_one_lego_by_hand() {
    let k = kinds();
    // divide_by_kind: human duck (3) and robot lego (3) together, minus one step.
    let (c, t) = table(&DIVIDE, vec![1, 1], 2);
    assert_eq!(t.policy(&c.start()), Some(ja(&k, "duck", "lego")));
    assert_eq!(t.value(&c.start()), 5.0);
    // robot_leads: (lego, duck) scores 1 + 3 - 1 = 3 at once; robot duck then robot lego also
    // scores 3, so the larger immediate reward breaks the tie.
    let (c, t) = table(&LEADS, vec![1, 1], 2);
    assert_eq!(t.policy(&c.start()), Some(ja(&k, "lego", "duck")));
    assert_eq!(t.value(&c.start()), 3.0);
    // human_solo: the human picks one per step, 1.5 each; duck before lego by list order.
    let (c, t) = table(&HUMAN_SOLO, vec![1, 1], 2);
    assert_eq!(t.policy(&c.start()), Some(ja(&k, "duck", "none")));
    assert_eq!(t.value(&c.start()), 3.0);
    let (c, t) = table(&ROBOT_SOLO, vec![1, 1], 2);
    assert_eq!(t.policy(&c.start()), Some(ja(&k, "none", "duck")));
    assert_eq!(t.value(&c.start()), 3.0);
}

#[test]
fn shipped_game_optimal_scores() {
    for (w, expect) in [(DIVIDE, 15.0), (LEADS, 9.0), (HUMAN_SOLO, 9.0), (ROBOT_SOLO, 9.0)] {
        let (c, t) = table(&w, vec![3, 3], 6);
        assert_eq!(t.value(&c.start()), expect, "{w:?}");
        let last = t.rollout(&c).last().unwrap().score;
        assert_eq!(last, expect);
    }
    let (c, t) = table(&[1., 1., 1., 1., -0.5], vec![2, 1], 3);
    assert!(t.value(&c.start()) > 0.0);
}

#[test]
fn mu_reproduces_q_and_no_action_beats_the_policy() {
    for w in [DIVIDE, LEADS, HUMAN_SOLO, ROBOT_SOLO, [-0.7, 1.2, -2.5, -2.0, -1.1]] {
        let (_, t) = table(&w, vec![4, 4], 8);
        let mut checked = 0;
        for s in t.states_in_order() {
            let Some(best) = t.policy(&s) else {
                assert!(s.is_terminal());
                assert_eq!(t.value(&s), 0.0);
                continue;
            };
            for a in joint_actions(&s) {
                let q = t.q(&s, a);
                let wmu = dot(&w, &t.mu(&s, a));
                assert!((q - wmu).abs() < 1e-9, "w.mu != Q at {s:?} {a:?}: {wmu} vs {q}");
                assert!(q <= t.value(&s) + 1e-9, "{a:?} beats pi* at {s:?}");
                checked += 1;
            }
            assert!((t.q(&s, best) - t.value(&s)).abs() < 1e-12);
            assert!((dot(&w, t.mu_policy(&s)) - t.value(&s)).abs() < 1e-9);
        }
        assert!(checked > 1000, "checked {checked} state-action pairs");
    }
}

#[test]
fn discount_applies_to_later_steps() {
    let k = kinds();
    let c = Context::new(&k, vec![0, 2]).unwrap();
    let w = Weights::new(&k, HUMAN_SOLO.to_vec()).unwrap();
    let t = Solver::covering([&c]).solve(&w, Gamma::new(0.5).unwrap(), TIE_TOLERANCE);
    // Two human picks: 1.5 + 0.5 * 1.5.
    assert_eq!(t.value(&c.start()), 2.25);
}

#[test]
fn invalid_input_is_a_typed_error() {
    let k = kinds();
    assert_eq!(Weights::new(&k, vec![1.0; 4]), Err(GameError::WrongWeightLength { expected: 5, got: 4 }));
    assert!(matches!(Weights::new(&k, vec![1., 1., f64::NAN, 1., 1.]), Err(GameError::NonFiniteWeight { index: 2 })));
    assert!(matches!(k.counts_from_pairs([("cup", 1)]), Err(GameError::UnknownKind(..))));
    assert!(matches!(k.counts_from_pairs([("duck", -1)]), Err(GameError::BadCount { .. })));
    assert_eq!(Context::new(&k, vec![0, 0]), Err(GameError::EmptyContext));
    assert!(matches!(Context::new(&k, vec![1]), Err(GameError::WrongCountLength { .. })));
    assert!(matches!(Kinds::new(["duck", "duck"]), Err(GameError::DuplicateKind(_))));
    assert!(matches!(Kinds::new(Vec::<String>::new()), Err(GameError::NoKinds)));
    assert!(matches!(Gamma::new(1.5), Err(GameError::BadGamma(_))));
    let s = State { counts: Counts(vec![0, 1]), steps_left: 1 };
    let err = check_action(&k, &s, "human", Action::Pick(0)).unwrap_err();
    assert_eq!(err.to_string(), "human cannot pick a duck: none is left on the table");
    assert!(matches!(k.parse_action("cup"), Err(GameError::UnknownAction(_))));
    let done = State { counts: Counts(vec![0, 0]), steps_left: 1 };
    assert_eq!(check_action(&k, &done, "human", Action::None), Err(GameError::Terminal));
}

#[test]
fn three_kinds_work_too() {
    let k = Kinds::new(["duck", "lego", "cup"]).unwrap();
    let c = Context::new(&k, vec![1, 1, 1]).unwrap();
    let w = Weights::new(&k, vec![3., 1., 1., 1., 3., 1., 1., 1., 3., -1.]).unwrap_err();
    assert_eq!(w, GameError::WrongWeightLength { expected: 7, got: 10 });
    let w = Weights::new(&k, vec![3., 1., 1., 1., 3., 1., -1.]).unwrap();
    let t = Solver::covering([&c]).solve(&w, Gamma::default(), TIE_TOLERANCE);
    // Human duck + robot lego (6 - 1), then someone takes the cup (1 - 1).
    assert_eq!(t.value(&c.start()), 5.0);
}
