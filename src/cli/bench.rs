//! `coteach bench`: the figures behind docs/benchmarks.md. Engine cases run each in a child
//! process so that each one's peak memory is its own.

use crate::analysis::descriptive::percentile;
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
    },
    /// Participants' `GET /api/v1/me` while experimenters reload the dashboard, on a
    /// database of simulated completers.
    Admin {
        #[arg(long, default_value_t = 3000)]
        participants: usize,
        #[arg(long, default_value_t = 8)]
        dashboards: usize,
        /// Seconds of each measured phase.
        #[arg(long, default_value_t = 20)]
        seconds: u64,
    },
    /// One engine case (used by `bench engine`, one child process per case).
    #[command(hide = true)]
    EngineCase { name: String },
}

pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    match args.what {
        None => {
            engine()?;
            load("1,16,64,256", 0, None)?;
            load("500", 0, None)?;
            load("500", 100, None)
        }
        Some(BenchWhat::Engine) => engine(),
        Some(BenchWhat::Load { participants, think_ms, url, study, admin_token, server_pid }) => {
            let remote = url.map(|url| Remote { url: url.trim_end_matches('/').to_string(), study, admin_token, server_pid });
            load(&participants, think_ms, remote.as_ref())
        }
        Some(BenchWhat::EngineCase { name }) => engine_case(&name),
        Some(BenchWhat::Admin { participants, dashboards, seconds }) => admin(participants, dashboards, seconds),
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

struct Bot {
    http: reqwest::Client,
    base: String,
    token: String,
    lat: Latencies,
    acknowledged: Vec<(i64, u64, String)>,
    /// Per round game: start, end, turns played.
    windows: Vec<(Instant, Instant, usize)>,
    errors: u64,
    think_ms: u64,
    rng: rand_chacha::ChaCha8Rng,
}

impl Bot {
    async fn call(&mut self, endpoint: &'static str, method: reqwest::Method, path: &str, body: Option<Value>) -> anyhow::Result<Value> {
        if self.think_ms > 0 {
            use rand::Rng;
            // Exponential pauses: participants act independently of each other.
            let u: f64 = self.rng.random_range(1e-9..1.0);
            tokio::time::sleep(Duration::from_secs_f64(-u.ln() * self.think_ms as f64 / 1000.0)).await;
        }
        let mut rb = self.http.request(method, format!("{}{path}", self.base)).bearer_auth(&self.token);
        if let Some(b) = body {
            rb = rb.json(&b);
        }
        let t = Instant::now();
        let r = rb.send().await?;
        let status = r.status();
        let text = r.text().await?;
        self.lat.add(endpoint, t.elapsed());
        if !status.is_success() {
            self.errors += 1;
            anyhow::bail!("{endpoint}: {status} {text}");
        }
        Ok(if text.is_empty() { Value::Null } else { serde_json::from_str(&text)? })
    }

    async fn play(&mut self, study: &Study, round: i64, prefix: &str, configuration: &str) -> anyhow::Result<()> {
        let cfg = study.configuration(configuration).expect("configuration from the server");
        let table = Solver::covering([&cfg.game]).solve(&cfg.weights, study.gamma, TIE_TOLERANCE);
        let mut g = self.call("GET game", reqwest::Method::GET, &format!("{prefix}/game"), None).await?;
        loop {
            let counts: Vec<u8> = study.kinds.names().iter().map(|k| g["counts"][k].as_u64().unwrap_or(0) as u8).collect();
            let s = State { counts: Counts(counts), steps_left: g["steps_left"].as_u64().unwrap_or(0) as u32 };
            let action = study.kinds.action_name(table.policy(&s).expect("live state").human).to_string();
            let turn = g["turn"].as_u64().unwrap_or(0);
            let a = self.call("POST turn", reqwest::Method::POST, &format!("{prefix}/game/turns"), Some(json!({"turn": turn, "action": action, "decision_ms": 500}))).await?;
            self.acknowledged.push((round, turn, action));
            if a["done"] == true {
                return Ok(());
            }
            g = json!({"counts": a["counts"], "steps_left": a["steps_left"], "turn": turn + 1});
        }
    }

    /// The whole study. Each round's game starts behind `barrier` for every bot at once, and
    /// its start and end are kept, so that turn throughput can be measured over games alone.
    async fn whole_study(&mut self, study: &Study, barrier: &tokio::sync::Barrier, rounds: usize) -> anyhow::Result<()> {
        let result = self.study_steps(study, barrier).await;
        // A failed bot still passes the remaining barriers so that the others go on.
        for _ in self.windows.len()..rounds {
            barrier.wait().await;
        }
        result
    }

    async fn study_steps(&mut self, study: &Study, barrier: &tokio::sync::Barrier) -> anyhow::Result<()> {
        use reqwest::Method;
        self.call("GET me", Method::GET, "/api/v1/me", None).await?;
        self.call("start game", Method::POST, "/api/v1/practice/game", None).await?;
        self.play(study, -1, "/api/v1/practice", "practice").await?;
        let me = self.call("GET me", Method::GET, "/api/v1/me", None).await?;
        let rounds: Vec<String> = me["rounds"].as_array().into_iter().flatten().filter_map(|r| r["configuration"].as_str().map(String::from)).collect();
        for (i, cfg) in rounds.iter().enumerate() {
            let p = format!("/api/v1/rounds/{i}");
            let t = self.call("GET teaching", Method::GET, &format!("{p}/teaching"), None).await?;
            let n = t["demonstrations"].as_array().map_or(0, |d| d.len());
            for j in 0..n {
                self.call("POST viewed", Method::POST, &format!("{p}/teaching/viewed"), Some(json!({"demonstration": j}))).await?;
            }
            self.call("start game", Method::POST, &format!("{p}/game"), None).await?;
            barrier.wait().await;
            let start = Instant::now();
            let before = self.acknowledged.len();
            self.play(study, i as i64, &p, cfg).await?;
            self.windows.push((start, Instant::now(), self.acknowledged.len() - before));
            self.call("GET strategy", Method::GET, &format!("{p}/strategy"), None).await?;
            self.call("POST strategy", Method::POST, &format!("{p}/strategy"), Some(json!({"choice": cfg}))).await?;
        }
        self.call("GET survey", Method::GET, "/api/v1/survey", None).await?;
        let answers: serde_json::Map<String, Value> = study.survey.items.iter().map(|i| (i.id.clone(), json!(4))).collect();
        self.call("POST survey", Method::POST, "/api/v1/survey", Some(json!({"answers": answers}))).await?;
        self.call("POST complete", Method::POST, "/api/v1/complete", None).await?;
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

fn load(list: &str, think_ms: u64, remote: Option<&Remote>) -> anyhow::Result<()> {
    let counts: Vec<usize> = list.split(',').map(|s| s.trim().parse()).collect::<Result<_, _>>()?;
    let dir = std::env::temp_dir().join(format!("coteach-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let server_rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    let client_rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    match remote {
        None => println!("load: simulated participants over loopback, whole studies, server in-process (2 worker threads), think time {think_ms} ms"),
        Some(r) => {
            println!("load: simulated participants over loopback, whole studies, against the running server {} (study {}), think time {think_ms} ms", r.url, r.study.display())
        }
    }
    println!("turns/s (games): turns of the round games over the time all N bots spent in them;");
    println!("turns/s (study): every turn over the whole run, teaching and questions included.");
    println!("requests/s, p50, p99, max: every request after the enrolment (the enrolments have a row of their own below).");
    println!(
        "{:>5} {:>7} {:>8} {:>15} {:>15} {:>10} {:>7} {:>7} {:>7} {:>6} {:>5}",
        "N", "turns", "wall_s", "turns/s(games)", "turns/s(study)", "requests/s", "p50_ms", "p99_ms", "max_ms", "errors", "lost"
    );
    let mut detail = Vec::new();
    let mut server_cpu_lines: Vec<String> = Vec::new();
    for &n in &counts {
        let db = dir.join(format!("load-{n}.db"));
        let (state, base, study) = match remote {
            Some(r) => (None, r.url.clone(), Study::from_path(&r.study)?),
            None => {
                let config = Config { seed: Some(1), ..Config::local(PathBuf::from("study.toml"), db.clone(), dir.join("teaching.json"), "bench-admin-token-0123456789".into()) };
                server_rt.block_on(async {
                    let application = Application::build(config).await?;
                    let (state, addr) = (application.state(), application.address());
                    let study = state.study.clone();
                    tokio::spawn(application.run_until_stopped(std::future::pending()));
                    anyhow::Ok((Some(state), format!("http://{addr}"), study))
                })?
            }
        };
        let cpu_before = remote.and_then(|r| r.server_pid).and_then(process_cpu);
        let (wall, lat, acknowledged, errors, game_rate, mut enrolments) = client_rt.block_on(async {
            let http = reqwest::Client::builder().pool_max_idle_per_host(512).build()?;
            let t = Instant::now();
            let rounds = study.configurations.len();
            let barrier = Arc::new(tokio::sync::Barrier::new(n));
            let mut tasks = Vec::new();
            for i in 0..n {
                let barrier = barrier.clone();
                let http = http.clone();
                let base = base.clone();
                let study = study.clone();
                tasks.push(tokio::spawn(async move {
                    let asked = Instant::now();
                    let r = http.post(format!("{base}/api/v1/participants")).json(&json!({"consent": true, "simulated": true})).send().await;
                    let v: Value = match r {
                        Ok(r) => r.json().await.unwrap_or(Value::Null),
                        Err(_) => Value::Null,
                    };
                    let enrolment_ms = asked.elapsed().as_secs_f64() * 1e3;
                    let mut bot = Bot {
                        http,
                        base,
                        token: v["token"].as_str().unwrap_or("").to_string(),
                        lat: Latencies::default(),
                        acknowledged: Vec::new(),
                        windows: Vec::new(),
                        errors: 0,
                        think_ms,
                        rng: {
                            use rand_chacha::rand_core::SeedableRng;
                            rand_chacha::ChaCha8Rng::seed_from_u64(i as u64)
                        },
                    };
                    if bot.token.is_empty() {
                        bot.errors += 1;
                        for _ in 0..rounds {
                            barrier.wait().await;
                        }
                    } else if bot.whole_study(&study, &barrier, rounds).await.is_err() && bot.errors == 0 {
                        bot.errors += 1;
                    }
                    (v["participant_id"].as_str().unwrap_or("").to_string(), bot, enrolment_ms)
                }));
            }
            let mut lat = Latencies::default();
            let mut acknowledged = Vec::new();
            let mut errors = 0;
            let mut windows: Vec<Vec<(Instant, Instant, usize)>> = vec![Vec::new(); rounds];
            let mut enrolments = Vec::new();
            for task in tasks {
                let (code, bot, enrolment_ms) = task.await?;
                enrolments.push(enrolment_ms);
                errors += bot.errors;
                lat.merge(bot.lat);
                for (r, w) in bot.windows.iter().enumerate() {
                    windows[r].push(*w);
                }
                acknowledged.push((code, bot.acknowledged));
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
            anyhow::Ok((t.elapsed().as_secs_f64(), lat, acknowledged, errors, game_turns as f64 / game_secs, enrolments))
        })?;
        let server_cpu = match (cpu_before, remote.and_then(|r| r.server_pid).and_then(process_cpu)) {
            (Some(a), Some(b)) => Some(b.saturating_sub(a)),
            _ => None,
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
        for (code, acks) in &acknowledged {
            for (round, turn, action) in acks {
                n_turns += 1;
                if stored.as_ref().is_some_and(|s| !s.contains(&(code.clone(), *round, *turn, action.clone()))) {
                    lost += 1;
                }
            }
        }
        if let Some(cpu) = server_cpu {
            server_cpu_lines.push(format!("{n:>5} {:>8.2} {:>13.3}", cpu.as_secs_f64(), cpu.as_secs_f64() * 1000.0 / n_turns.max(1) as f64));
        }
        let mut all: Vec<f64> = lat.0.values().flatten().cloned().collect();
        all.sort_by(f64::total_cmp);
        let mut turn_lat = lat.0.get("POST turn").cloned().unwrap_or_default();
        turn_lat.sort_by(f64::total_cmp);
        println!(
            "{:>5} {:>7} {:>8.2} {:>15.0} {:>15.0} {:>10.0} {:>7.2} {:>7.2} {:>7.2} {:>6} {:>5}",
            n,
            n_turns,
            wall,
            game_rate,
            n_turns as f64 / wall,
            all.len() as f64 / wall,
            percentile(&all, 0.5),
            percentile(&all, 0.99),
            all.last().cloned().unwrap_or(f64::NAN),
            errors,
            if stored.is_some() { lost.to_string() } else { "n/a".into() }
        );
        for (endpoint, v) in &lat.0 {
            let mut v = v.clone();
            v.sort_by(f64::total_cmp);
            detail.push(format!("{n:>5} {endpoint:<14} {:>7} {:>7.2} {:>7.2} {:>7.2}", v.len(), percentile(&v, 0.5), percentile(&v, 0.99), v.last().cloned().unwrap_or(f64::NAN)));
        }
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
    if !server_cpu_lines.is_empty() {
        println!("\nserver CPU (user + system, from /proc):\n{:>5} {:>8} {:>13}", "N", "cpu_s", "cpu_ms/turn");
        for l in &server_cpu_lines {
            println!("{l}");
        }
    }
    println!("\nper endpoint:\n{:>5} {:<14} {:>7} {:>7} {:>7} {:>7}", "N", "endpoint", "count", "p50_ms", "p99_ms", "max_ms");
    for d in detail {
        println!("{d}");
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

/// `bench admin`: enrols and simulates `n` whole participants, then measures 16 paced
/// participants' `GET /api/v1/me` alone and while `dashboards` loops reload `/admin`.
/// The server (its runtime, database threads and figure thread) runs on CPU 0, the
/// clients on CPU 1 when there are two.
fn admin(n: usize, dashboards: usize, seconds: u64) -> anyhow::Result<()> {
    // SAFETY: no other thread runs yet; the simulated enrolments all come from loopback.
    unsafe { std::env::set_var("COTEACH_CREATE_PER_MINUTE", "100000000") };
    let two_cpus = std::thread::available_parallelism().map(|p| p.get() >= 2).unwrap_or(false);
    if two_cpus {
        pin_to_cpu(0);
    }
    let dir = std::env::temp_dir().join(format!("coteach-bench-admin-{}", std::process::id()));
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
    let config = Config { seed: Some(1), ..Config::local(PathBuf::from("study.toml"), dir.join("admin.db"), dir.join("teaching.json"), token.into()) };
    let (addr, study) = server_rt.block_on(async {
        let application = Application::build(config).await?;
        let addr = application.address();
        let study = application.state().study.clone();
        tokio::spawn(application.run_until_stopped(std::future::pending()));
        anyhow::Ok((addr, study))
    })?;
    let base = format!("http://{addr}");
    println!("bench admin: {n} simulated participants, {dashboards} dashboard loops, {seconds} s per phase; server on CPU 0, clients on CPU 1: {two_cpus}");
    client_rt.block_on(async move {
        let t = Instant::now();
        let sim = crate::simulate::SimConfig { participants: n, concurrency: 32, ..Default::default() };
        crate::simulate::driver::run(&base, &study, &sim, |_| {}).await?;
        println!("simulated {n} participants in {:.0} s", t.elapsed().as_secs_f64());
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
        println!("first dashboard view (figures computed): {:.0} ms", t.elapsed().as_secs_f64() * 1000.0);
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
    std::fs::remove_dir_all(&dir).ok();
    Ok(())
}
