use super::driver::demonstrations_of;
use super::irl::{IrlParams, cosine, posterior};
use super::learner::{LearnerModel, Teaching, learn};
use super::model::Graph;
use super::player::{GameValues, SurveySignal, closest, softmax_choice, survey_answers};
use crate::game::{Action, Context, Gamma, Kinds, Solver, State, TIE_TOLERANCE, Weights, joint_actions};
use crate::study::{Study, bundle};
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;

fn shipped() -> Study {
    Study::from_path(&std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("study.toml")).expect("shipped study")
}

#[test]
fn graph_values_and_q_match_the_solver() {
    let kinds = Kinds::new(["duck", "lego"]).unwrap();
    let ctx = Context::new(&kinds, vec![3, 3]).unwrap();
    let short = Context::with_horizon(&kinds, vec![2, 4], 4).unwrap();
    for w in [vec![3.0, 1.0, 1.0, 3.0, -1.0], vec![-0.7, 1.2, -2.5, -2.0, -1.1], vec![0.3, -0.2, 0.9, 0.1, 0.05]] {
        for gamma in [1.0, 0.9] {
            let table = Solver::covering([&ctx, &short]).solve(&Weights::new(&kinds, w.clone()).unwrap(), Gamma::new(gamma).unwrap(), TIE_TOLERANCE);
            let g = Graph::reachable(2, gamma, [ctx.start(), short.start()]);
            let v = g.values(&w);
            let wx = g.padded(&w);
            assert!(g.len() > 20);
            for i in 0..g.len() {
                let s = g.state(i);
                assert!((v[i] - table.value(s)).abs() < 1e-12, "V at {s:?}");
                let edges = g.edges(i);
                assert_eq!(edges.len(), joint_actions(s).len());
                for e in edges {
                    assert!((g.q(&wx, &v, e) - table.q(s, e.joint)).abs() < 1e-12, "Q at {s:?} {:?}", e.joint);
                }
            }
        }
    }
}

#[test]
fn softmax_prefers_the_best_and_spreads_at_low_rationality() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let opts = [(Action::None, 0.0), (Action::Pick(0), 1.0), (Action::Pick(1), 0.5)];
    let hits = (0..1000).filter(|_| softmax_choice(&opts, 50.0, &mut rng) == Action::Pick(0)).count();
    assert_eq!(hits, 1000);
    let hits = (0..3000).filter(|_| softmax_choice(&opts, 0.0, &mut rng) == Action::Pick(0)).count();
    assert!((800..1200).contains(&hits), "{hits}");
}

#[test]
fn score_sheet_learner_plays_optimally_when_fully_rational() {
    let study = shipped();
    for cfg in &study.configurations {
        let table = Solver::covering([&cfg.game]).solve(&cfg.weights, study.gamma, TIE_TOLERANCE);
        let l = learn(
            &Teaching::ScoreSheet(cfg.weights.as_slice().to_vec()),
            &cfg.game.start(),
            2,
            1.0,
            &IrlParams::default(),
            &LearnerModel::Ideal,
            &mut ChaCha8Rng::seed_from_u64(1),
        );
        assert_eq!(l.confidence, 1.0);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut s = cfg.game.start();
        let mut score = 0.0;
        while let Some(best) = table.policy(&s) {
            let h = l.values.choose(&s, 1e4, &mut rng).unwrap();
            let a = crate::game::JointAction { human: h, robot: best.robot };
            score += table.reward(&s, a);
            s = crate::game::step(&s, a).next;
        }
        assert!((score - table.value(&cfg.game.start())).abs() < 1e-9, "{}: {score}", cfg.name);
    }
}

