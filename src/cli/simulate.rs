//! `coteach simulate`: simulated participants through the real HTTP API of a running server
//! (`--url`) or of one started in-process on a temporary database, ending with a prediction
//! of the study's results. See `crate::simulate` for the bots.

use super::StudyArg;
use crate::analysis::descriptive::{mean, percentile};
use crate::simulate::bounded::Bounds;
use crate::simulate::driver::{self, RunReport};
use crate::simulate::irl::{IrlParams, posterior};
use crate::simulate::learner::LearnerModel;
use crate::simulate::population::{Count, Distribution, Population};
use crate::simulate::{BotKind, SimConfig, report};
use crate::startup::{Application, Config};
use crate::study::Study;
use crate::study::bundle::{self, Bundle};
use anyhow::Context as _;
use indicatif::{ProgressBar, ProgressStyle};
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// How many simulated participants.
    #[arg(long, default_value_t = 40)]
    pub participants: usize,
    /// Seed of every random choice the bots make (and of the in-process server's tie-breaks).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// A running server (http://ADDR); without it a server is started in-process on a
    /// temporary database, seeded with --seed. A running server's own COTEACH_SEED decides
    /// its condition ties and option orders, so only a seeded, empty server repeats a run.
    #[arg(long)]
    pub url: Option<String>,
    #[command(flatten)]
    pub study: StudyArg,
    /// The teaching bundle the in-process server uses when it fits the study (never written).
    #[arg(long, env = "COTEACH_BUNDLE", default_value = "./teaching.json")]
    pub bundle: PathBuf,
    /// Keep the in-process server's database at this path (it must not exist yet); serve it
    /// with COTEACH_ADMIN_TOKEN set to see the bots in the dashboard.
    #[arg(long)]
    pub keep_db: Option<PathBuf>,
    /// Which bots: learner (Bayesian IRL / score sheet), random or optimal.
    #[arg(long, default_value = "learner")]
    pub bot: BotKind,
    /// Softmax rationality of the learners' play (action values of unit-norm weights): a
    /// number (every bot alike) or a distribution each bot draws from, e.g.
    /// "normal(10, 3) at least 1". This and the other bot parameters below default to the
    /// study file's [simulate] table, and without one to the defaults the guide lists.
    #[arg(long)]
    pub rationality: Option<Distribution>,
    /// Rationality the demonstration learner assumes of the demonstrator (IRL likelihood).
    #[arg(long, default_value_t = 10.0)]
    pub irl_beta: f64,
    /// MCMC samples after burn-in, per posterior.
    #[arg(long, default_value_t = 4000)]
    pub mcmc_samples: usize,
    /// MCMC burn-in steps, per posterior.
    #[arg(long, default_value_t = 1000)]
    pub burn_in: usize,
    /// Which learner mind: bounded (the models below) or ideal (exact Bayesian IRL over every
    /// step, exact planning on the score sheet, strategy named by cosine: an upper bound).
    #[arg(long, default_value = "bounded")]
    pub learner: LearnerKind,
    /// Complexity noise lambda: a demonstration starting with N objects is taken as
    /// Boltzmann-rational with beta / (1 + lambda (N - 1)) (bounded learner); a number or a
    /// distribution.
    #[arg(long)]
    pub complexity_noise: Option<Distribution>,
    /// Demonstrations remembered per round, the last ones shown: a number, "all", or a
    /// distribution (drawn values rounded, at least 1) (bounded learner).
    #[arg(long, value_parser = memory_count)]
    pub memory: Option<Count>,
    /// Lookahead of the score-sheet learner against a robot assumed to take its best item on
    /// the sheet: a number of steps, "exact" (solve the joint game), or a distribution
    /// (rounded, at least 1) (bounded learner).
    #[arg(long, value_parser = depth_count)]
    pub plan_depth: Option<Count>,
    /// The chance of misreading each number of the score sheet (taken as another number of
    /// the sheet): a number or a distribution (learners).
    #[arg(long)]
    pub sheet_errors: Option<Distribution>,
    /// The median decision time a bot reports, ms: a number or a distribution.
    #[arg(long)]
    pub decision_ms: Option<Distribution>,
    /// The chance of answering each questionnaire item at random, without reading it: a
    /// number or a distribution (learners).
    #[arg(long)]
    pub careless: Option<Distribution>,
    /// How a demonstration's steps weigh in the bounded learner's likelihood: "mean" (one
    /// episode per demonstration, its steps weigh 1/length) or "sum" (every step fully, as the
    /// ideal learner).
    #[arg(long, default_value = "mean")]
    pub evidence: Evidence,
    /// Run a grid of bounded-learner parameters, --participants at each grid point, each on a
    /// fresh in-process server seeded alike, and print the sensitivity table. The grid fixes
    /// complexity noise, memory and planning depth for every bot; the other parameters are
    /// drawn as in any run (the same draws at every point).
    #[arg(long)]
    pub sweep: bool,
    /// Complexity-noise values of the sweep.
    #[arg(long, value_delimiter = ',', default_value = "0,0.25,0.5")]
    pub sweep_noise: Vec<f64>,
    /// Memory values of the sweep.
    #[arg(long, value_delimiter = ',', default_value = "1,3")]
    pub sweep_memory: Vec<Limit>,
    /// Planning depths of the sweep.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    pub sweep_depth: Vec<Limit>,
    /// Participants running at the same time.
    #[arg(long, default_value_t = 16)]
    pub concurrency: usize,
    /// Also time posteriors on their own (every teaching set of the study) and print the figures.
    #[arg(long)]
    pub bench: bool,
    /// Write every participant's outcome as one JSON line to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Power from the declared plan: the share of replications in which each declared
    /// hypothesis is supported (declared alpha, correction and exclusions), over --grid
    /// participants per condition, --replications each.
    #[arg(long)]
    pub power: bool,
    /// Participants per condition of the power run's grid points.
    #[arg(long, default_value = "10,20,40,80,160")]
    pub grid: String,
    /// Replications per grid point of the power run.
    #[arg(long, default_value_t = 200)]
    pub replications: usize,
    /// Write the power run's result as JSON to this file (what `coteach preregister` reads).
    #[arg(long)]
    pub power_out: Option<PathBuf>,
    /// Simulated participants per condition the power run serves and draws its replications
    /// from; by default twice the largest grid point, at least 100.
    #[arg(long)]
    pub pool: Option<usize>,
    /// Threads running the power run's replications.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
}

