//! The HTTP side of the bots: each simulated participant goes through the JSON API exactly as
//! SPEC section 4 describes (consent, practice, per round teaching -> viewed -> game ->
//! strategy, questionnaire, completion), with `"simulated": true` at enrolment.
//!
//! The bots read the study file (it is the researcher's own) for what a participant is told
//! (the practice's weights, the strategy sentences to map option texts to configurations,
//! the kinds); the learners take what they learn only from the round's teaching material.
//! The optimal bot, a test oracle, also uses the round's configuration name.

use super::irl::{Demonstration, standard_normal};
use super::learner::{Learned, LearnerModel, PosteriorStats, Teaching, learn};
use super::model::Graph;
use super::player::{GameValues, PolicyOption, SurveySignal, careless_answers, closest, closest_policy, survey_answers};
use super::population::{BotParameters, quirks_rng, read_sheet};
use super::{BotKind, SimConfig};
use crate::api;
use crate::api::client::{Client, Game};
use crate::game::{JointAction, Kinds, PolicyTable, Solver, State, TIE_TOLERANCE, legal_actions};
use crate::study::bundle::DemonstrationJson;
use crate::study::{Study, SurveyItem};
use anyhow::{Context as _, anyhow, bail};
use futures::StreamExt;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use serde::Serialize;
use serde_json::Value;
use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// One round as the bot lived it.
#[derive(Debug, Clone, Serialize)]
pub struct RoundOutcome {
    pub index: usize,
    pub configuration: String,
    /// "demonstrations" or "score_sheet".
    pub teaching: String,
    pub demonstrations: usize,
    pub human_actions: Vec<String>,
    pub score: f64,
    pub optimal_score: f64,
    pub performance_ratio: f64,
    /// The option id sent, and the configuration its text names.
    pub choice: String,
    pub chosen_configuration: String,
    pub correct: bool,
    pub posterior: Option<PosteriorStats>,
    /// Share of the turns whose robot move was the one the learner expected (learners only).
    pub predicted_robot: Option<f64>,
}

/// One simulated participant's whole run.
#[derive(Debug, Clone, Serialize)]
pub struct ParticipantOutcome {
    pub index: usize,
    pub participant_id: String,
    pub condition: String,
    pub bot: BotKind,
    /// The bot's own parameters, as drawn.
    pub parameters: BotParameters,
    pub practice_ratio: f64,
    pub rounds: Vec<RoundOutcome>,
    pub survey: BTreeMap<String, i64>,
    pub completion_code: String,
    pub wall_ms: f64,
}

impl ParticipantOutcome {
    pub fn mean_ratio(&self) -> f64 {
        self.rounds.iter().map(|r| r.performance_ratio).sum::<f64>() / self.rounds.len().max(1) as f64
    }
    pub fn accuracy(&self) -> f64 {
        self.rounds.iter().filter(|r| r.correct).count() as f64 / self.rounds.len().max(1) as f64
    }
}

/// A finished run.
#[derive(Debug, Clone)]
pub struct RunReport {
    pub outcomes: Vec<ParticipantOutcome>,
    pub enrol_time: Duration,
    pub wall: Duration,
}

/// What every bot of a run shares.
struct Ctx {
    /// Retrying: a refused connection or a 429/503 (which change nothing on the server) is
    /// tried again with backoff; anything else is final.
    api: Client,
    study: Study,
    config: SimConfig,
    /// Strategy sentence -> configuration name and weights.
    by_text: HashMap<String, (String, Vec<f64>)>,
    /// `pi*` of every configuration and the practice over its game (the optimal bot).
    optimal: HashMap<String, PolicyTable>,
    /// `pi*` of each configuration (second) over the game of each round's configuration
    /// (first): what a belief-based strategy answer compares its policy with.
    policies: HashMap<(String, String), PolicyTable>,
}

struct Enrolled {
    index: usize,
    token: String,
    participant_id: String,
    condition: String,
    rounds: Vec<String>,
}