#[test]
fn the_sampler_is_seeded() {
    let study = shipped();
    let (b, _) = bundle::compute(&study, 2, |_, _| {}).unwrap();
    let level = b.level("divide_by_kind", 2).unwrap();
    let demos = demonstrations_of(&study.kinds, &level.demonstrations).unwrap();
    let p = IrlParams { samples: 400, burn_in: 200, ..IrlParams::default() };
    let a = posterior(&demos, 2, 1.0, &p, &mut ChaCha8Rng::seed_from_u64(9));
    let b2 = posterior(&demos, 2, 1.0, &p, &mut ChaCha8Rng::seed_from_u64(9));
    assert_eq!(a.samples, b2.samples);
    assert!(a.acceptance > 0.05 && a.acceptance < 0.95, "{}", a.acceptance);
    for i in 0..a.len() {
        assert!((super::irl::norm(a.sample(i)) - 1.0).abs() < 1e-9);
    }
}

/// The demonstration learner, fed each configuration's teaching set at the study's
/// complexities, names the configuration's strategy (closest in cosine) in most seeds.
#[test]
fn demonstration_learner_recovers_the_strategy() {
    let study = shipped();
    let (b, _) = bundle::compute(&study, study.k_max, |_, _| {}).unwrap();
    let options: Vec<(String, Vec<f64>)> = study.configurations.iter().map(|c| (c.name.clone(), c.weights.as_slice().to_vec())).collect();
    let seeds = 20u64;
    let mut hits = 0;
    let mut total = 0;
    let mut per: Vec<String> = Vec::new();
    for cfg in &study.configurations {
        for cond in study.conditions.iter().filter_map(|c| c.complexity()) {
            let level = b.level(&cfg.name, cond).unwrap();
            let teaching = Teaching::Demonstrations(demonstrations_of(&study.kinds, &level.demonstrations).unwrap());
            let mut h = 0;
            for seed in 0..seeds {
                let l = learn(&teaching, &cfg.game.start(), 2, 1.0, &IrlParams::default(), &LearnerModel::Ideal, &mut ChaCha8Rng::seed_from_u64(seed));
                if closest(&l.estimate, &options) == cfg.name {
                    h += 1;
                }
                assert!(cosine(&l.estimate, &l.estimate) > 0.99);
            }
            per.push(format!("{} k={cond}: {h}/{seeds}", cfg.name));
            hits += h;
            total += seeds;
        }
    }
    let rate = hits as f64 / total as f64;
    eprintln!("strategy recovery {hits}/{total} = {rate:.3}; {}", per.join(", "));
    assert!(rate >= RECOVERY_THRESHOLD, "recovery rate {rate:.3}: {}", per.join(", "));
}

/// Measured with the default parameters (beta 10, 1000 burn-in + 4000 samples): 240 of 240
/// (4 configurations x k = 2, 3, 4 x 20 seeds). The bar leaves room for sampler changes.
const RECOVERY_THRESHOLD: f64 = 0.9;

#[test]
fn survey_rule_is_in_range_and_reverses() {
    let study = shipped();
    let items = &study.survey.items;
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for signal in [SurveySignal::Random, SurveySignal::Learner { confidence: 1.0, performance: 1.0 }, SurveySignal::Learner { confidence: 0.0, performance: 0.2 }] {
        let a = survey_answers(items, 1, 7, signal, &mut rng);
        assert_eq!(a.len(), items.len());
        assert!(a.values().all(|v| (1..=7).contains(v)));
    }
    // A confident learner agrees with learning_1 and disagrees with its reverse, learning_2.
    let mut l1 = 0;
    let mut l2 = 0;
    for _ in 0..200 {
        let a = survey_answers(items, 1, 7, SurveySignal::Learner { confidence: 1.0, performance: 1.0 }, &mut rng);
        l1 += a["learning_1"];
        l2 += a["learning_2"];
    }
    assert!(l1 as f64 / 200.0 > 5.5 && (l2 as f64 / 200.0) < 2.5, "{l1} {l2}");
}

#[test]
fn human_values_follow_the_believed_robot() {
    // divide_by_kind on (1, 1): the optimal joint action is (duck, lego); the human's values
    // are those with the robot on lego, so picking the duck is best.
    let g = Graph::reachable(2, 1.0, [State { counts: crate::game::Counts(vec![1, 1]), steps_left: 2 }]);
    let v = GameValues::from_weights(g, &[3.0, 1.0, 1.0, 3.0, -1.0]);
    let hv = v.human_values(&State { counts: crate::game::Counts(vec![1, 1]), steps_left: 2 }).unwrap();
    let best = hv.iter().max_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
    assert_eq!(best.0, Action::Pick(0));
    assert_eq!(hv.len(), 3);
}