/// `ideal` or `bounded`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LearnerKind {
    Bounded,
    Ideal,
}

impl std::str::FromStr for LearnerKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "bounded" => Ok(LearnerKind::Bounded),
            "ideal" => Ok(LearnerKind::Ideal),
            _ => Err(format!("unknown learner {s:?}: use bounded or ideal")),
        }
    }
}

/// `mean` or `sum`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Evidence {
    Mean,
    Sum,
}

impl std::str::FromStr for Evidence {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "mean" => Ok(Evidence::Mean),
            "sum" => Ok(Evidence::Sum),
            _ => Err(format!("unknown evidence rule {s:?}: use mean or sum")),
        }
    }
}

/// A count, or no limit ("all", "exact").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limit(pub Option<u32>);

impl std::str::FromStr for Limit {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "all" | "exact" => Ok(Limit(None)),
            _ => match s.parse::<u32>() {
                Ok(n) if n >= 1 => Ok(Limit(Some(n))),
                _ => Err(format!("{s:?}: use a whole number of at least 1, \"all\" or \"exact\"")),
            },
        }
    }
}

impl std::fmt::Display for Limit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.0 {
            Some(n) => write!(f, "{n}"),
            None => f.write_str("none"),
        }
    }
}

fn memory_count(s: &str) -> Result<Count, String> {
    Count::parse(s, &["all"])
}

fn depth_count(s: &str) -> Result<Count, String> {
    Count::parse(s, &["exact"])
}

fn limit_count(l: Option<u32>) -> Count {
    l.map_or(Count::Unlimited, |n| Count::Drawn(Distribution::Fixed(n as f64)))
}