/// Runs `config.participants` bots against the server at `base`.
pub async fn run(base: &str, study: &Study, config: &SimConfig, progress: impl Fn(usize) + Send + Sync + 'static) -> anyhow::Result<RunReport> {
    let started = Instant::now();
    let http = reqwest::Client::builder().timeout(Duration::from_secs(60)).pool_max_idle_per_host(64).build()?;
    let api = Client::new(http, base).retrying();
    let by_text = study.configurations.iter().map(|c| (c.strategy.clone(), (c.name.clone(), c.weights.as_slice().to_vec()))).collect();
    let optimal = std::iter::once(&study.practice)
        .chain(&study.configurations)
        .map(|c| (c.name.clone(), Solver::covering([&c.game]).solve(&c.weights, study.gamma, TIE_TOLERANCE)))
        .collect();
    let policies = study
        .configurations
        .iter()
        .flat_map(|round| {
            study.configurations.iter().map(move |c| ((round.name.clone(), c.name.clone()), Solver::covering([&round.game]).solve(&c.weights, study.gamma, TIE_TOLERANCE)))
        })
        .collect();
    let ctx = Arc::new(Ctx { api, study: study.clone(), config: config.clone(), by_text, optimal, policies });
    // One after the other, in index order: a seeded server then assigns the same conditions.
    let mut enrolled = Vec::with_capacity(config.participants);
    for index in 0..config.participants {
        enrolled.push(enrol(&ctx, index).await?);
    }
    let enrol_time = started.elapsed();
    let progress = Arc::new(progress);
    let done = Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let results: Vec<anyhow::Result<ParticipantOutcome>> = futures::stream::iter(enrolled)
        .map(|e| {
            let ctx = ctx.clone();
            let progress = progress.clone();
            let done = done.clone();
            async move {
                let index = e.index;
                let r = tokio::spawn(participant(ctx, e)).await.map_err(|j| anyhow!("participant {index}: task failed: {j}")).and_then(|r| r);
                progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1);
                r
            }
        })
        .buffer_unordered(config.concurrency.max(1))
        .collect()
        .await;
    let mut outcomes = Vec::with_capacity(results.len());
    let mut errors = Vec::new();
    for r in results {
        match r {
            Ok(o) => outcomes.push(o),
            Err(e) => errors.push(format!("{e:#}")),
        }
    }
    if !errors.is_empty() {
        bail!("{} of {} simulated participants failed; first: {}", errors.len(), config.participants, errors[0]);
    }
    outcomes.sort_by_key(|o| o.index);
    Ok(RunReport { outcomes, enrol_time, wall: started.elapsed() })
}

async fn enrol(ctx: &Ctx, index: usize) -> anyhow::Result<Enrolled> {
    let v =
        ctx.api.enrol(&api::Enrolment { consent: Some(true), simulated: true, ..Default::default() }).await.with_context(|| format!("enrolling simulated participant {index}"))?;
    // A simulated participant is told each round's configuration (a person never is).
    let rounds = v
        .rounds
        .into_iter()
        .map(|r| r.configuration.ok_or_else(|| anyhow!("the server did not name round {}'s configuration to simulated participant {index}", r.index)))
        .collect::<anyhow::Result<_>>()?;
    Ok(Enrolled { index, token: v.token, participant_id: v.participant_id, condition: v.condition, rounds })
}

/// The bot's generator: the run's seed, the participant's index as the stream.
pub fn participant_rng(seed: u64, index: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(index as u64);
    rng
}