/// The sampler targets the posterior: its mean agrees with self-normalised importance
/// sampling from the uniform prior (a broad posterior, so the importance weights are usable).
#[test]
fn mcmc_mean_matches_importance_sampling() {
    use super::irl::{Likelihood, standard_normal};
    let study = shipped();
    let (b, _) = bundle::compute(&study, 2, |_, _| {}).unwrap();
    for name in ["robot_leads", "divide_by_kind"] {
        let level = b.level(name, 2).unwrap();
        let demos = demonstrations_of(&study.kinds, &level.demonstrations).unwrap();
        let params = IrlParams { beta: 2.0, burn_in: 2000, samples: 40_000, thin: 2, step: 0.3 };
        let p = posterior(&demos, 2, 1.0, &params, &mut ChaCha8Rng::seed_from_u64(5));
        let mut lik = Likelihood::new(&demos, 2, 1.0, 2.0);
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let draws: Vec<(Vec<f64>, f64)> = (0..100_000)
            .map(|_| {
                let z: Vec<f64> = (0..5).map(|_| standard_normal(&mut rng)).collect();
                let u = super::irl::normalised(&z).unwrap();
                let l = lik.log_likelihood(&u);
                (u, l)
            })
            .collect();
        let max = draws.iter().map(|d| d.1).fold(f64::NEG_INFINITY, f64::max);
        let wts: Vec<f64> = draws.iter().map(|d| (d.1 - max).exp()).collect();
        let sum: f64 = wts.iter().sum();
        let ess = sum * sum / wts.iter().map(|w| w * w).sum::<f64>();
        assert!(ess > 2000.0, "{name}: importance sampling too degenerate to compare (ess {ess:.0})");
        let mut mean = vec![0.0; 5];
        for ((u, _), w) in draws.iter().zip(&wts) {
            for (m, x) in mean.iter_mut().zip(u) {
                *m += w * x / sum;
            }
        }
        for (a, b) in p.mean.iter().zip(&mean) {
            assert!((a - b).abs() < 0.03, "{name}: MCMC mean {:?} vs importance sampling {mean:?} (ess {ess:.0})", p.mean);
        }
    }
}

mod bounded_learners {
    use super::super::bounded::{Bounds, evidence, level0_robot, plan_values};
    use super::super::irl::{Demonstration, IrlParams, posterior, posterior_of};
    use super::super::learner::{LearnerModel, Teaching, learn};
    use super::super::model::Graph;
    use super::super::player::{GameValues, PolicyOption, closest_policy};
    use super::shipped;
    use crate::game::{Action, Context, Gamma, Kinds, Solver, State, TIE_TOLERANCE, Weights};
    use rand_chacha::ChaCha8Rng;
    use rand_chacha::rand_core::SeedableRng;

    fn demo(w: &[f64], counts: Vec<u8>) -> Demonstration {
        let kinds = Kinds::new(["duck", "lego"]).unwrap();
        let ctx = Context::new(&kinds, counts).unwrap();
        let table = Solver::covering([&ctx]).solve(&Weights::new(&kinds, w.to_vec()).unwrap(), Gamma::default(), TIE_TOLERANCE);
        Demonstration { steps: table.rollout(&ctx).into_iter().map(|s| (s.state, s.action)).collect() }
    }

    fn concentration(demos: &[Demonstration], model: Option<Bounds>, seed: u64) -> f64 {
        let params = IrlParams { samples: 8000, ..IrlParams::default() };
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        match model {
            Some(b) => posterior_of(&evidence(demos, params.beta, &b), 2, 1.0, &params, &mut rng).concentration(),
            None => posterior(demos, 2, 1.0, &params, &mut rng).concentration(),
        }
    }

