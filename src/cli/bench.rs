//! `coteach bench`: the figures behind docs/benchmarks.md. Engine cases run each in a child
//! process so that each one's peak memory is its own.

use crate::analysis::descriptive::percentile;
use crate::api::{self, client::Call, client::Client, client::ClientError, client::Game};
use crate::game::{Counts, Solver, State, TIE_TOLERANCE};
use crate::startup::{Application, Config};
use crate::study::{Study, bundle};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    #[command(subcommand)]
    pub what: Option<BenchWhat>,
}

#[derive(Debug, Clone, clap::Subcommand)]
pub enum BenchWhat {
    /// The teaching engine: shipped study, a 3-kind and a 4-kind study.
    Engine,
    /// Simulated participants over loopback through whole studies.
    Load {
        /// Comma-separated participant counts.
        #[arg(long, default_value = "1,16,64,256")]
        participants: String,
        /// Mean pause in ms before each request (exponential), as a person deciding; 0 is a
        /// closed loop that sends the next request as soon as the answer arrives.
        #[arg(long, default_value_t = 0)]
        think_ms: u64,
        /// Drive a running server (http://ADDR) instead of one started in this process, so
        /// that server and clients can be pinned to different cores (`taskset`). Its study
        /// file must be --study; every N runs against the same database.
        #[arg(long)]
        url: Option<String>,
        /// The running server's study file (with --url).
        #[arg(long, env = "COTEACH_STUDY", default_value = "./study.toml")]
        study: PathBuf,
        /// The running server's admin token (with --url): the acknowledged turns are checked
        /// against its turns.csv export.
        #[arg(long, env = "COTEACH_ADMIN_TOKEN")]
        admin_token: Option<String>,
        /// The running server's process id (with --url): its CPU time per turn is reported.
        #[arg(long)]
        server_pid: Option<u32>,
        /// Steady state instead of one whole study per bot: N bots, each enrolling a new
        /// participant whenever its participant finishes, for a warm-up of 2 s (connections
        /// open, the server's caches and WAL warm, the bots out of step) and then SECONDS
        /// measured seconds; the figures cover those seconds only. Against --url, start the
        /// server with COTEACH_CREATE_PER_MINUTE above the enrolments a minute (in process
        /// it is raised).
        #[arg(long)]
        seconds: Option<u64>,
    },
    /// The experimenter's side on a database of simulated completers: each admin API's
    /// first and cached answers, the export's time and peak memory, then participants'
    /// `GET /api/v1/me` while experimenters reload the dashboard.
    Admin {
        #[arg(long, default_value_t = 3000)]
        participants: usize,
        /// How many of them are played over HTTP; the others are copies of those, every row
        /// included, made in the database (`Store::copy_participants`), so that 10,000 take
        /// seconds instead of minutes.
        #[arg(long, default_value_t = 250)]
        played: usize,
        #[arg(long, default_value_t = 8)]
        dashboards: usize,
        /// Seconds of each measured phase.
        #[arg(long, default_value_t = 20)]
        seconds: u64,
        /// Keep the database (with its teaching bundle) in this new folder, for `coteach
        /// export` or `serve` on it afterwards, instead of a temporary one that goes.
        #[arg(long)]
        keep: Option<PathBuf>,
    },
    /// One engine case (used by `bench engine`, one child process per case).
    #[command(hide = true)]
    EngineCase { name: String },
}

pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    match args.what {
        None => {
            engine()?;
            load("1,16,64,256", 0, None, None)?;
            load("500", 0, None, None)?;
            load("500", 100, None, None)
        }
        Some(BenchWhat::Engine) => engine(),
        Some(BenchWhat::Load { participants, think_ms, url, study, admin_token, server_pid, seconds }) => {
            let remote = url.map(|url| Remote { url: url.trim_end_matches('/').to_string(), study, admin_token, server_pid });
            load(&participants, think_ms, remote.as_ref(), seconds)
        }
        Some(BenchWhat::EngineCase { name }) => engine_case(&name),
        Some(BenchWhat::Admin { participants, played, dashboards, seconds, keep }) => admin(participants, played, dashboards, seconds, keep),
    }
}

const THREE_KINDS: &str = r#"
[study]
title = "bench: three kinds"
kinds = ["duck", "lego", "cup"]
k_max = 4
consent = "bench"
[conditions]
easy = 2
[practice]
name = "practice"
weights = [1, 1, 1, 1, 1, 1, -0.5]
game = { duck = 1, lego = 1, cup = 1 }
strategy = "anything"
[[configurations]]
name = "divide_three"
weights = [3, 1, 2, 1, 3, 1, -1]
strategy = "You pick ducks and cups, the robot picks legos."
game = { duck = 2, lego = 2, cup = 2 }
[[configurations]]
name = "robot_solo_three"
weights = [-2, -2, -2, 2, 2, 2, -0.5]
strategy = "The robot cleans up."
game = { duck = 2, lego = 2, cup = 2 }
[survey]
min = 1
max = 7
[[survey.items]]
id = "a"
scale = "s"
text = "t"
"#;

fn four_kinds() -> String {
    THREE_KINDS
        .replace("\"bench: three kinds\"", "\"bench: four kinds\"")
        .replace("[\"duck\", \"lego\", \"cup\"]", "[\"duck\", \"lego\", \"cup\", \"ball\"]")
        .replace("k_max = 4", "k_max = 3")
        .replace("[1, 1, 1, 1, 1, 1, -0.5]", "[1, 1, 1, 1, 1, 1, 1, 1, -0.5]")
        .replace("{ duck = 1, lego = 1, cup = 1 }", "{ duck = 1, lego = 1, cup = 1, ball = 1 }")
        .replace("[3, 1, 2, 1, 3, 1, -1]", "[3, 1, 2, 1, 1, 3, 1, 2, -1]")
        .replace("[-2, -2, -2, 2, 2, 2, -0.5]", "[-2, -2, -2, -2, 2, 2, 2, 2, -0.5]")
        .replace("{ duck = 2, lego = 2, cup = 2 }", "{ duck = 2, lego = 2, cup = 2, ball = 1 }")
}