fn bounds(noise: f64, memory: Limit, depth: Limit, evidence: Evidence) -> Bounds {
    Bounds { complexity_noise: noise, memory: memory.0.map(|m| m as usize), plan_depth: depth.0, episodic: evidence == Evidence::Mean }
}

/// How a run's learner is described in its output.
pub fn describe(config: &SimConfig) -> String {
    let bots = config.population.describe().into_iter().map(|(name, d)| format!("  {name}: {d}")).collect::<Vec<_>>().join("\n");
    match config.model {
        LearnerModel::Ideal => format!("ideal learner (Bayesian IRL over every step, exact planning); each bot's parameters:\n{bots}"),
        LearnerModel::Bounded(b) => {
            format!("bounded learner, evidence per demonstration: {}; each bot draws its parameters:\n{bots}", if b.episodic { "mean of its steps" } else { "sum of its steps" })
        }
    }
}

/// A grid point in the sweep table's width.
pub fn short_label(b: &Bounds) -> String {
    format!(
        "noise {:.2} memory {:<3} depth {}",
        b.complexity_noise,
        b.memory.map(|m| m.to_string()).unwrap_or_else(|| "all".into()),
        b.plan_depth.map(|d| d.to_string()).unwrap_or_else(|| "exact".into())
    )
}

impl SimulateArgs {
    /// The sweep's grid, noise outermost, depth innermost.
    pub fn grid(&self) -> Vec<Bounds> {
        let mut g = Vec::new();
        for &n in &self.sweep_noise {
            for &m in &self.sweep_memory {
                for &d in &self.sweep_depth {
                    g.push(bounds(n, m, d, self.evidence));
                }
            }
        }
        g
    }

    /// The bots' population: the study file's `[simulate]` (or the defaults), each parameter
    /// given by a flag replaced. The ideal learner draws nothing: every bot plays at
    /// rationality 10 and reports 1.5 s per decision, reads the sheet right and answers
    /// carefully (the bot of issue 7), unless a flag says otherwise.
    pub fn population(&self, study: &Study) -> Population {
        let mut p = match self.learner {
            LearnerKind::Bounded => study.simulate,
            LearnerKind::Ideal => Population::fixed(10.0, 1500.0),
        };
        let set = |d: &mut Distribution, flag: &Option<Distribution>| {
            if let Some(f) = flag {
                *d = *f;
            }
        };
        set(&mut p.rationality, &self.rationality);
        set(&mut p.complexity_noise, &self.complexity_noise);
        set(&mut p.sheet_errors, &self.sheet_errors);
        set(&mut p.decision_ms, &self.decision_ms);
        set(&mut p.careless, &self.careless);
        if let Some(m) = self.memory {
            p.memory = m;
        }
        if let Some(d) = self.plan_depth {
            p.plan_depth = d;
        }
        p
    }

    pub fn config(&self, study: &Study) -> SimConfig {
        SimConfig {
            participants: self.participants,
            seed: self.seed,
            concurrency: self.concurrency,
            bot: self.bot,
            irl: IrlParams { beta: self.irl_beta, samples: self.mcmc_samples, burn_in: self.burn_in, ..IrlParams::default() },
            model: match self.learner {
                LearnerKind::Ideal => LearnerModel::Ideal,
                LearnerKind::Bounded => LearnerModel::Bounded(Bounds { episodic: self.evidence == Evidence::Mean, ..Bounds::default() }),
            },
            population: self.population(study),
        }
    }
}

/// The in-process server: its address, its directory (removed at the end) and a stop switch.
struct Local {
    base: String,
    dir: PathBuf,
    stop: tokio::sync::oneshot::Sender<()>,
    task: tokio::task::JoinHandle<anyhow::Result<()>>,
    store: crate::store::Store,
    state: std::sync::Arc<crate::web::AppState>,
}