    /// Demonstrations of the same behaviour on ever larger tables: (n, n), (n, 0), (0, n) and
    /// (n, 2n) for n = 1..4, each the full rollout of the configuration's `pi*`.
    fn chains(w: &[f64]) -> Vec<Vec<Demonstration>> {
        [[1u8, 1], [1, 0], [0, 1], [1, 2]].iter().map(|c| (1..=4u8).map(|n| demo(w, vec![c[0] * n, c[1] * n])).collect()).collect()
    }

    #[test]
    fn a_longer_demonstration_never_makes_the_complexity_noise_learner_more_certain() {
        let study = shipped();
        // Above the MCMC error of a concentration at 8000 samples (under 0.005 for these chains).
        let tol = 0.005;
        for cfg in &study.configurations {
            for chain in chains(cfg.weights.as_slice()) {
                let shown: Vec<usize> = chain.iter().map(|d| d.steps.len()).collect();
                for noise in [0.0, 0.25, 1.0] {
                    let b = Bounds { complexity_noise: noise, memory: None, plan_depth: None, episodic: true };
                    let c: Vec<f64> = chain.iter().map(|d| concentration(std::slice::from_ref(d), Some(b), 1)).collect();
                    for i in 1..c.len() {
                        assert!(c[i] <= c[i - 1] + tol, "{} noise {noise}: steps {shown:?}, concentrations {c:?}", cfg.name);
                    }
                    if noise > 0.0 {
                        assert!(c[3] < c[0] - 0.01, "{} noise {noise}: the largest table should be weaker evidence: {c:?}", cfg.name);
                    }
                }
                // The ideal learner counts every step: the same chain makes it more certain,
                // so the property above is the model's, not the chain's.
                let ideal: Vec<f64> = chain.iter().map(|d| concentration(std::slice::from_ref(d), None, 1)).collect();
                assert!(ideal[3] > ideal[0] + 0.05, "{}: {ideal:?}", cfg.name);
            }
        }
    }

    #[test]
    fn rationality_falls_with_the_objects_on_the_table() {
        use super::super::bounded::demonstration_beta;
        assert_eq!(demonstration_beta(10.0, 0.25, 1), 10.0);
        assert_eq!(demonstration_beta(10.0, 0.25, 5), 5.0);
        assert_eq!(demonstration_beta(10.0, 0.0, 8), 10.0);
        let d = [demo(&[3.0, 1.0, 1.0, 3.0, -1.0], vec![2, 2])];
        let e = evidence(&d, 10.0, &Bounds { complexity_noise: 0.5, memory: None, plan_depth: None, episodic: true });
        assert_eq!(e.len(), 1);
        assert_eq!(e[0].beta, 10.0 / 2.5);
        assert_eq!(e[0].step_weight, 1.0 / d[0].steps.len() as f64);
    }

    #[test]
    fn without_its_bounds_the_demonstration_learner_is_the_ideal_one() {
        let w = [-1.0, 1.0, 3.0, 2.0, -1.0];
        let demos = [demo(&w, vec![1, 2]), demo(&w, vec![2, 3])];
        let params = IrlParams { samples: 1000, burn_in: 300, ..IrlParams::default() };
        let open = Bounds { complexity_noise: 0.0, memory: None, plan_depth: None, episodic: false };
        let a = posterior_of(&evidence(&demos, params.beta, &open), 2, 1.0, &params, &mut ChaCha8Rng::seed_from_u64(8));
        let b = posterior(&demos, 2, 1.0, &params, &mut ChaCha8Rng::seed_from_u64(8));
        assert_eq!(a.samples, b.samples);
        // Each bound on its own moves the posterior away from the ideal one.
        for bound in [Bounds { complexity_noise: 0.25, ..open }, Bounds { memory: Some(1), ..open }, Bounds { episodic: true, ..open }] {
            let c = posterior_of(&evidence(&demos, params.beta, &bound), 2, 1.0, &params, &mut ChaCha8Rng::seed_from_u64(8));
            assert_ne!(c.samples, b.samples, "{bound:?}");
        }
    }