/// Issue 17's case: equal weights for different agents and kinds, so demonstrations show
/// tied optimal actions and the learner needs its soft margin.
fn four_kinds_ties() -> String {
    four_kinds()
        .replace("\"bench: four kinds\"", "\"bench: four kinds with ties\"")
        .replace("[3, 1, 2, 1, 1, 3, 1, 2, -1]", "[3, -1, 1, 2, -1, 2, 1, 1, -1]")
        .replace("[-2, -2, -2, -2, 2, 2, 2, 2, -0.5]", "[2, 2, 1, 1, 1, 1, 2, 2, -1]")
}

fn peak_rss_mb() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let kb: f64 = s.lines().find(|l| l.starts_with("VmHWM:"))?.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

fn engine_case(name: &str) -> anyhow::Result<()> {
    let (study, k_max) = match name {
        "shipped" => (Study::parse(include_str!("../../study.toml"))?, 4),
        "three-kinds" => (Study::parse(THREE_KINDS)?, 4),
        "four-kinds" => (Study::parse(&four_kinds())?, 3),
        "four-kinds-ties" => (Study::parse(&four_kinds_ties())?, 3),
        other => anyhow::bail!("unknown engine case {other}"),
    };
    let t = Instant::now();
    let (b, effort) = bundle::compute(&study, k_max, |_, _| {})?;
    let secs = t.elapsed().as_secs_f64();
    let sets: usize = b.configurations.iter().map(|c| c.levels.len()).sum();
    println!(
        "{}",
        json!({"case": name, "kinds": study.kinds.len(), "configurations": study.configurations.len(), "k_max": k_max,
               "teaching_sets": sets, "seconds": secs, "lps": effort.lps, "qps": effort.qps,
               "states_solved": effort.states_solved, "lp_failures": effort.lp_failures,
               "slack_levels": b.configurations.iter().flat_map(|c| &c.levels).filter(|l| l.learner_slack > 0.0).count(),
               "max_loss": b.configurations.iter().flat_map(|c| &c.levels).map(|l| l.loss_max.max(l.game_loss_max)).fold(0.0, f64::max),
               "peak_rss_mb": peak_rss_mb()})
    );
    Ok(())
}

fn engine() -> anyhow::Result<()> {
    let exe = std::env::current_exe()?;
    println!("teaching engine (release build, one process per case)");
    println!(
        "{:<15} {:>5} {:>7} {:>3} {:>5} {:>9} {:>7} {:>7} {:>13} {:>7} {:>5} {:>8} {:>8}",
        "case", "kinds", "configs", "k", "sets", "wall_s", "LPs", "QPs", "states_solved", "LP_fail", "slack", "max_loss", "peak_MB"
    );
    for case in ["shipped", "three-kinds", "four-kinds", "four-kinds-ties"] {
        let out = std::process::Command::new(&exe).args(["bench", "engine-case", case]).output()?;
        anyhow::ensure!(out.status.success(), "engine case {case} failed: {}", String::from_utf8_lossy(&out.stderr));
        let v: Value = serde_json::from_slice(&out.stdout)?;
        println!(
            "{:<15} {:>5} {:>7} {:>3} {:>5} {:>9.4} {:>7} {:>7} {:>13} {:>7} {:>5} {:>8.4} {:>8.1}",
            case,
            v["kinds"].to_string(),
            v["configurations"].to_string(),
            format!("1-{}", v["k_max"]),
            v["teaching_sets"].to_string(),
            v["seconds"].as_f64().unwrap_or(0.0),
            v["lps"].to_string(),
            v["qps"].to_string(),
            v["states_solved"].to_string(),
            v["lp_failures"].to_string(),
            v["slack_levels"].to_string(),
            v["max_loss"].as_f64().unwrap_or(f64::NAN),
            v["peak_rss_mb"].as_f64().unwrap_or(0.0)
        );
    }
    Ok(())
}

/// Latencies by endpoint, in milliseconds.
#[derive(Default)]
struct Latencies(BTreeMap<&'static str, Vec<f64>>);

impl Latencies {
    fn add(&mut self, endpoint: &'static str, d: Duration) {
        self.0.entry(endpoint).or_default().push(d.as_secs_f64() * 1000.0);
    }
    fn merge(&mut self, o: Latencies) {
        for (k, mut v) in o.0 {
            self.0.entry(k).or_default().append(&mut v);
        }
    }
}

/// The warm-up of a steady-state run before its measured seconds: the bots' connections are
/// open, the server's caches and its WAL are warm, and the bots, which all enrol at once,
/// have drifted out of step (at N = 256 a participant takes well under a second).
const STEADY_WARM_UP: Duration = Duration::from_secs(2);

/// The measured seconds of a steady-state run: what is answered within them counts, and
/// the bots send nothing after them.
#[derive(Clone, Copy)]
struct Window {
    from: Instant,
    to: Instant,
}

impl Window {
    fn covers(&self, t: Instant) -> bool {
        self.from <= t && t <= self.to
    }
}

/// A bot that stopped because the measured seconds are over (not an error).
#[derive(Debug)]
struct Stopped;

impl std::fmt::Display for Stopped {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("the measured seconds are over")
    }
}

impl std::error::Error for Stopped {}

fn bench_enrolment() -> api::Enrolment {
    api::Enrolment { consent: Some(true), simulated: true, ..Default::default() }
}

/// The turns a participant was answered, as (round, turn, human); the practice's round is -1.
type Answered = Vec<(i64, u64, String)>;

struct Bot {
    /// The participant API as the bot's participant (the token set once enrolled).
    client: Client,
    lat: Latencies,
    acknowledged: Answered,
    /// Per round game: start, end, turns played (rounds mode).
    windows: Vec<(Instant, Instant, usize)>,
    errors: u64,
    think_ms: u64,
    rng: rand_chacha::ChaCha8Rng,
    /// Steady state: the measured seconds, and the turns answered within them.
    window: Option<Window>,
    window_turns: usize,
}

