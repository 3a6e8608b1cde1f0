//! `coteach simulate`: simulated participants through the real HTTP API of a running server
//! (`--url`) or of one started in-process on a temporary database, ending with a prediction
//! of the study's results. See `crate::simulate` for the bots.

use super::StudyArg;
use crate::analysis::descriptive::{mean, percentile};
use crate::simulate::bounded::Bounds;
use crate::simulate::driver::{self, RunReport};
use crate::simulate::irl::{IrlParams, posterior};
use crate::simulate::learner::LearnerModel;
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
    /// Softmax rationality of the learners' play (action values of unit-norm weights).
    #[arg(long, default_value_t = 10.0)]
    pub rationality: f64,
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
    /// Boltzmann-rational with beta / (1 + lambda (N - 1)) (bounded learner).
    #[arg(long, default_value_t = 0.25)]
    pub complexity_noise: f64,
    /// Demonstrations remembered per round, the last ones shown: a number or "all" (bounded learner).
    #[arg(long, default_value = "3")]
    pub memory: Limit,
    /// Lookahead of the score-sheet learner against a robot assumed to take its best item on
    /// the sheet: a number of steps or "exact" (solve the joint game) (bounded learner).
    #[arg(long, default_value = "2")]
    pub plan_depth: Limit,
    /// How a demonstration's steps weigh in the bounded learner's likelihood: "mean" (one
    /// episode per demonstration, its steps weigh 1/length) or "sum" (every step fully, as the
    /// ideal learner).
    #[arg(long, default_value = "mean")]
    pub evidence: Evidence,
    /// Run a grid of bounded-learner parameters, --participants at each grid point, each on a
    /// fresh in-process server seeded alike, and print the sensitivity table.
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

fn bounds(noise: f64, memory: Limit, depth: Limit, evidence: Evidence) -> Bounds {
    Bounds { complexity_noise: noise, memory: memory.0.map(|m| m as usize), plan_depth: depth.0, episodic: evidence == Evidence::Mean }
}

/// How a run's learner is described in its output.
pub fn describe(model: &LearnerModel) -> String {
    match model {
        LearnerModel::Ideal => "ideal learner (Bayesian IRL over every step, exact planning)".into(),
        LearnerModel::Bounded(b) => format!(
            "bounded learner: complexity noise {:.2}, evidence per demonstration: {}, memory {}, plan depth {}",
            b.complexity_noise,
            if b.episodic { "mean of its steps" } else { "sum of its steps" },
            b.memory.map(|m| m.to_string()).unwrap_or_else(|| "all".into()),
            b.plan_depth.map(|d| d.to_string()).unwrap_or_else(|| "exact".into())
        ),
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

    pub fn config(&self) -> SimConfig {
        SimConfig {
            participants: self.participants,
            seed: self.seed,
            concurrency: self.concurrency,
            bot: self.bot,
            rationality: self.rationality,
            irl: IrlParams { beta: self.irl_beta, samples: self.mcmc_samples, burn_in: self.burn_in, ..IrlParams::default() },
            model: match self.learner {
                LearnerKind::Ideal => LearnerModel::Ideal,
                LearnerKind::Bounded => LearnerModel::Bounded(bounds(self.complexity_noise, self.memory, self.plan_depth, self.evidence)),
            },
            ..SimConfig::default()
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
    let store = application.state().store.clone();
    let addr = application.address();
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let task = tokio::spawn(application.run_until_stopped(async move {
        stopped.await.ok();
    }));
    Ok(Local { base: format!("http://{addr}"), dir, stop, task, store })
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

/// One run through the server of `--url` or a fresh in-process one; the run and where it ran.
async fn run_once(args: &SimulateArgs, study: &Study, config: &SimConfig, bar: &ProgressBar) -> anyhow::Result<(RunReport, String)> {
    let local = match &args.url {
        Some(_) => None,
        None => Some(start_local(args).await?),
    };
    let base = args.url.clone().unwrap_or_else(|| local.as_ref().expect("local server").base.clone());
    let b2 = bar.clone();
    let offset = bar.position();
    let result = driver::run(&base, study, config, move |done| b2.set_position(offset + done as u64)).await;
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
    Ok((result?, where_))
}

fn progress_bar(total: usize) -> ProgressBar {
    let bar = if std::io::stderr().is_terminal() { ProgressBar::new(total as u64) } else { ProgressBar::hidden() };
    bar.set_style(ProgressStyle::with_template("{bar:30} {pos}/{len} simulated participants {elapsed}").expect("valid template"));
    bar
}

fn check(args: &SimulateArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.participants >= 1, "--participants must be at least 1");
    anyhow::ensure!(args.rationality.is_finite() && args.rationality >= 0.0, "--rationality must be a number >= 0");
    anyhow::ensure!(args.irl_beta.is_finite() && args.irl_beta >= 0.0, "--irl-beta must be a number >= 0");
    let noises = std::iter::once(&args.complexity_noise).chain(&args.sweep_noise);
    for n in noises {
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
    let grid = args.grid();
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let bar = progress_bar(grid.len() * args.participants);
    let mut runs = Vec::with_capacity(grid.len());
    for b in &grid {
        let config = SimConfig { model: LearnerModel::Bounded(*b), ..args.config() };
        let (run, _) = rt.block_on(run_once(args, &study, &config, &bar))?;
        runs.push((*b, run));
    }
    bar.finish_and_clear();
    let points: Vec<report::SweepPoint> = runs.iter().map(|(b, run)| report::SweepPoint { label: short_label(b), run }).collect();
    let rule = if args.evidence == Evidence::Mean { "the mean of its steps (--evidence mean)" } else { "the sum of its steps (--evidence sum)" };
    let table = format!(
        "{}at every point a demonstration's evidence is {rule}; rationality {} (play), {} (IRL)\n",
        report::sweep_table(&study, &points, args.seed),
        args.rationality,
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

pub fn run(args: SimulateArgs) -> anyhow::Result<()> {
    if std::env::var_os("COTEACH_LOG").is_some() {
        crate::init_tracing();
    }
    check(&args)?;
    if args.sweep {
        let started = Instant::now();
        let (table, runs) = sweep(&args)?;
        print!("{table}");
        let n: usize = runs.iter().map(|r| r.1.outcomes.len()).sum();
        println!("wall time: {} grid points, {n} simulated participants in {:.2} s", runs.len(), started.elapsed().as_secs_f64());
        return Ok(());
    }
    let study = study_of(&args)?;
    let config = args.config();
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let bar = progress_bar(args.participants);
    let (run, where_) = rt.block_on(run_once(&args, &study, &config, &bar))?;
    bar.finish_and_clear();
    if let Some(path) = &args.out {
        write_outcomes(path, &run)?;
    }
    println!("{} simulated participants ({} bots) through {where_}", run.outcomes.len(), config.bot);
    if config.bot == BotKind::Learner {
        println!("{}", describe(&config.model));
    }
    print!("{}", report::prediction_table(&study, &run, config.seed));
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