    #[test]
    fn memory_of_one_forgets_the_first_of_two_demonstrations() {
        let w = [3.0, 1.0, 1.0, 3.0, -1.0];
        let (first, second) = (demo(&w, vec![0, 2]), demo(&w, vec![2, 0]));
        let params = IrlParams { samples: 1000, burn_in: 300, ..IrlParams::default() };
        let run = |demos: &[Demonstration], memory: Option<usize>| {
            let b = Bounds { complexity_noise: 0.25, memory, plan_depth: None, episodic: true };
            posterior_of(&evidence(demos, params.beta, &b), 2, 1.0, &params, &mut ChaCha8Rng::seed_from_u64(4))
        };
        let both = [first.clone(), second.clone()];
        let forgetful = run(&both, Some(1));
        // Exactly the posterior of the second demonstration alone: the first left no trace.
        assert_eq!(forgetful.samples, run(std::slice::from_ref(&second), Some(1)).samples);
        assert_eq!(forgetful.steps, second.steps.len());
        // With room for both, the first one counts.
        let remembering = run(&both, Some(2));
        assert_ne!(remembering.samples, forgetful.samples);
        assert_eq!(remembering.steps, first.steps.len() + second.steps.len());
        // What the first demonstration teaches (the robot takes legos: weight 3 of the robot's
        // lego) is only known with it.
        assert!(remembering.mean[3] > forgetful.mean[3] + 0.1, "{:?} vs {:?}", remembering.mean, forgetful.mean);
    }

    /// A score sheet where the human should clean up alone (its rewards are three times the
    /// robot's and time is plentiful), on the shipped 3 + 3 game.
    fn human_alone() -> Vec<f64> {
        vec![3.0, 3.0, 1.0, 1.0, -0.1]
    }

    #[test]
    fn depth_one_planning_names_a_configuration_wrong_that_exact_planning_names_right() {
        let study = shipped();
        let game = study.configuration("human_solo").unwrap().game.clone();
        let options: Vec<(String, Vec<f64>, crate::game::PolicyTable)> =
            study.configurations.iter().map(|c| (c.name.clone(), c.weights.as_slice().to_vec(), Solver::covering([&game]).solve(&c.weights, study.gamma, TIE_TOLERANCE))).collect();
        let weighed: Vec<PolicyOption> = options.iter().map(|(id, w, t)| PolicyOption { id, weights: w, policy: t }).collect();
        let sheet = Teaching::ScoreSheet(human_alone());
        let answer = |depth: Option<u32>| {
            let model = LearnerModel::Bounded(Bounds { plan_depth: depth, ..Bounds::default() });
            let l = learn(&sheet, &game.start(), 2, 1.0, &IrlParams::default(), &model, &mut ChaCha8Rng::seed_from_u64(1));
            closest_policy(&l.values, &game.start(), &l.estimate, &weighed).to_string()
        };
        // Exact planning sees that the robot should wait: the human_solo strategy.
        assert_eq!(answer(None), "human_solo");
        // Depth 1 expects the robot to take the ducks (its best item on the sheet), so it
        // takes legos beside it and believes in the robot_leads strategy.
        assert_eq!(answer(Some(1)), "robot_leads");
        let kinds = study.kinds.clone();
        let s = game.start();
        assert_eq!(level0_robot(&human_alone(), &s), kinds.parse_action("duck").unwrap());
        let v = plan_values(Graph::reachable(2, 1.0, [s.clone()]), &human_alone(), 1);
        assert_eq!(v.believed(&s).unwrap().human, kinds.parse_action("lego").unwrap());
    }

    #[test]
    fn deeper_planning_against_the_level0_robot_reaches_the_exact_plan_where_it_agrees() {
        // divide_by_kind: the level-0 robot (legos, its best item) is what pi* has it do while
        // legos remain, so every depth plays the human half of pi* on the game's optimal path.
        let study = shipped();
        let cfg = study.configuration("divide_by_kind").unwrap();
        let table = Solver::covering([&cfg.game]).solve(&cfg.weights, study.gamma, TIE_TOLERANCE);
        for depth in 1..=6 {
            let v = plan_values(Graph::reachable(2, 1.0, [cfg.game.start()]), cfg.weights.as_slice(), depth);
            let mut s = cfg.game.start();
            while let Some(best) = table.policy(&s) {
                assert_eq!(v.believed(&s).unwrap().human, best.human, "depth {depth} at {s:?}");
                s = crate::game::step(&s, best).next;
            }
        }
        // Off that path (no legos left) the level-0 robot reaches for a duck; the human waits
        // although pi* has it take the duck: limited planning's mistake.
        let off = State { counts: crate::game::Counts(vec![2, 0]), steps_left: 2 };
        let v = plan_values(Graph::reachable(2, 1.0, [off.clone()]), cfg.weights.as_slice(), 2);
        assert_eq!(v.believed(&off).unwrap().human, Action::None);
        assert_eq!(table.policy(&off).unwrap().human, Action::Pick(0));
    }