impl Bot {
    fn new(client: Client, think_ms: u64, seed: u64, window: Option<Window>) -> Bot {
        use rand_chacha::rand_core::SeedableRng;
        Bot {
            client,
            lat: Latencies::default(),
            acknowledged: Vec::new(),
            windows: Vec::new(),
            errors: 0,
            think_ms,
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(seed),
            window,
            window_turns: 0,
        }
    }

    async fn call<T: serde::de::DeserializeOwned>(&mut self, endpoint: &'static str, call: Call<'_>) -> anyhow::Result<T> {
        if self.think_ms > 0 {
            use rand::Rng;
            // Exponential pauses: participants act independently of each other.
            let u: f64 = self.rng.random_range(1e-9..1.0);
            tokio::time::sleep(Duration::from_secs_f64(-u.ln() * self.think_ms as f64 / 1000.0)).await;
        }
        if self.window.is_some_and(|w| Instant::now() >= w.to) {
            return Err(Stopped.into());
        }
        let t = Instant::now();
        let answer = self.client.send(call).await?;
        let answered = Instant::now();
        if self.window.is_none_or(|w| w.covers(answered)) {
            self.lat.add(endpoint, answered - t);
        }
        match answer.decode(&call) {
            Ok(v) => Ok(v),
            Err(e) => {
                if matches!(e, ClientError::Refused { .. }) {
                    self.errors += 1;
                }
                Err(e.into())
            }
        }
    }

    async fn play(&mut self, study: &Study, round: i64, game: Game, configuration: &str) -> anyhow::Result<()> {
        let cfg = study.configuration(configuration).expect("configuration from the server");
        let table = Solver::covering([&cfg.game]).solve(&cfg.weights, study.gamma, TIE_TOLERANCE);
        let g: api::GameState = self.call("GET game", Call::Game(game)).await?;
        let (mut counts, mut steps_left, mut turn) = (g.counts, g.steps_left as u32, g.turn as u32);
        loop {
            let c: Vec<u8> = study.kinds.names().iter().map(|k| counts.get(k).copied().unwrap_or(0)).collect();
            let s = State { counts: Counts(c), steps_left };
            let action = study.kinds.action_name(table.policy(&s).expect("live state").human).to_string();
            let request = api::TurnRequest { turn, action, decision_ms: Some(500.0) };
            let a: api::TurnAnswer = self.call("POST turn", Call::Turn(game, &request)).await?;
            if self.window.is_some_and(|w| w.covers(Instant::now())) {
                self.window_turns += 1;
            }
            self.acknowledged.push((round, u64::from(turn), request.action));
            if a.done {
                return Ok(());
            }
            (counts, steps_left, turn) = (a.counts, a.steps_left, turn + 1);
        }
    }

    /// The whole study. Each round's game starts behind `barrier` for every bot at once, and
    /// its start and end are kept, so that turn throughput can be measured over games alone.
    async fn whole_study(&mut self, study: &Study, barrier: &tokio::sync::Barrier, rounds: usize) -> anyhow::Result<()> {
        let result = self.study_steps(study, Some(barrier)).await;
        // A failed bot still passes the remaining barriers so that the others go on.
        for _ in self.windows.len()..rounds {
            barrier.wait().await;
        }
        result
    }

    /// The study from the first look at `me` to the completion; with a barrier, each round's
    /// game starts behind it and its start, end and turns are kept.
    async fn study_steps(&mut self, study: &Study, barrier: Option<&tokio::sync::Barrier>) -> anyhow::Result<()> {
        let _: api::Me = self.call("GET me", Call::Me).await?;
        let _: api::GameState = self.call("start game", Call::StartGame(Game::Practice)).await?;
        self.play(study, -1, Game::Practice, "practice").await?;
        if let Some(plan) = &study.comprehension {
            let check: api::ComprehensionCheck = self.call("GET comprehension", Call::Comprehension).await?;
            let answers = crate::api::client::right_answers(&check, plan);
            let _: api::ComprehensionResult = self.call("POST comprehension", Call::AnswerComprehension(&answers)).await?;
        }
        let me: api::Me = self.call("GET me", Call::Me).await?;
        for (i, r) in me.rounds.iter().enumerate() {
            // The bots are simulated participants: the server names their rounds' configurations.
            let configuration = r.configuration.clone().ok_or_else(|| anyhow::anyhow!("round {i} without its configuration"))?;
            let t: api::TeachingMaterial = self.call("GET teaching", Call::Teaching(i)).await?;
            for (j, d) in t.demonstrations().iter().enumerate() {
                // A whole play by the bot's own clock, then `viewed`.
                let (start, end) = crate::api::client::whole_play(j as i64, d.steps.len());
                self.call::<()>("POST play", Call::Play(i, &start)).await?;
                self.call::<()>("POST play", Call::Play(i, &end)).await?;
                let viewed = api::Viewed { demonstration: j as i64, watched_ms: None, speed: None };
                self.call::<()>("POST viewed", Call::Viewed(i, &viewed)).await?;
            }
            let _: api::GameState = self.call("start game", Call::StartGame(Game::Round(i))).await?;
            match barrier {
                Some(barrier) => {
                    barrier.wait().await;
                    let start = Instant::now();
                    let before = self.acknowledged.len();
                    self.play(study, i as i64, Game::Round(i), &configuration).await?;
                    self.windows.push((start, Instant::now(), self.acknowledged.len() - before));
                }
                None => self.play(study, i as i64, Game::Round(i), &configuration).await?,
            }
            let question: api::StrategyQuestion = self.call("GET strategy", Call::Strategy(i)).await?;
            let sentence = &study.configuration(&configuration).expect("configuration from the server").strategy;
            let id = question.options.iter().find(|o| &o.text == sentence).map(|o| o.id.clone()).ok_or_else(|| anyhow::anyhow!("round {i}: no option reads {sentence:?}"))?;
            let choice = api::StrategyChoice { choice: id };
            self.call::<()>("POST strategy", Call::ChooseStrategy(i, &choice)).await?;
        }
        let _: api::Survey = self.call("GET survey", Call::Survey).await?;
        let answers = study.survey.items.iter().map(|i| (i.id.clone(), json!(4))).collect();
        self.call::<()>("POST survey", Call::AnswerSurvey(&api::SurveyAnswers { answers })).await?;
        let _: api::Completion = self.call("POST complete", Call::Complete).await?;
        Ok(())
    }
}