fn temp_dir() -> anyhow::Result<PathBuf> {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
    let dir = std::env::temp_dir().join(format!("coteach-simulate-{}-{nanos}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    Ok(dir)
}

async fn start_local(args: &SimulateArgs) -> anyhow::Result<Local> {
    let dir = temp_dir()?;
    // The bundle is copied, never written: the server computes one in the temp dir if needed.
    let bundle = dir.join("teaching.json");
    if args.bundle.is_file() {
        std::fs::copy(&args.bundle, &bundle).ok();
    }
    let db = match &args.keep_db {
        Some(p) => {
            anyhow::ensure!(!p.exists(), "--keep-db {} exists already; give a new file", p.display());
            p.clone()
        }
        None => dir.join("study.db"),
    };
    let config = Config { seed: Some(args.seed), ..Config::local(args.study.study.clone(), db, bundle, crate::web::auth::new_token()) };
    let application = Application::build(config).await?;
    let state = application.state();
    let store = state.app.store.clone();
    let addr = application.address();
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let task = tokio::spawn(application.run_until_stopped(async move {
        stopped.await.ok();
    }));
    Ok(Local { base: format!("http://{addr}"), dir, stop, task, store, state })
}

/// The study's bundle for the posterior benchmark: the file when it fits, else computed.
fn bench_bundle(study: &Study, path: &Path) -> anyhow::Result<Bundle> {
    let stored = std::fs::read_to_string(path).ok().and_then(|t| serde_json::from_str::<Bundle>(&t).ok()).filter(|b| b.fits(study).is_ok());
    match stored {
        Some(b) => Ok(b),
        None => Ok(bundle::compute(study, study.k_max, |_, _| {})?.0),
    }
}

/// Posteriors on their own: every configuration at every demonstration condition's
/// complexity, `reps` seeds each.
pub fn posterior_bench(study: &Study, b: &Bundle, params: &IrlParams, reps: u64) -> String {
    let mut ms = Vec::new();
    let mut acc = Vec::new();
    let mut lines = String::new();
    for cfg in &study.configurations {
        for cond in &study.conditions {
            let Some(k) = cond.complexity() else { continue };
            let Some(level) = b.level(&cfg.name, k) else { continue };
            let Ok(demos) = driver::demonstrations_of(&study.kinds, &level.demonstrations) else { continue };
            let mut here = Vec::new();
            for seed in 0..reps {
                let p = posterior(&demos, study.kinds.len(), study.gamma.value(), params, &mut ChaCha8Rng::seed_from_u64(seed));
                here.push(p.elapsed.as_secs_f64() * 1e3);
                acc.push(p.acceptance);
            }
            let here_ms = mean(&here).unwrap_or(f64::NAN);
            lines += &format!("  {:<16} {:<8} k={k} {} steps: {:.1} ms\n", cfg.name, cond.name, level.demonstrated_steps, here_ms);
            ms.extend(here);
        }
    }
    ms.sort_by(f64::total_cmp);
    let (mean_ms, am) = (mean(&ms).unwrap_or(0.0), mean(&acc).unwrap_or(0.0));
    format!(
        "posterior benchmark ({} posteriors, {} burn-in + {} samples, one thread): mean {:.1} ms, median {:.1}, max {:.1}; acceptance mean {:.3}\n{lines}",
        ms.len(),
        params.burn_in,
        params.samples,
        mean_ms,
        percentile(&ms, 0.5),
        ms.last().copied().unwrap_or(f64::NAN),
        am
    )
}

/// The bots' parameters as the store keeps them.
fn parameter_rows(run: &RunReport) -> Vec<crate::store::BotParameterRow> {
    run.outcomes
        .iter()
        .map(|o| {
            let p = &o.parameters;
            crate::store::BotParameterRow {
                code: o.participant_id.clone(),
                rationality: p.rationality,
                complexity_noise: p.complexity_noise,
                memory: p.memory.map(i64::from),
                plan_depth: p.plan_depth.map(i64::from),
                sheet_errors: p.sheet_errors,
                decision_ms: p.decision_ms,
                careless: p.careless,
            }
        })
        .collect()
}

/// What a served run leaves for the power estimate: the analysis records of the in-process
/// server's participants, as the dashboard reads them, and the version it served.
struct Served {
    results: Vec<crate::analysis::results::ParticipantResult>,
    version: String,
}

/// One run through the server of `--url` or a fresh in-process one; the run and where it
/// ran, and with `read_results` the in-process server's analysis records. On the
/// in-process server each bot's parameters are stored beside its data; a server of `--url`
/// is not asked to (the bots' parameters are in `--out`).
async fn run_once(args: &SimulateArgs, study: &Study, config: &SimConfig, bar: &ProgressBar, read_results: bool) -> anyhow::Result<(RunReport, String, Option<Served>)> {
    let local = match &args.url {
        Some(_) => None,
        None => Some(start_local(args).await?),
    };
    let base = args.url.clone().unwrap_or_else(|| local.as_ref().expect("local server").base.clone());
    let b2 = bar.clone();
    let offset = bar.position();
    let result = driver::run(&base, study, config, move |done| b2.set_position(offset + done as u64)).await;
    let mut served = None;
    if let (Some(l), Ok(run)) = (&local, &result) {
        l.store.set_bot_parameters(&parameter_rows(run)).await?;
        if read_results {
            // The participant's own version is the lead's next change: read through the one
            // Context the server serves.
            let all = crate::app::admin::FilterQuery { simulated: Some("include".into()), ..Default::default() };
            let results = crate::app::admin::participant_results(&l.state.app, &all).await.map_err(|e| anyhow::anyhow!("reading the served results: {e:?}"))?;
            served = Some(Served { results, version: l.state.app.version.clone() });
        }
    }
    let where_ = match local {
        Some(l) => {
            l.stop.send(()).ok();
            l.task.await.ok();
            l.store.close().await;
            std::fs::remove_dir_all(&l.dir).ok();
            match &args.keep_db {
                Some(p) => format!("in-process server, database kept at {}", p.display()),
                None => "in-process server on a temporary database (removed)".to_string(),
            }
        }
        None => format!("server {base}"),
    };
    Ok((result?, where_, served))
}

fn progress_bar(total: usize) -> ProgressBar {
    let bar = if std::io::stderr().is_terminal() { ProgressBar::new(total as u64) } else { ProgressBar::hidden() };
    bar.set_style(ProgressStyle::with_template("{bar:30} {pos}/{len} simulated participants {elapsed}").expect("valid template"));
    bar
}

fn check(args: &SimulateArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.participants >= 1, "--participants must be at least 1");
    anyhow::ensure!(args.irl_beta.is_finite() && args.irl_beta >= 0.0, "--irl-beta must be a number >= 0");
    for n in &args.sweep_noise {
        anyhow::ensure!(n.is_finite() && *n >= 0.0, "complexity noise must be a number >= 0, got {n}");
    }
    if args.sweep {
        anyhow::ensure!(args.keep_db.is_none(), "--keep-db keeps one database; a sweep runs one server per grid point");
        anyhow::ensure!(args.out.is_none(), "--out writes one run; a sweep has one run per grid point");
        anyhow::ensure!(
            args.bot == BotKind::Learner && args.learner == LearnerKind::Bounded,
            "--sweep varies the bounded learner's parameters: use it with the default --bot learner --learner bounded"
        );
        anyhow::ensure!(!args.grid().is_empty(), "the sweep's grid is empty");
    }
    if let Some(u) = &args.url {
        anyhow::ensure!(u.starts_with("http://"), "--url must be an http:// address (simulate speaks plain HTTP, no TLS): got {u}");
    }
    Ok(())
}

/// The sweep: every grid point on its own run, the same seed at each (so on in-process
/// servers every point gets the same conditions, round orders and bot seeds, and the
/// differences between points come from the parameters). Returns the table and the runs.
pub fn sweep(args: &SimulateArgs) -> anyhow::Result<(String, Vec<(Bounds, RunReport)>)> {
    check(args)?;
    let study = study_of(args)?;
    let base = args.config(&study);
    base.population.check().map_err(|e| anyhow::anyhow!("{e}"))?;
    let grid = args.grid();
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let bar = progress_bar(grid.len() * args.participants);
    let mut runs = Vec::with_capacity(grid.len());
    for b in &grid {
        // The grid point's bounds for every bot; the other parameters drawn as always.
        let population = Population {
            complexity_noise: Distribution::Fixed(b.complexity_noise),
            memory: limit_count(b.memory.map(|m| m as u32)),
            plan_depth: limit_count(b.plan_depth),
            ..base.population
        };
        let config = SimConfig { model: LearnerModel::Bounded(*b), population, ..base.clone() };
        let (run, _, _) = rt.block_on(run_once(args, &study, &config, &bar, false))?;
        runs.push((*b, run));
    }
    bar.finish_and_clear();
    let points: Vec<report::SweepPoint> = runs.iter().map(|(b, run)| report::SweepPoint { label: short_label(b), run }).collect();
    let rule = if args.evidence == Evidence::Mean { "the mean of its steps (--evidence mean)" } else { "the sum of its steps (--evidence sum)" };
    let others = base
        .population
        .describe()
        .into_iter()
        .filter(|(n, _)| !["complexity_noise", "memory", "plan_depth"].contains(n))
        .map(|(n, d)| format!("{n} {d}"))
        .collect::<Vec<_>>()
        .join("; ");
    let table = format!(
        "{}at every point a demonstration's evidence is {rule}; IRL rationality {}; each bot draws the other parameters: {others}\n",
        report::sweep_table(&study, &points, args.seed),
        args.irl_beta
    );
    Ok((table, runs))
}

/// The study the bots play. Its file is needed even with `--url`: the server serves no study
/// file, and the bots learn from its rewards and strategies; a missing one says what to pass.
fn study_of(args: &SimulateArgs) -> anyhow::Result<Study> {
    let path = &args.study.study;
    if !path.exists() {
        let whose = match &args.url {
            Some(url) => format!("the study file of the server at {url}"),
            None => "the study file to simulate".into(),
        };
        anyhow::bail!(
            "there is no study file at {}: simulate needs {whose} (its bots play from its rewards and strategies); pass it with --study PATH or COTEACH_STUDY",
            path.display()
        );
    }
    Ok(Study::from_path(path)?)
}

/// `--power`: serves a pool of simulated participants on an in-process server (the same
/// assignment, teaching, games, answers and exclusions as any run), reads their analysis
/// records as the dashboard does, and estimates each declared hypothesis's power from
/// replications drawn from them ([`crate::simulate::power`]). Returns the JSON's content and
/// the table.
pub fn power(args: &SimulateArgs) -> anyhow::Result<(crate::simulate::power::PowerReport, String)> {
    use crate::simulate::power as pw;
    let started = Instant::now();
    let grid = pw::parse_grid(&args.grid).map_err(|e| anyhow::anyhow!("{e}"))?;
    pw::check(&grid, args.replications).map_err(|e| anyhow::anyhow!("{e}"))?;
    anyhow::ensure!(args.url.is_none(), "--power serves its own in-process server: leave out --url");
    anyhow::ensure!(!args.sweep, "--power and --sweep are two runs: give one of them");
    anyhow::ensure!(args.threads >= 1, "--threads must be at least 1");
    let study = study_of(args)?;
    let largest = grid.iter().copied().max().unwrap_or(1);
    let pool = args.pool.unwrap_or((2 * largest).max(100));
    anyhow::ensure!(pool >= 2, "--pool must be at least 2 participants per condition");
    let config = SimConfig { participants: pool * study.conditions.len(), ..args.config(&study) };
    config.population.check().map_err(|e| anyhow::anyhow!("{e}"))?;
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let terminal = std::io::stderr().is_terminal();
    let bar = progress_bar(config.participants);
    if !terminal {
        eprintln!("power: serving {} simulated participants ({pool} per condition) on an in-process server", config.participants);
    }
    let (_, _, served) = rt.block_on(run_once(args, &study, &config, &bar, true))?;
    bar.finish_and_clear();
    let served = served.expect("the in-process server's results");
    let total = grid.len() * args.replications;
    let bar = if terminal { ProgressBar::new(total as u64) } else { ProgressBar::hidden() };
    bar.set_style(ProgressStyle::with_template("{bar:30} {pos}/{len} replications {msg} {elapsed}").expect("valid template"));
    let replications = args.replications;
    let progress = |done: usize, g: usize| {
        bar.set_position(done as u64);
        bar.set_message(format!("(n = {} per condition)", grid[g]));
        if !terminal && done.is_multiple_of(replications) {
            eprintln!("power: n = {} per condition, {replications} replications done ({:.1} s)", grid[g], started.elapsed().as_secs_f64());
        }
    };
    let hypotheses = pw::estimate(&study, &served.results, &grid, args.replications, args.seed, args.threads, &progress);
    bar.finish_and_clear();
    let report = pw::PowerReport {
        study_version: served.version,
        seed: args.seed,
        replications: args.replications,
        grid,
        alpha: study.analysis.alpha,
        correction: study.analysis.correction.word().to_string(),
        seconds: (started.elapsed().as_secs_f64() * 10.0).round() / 10.0,
        bots: config.population.describe().into_iter().map(|(k, v)| (k.to_string(), v)).collect(),
        hypotheses,
    };
    if let Some(path) = &args.power_out {
        std::fs::write(path, serde_json::to_string_pretty(&report)? + "\n").with_context(|| format!("cannot write {}", path.display()))?;
    }
    let sizes: Vec<(String, usize)> = pw::pools(&study, &served.results).into_iter().map(|(c, p)| (c, p.len())).collect();
    Ok((report.clone(), pw::table(&report, &sizes)))
}

pub fn run(args: SimulateArgs) -> anyhow::Result<()> {
    if std::env::var_os("COTEACH_LOG").is_some() {
        crate::init_tracing();
    }
    check(&args)?;
    if args.url.is_none() && std::env::var_os("COTEACH_CREATE_PER_MINUTE").is_none() {
        // SAFETY: no other thread runs yet (the runtimes start below). Every bot enrols from
        // loopback, one after the other: far more than a real address a minute.
        unsafe { std::env::set_var("COTEACH_CREATE_PER_MINUTE", "100000000") };
    }
    if args.power {
        let (report, table) = power(&args)?;
        print!("{table}");
        println!("wall time: {:.1} s (serving the pool and every replication)", report.seconds);
        return Ok(());
    }
    if args.sweep {
        let started = Instant::now();
        let (table, runs) = sweep(&args)?;
        print!("{table}");
        let n: usize = runs.iter().map(|r| r.1.outcomes.len()).sum();
        println!("wall time: {} grid points, {n} simulated participants in {:.2} s", runs.len(), started.elapsed().as_secs_f64());
        return Ok(());
    }
    let study = study_of(&args)?;
    let config = args.config(&study);
    config.population.check().map_err(|e| anyhow::anyhow!("{e}"))?;
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let bar = progress_bar(args.participants);
    let (run, where_, served) = rt.block_on(run_once(&args, &study, &config, &bar, args.url.is_none()))?;
    bar.finish_and_clear();
    if let Some(path) = &args.out {
        write_outcomes(path, &run)?;
    }
    println!("{} simulated participants ({} bots) through {where_}", run.outcomes.len(), config.bot);
    if config.bot == BotKind::Learner {
        println!("{}", describe(&config));
    }
    print!("{}", report::prediction_table(&study, &run, config.seed));
    if let Some(served) = &served {
        // The dashboard's primary model on the served records: whether the bots differ as
        // participants, not only round by round.
        let completers: Vec<_> = served.results.iter().filter(|p| p.finished() && !p.excluded).collect();
        match crate::analysis::results::ratio_model(&study, &completers) {
            Some(m) => println!("mixed model {}: participant variance {:.5}, residual variance {:.5}, ICC {:.3}", m.formula, m.tau2, m.sigma2, m.icc),
            None => println!("mixed model: not estimable on this run"),
        }
    }
    print!("{}", report::timing(&run));
    if args.bench {
        let b = bench_bundle(&study, &args.bundle)?;
        let started = Instant::now();
        print!("{}", posterior_bench(&study, &b, &config.irl, 10));
        println!("(benchmark took {:.2} s)", started.elapsed().as_secs_f64());
    }
    Ok(())
}

fn write_outcomes(path: &Path, run: &RunReport) -> anyhow::Result<()> {
    let mut text = String::new();
    for o in &run.outcomes {
        text += &serde_json::to_string(o)?;
        text.push('\n');
    }
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}