/// How the bot picks its action in a game.
enum Mind<'a> {
    Values(&'a GameValues),
    Random,
    Optimal(&'a PolicyTable),
}

/// The round's teaching material turned into what the learner sees.
pub fn teaching_of(kinds: &Kinds, t: &api::TeachingMaterial) -> anyhow::Result<Teaching> {
    // The sheet's weights are read exactly, so with demonstrations beside it the bot goes by
    // the sheet; with nothing shown its posterior is its prior.
    if let Some((rewards, step_cost)) = t.sheet() {
        let per = |agent: &str, values: &api::PerKind<f64>| -> anyhow::Result<Vec<f64>> {
            kinds.names().iter().map(|k| values.get(k).copied().ok_or_else(|| anyhow!("score sheet without {agent}.{k}"))).collect()
        };
        let mut w = per("human", &rewards.human)?;
        w.extend(per("robot", &rewards.robot)?);
        w.push(step_cost);
        return Ok(Teaching::ScoreSheet(w));
    }
    Ok(Teaching::Demonstrations(demonstrations_of(kinds, t.demonstrations())?))
}

/// Demonstrations as the server shows them (and the bundle holds them), as states and joint
/// actions.
pub fn demonstrations_of(kinds: &Kinds, shown: &[DemonstrationJson]) -> anyhow::Result<Vec<Demonstration>> {
    let mut demos = Vec::with_capacity(shown.len());
    for d in shown {
        let mut steps = Vec::with_capacity(d.steps.len());
        for s in &d.steps {
            let counts = kinds.counts_from_pairs(s.counts.iter().map(|(k, c)| (k.as_str(), c.as_i64().unwrap_or(-1))))?;
            let a = JointAction { human: kinds.parse_action(&s.human)?, robot: kinds.parse_action(&s.robot)? };
            steps.push((State { counts, steps_left: s.steps_left }, a));
        }
        demos.push(Demonstration { steps });
    }
    Ok(demos)
}

/// Plays a started game to its end; returns the human actions, the last answer and, for a
/// learner, the share of turns whose robot move it expected.
async fn play(
    ctx: &Ctx,
    api: &Client,
    game: Game,
    start: api::GameState,
    mind: Mind<'_>,
    p: &BotParameters,
    rng: &mut ChaCha8Rng,
) -> anyhow::Result<(Vec<String>, api::TurnAnswer, Option<f64>)> {
    let kinds = &ctx.study.kinds;
    let mut state = State { counts: counts_of(kinds, &start.counts)?, steps_left: start.steps_left as u32 };
    let mut turn = u32::try_from(start.turn)?;
    let mut actions = Vec::new();
    let (mut expected_right, mut turns) = (0usize, 0usize);
    if start.done {
        bail!("{game:?}: the game was over before the bot played");
    }
    loop {
        let a = match &mind {
            Mind::Values(v) => v.choose(&state, p.rationality, rng).ok_or_else(|| anyhow!("state {state:?} outside the learner's game"))?,
            Mind::Random => {
                let legal = legal_actions(&state);
                legal[rng.random_range(0..legal.len())]
            }
            Mind::Optimal(t) => t.policy(&state).ok_or_else(|| anyhow!("no optimal action in {state:?}"))?.human,
        };
        let expected_robot = match &mind {
            Mind::Values(v) => v.believed(&state).map(|j| j.robot),
            _ => None,
        };
        // A lognormal decision time around the bot's own median: reported, not waited.
        let ms = (p.decision_ms * (0.4 * standard_normal(rng)).exp()).round();
        let request = api::TurnRequest { turn, action: kinds.action_name(a).to_string(), decision_ms: Some(ms) };
        let ans = api.turn(game, &request).await?;
        actions.push(request.action);
        turns += 1;
        if let Some(e) = expected_robot {
            expected_right += (kinds.parse_action(&ans.robot)? == e) as usize;
        }
        if ans.done {
            let predicted = matches!(mind, Mind::Values(_)).then(|| expected_right as f64 / turns as f64);
            return Ok((actions, ans, predicted));
        }
        state = State { counts: counts_of(kinds, &ans.counts)?, steps_left: ans.steps_left };
        turn = u32::try_from(ans.turn + 1)?;
    }
}

fn counts_of(kinds: &Kinds, counts: &api::PerKind<u8>) -> anyhow::Result<crate::game::Counts> {
    Ok(kinds.counts_from_pairs(counts.iter().map(|(k, &c)| (k, i64::from(c))))?)
}

fn ratio_of(ans: &api::TurnAnswer) -> anyhow::Result<(f64, f64, f64)> {
    let missing = || anyhow!("the last turn's answer has no optimal_score or performance_ratio: {ans:?}");
    Ok((ans.score, ans.optimal_score.ok_or_else(missing)?, ans.performance_ratio.ok_or_else(missing)?))
}

async fn participant(ctx: Arc<Ctx>, e: Enrolled) -> anyhow::Result<ParticipantOutcome> {
    let index = e.index;
    run_participant(&ctx, e).await.with_context(|| format!("simulated participant {index}"))
}

async fn run_participant(ctx: &Ctx, e: Enrolled) -> anyhow::Result<ParticipantOutcome> {
    let started = Instant::now();
    let api = &ctx.api.with_token(&e.token);
    let study = &ctx.study;
    let k = study.kinds.len();
    let gamma = study.gamma.value();
    let bot = ctx.config.bot;
    let mut rng = participant_rng(ctx.config.seed, e.index);
    let parameters = ctx.config.parameters(e.index);
    let model = ctx.config.model_of(&parameters);
    let mut quirks = quirks_rng(ctx.config.seed, e.index);

    // Practice: told the practice's scores (the instructions), so learners play them.
    let start = api.start_game(Game::Practice).await?;
    let practice_values;
    let mind = match bot {
        BotKind::Learner => {
            let s = State { counts: counts_of(&study.kinds, &start.counts)?, steps_left: start.steps_left as u32 };
            practice_values = GameValues::from_weights(Graph::reachable(k, gamma, [s]), study.practice.weights.as_slice());
            Mind::Values(&practice_values)
        }
        BotKind::Random => Mind::Random,
        BotKind::Optimal => Mind::Optimal(&ctx.optimal[&study.practice.name]),
    };
    let (_, last, _) = play(ctx, api, Game::Practice, start, mind, &parameters, &mut rng).await?;
    let practice_ratio = ratio_of(&last)?.2;
    // The bots know the rules they play by: they pass the comprehension check.
    if let Some(plan) = &study.comprehension {
        let check = api.comprehension().await?;
        api.answer_comprehension(&crate::api::client::right_answers(&check, plan)).await?;
    }

    let mut rounds = Vec::new();
    let mut confidences = Vec::new();
    for (i, configuration) in e.rounds.iter().enumerate() {
        let t = api.teaching(i).await?;
        let teaching = match teaching_of(&study.kinds, &t)? {
            // A learner plays and names the strategy from the sheet as it read it.
            Teaching::ScoreSheet(w) if bot == BotKind::Learner => Teaching::ScoreSheet(read_sheet(&w, parameters.sheet_errors, &mut quirks)),
            other => other,
        };
        let shown = t.demonstrations().len();
        // Each demonstration played from its first step to its last, by the bot's own clock.
        for (j, d) in t.demonstrations().iter().enumerate() {
            api.watch(i, j as i64, d.steps.len()).await?;
        }
        let start = api.start_game(Game::Round(i)).await?;
        let learned: Option<Learned> = match bot {
            BotKind::Learner => {
                let s = State { counts: counts_of(&study.kinds, &start.counts)?, steps_left: start.steps_left as u32 };
                let params = ctx.config.irl;
                let mut sub = ChaCha8Rng::seed_from_u64(rng.random());
                let teaching = teaching.clone();
                Some(tokio::task::spawn_blocking(move || learn(&teaching, &s, k, gamma, &params, &model, &mut sub)).await?)
            }
            _ => None,
        };
        let table = ctx.optimal.get(configuration).ok_or_else(|| anyhow!("round {i}: configuration {configuration:?} is not in the study file"))?;
        let mind = match (&learned, bot) {
            (Some(l), _) => Mind::Values(&l.values),
            (None, BotKind::Optimal) => Mind::Optimal(table),
            _ => Mind::Random,
        };
        let (human_actions, last, predicted_robot) = play(ctx, api, Game::Round(i), start, mind, &parameters, &mut rng).await?;
        let (score, optimal_score, performance_ratio) = ratio_of(&last)?;

        let question = api.strategy(i).await?;
        let mut options: Vec<(String, Vec<f64>)> = Vec::new();
        let mut named: HashMap<String, String> = HashMap::new();
        for o in question.options {
            let text = &o.text;
            let (name, w) = ctx.by_text.get(text).ok_or_else(|| anyhow!("option text {text:?} is no strategy of the study file (is --study the server's?)"))?;
            named.insert(o.id.clone(), name.clone());
            options.push((o.id, w.clone()));
        }
        if options.is_empty() {
            bail!("the strategy question has no options");
        }
        let choice = match (&learned, bot) {
            (Some(l), _) if matches!(ctx.config.model, LearnerModel::Bounded(_)) => {
                let weighed: Vec<PolicyOption> =
                    options.iter().map(|(id, w)| PolicyOption { id, weights: w, policy: &ctx.policies[&(configuration.clone(), named[id].clone())] }).collect();
                let start = study.configuration(configuration).expect("checked above").game.start();
                closest_policy(&l.values, &start, &l.estimate, &weighed).to_string()
            }
            (Some(l), _) => closest(&l.estimate, &options).to_string(),
            (None, BotKind::Optimal) => {
                let truth = study.configuration(configuration).expect("checked above").weights.as_slice();
                closest(truth, &options).to_string()
            }
            _ => options[rng.random_range(0..options.len())].0.clone(),
        };
        api.choose_strategy(i, &api::StrategyChoice { choice: choice.clone() }).await?;
        let chosen_configuration = named[&choice].clone();
        if let Some(l) = &learned {
            // A bounded learner's confidence also reflects how often the robot surprised it.
            confidences.push(match (ctx.config.model, predicted_robot) {
                (LearnerModel::Bounded(_), Some(p)) => l.confidence * p,
                _ => l.confidence,
            });
        } else if bot == BotKind::Optimal {
            confidences.push(1.0);
        }
        rounds.push(RoundOutcome {
            index: i,
            configuration: configuration.clone(),
            teaching: t.kind().to_string(),
            demonstrations: shown,
            human_actions,
            score,
            optimal_score,
            performance_ratio,
            correct: &chosen_configuration == configuration,
            choice,
            chosen_configuration,
            posterior: learned.as_ref().and_then(|l| l.posterior),
            predicted_robot,
        });
    }

    let sv = api.survey().await?;
    let (min, max) = (sv.min, sv.max);
    // An attention item's passing answers come from the study file (the page does not send
    // them): every bot reads the instruction and follows it.
    let passing = |id: &str| study.survey.items.iter().find(|i| i.id == id).and_then(|i| i.attention.clone());
    let items: Vec<SurveyItem> = sv.items.into_iter().map(|i| SurveyItem { attention: passing(&i.id), id: i.id, scale: i.scale, text: i.text, reverse: i.reverse }).collect();
    let signal = match bot {
        BotKind::Random => SurveySignal::Random,
        _ => {
            let performance = rounds.iter().map(|r| r.performance_ratio).sum::<f64>() / rounds.len().max(1) as f64;
            let confidence = confidences.iter().sum::<f64>() / confidences.len().max(1) as f64;
            SurveySignal::Learner { confidence, performance }
        }
    };
    let mut survey = survey_answers(&items, min, max, signal, &mut rng);
    if bot == BotKind::Learner {
        survey = careless_answers(survey, min, max, parameters.careless, &mut quirks);
    }
    let answers = survey.iter().map(|(id, &v)| (id.clone(), Value::from(v))).collect();
    api.answer_survey(&api::SurveyAnswers { answers }).await?;
    let completion_code = api.complete().await?.completion_code;
    let me = api.me().await?;
    if me.stage != "done" {
        bail!("after completion the participant is at {}, not done", me.stage);
    }
    Ok(ParticipantOutcome {
        index: e.index,
        participant_id: e.participant_id,
        condition: e.condition,
        bot,
        parameters,
        practice_ratio,
        rounds,
        survey,
        completion_code,
        wall_ms: started.elapsed().as_secs_f64() * 1e3,
    })
}