/// A server `bench load` drives over HTTP instead of starting one.
struct Remote {
    url: String,
    study: PathBuf,
    admin_token: Option<String>,
    server_pid: Option<u32>,
}

/// User plus system CPU time of a process so far, from /proc.
fn process_cpu(pid: u32) -> Option<Duration> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The fields after the command name (which may hold spaces) start after its ')'.
    let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    let ticks: u64 = fields.get(11)?.parse::<u64>().ok()? + fields.get(12)?.parse::<u64>().ok()?;
    // SAFETY: sysconf has no preconditions.
    let per_s = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as u64;
    Some(Duration::from_secs_f64(ticks as f64 / per_s as f64))
}

/// The turns a running server stored, as (participant, round, turn, human), from its
/// turns.csv export (the practice's round is -1, as the bots count it).
async fn stored_turns(http: &reqwest::Client, base: &str, token: &str) -> anyhow::Result<std::collections::HashSet<(String, i64, u64, String)>> {
    let r = http.get(format!("{base}/admin/export/turns.csv?simulated=only&version=all")).bearer_auth(token).send().await?;
    anyhow::ensure!(r.status().is_success(), "the turns export answered {}", r.status());
    let text = r.text().await?;
    let mut rd = csv::Reader::from_reader(text.as_bytes());
    let h = rd.headers()?.clone();
    let col = |n: &str| h.iter().position(|c| c == n).ok_or_else(|| anyhow::anyhow!("turns.csv has no {n} column"));
    let (p, round, turn, human) = (col("participant")?, col("round")?, col("turn")?, col("human")?);
    let mut out = std::collections::HashSet::new();
    for rec in rd.records() {
        let rec = rec?;
        let r = if &rec[round] == "NA" { -1 } else { rec[round].parse()? };
        out.insert((rec[p].to_string(), r, rec[turn].parse()?, rec[human].to_string()));
    }
    Ok(out)
}

/// What one N's run measured.
struct Measured {
    lat: Latencies,
    /// Per participant: its code and the turns it was answered.
    acknowledged: Vec<(String, Answered)>,
    errors: u64,
    /// Enrolment times, ms (steady state: those answered in the measured seconds).
    enrolments: Vec<f64>,
    /// Rounds: the turns of the round games over the time all N bots spent in them.
    game_rate: f64,
    /// Steady state: participants enrolled over the whole run, those who finished the study,
    /// the turns answered in the measured seconds and the server's CPU time in them.
    started: usize,
    finished: usize,
    window_turns: usize,
    window_cpu: Option<Duration>,
}

/// Rounds: `n` bots through one whole study each, every round's game started behind a
/// barrier for all of them at once.
async fn rounds_run(http: &reqwest::Client, base: &str, study: &Study, n: usize, think_ms: u64) -> anyhow::Result<Measured> {
    let rounds = study.configurations.len();
    let barrier = Arc::new(tokio::sync::Barrier::new(n));
    let mut tasks = Vec::new();
    for i in 0..n {
        let barrier = barrier.clone();
        let client = Client::new(http.clone(), base);
        let study = study.clone();
        tasks.push(tokio::spawn(async move {
            let asked = Instant::now();
            let enrolled = client.enrol(&bench_enrolment()).await;
            let enrolment_ms = asked.elapsed().as_secs_f64() * 1e3;
            let mut bot = Bot::new(client, think_ms, i as u64, None);
            let code = match enrolled {
                Ok(e) => {
                    bot.client.set_token(Some(e.token));
                    if bot.whole_study(&study, &barrier, rounds).await.is_err() && bot.errors == 0 {
                        bot.errors += 1;
                    }
                    e.participant_id
                }
                Err(_) => {
                    bot.errors += 1;
                    for _ in 0..rounds {
                        barrier.wait().await;
                    }
                    String::new()
                }
            };
            (code, bot, enrolment_ms)
        }));
    }
    let mut m = Measured {
        lat: Latencies::default(),
        acknowledged: Vec::new(),
        errors: 0,
        enrolments: Vec::new(),
        game_rate: 0.0,
        started: n,
        finished: 0,
        window_turns: 0,
        window_cpu: None,
    };
    let mut windows: Vec<Vec<(Instant, Instant, usize)>> = vec![Vec::new(); rounds];
    for task in tasks {
        let (code, bot, enrolment_ms) = task.await?;
        m.enrolments.push(enrolment_ms);
        m.errors += bot.errors;
        m.lat.merge(bot.lat);
        for (r, w) in bot.windows.iter().enumerate() {
            windows[r].push(*w);
        }
        m.acknowledged.push((code, bot.acknowledged));
    }
    // Round games: from the first start to the last end, summed over rounds.
    let mut game_secs = 0.0;
    let mut game_turns = 0;
    for w in &windows {
        if let (Some(a), Some(b)) = (w.iter().map(|x| x.0).min(), w.iter().map(|x| x.1).max()) {
            game_secs += (b - a).as_secs_f64();
            game_turns += w.iter().map(|x| x.2).sum::<usize>();
        }
    }
    m.game_rate = game_turns as f64 / game_secs;
    Ok(m)
}