    #[test]
    fn believed_policy_of_known_weights_is_pi_star() {
        let study = shipped();
        for cfg in &study.configurations {
            let table = Solver::covering([&cfg.game]).solve(&cfg.weights, study.gamma, TIE_TOLERANCE);
            let v = GameValues::from_weights(Graph::reachable(2, 1.0, [cfg.game.start()]), cfg.weights.as_slice());
            assert_eq!(v.agreement(&table), 1.0, "{}", cfg.name);
        }
    }
}

/// Simulated participants who differ (issue 29): what each drawn parameter changes.
mod differing_bots {
    use super::super::bounded::Bounds;
    use super::super::irl::IrlParams;
    use super::super::learner::{LearnerModel, Teaching, learn};
    use super::super::player::{PolicyOption, SurveySignal, careless_answers, closest_policy, survey_answers};
    use super::super::population::{Count, Distribution, PARAMETERS, Population, quirks_rng, read_sheet};
    use super::shipped;
    use crate::game::{Solver, TIE_TOLERANCE};
    use rand_chacha::ChaCha8Rng;
    use rand_chacha::rand_core::SeedableRng;

    #[test]
    fn distributions_read_back_as_written_and_refuse_what_they_cannot_draw() {
        for text in ["10", "normal(10, 3)", "normal(10, 3) at least 1", "lognormal(1500, 0.4)", "uniform(0, 0.2)"] {
            let d: Distribution = text.parse().unwrap();
            assert_eq!(d.to_string(), text);
            assert_eq!(d.to_string().parse::<Distribution>().unwrap(), d);
        }
        assert_eq!("normal(10, 3) at least 1".parse::<Distribution>().unwrap().describe(), "normal(mean 10, sd 3) truncated at 1");
        assert_eq!("lognormal(1500, 0.4)".parse::<Distribution>().unwrap().describe(), "lognormal(median 1500, sd of log 0.4)");
        for bad in
            ["", "normal(1)", "normal(1, -1)", "normal(0, 1) at least 9", "uniform(1, 0)", "lognormal(0, 1)", "gamma(1, 2)", "normal(1, 2", "uniform(0, 1) at least 0", "nan"]
        {
            assert!(bad.parse::<Distribution>().is_err(), "{bad:?} parsed");
        }
        assert_eq!(Count::parse("all", &["all"]).unwrap(), Count::Unlimited);
        assert!(Count::parse("0", &["all"]).is_err() && Count::parse("2.5", &["all"]).is_err());
        // A chance outside 0..1, a rationality below 0: refused, naming the parameter.
        let p = Population { sheet_errors: "uniform(0, 1.5)".parse().unwrap(), ..Population::default() };
        assert!(p.check().unwrap_err().starts_with("simulate.sheet_errors"));
        let p = Population { rationality: "normal(10, 3)".parse().unwrap(), ..Population::default() };
        assert!(p.check().unwrap_err().starts_with("simulate.rationality"));
        assert_eq!(Population::default().check(), Ok(()));
        assert_eq!(Population::default().describe().iter().map(|d| d.0).collect::<Vec<_>>(), PARAMETERS);
    }

