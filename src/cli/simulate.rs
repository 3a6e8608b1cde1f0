//! `coteach simulate`: simulated participants through the real HTTP API of a running server
//! (`--url`) or of one started in-process on a temporary database, ending with a prediction
//! of the study's results. See `crate::simulate` for the bots.

use super::StudyArg;
use crate::startup::{Application, Config};
use crate::simulate::driver::{self, RunReport};
use crate::simulate::irl::{IrlParams, posterior};
use crate::simulate::{BotKind, SimConfig, report};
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

impl SimulateArgs {
    pub fn config(&self) -> SimConfig {
        SimConfig {
            participants: self.participants,
            seed: self.seed,
            concurrency: self.concurrency,
            bot: self.bot,
            rationality: self.rationality,
            irl: IrlParams { beta: self.irl_beta, samples: self.mcmc_samples, burn_in: self.burn_in, ..IrlParams::default() },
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
fn bench_bundle(study: &Study, path: &Path) -> Bundle {
    std::fs::read_to_string(path)
        .ok()
        .and_then(|t| serde_json::from_str::<Bundle>(&t).ok())
        .filter(|b| b.fits(study).is_ok())
        .unwrap_or_else(|| bundle::compute(study, study.k_max, |_, _| {}).0)
}

/// Posteriors on their own: every configuration at every demonstration condition's
/// complexity, `reps` seeds each.
pub fn posterior_bench(study: &Study, b: &Bundle, params: &IrlParams, reps: u64) -> String {
    let mut ms = Vec::new();
    let mut acc = Vec::new();
    let mut lines = String::new();
    for cfg in &study.configurations {
        for cond in &study.conditions {
            let Some(k) = cond.complexity else { continue };
            let Some(level) = b.level(&cfg.name, k) else { continue };
            let t = serde_json::json!({"kind": "demonstrations", "demonstrations": level.demonstrations});
            let Ok(crate::simulate::learner::Teaching::Demonstrations(demos)) = driver::parse_teaching(&study.kinds, &t) else { continue };
            let mut here = Vec::new();
            for seed in 0..reps {
                let p = posterior(&demos, study.kinds.len(), study.gamma.value(), params, &mut ChaCha8Rng::seed_from_u64(seed));
                here.push(p.elapsed.as_secs_f64() * 1e3);
                acc.push(p.acceptance);
            }
            let mean = here.iter().sum::<f64>() / here.len() as f64;
            lines += &format!("  {:<16} {:<8} k={k} {} steps: {:.1} ms\n", cfg.name, cond.name, level.demonstrated_steps, mean);
            ms.extend(here);
        }
    }
    ms.sort_by(f64::total_cmp);
    let n = ms.len().max(1);
    let mean = ms.iter().sum::<f64>() / n as f64;
    let am = acc.iter().sum::<f64>() / acc.len().max(1) as f64;
    format!(
        "posterior benchmark ({} posteriors, {} burn-in + {} samples, one thread): mean {:.1} ms, median {:.1}, max {:.1}; acceptance mean {:.3}\n{lines}",
        ms.len(),
        params.burn_in,
        params.samples,
        mean,
        ms.get(n / 2).copied().unwrap_or(f64::NAN),
        ms.last().copied().unwrap_or(f64::NAN),
        am
    )
}

pub fn run(args: SimulateArgs) -> anyhow::Result<()> {
    if std::env::var_os("COTEACH_LOG").is_some() {
        crate::init_tracing();
    }
    anyhow::ensure!(args.participants >= 1, "--participants must be at least 1");
    anyhow::ensure!(args.rationality.is_finite() && args.rationality >= 0.0, "--rationality must be a number >= 0");
    anyhow::ensure!(args.irl_beta.is_finite() && args.irl_beta >= 0.0, "--irl-beta must be a number >= 0");
    if let Some(u) = &args.url {
        anyhow::ensure!(u.starts_with("http://"), "--url must be an http:// address (simulate speaks plain HTTP, no TLS): got {u}");
    }
    let study = Study::from_path(&args.study.study)?;
    let config = args.config();
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let (run, where_) = rt.block_on(async {
        let local = match &args.url {
            Some(_) => None,
            None => Some(start_local(&args).await?),
        };
        let base = args.url.clone().unwrap_or_else(|| local.as_ref().expect("local server").base.clone());
        let bar = if std::io::stderr().is_terminal() { ProgressBar::new(args.participants as u64) } else { ProgressBar::hidden() };
        bar.set_style(ProgressStyle::with_template("{bar:30} {pos}/{len} simulated participants {elapsed}").expect("valid template"));
        let b2 = bar.clone();
        let result = driver::run(&base, &study, &config, move |done| b2.set_position(done as u64)).await;
        bar.finish_and_clear();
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
        anyhow::Ok((result?, where_))
    })?;
    if let Some(path) = &args.out {
        write_outcomes(path, &run)?;
    }
    println!("{} simulated participants ({} bots) through {where_}", run.outcomes.len(), config.bot);
    print!("{}", report::prediction_table(&study, &run, config.seed));
    print!("{}", report::timing(&run));
    if args.bench {
        let b = bench_bundle(&study, &args.bundle);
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