/// Steady state: `n` bots, each enrolling a new participant whenever its participant
/// finishes, for the warm-up and then `measured`; the figures count what is answered in
/// the measured seconds, and the bots stop sending when they end.
async fn steady_run(http: &reqwest::Client, base: &str, study: &Study, n: usize, think_ms: u64, measured: Duration, server_pid: Option<u32>) -> anyhow::Result<Measured> {
    let from = Instant::now() + STEADY_WARM_UP;
    let window = Window { from, to: from + measured };
    let cpu = tokio::spawn(async move {
        tokio::time::sleep_until(window.from.into()).await;
        let before = server_pid.and_then(process_cpu);
        tokio::time::sleep_until(window.to.into()).await;
        Some(server_pid.and_then(process_cpu)?.saturating_sub(before?))
    });
    let mut tasks = Vec::new();
    for i in 0..n {
        let client = Client::new(http.clone(), base);
        let study = study.clone();
        tasks.push(tokio::spawn(async move {
            let mut bot = Bot::new(client, think_ms, i as u64, Some(window));
            let (mut participants, mut enrolments, mut finished) = (Vec::new(), Vec::new(), 0);
            while Instant::now() < window.to {
                let asked = Instant::now();
                let enrolled = bot.client.enrol(&bench_enrolment()).await;
                let answered = Instant::now();
                let Ok(e) = enrolled else {
                    bot.errors += 1;
                    break;
                };
                if window.covers(answered) {
                    enrolments.push((answered - asked).as_secs_f64() * 1e3);
                }
                bot.client.set_token(Some(e.token));
                let result = bot.study_steps(&study, None).await;
                participants.push((e.participant_id, std::mem::take(&mut bot.acknowledged)));
                match result {
                    Ok(()) => finished += 1,
                    Err(e) if e.is::<Stopped>() => break,
                    // As in rounds, a bot that failed stops, and counts one error at least.
                    Err(_) => {
                        bot.errors = bot.errors.max(1);
                        break;
                    }
                }
            }
            (participants, bot, enrolments, finished)
        }));
    }
    let mut m = Measured {
        lat: Latencies::default(),
        acknowledged: Vec::new(),
        errors: 0,
        enrolments: Vec::new(),
        game_rate: 0.0,
        started: 0,
        finished: 0,
        window_turns: 0,
        window_cpu: None,
    };
    for task in tasks {
        let (participants, bot, enrolments, finished) = task.await?;
        m.started += participants.len();
        m.finished += finished;
        m.errors += bot.errors;
        m.window_turns += bot.window_turns;
        m.lat.merge(bot.lat);
        m.enrolments.extend(enrolments);
        m.acknowledged.extend(participants);
    }
    m.window_cpu = cpu.await?;
    Ok(m)
}