    #[test]
    fn each_bot_draws_its_own_parameters_from_the_seed_and_its_index() {
        let p = Population::default();
        let a: Vec<_> = (0..200).map(|i| p.draw(7, i)).collect();
        assert_eq!(a, (0..200).map(|i| p.draw(7, i)).collect::<Vec<_>>(), "the same seed draws the same bots");
        assert_ne!(a[..10], (0..10).map(|i| p.draw(8, i)).collect::<Vec<_>>()[..]);
        let mean = |f: &dyn Fn(&super::super::population::BotParameters) -> f64| a.iter().map(f).sum::<f64>() / a.len() as f64;
        let sd = |f: &dyn Fn(&super::super::population::BotParameters) -> f64| {
            let m = mean(f);
            (a.iter().map(|x| (f(x) - m).powi(2)).sum::<f64>() / (a.len() - 1) as f64).sqrt()
        };
        // The default distributions, roughly: centres and spreads as documented.
        assert!((mean(&|x| x.rationality.ln()) - 10f64.ln()).abs() < 0.1 && (sd(&|x| x.rationality.ln()) - 0.6).abs() < 0.08, "{}", mean(&|x| x.rationality));
        assert!(a.iter().all(|x| x.rationality > 0.0 && x.complexity_noise >= 0.0 && (0.0..=0.2).contains(&x.sheet_errors) && (0.0..=0.3).contains(&x.careless)));
        assert!(a.iter().all(|x| x.memory.is_some_and(|m| m >= 1) && x.plan_depth.is_some_and(|d| d >= 1)));
        let memories: std::collections::BTreeSet<u32> = a.iter().filter_map(|x| x.memory).collect();
        assert!(memories.len() >= 4, "memory varies: {memories:?}");
        let mut times: Vec<f64> = a.iter().map(|x| x.decision_ms).collect();
        times.sort_by(f64::total_cmp);
        assert!((times[100] - 1500.0).abs() < 200.0, "median decision time {}", times[100]);
        // A fixed population: every bot alike, no reading errors, careful.
        let fixed = Population::fixed(10.0, 1500.0);
        let b: Vec<_> = (0..5).map(|i| fixed.draw(7, i)).collect();
        assert!(b.iter().all(|x| *x == b[0] && x.rationality == 10.0 && x.sheet_errors == 0.0 && x.careless == 0.0 && x.memory == Some(3) && x.plan_depth == Some(2)));
        // Fixing one parameter (as the sweep does) leaves the others' draws as they were.
        let swept = Population { complexity_noise: Distribution::Fixed(0.5), ..p };
        let c = swept.draw(7, 3);
        assert_eq!((c.complexity_noise, c.rationality, c.memory, c.careless), (0.5, a[3].rationality, a[3].memory, a[3].careless));
    }

    #[test]
    fn reading_errors_take_another_number_of_the_sheet_at_their_rate() {
        let sheet = [3.0, 1.0, -1.0, 2.0, -0.5];
        let mut rng = quirks_rng(1, 0);
        assert!((0..100).all(|_| read_sheet(&sheet, 0.0, &mut rng) == sheet));
        let (mut misread, mut all) = (0, 0);
        for _ in 0..2000 {
            let read = read_sheet(&sheet, 0.2, &mut rng);
            for (i, v) in read.iter().enumerate() {
                assert!(sheet.contains(v), "a misread number is one of the sheet's");
                all += 1;
                misread += (*v != sheet[i]) as usize;
            }
        }
        let rate = misread as f64 / all as f64;
        assert!((rate - 0.2).abs() < 0.02, "{rate}");
        assert!(read_sheet(&sheet, 1.0, &mut rng).iter().zip(&sheet).all(|(a, b)| a != b), "every number misread");
    }