fn load(list: &str, think_ms: u64, remote: Option<&Remote>, seconds: Option<u64>) -> anyhow::Result<()> {
    let counts: Vec<usize> = list.split(',').map(|s| s.trim().parse()).collect::<Result<_, _>>()?;
    if seconds.is_some() && remote.is_none() {
        // SAFETY: no other thread runs yet. Every bot enrols a participant after the other,
        // all from loopback: far more than a real address a minute.
        unsafe { std::env::set_var("COTEACH_CREATE_PER_MINUTE", "100000000") };
    }
    let dir = std::env::temp_dir().join(format!("coteach-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let server_rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    let client_rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    let what = match seconds {
        None => "whole studies".to_string(),
        Some(s) => format!("steady state (each bot enrols a new participant when its participant finishes; {} s warm-up, then {s} s measured)", STEADY_WARM_UP.as_secs()),
    };
    match remote {
        None => println!(
            "load: simulated participants over loopback, {what}, server in-process (2 worker threads), think time {think_ms} ms; each N runs with COTEACH_SYNC=full and with =lose-on-power-cut, one after the other, alternating which goes first"
        ),
        Some(r) => println!("load: simulated participants over loopback, {what}, against the running server {} (study {}), think time {think_ms} ms", r.url, r.study.display()),
    }
    // In process, each N runs under both sync settings, the order alternating from one N to
    // the next, so that a machine that slows down (or warms up) during the run favours
    // neither. A running server's setting is its own.
    let runs: Vec<(usize, Option<bool>)> = counts
        .iter()
        .enumerate()
        .flat_map(|(i, &n)| match remote {
            Some(_) => vec![(n, None)],
            None if i % 2 == 0 => vec![(n, Some(true)), (n, Some(false))],
            None => vec![(n, Some(false)), (n, Some(true))],
        })
        .collect();
    let mut rows: BTreeMap<&'static str, Vec<String>> = BTreeMap::new();
    let mut detail: BTreeMap<&'static str, Vec<String>> = BTreeMap::new();
    let mut server_cpu_lines: BTreeMap<&'static str, Vec<String>> = BTreeMap::new();
    for &(n, sync_full) in &runs {
        let sync = match sync_full {
            Some(true) => "full",
            Some(false) => "lose-on-power-cut",
            None => "as the running server",
        };
        let db = dir.join(format!("load-{n}-{sync}.db"));
        let (state, base, study) = match remote {
            Some(r) => (None, r.url.clone(), Study::from_path(&r.study)?),
            None => {
                let config = Config {
                    seed: Some(1),
                    sync_full: sync_full.unwrap_or(true),
                    ..Config::local(PathBuf::from("study.toml"), db.clone(), dir.join("teaching.json"), "bench-admin-token-0123456789".into())
                };
                server_rt.block_on(async {
                    let application = Application::build(config).await?;
                    let (state, addr) = (application.state(), application.address());
                    let study = state.study.clone();
                    tokio::spawn(application.run_until_stopped(std::future::pending()));
                    anyhow::Ok((Some(state), format!("http://{addr}"), study))
                })?
            }
        };
        let server_pid = remote.and_then(|r| r.server_pid);
        let cpu_before = server_pid.and_then(process_cpu);
        let (m, wall) = client_rt.block_on(async {
            let http = reqwest::Client::builder().pool_max_idle_per_host(512).build()?;
            let t = Instant::now();
            let m = match seconds {
                None => rounds_run(&http, &base, &study, n, think_ms).await?,
                Some(s) => steady_run(&http, &base, &study, n, think_ms, Duration::from_secs(s), server_pid).await?,
            };
            anyhow::Ok((m, t.elapsed().as_secs_f64()))
        })?;
        let server_cpu = match seconds {
            None => match (cpu_before, server_pid.and_then(process_cpu)) {
                (Some(a), Some(b)) => Some(b.saturating_sub(a)),
                _ => None,
            },
            Some(_) => m.window_cpu,
        };
        // Every acknowledged turn must be stored, exactly as answered: read from the
        // database in process, from the running server's turns export otherwise.
        let stored: Option<std::collections::HashSet<(String, i64, u64, String)>> = match (&state, remote) {
            (Some(state), _) => Some(server_rt.block_on(async {
                let turns = state.store.all_turns().await?;
                let games = state.store.games().await?;
                let participants = state.store.participants().await?;
                let code_of: std::collections::HashMap<i64, &str> = participants.iter().map(|p| (p.id, p.code.as_str())).collect();
                let game_of: std::collections::HashMap<i64, (i64, i64)> = games.iter().map(|g| (g.id, (g.participant_id, g.round))).collect();
                anyhow::Ok(
                    turns
                        .iter()
                        .filter_map(|t| {
                            let (pid, round) = game_of.get(&t.game_id)?;
                            Some((code_of.get(pid)?.to_string(), *round, t.turn as u64, t.human.clone()))
                        })
                        .collect(),
                )
            })?),
            (None, Some(Remote { admin_token: Some(token), .. })) => Some(client_rt.block_on(stored_turns(&reqwest::Client::new(), &base, token))?),
            (None, _) => None,
        };
        let mut lost = 0;
        let mut n_turns = 0;
        for (code, acks) in &m.acknowledged {
            for (round, turn, action) in acks {
                n_turns += 1;
                if stored.as_ref().is_some_and(|s| !s.contains(&(code.clone(), *round, *turn, action.clone()))) {
                    lost += 1;
                }
            }
        }
        let lost = if stored.is_some() { lost.to_string() } else { "n/a".into() };
        let mut all: Vec<f64> = m.lat.0.values().flatten().cloned().collect();
        all.sort_by(f64::total_cmp);
        match seconds {
            None => {
                if let Some(cpu) = server_cpu {
                    server_cpu_lines.entry(sync).or_default().push(format!("{n:>5} {:>8.2} {:>13.3}", cpu.as_secs_f64(), cpu.as_secs_f64() * 1000.0 / n_turns.max(1) as f64));
                }
                rows.entry(sync).or_default().push(format!(
                    "{:>5} {:>7} {:>8.2} {:>15.0} {:>15.0} {:>10.0} {:>7.2} {:>7.2} {:>7.2} {:>6} {:>5}",
                    n,
                    n_turns,
                    wall,
                    m.game_rate,
                    n_turns as f64 / wall,
                    all.len() as f64 / wall,
                    percentile(&all, 0.5),
                    percentile(&all, 0.99),
                    all.last().cloned().unwrap_or(f64::NAN),
                    m.errors,
                    lost
                ));
            }
            Some(s) => {
                let secs = s as f64;
                if let Some(cpu) = server_cpu {
                    server_cpu_lines.entry(sync).or_default().push(format!(
                        "{n:>5} {:>8.2} {:>13.3}",
                        cpu.as_secs_f64(),
                        cpu.as_secs_f64() * 1000.0 / m.window_turns.max(1) as f64
                    ));
                }
                rows.entry(sync).or_default().push(format!(
                    "{:>5} {:>12} {:>8} {:>7} {:>8.2} {:>9.0} {:>10.0} {:>7.2} {:>7.2} {:>7.2} {:>6} {:>5}",
                    n,
                    m.started,
                    m.finished,
                    m.window_turns,
                    secs,
                    m.window_turns as f64 / secs,
                    all.len() as f64 / secs,
                    percentile(&all, 0.5),
                    percentile(&all, 0.99),
                    all.last().cloned().unwrap_or(f64::NAN),
                    m.errors,
                    lost
                ));
            }
        }
        let detail = detail.entry(sync).or_default();
        for (endpoint, v) in &m.lat.0 {
            let mut v = v.clone();
            v.sort_by(f64::total_cmp);
            detail.push(format!("{n:>5} {endpoint:<14} {:>7} {:>7.2} {:>7.2} {:>7.2}", v.len(), percentile(&v, 0.5), percentile(&v, 0.99), v.last().cloned().unwrap_or(f64::NAN)));
        }
        let mut enrolments = m.enrolments;
        enrolments.sort_by(f64::total_cmp);
        detail.push(format!(
            "{n:>5} {:<14} {:>7} {:>7.2} {:>7.2} {:>7.2}",
            "enrolment",
            enrolments.len(),
            percentile(&enrolments, 0.5),
            percentile(&enrolments, 0.99),
            enrolments.last().cloned().unwrap_or(f64::NAN)
        ));
        if let Some(state) = state {
            server_rt.block_on(state.store.close());
            for ext in ["", "-wal", "-shm"] {
                let _ = std::fs::remove_file(format!("{}{ext}", db.display()));
            }
        }
    }
    // A table per sync setting, `full` (the default) first.
    let mut syncs: Vec<&'static str> = rows.keys().copied().collect();
    syncs.sort_by_key(|s| (*s != "full", *s));
    for sync in &syncs {
        println!("\nsync: {sync}");
        match seconds {
            None => {
                println!("turns/s (games): turns of the round games over the time all N bots spent in them;");
                println!("turns/s (study): every turn over the whole run, teaching and questions included.");
                println!("requests/s, p50, p99, max: every request after the enrolment (the enrolments have a row of their own below).");
                println!(
                    "{:>5} {:>7} {:>8} {:>15} {:>15} {:>10} {:>7} {:>7} {:>7} {:>6} {:>5}",
                    "N", "turns", "wall_s", "turns/s(games)", "turns/s(study)", "requests/s", "p50_ms", "p99_ms", "max_ms", "errors", "lost"
                );
            }
            Some(_) => {
                println!("N: bots, each with one participant at a time; participants: enrolled over the whole run, finished: of those, through the whole study;");
                println!("turns, turns/s: turns answered in the measured seconds, teaching and questions going on around them;");
                println!("requests/s, p50, p99, max: the requests after the enrolments answered in the measured seconds (the enrolments have a row of their own below);");
                println!("errors and lost: over the whole run.");
                println!(
                    "{:>5} {:>12} {:>8} {:>7} {:>8} {:>9} {:>10} {:>7} {:>7} {:>7} {:>6} {:>5}",
                    "N", "participants", "finished", "turns", "window_s", "turns/s", "requests/s", "p50_ms", "p99_ms", "max_ms", "errors", "lost"
                );
            }
        }
        for row in &rows[sync] {
            println!("{row}");
        }
    }
    for sync in &syncs {
        if let Some(lines) = server_cpu_lines.get(sync) {
            let when = if seconds.is_some() { ", in the measured seconds" } else { "" };
            println!("\nserver CPU (user + system, from /proc{when}), sync {sync}:\n{:>5} {:>8} {:>13}", "N", "cpu_s", "cpu_ms/turn");
            for l in lines {
                println!("{l}");
            }
        }
    }
    for sync in &syncs {
        println!("\nper endpoint, sync {sync}:\n{:>5} {:<14} {:>7} {:>7} {:>7} {:>7}", "N", "endpoint", "count", "p50_ms", "p99_ms", "max_ms");
        for d in detail.get(sync).into_iter().flatten() {
            println!("{d}");
        }
    }
    if let Some(mb) = peak_rss_mb() {
        println!("\npeak RSS of the bench process (server + clients): {mb:.1} MB");
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// Pins the calling thread (and the threads it starts later) to one CPU.
fn pin_to_cpu(cpu: usize) {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; the call only reads it.
    #[cfg(target_os = "linux")]
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}

/// The peak resident memory of the largest child process waited for so far, in MB.
fn children_peak_rss_mb() -> Option<f64> {
    // SAFETY: getrusage fills the zeroed struct it is given.
    #[cfg(target_os = "linux")]
    unsafe {
        let mut usage: libc::rusage = std::mem::zeroed();
        if libc::getrusage(libc::RUSAGE_CHILDREN, &mut usage) == 0 {
            return Some(usage.ru_maxrss as f64 / 1024.0);
        }
    }
    None
}

/// The admin answers measured, each asked first (cold: read and fitted) and then again
/// with nothing changed (cached).
const ADMIN_GETS: [&str; 8] = [
    "/api/v1/admin/summary?simulated=include",
    "/api/v1/admin/results?simulated=include",
    "/api/v1/admin/flow?simulated=include",
    "/api/v1/admin/live",
    "/api/v1/admin/participants",
    "/api/v1/admin/participants/{code}",
    "/admin?simulated=include",
    "/admin/analysis?simulated=include",
];

/// `bench admin`: `n` whole simulated participants (`played` of them over HTTP, the others
/// copies of those made in the database), then each admin answer cold and cached, the export
/// command's time and peak memory, and 16 paced participants' `GET /api/v1/me` alone and
/// while `dashboards` loops reload `/admin`. The server (its runtime, database threads and
/// figure thread) runs on CPU 0, the clients on CPU 1 when there are two.
fn admin(n: usize, played: usize, dashboards: usize, seconds: u64, keep: Option<PathBuf>) -> anyhow::Result<()> {
    // SAFETY: no other thread runs yet; the simulated enrolments all come from loopback.
    unsafe { std::env::set_var("COTEACH_CREATE_PER_MINUTE", "100000000") };
    let two_cpus = std::thread::available_parallelism().map(|p| p.get() >= 2).unwrap_or(false);
    if two_cpus {
        pin_to_cpu(0);
    }
    if let Some(k) = &keep {
        anyhow::ensure!(!k.exists(), "{} exists already; give a new folder to keep the database in", k.display());
    }
    let dir = keep.clone().unwrap_or_else(|| std::env::temp_dir().join(format!("coteach-bench-admin-{}", std::process::id())));
    std::fs::create_dir_all(&dir)?;
    let server_rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    let client_rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .on_thread_start(move || {
            if two_cpus {
                pin_to_cpu(1)
            }
        })
        .enable_all()
        .build()?;
    let token = "bench-admin-token-0123456789";
    let (db, bundle) = (dir.join("admin.db"), dir.join("teaching.json"));
    let config = Config { seed: Some(1), ..Config::local(PathBuf::from("study.toml"), db.clone(), bundle.clone(), token.into()) };
    let (addr, study, state) = server_rt.block_on(async {
        let application = Application::build(config).await?;
        let addr = application.address();
        let state = application.state();
        let study = state.study.clone();
        tokio::spawn(application.run_until_stopped(std::future::pending()));
        anyhow::Ok((addr, study, state))
    })?;
    let base = format!("http://{addr}");
    let played = played.clamp(1, n.max(1));
    let copies = n / played - 1;
    let rest = n - played * (copies + 1);
    println!(
        "bench admin: {n} simulated participants ({played} played over HTTP, {copies} copies of them made in the database, {rest} more played), {dashboards} dashboard loops, {seconds} s per phase; server on CPU 0, clients on CPU 1: {two_cpus}"
    );
    let sim = |participants: usize| crate::simulate::SimConfig { participants, concurrency: 32, ..Default::default() };
    let t = Instant::now();
    client_rt.block_on(crate::simulate::driver::run(&base, &study, &sim(played), |_| {}))?;
    let played_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let total = server_rt.block_on(state.store.copy_participants(copies as i64, crate::app::enrolment::participant_code))?;
    let copied_s = t.elapsed().as_secs_f64();
    if rest > 0 {
        client_rt.block_on(crate::simulate::driver::run(&base, &study, &sim(rest), |_| {}))?;
    }
    let wal = PathBuf::from(format!("{}-wal", db.display()));
    println!("played {played} in {played_s:.1} s, copied to {total} in {copied_s:.1} s; database {:.0} MB (and its WAL)", file_mb(&db) + file_mb(&wal));
    client_rt.block_on(async {
        let http = reqwest::Client::builder().pool_max_idle_per_host(64).build()?;
        // A list of another filter than the one measured: that one's first answer stays cold.
        let list: Value = http.get(format!("{base}/api/v1/admin/participants?stage=done")).bearer_auth(token).send().await?.json().await?;
        let code = list["participants"][0]["participant_id"].as_str().unwrap_or_default().to_string();
        println!("\n{:<45} {:>9} {:>11} {:>11} {:>9}", "admin answer (nothing changed between calls)", "cold_ms", "cached_p50", "cached_max", "bytes");
        for path in ADMIN_GETS {
            let url = format!("{base}{}", path.replace("{code}", &code));
            let mut times = Vec::new();
            let mut bytes = 0;
            for _ in 0..11 {
                let t = Instant::now();
                let r = http.get(&url).bearer_auth(token).send().await?;
                anyhow::ensure!(r.status().is_success(), "{path} answered {}", r.status());
                bytes = r.bytes().await?.len();
                times.push(t.elapsed().as_secs_f64() * 1000.0);
            }
            let cold = times.remove(0);
            times.sort_by(f64::total_cmp);
            println!("{path:<45} {cold:>9.1} {:>11.1} {:>11.1} {bytes:>9}", percentile(&times, 0.5), percentile(&times, 1.0));
        }
        anyhow::Ok(())
    })?;
    export_figures(&db, &bundle, &dir)?;
    client_rt.block_on(async move {
        let http = reqwest::Client::builder().pool_max_idle_per_host(64).build()?;
        let mut tokens = Vec::new();
        for _ in 0..16 {
            let v: Value = http.post(format!("{base}/api/v1/participants")).json(&json!({"consent": true})).send().await?.json().await?;
            tokens.push(v["token"].as_str().unwrap_or_default().to_string());
        }
        // One view first, so that the cache is warm as it is once anyone has looked.
        let t = Instant::now();
        let r = http.get(format!("{base}/admin?simulated=include")).bearer_auth(token).send().await?;
        anyhow::ensure!(r.status().is_success(), "dashboard answered {}", r.status());
        println!("\ndashboard view after 16 enrolments (the previous figures, refreshed behind it): {:.0} ms", t.elapsed().as_secs_f64() * 1000.0);
        for with in [0, dashboards] {
            let until = Instant::now() + Duration::from_secs(seconds);
            let mut players = Vec::new();
            for tok in &tokens {
                let (http, base, tok) = (http.clone(), base.clone(), tok.clone());
                players.push(tokio::spawn(async move {
                    let mut lat = Vec::new();
                    let mut errors = 0usize;
                    while Instant::now() < until {
                        let t = Instant::now();
                        match http.get(format!("{base}/api/v1/me")).bearer_auth(&tok).send().await {
                            Ok(r) if r.status().is_success() => {
                                let _ = r.bytes().await;
                                lat.push(t.elapsed().as_secs_f64() * 1000.0);
                            }
                            _ => errors += 1,
                        }
                        tokio::time::sleep(Duration::from_millis(50)).await;
                    }
                    (lat, errors)
                }));
            }
            let mut admins = Vec::new();
            for _ in 0..with {
                let (http, base) = (http.clone(), base.clone());
                admins.push(tokio::spawn(async move {
                    let mut lat = Vec::new();
                    while Instant::now() < until {
                        let t = Instant::now();
                        if let Ok(r) = http.get(format!("{base}/admin?simulated=include")).bearer_auth(token).send().await
                            && r.status().is_success()
                        {
                            let _ = r.bytes().await;
                            lat.push(t.elapsed().as_secs_f64() * 1000.0);
                        }
                    }
                    lat
                }));
            }
            let (mut me, mut errors) = (Vec::new(), 0);
            for p in players {
                let (l, e) = p.await?;
                me.extend(l);
                errors += e;
            }
            let mut adm = Vec::new();
            for a in admins {
                adm.extend(a.await?);
            }
            me.sort_by(f64::total_cmp);
            adm.sort_by(f64::total_cmp);
            println!(
                "{with} dashboards: GET /api/v1/me n={} p50 {:.1} ms p99 {:.1} ms max {:.1} ms errors {errors}; GET /admin n={} p50 {:.1} ms p99 {:.1} ms max {:.1} ms",
                me.len(),
                percentile(&me, 0.5),
                percentile(&me, 0.99),
                percentile(&me, 1.0),
                adm.len(),
                percentile(&adm, 0.5),
                percentile(&adm, 0.99),
                percentile(&adm, 1.0)
            );
        }
        anyhow::Ok(())
    })?;
    server_rt.block_on(state.store.close());
    match keep {
        Some(k) => println!("\nthe database is kept in {} (admin.db, teaching.json)", k.display()),
        None => {
            std::fs::remove_dir_all(&dir).ok();
        }
    }
    Ok(())
}

fn file_mb(path: &std::path::Path) -> f64 {
    std::fs::metadata(path).map(|m| m.len() as f64 / 1e6).unwrap_or(0.0)
}

/// `coteach export` of everyone on the database, in a child process beside the running
/// server (exports only read): its time, its peak memory and what it wrote.
fn export_figures(db: &std::path::Path, bundle: &std::path::Path, dir: &std::path::Path) -> anyhow::Result<()> {
    let out = dir.join("export");
    let t = Instant::now();
    let run = std::process::Command::new(std::env::current_exe()?)
        .arg("export")
        .arg("--study")
        .arg("study.toml")
        .arg("--db")
        .arg(db)
        .arg("--bundle")
        .arg(bundle)
        .arg("--out")
        .arg(&out)
        .args(["--phase", "all", "--simulated", "include"])
        .output()?;
    let secs = t.elapsed().as_secs_f64();
    anyhow::ensure!(run.status.success(), "coteach export failed: {}", String::from_utf8_lossy(&run.stderr));
    let mut csv = 0.0;
    for entry in std::fs::read_dir(&out)? {
        let path = entry?.path();
        if path.extension().is_some_and(|e| e == "csv") {
            csv += file_mb(&path);
        }
    }
    println!(
        "\ncoteach export --phase all --simulated include: {secs:.2} s, peak RSS {:.1} MB; CSV files {csv:.0} MB, zip {:.0} MB",
        children_peak_rss_mb().unwrap_or(f64::NAN),
        file_mb(&out.join(crate::export::ZIP_NAME))
    );
    std::fs::remove_dir_all(&out).ok();
    Ok(())
}