    #[test]
    fn a_score_sheet_bot_names_the_strategy_it_read_not_the_true_one() {
        // The explicit condition's strategy answer comes from the sheet as read: the robot's
        // and the human's rows mixed up on divide_by_kind's sheet give another strategy.
        let study = shipped();
        let cfg = study.configuration("divide_by_kind").unwrap();
        let game = cfg.game.clone();
        let options: Vec<(String, Vec<f64>, crate::game::PolicyTable)> =
            study.configurations.iter().map(|c| (c.name.clone(), c.weights.as_slice().to_vec(), Solver::covering([&game]).solve(&c.weights, study.gamma, TIE_TOLERANCE))).collect();
        let weighed: Vec<PolicyOption> = options.iter().map(|(id, w, t)| PolicyOption { id, weights: w, policy: t }).collect();
        let answer = |w: Vec<f64>| {
            let l = learn(&Teaching::ScoreSheet(w), &game.start(), 2, 1.0, &IrlParams::default(), &LearnerModel::Bounded(Bounds::default()), &mut ChaCha8Rng::seed_from_u64(1));
            closest_policy(&l.values, &game.start(), &l.estimate, &weighed).to_string()
        };
        let truth = cfg.weights.as_slice().to_vec();
        assert_eq!(answer(truth.clone()), "divide_by_kind");
        // [3, 1, 1, 3, -1] read as [1, 3, 3, 1, -1]: the human's duck reward taken from the robot's row, and so on.
        let mixed = vec![truth[2], truth[3], truth[0], truth[1], truth[4]];
        assert_ne!(answer(mixed), "divide_by_kind");
    }

    #[test]
    fn a_careless_bot_answers_at_random_and_a_careful_one_as_before() {
        let study = shipped();
        let items = &study.survey.items;
        let signal = SurveySignal::Learner { confidence: 0.8, performance: 0.9 };
        let careful = survey_answers(items, 1, 7, signal, &mut ChaCha8Rng::seed_from_u64(4));
        assert_eq!(careless_answers(careful.clone(), 1, 7, 0.0, &mut quirks_rng(1, 0)), careful);
        // Always careless: the attention checks fail at the chance of a random answer.
        let mut failed = 0;
        let runs = 400;
        for i in 0..runs {
            let a = careless_answers(careful.clone(), 1, 7, 1.0, &mut quirks_rng(1, i));
            assert!(a.values().all(|v| (1..=7).contains(v)));
            failed += items.iter().filter(|it| it.is_attention() && !it.passes(a[&it.id])).count();
        }
        // attention_1 passes 1 of 7 answers, attention_2 3 of 7: 6/7 + 4/7 failures a bot.
        let per_bot = failed as f64 / runs as f64;
        assert!((per_bot - 10.0 / 7.0).abs() < 0.12, "{per_bot}");
        assert!(items.iter().filter(|it| it.is_attention()).all(|it| it.passes(careful[&it.id])), "a careful bot passes them");
    }

    #[test]
    fn the_study_file_sets_the_population_and_leaves_the_version_alone() {
        let text = include_str!("../../study.toml");
        let plain = crate::study::Study::parse(text).unwrap();
        assert_eq!(plain.simulate, Population::default());
        let with = format!("{text}\n[simulate]\nrationality = 5\nmemory = \"all\"\nsheet_errors = \"uniform(0, 0.5)\"\nplan_depth = \"normal(3, 1)\"\n");
        let s = crate::study::Study::parse(&with).unwrap();
        assert_eq!(s.simulate.rationality, Distribution::Fixed(5.0));
        assert_eq!(s.simulate.memory, Count::Unlimited);
        assert_eq!(s.simulate.sheet_errors, Distribution::Uniform { low: 0.0, high: 0.5 });
        assert_eq!(s.simulate.plan_depth, Count::Drawn(Distribution::Normal { mean: 3.0, sd: 1.0, min: None }));
        assert_eq!(s.simulate.careless, Population::default().careless, "a parameter not named keeps its default");
        // No participant sees the bots' population: the version is the same.
        let b = crate::study::bundle::compute(&plain, plain.k_max, |_, _| {}).unwrap().0;
        assert_eq!(crate::study::version::version(&plain, &b).0, crate::study::version::version(&s, &b).0);
        for (bad, field) in
            [("rationality = \"normal(1, 2\"", "simulate.rationality"), ("patience = 3", "simulate.patience"), ("careless = 2", "simulate"), ("memory = 0", "simulate.memory")]
        {
            let e = crate::study::Study::parse(&format!("{text}\n[simulate]\n{bad}\n")).unwrap_err();
            assert_eq!(e.field, field, "{bad}: {e}");
            assert!(e.line.is_some(), "{bad}: {e}");
        }
    }
}
