//! `coteach simulate`: bots through the real API (issue 7).

use crate::common::*;
use coteach::simulate::driver::{self, RunReport};
use coteach::simulate::{BotKind, SimConfig};
use reqwest::StatusCode;
use serde_json::{Value, json};
use sqlx::SqlitePool;
use sqlx::sqlite::SqliteConnectOptions;

/// A server as `spawn_app` starts it, but with a seeded study generator (condition ties and
/// option orders), as `simulate` starts its own.
struct Seeded(TestApp);

async fn seeded_app(seed: u64) -> Seeded {
    Seeded(spawn_app_with(|a| a.seed = Some(seed)).await)
}

impl std::ops::Deref for Seeded {
    type Target = TestApp;
    fn deref(&self) -> &TestApp {
        &self.0
    }
}

impl Seeded {
    async fn simulate(&self, config: &SimConfig) -> RunReport {
        driver::run(&self.base, &self.study, config, |_| {}).await.unwrap()
    }
}

fn config(bot: BotKind, participants: usize, seed: u64) -> SimConfig {
    SimConfig { participants, seed, bot, concurrency: 8, ..SimConfig::default() }
}

/// Everything a participant chose, per participant in creation order.
async fn stored_choices(db: &SqlitePool) -> Vec<String> {
    sqlx::query_scalar::<_, String>(
        "SELECT p.condition || '|' || p.round_order || '|' || p.simulated
            || '|' || ifnull((SELECT group_concat(x, ',') FROM (SELECT g.round || ':' || t.turn || ':' || t.human || ':' || t.decision_ms AS x
                 FROM games g JOIN turns t ON t.game_id = g.id WHERE g.participant_id = p.id ORDER BY g.round, t.turn)), '')
            || '|' || ifnull((SELECT group_concat(x, ',') FROM (SELECT round || ':' || choice AS x FROM strategy_answers WHERE participant_id = p.id ORDER BY round)), '')
            || '|' || ifnull((SELECT group_concat(x, ',') FROM (SELECT item_id || ':' || value AS x FROM survey_answers WHERE participant_id = p.id ORDER BY item_id)), '')
         FROM participants p ORDER BY p.id",
    )
    .fetch_all(db)
    .await
    .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn same_seed_same_data() {
    let mut runs = Vec::new();
    for _ in 0..2 {
        let app = seeded_app(11).await;
        let report = app.simulate(&config(BotKind::Learner, 12, 5)).await;
        assert_eq!(report.outcomes.len(), 12);
        let db = app.db().await;
        let choices = stored_choices(&db).await;
        assert_eq!(choices.len(), 12);
        // Every demonstration shown was reported watched; the score sheet was fetched.
        let views: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM demonstration_views").fetch_one(&db).await.unwrap();
        let shown: usize = report.outcomes.iter().flat_map(|o| &o.rounds).map(|r| if r.teaching == "score_sheet" { 1 } else { r.demonstrations }).sum();
        assert_eq!(views as usize, shown);
        let simulated: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM participants WHERE simulated = 1 AND completed_at IS NOT NULL").fetch_one(&db).await.unwrap();
        assert_eq!(simulated, 12);
        runs.push(choices);
        db.close().await;
    }
    assert_eq!(runs[0], runs[1], "the same seeds gave different data");
    // And another bot seed changes the choices (on an equally seeded server).
    let app = seeded_app(11).await;
    app.simulate(&config(BotKind::Learner, 12, 6)).await;
    let other = stored_choices(&app.db().await).await;
    assert_ne!(other, runs[0]);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn optimal_bot_scores_ratio_one() {
    let app = seeded_app(3).await;
    let report = app.simulate(&config(BotKind::Optimal, 8, 1)).await;
    assert!(report.outcomes.iter().all(|o| o.accuracy() == 1.0 && o.mean_ratio() == 1.0));
    let db = app.db().await;
    let games: Vec<(i64, bool, Option<f64>, f64, f64)> = sqlx::query_as("SELECT round, done, performance_ratio, score, optimal_score FROM games").fetch_all(&db).await.unwrap();
    assert_eq!(games.len(), 8 * 5, "a practice and four rounds each");
    for (round, done, ratio, score, optimal) in games {
        assert!(done);
        assert_eq!(ratio, Some(1.0), "round {round}: {score} of {optimal}");
    }
    let wrong: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM strategy_answers WHERE correct = 0").fetch_one(&db).await.unwrap();
    assert_eq!(wrong, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn random_bot_data_pass_the_summary_and_exports() {
    let app = seeded_app(8).await;
    let report = app.simulate(&config(BotKind::Random, 12, 2)).await;
    assert_eq!(report.outcomes.len(), 12);
    let admin = Client::new(app.base.clone(), Some(ADMIN_TOKEN.into()), reqwest::Client::new());
    let (st, s) = admin.get("/api/v1/admin/summary?simulated=include").await;
    assert_eq!(st, StatusCode::OK, "{s}");
    assert_eq!(s["participants"], 12);
    for c in s["conditions"].as_array().unwrap() {
        assert_eq!(c["total"], 3, "{c}");
        assert_eq!(c["completed"], 3, "{c}");
        assert_eq!(c["simulated"], 3, "{c}");
        assert_eq!(c["performance_ratio"]["n"], 3, "{c}");
        assert_eq!(c["strategy_accuracy"]["n"], 3, "{c}");
        let m = c["performance_ratio"]["mean"].as_f64().unwrap();
        assert!(m.is_finite() && m <= 1.0 + 1e-12, "{c}");
    }
    // The summary's figures are those of the bots' own records.
    let mine: f64 = report.outcomes.iter().map(|o| o.mean_ratio()).sum::<f64>() / 12.0;
    let theirs: f64 = s["conditions"].as_array().unwrap().iter().map(|c| c["performance_ratio"]["mean"].as_f64().unwrap()).sum::<f64>() / 4.0;
    assert!((mine - theirs).abs() < 1e-9, "{mine} vs {theirs}");
    // The CSV exports (bots are left out unless asked for) parse as rectangular tables with rows.
    for name in ["participants", "rounds", "turns", "survey"] {
        let r = reqwest::Client::new().get(format!("{}/admin/export/{name}.csv?simulated=include", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap();
        assert_eq!(r.status(), StatusCode::OK, "{name}.csv");
        let text = r.text().await.unwrap();
        let mut rd = csv::Reader::from_reader(text.as_bytes());
        let width = rd.headers().unwrap().len();
        let rows: Vec<csv::StringRecord> = rd.records().map(|r| r.unwrap()).collect();
        assert!(!rows.is_empty(), "{name}.csv has no rows");
        assert!(rows.iter().all(|r| r.len() == width), "{name}.csv is ragged");
    }
}

/// The command itself, with its in-process server on a temporary database.
#[test]
fn the_command_runs_in_process_and_keeps_the_database() {
    let dir = tempfile::tempdir().unwrap();
    let keep = dir.path().join("kept.db");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_coteach"))
        .args(["simulate", "--participants", "6", "--seed", "3", "--bot", "learner", "--rationality", "10", "--irl-beta", "10"])
        .args(["--mcmc-samples", "1000", "--burn-in", "300", "--concurrency", "4"])
        .arg("--study")
        .arg(repo_file("study.toml"))
        .arg("--bundle")
        .arg(dir.path().join("no-bundle.json"))
        .arg("--keep-db")
        .arg(&keep)
        .arg("--out")
        .arg(dir.path().join("out.jsonl"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let lines = std::fs::read_to_string(dir.path().join("out.jsonl")).unwrap();
    assert_eq!(lines.lines().count(), 6);
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let db = SqlitePool::connect_with(SqliteConnectOptions::new().filename(&keep).read_only(true)).await.unwrap();
        let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM participants WHERE simulated = 1 AND stage = 'done'").fetch_one(&db).await.unwrap();
        assert_eq!(n, 6);
    });
    assert!(!dir.path().join("no-bundle.json").exists(), "the bundle path is never written");
}

fn simulate_args(extra: &[&str]) -> coteach::cli::simulate::SimulateArgs {
    use clap::Parser;
    let study = repo_file("study.toml");
    let mut argv = vec!["coteach".to_string(), "simulate".into(), "--study".into(), study.display().to_string(), "--bundle".into(), "/nonexistent/teaching.json".into()];
    argv.extend(extra.iter().map(|s| s.to_string()));
    match coteach::cli::Cli::try_parse_from(argv).unwrap().command {
        coteach::cli::Command::Simulate(a) => a,
        other => panic!("parsed as {other:?}"),
    }
}

/// The sweep on a small grid, each point's bots through the real HTTP API of a fresh
/// in-process server: twice with the same seed (the same table), and the grid's structure
/// visible in the bots' own records.
#[test]
fn sweep_through_the_api_repeats_and_varies_only_what_its_parameters_touch() {
    use coteach::simulate::report::hypotheses;
    let args = simulate_args(&[
        "--sweep",
        "--participants",
        "8",
        "--seed",
        "4",
        "--mcmc-samples",
        "600",
        "--burn-in",
        "200",
        "--concurrency",
        "4",
        "--sweep-noise",
        "0,0.5",
        "--sweep-memory",
        "all",
        "--sweep-depth",
        "1,exact",
    ]);
    let (table, runs) = coteach::cli::simulate::sweep(&args).unwrap();
    let (again, _) = coteach::cli::simulate::sweep(&args).unwrap();
    assert_eq!(table, again, "the same seed printed another table");
    assert_eq!(runs.len(), 4);
    let study = coteach::study::Study::from_path(&repo_file("study.toml")).unwrap();
    for (b, run) in &runs {
        assert_eq!(run.outcomes.len(), 8, "{b:?}");
        for c in ["easy", "medium", "hard", "explicit"] {
            assert_eq!(run.outcomes.iter().filter(|o| o.condition == c).count(), 2, "{b:?} {c}");
        }
        assert!(run.outcomes.iter().all(|o| o.rounds.len() == 4 && !o.completion_code.is_empty()));
    }
    // Grid order: noise outer, depth inner.
    assert_eq!((runs[0].0.complexity_noise, runs[0].0.plan_depth, runs[1].0.plan_depth, runs[2].0.complexity_noise), (0.0, Some(1), None, 0.5));
    let played = |run: &RunReport, explicit: bool| -> Vec<(String, Vec<Vec<String>>, Vec<String>)> {
        run.outcomes
            .iter()
            .filter(|o| (o.condition == "explicit") == explicit)
            .map(|o| (o.condition.clone(), o.rounds.iter().map(|r| r.human_actions.clone()).collect(), o.rounds.iter().map(|r| r.choice.clone()).collect()))
            .collect()
    };
    // Complexity noise touches only the demonstration learners: every explicit participant
    // plays and answers alike at noise 0 and 0.5 (the same seeds), the demonstration ones not.
    assert_eq!(played(&runs[0].1, true), played(&runs[2].1, true));
    assert_ne!(played(&runs[0].1, false), played(&runs[2].1, false));
    // Planning depth touches only the score-sheet learners.
    assert_eq!(played(&runs[0].1, false), played(&runs[1].1, false));
    // The table shows each point's condition means as computed from the bots' records, and
    // one hypothesis line per point.
    for (i, (_, run)) in runs.iter().enumerate() {
        let easy: Vec<f64> = run.outcomes.iter().filter(|o| o.condition == "easy").map(|o| o.mean_ratio()).collect();
        let mean = easy.iter().sum::<f64>() / easy.len() as f64;
        let block = table.split(&format!("[{}] ", i + 1)).nth(1).unwrap();
        let easy_line = block.lines().find(|l| l.trim_start().starts_with("easy")).unwrap();
        assert!(easy_line.contains(&format!("{mean:.3} [")), "point {}: {easy_line} vs {mean:.3}", i + 1);
        let predicted = hypotheses(&study, &run.outcomes);
        assert_eq!(predicted.iter().map(|(id, _)| id.as_str()).collect::<Vec<_>>(), ["H1", "H2", "H3"], "the study file's hypotheses, in its order");
        for (_, h) in &predicted {
            assert!(["+", "-", "?", "n/a"].contains(&h.sign));
        }
        let h1 = &predicted[0].1;
        let demo: Vec<f64> = run.outcomes.iter().filter(|o| o.condition != "explicit").map(|o| o.mean_ratio()).collect();
        let expl: Vec<f64> = run.outcomes.iter().filter(|o| o.condition == "explicit").map(|o| o.mean_ratio()).collect();
        // Two participants a condition: the equally weighted mean of the condition means is the
        // mean of the demonstration participants.
        let diff = demo.iter().sum::<f64>() / demo.len() as f64 - expl.iter().sum::<f64>() / expl.len() as f64;
        assert!((h1.difference.unwrap().0 - diff).abs() < 1e-12, "H1 difference of point {}", i + 1);
    }
    assert_eq!(table.lines().filter(|l| l.contains("noise 0.") && l.contains(" n=")).count(), 4, "{table}");
}

#[test]
fn sweep_refuses_what_it_cannot_do() {
    for extra in [&["--sweep", "--keep-db", "/tmp/x.db"][..], &["--sweep", "--learner", "ideal"], &["--sweep", "--sweep-noise=-1"]] {
        let args = simulate_args(extra);
        assert!(coteach::cli::simulate::sweep(&args).is_err(), "{extra:?}");
    }
    let parsed = {
        use clap::Parser;
        coteach::cli::Cli::try_parse_from(["coteach", "simulate", "--memory", "0"])
    };
    assert!(parsed.is_err(), "memory 0 remembers nothing");
}

/// Everything the bots of a kept database chose, as `stored_choices` lists it, as one digest.
async fn choices_digest(db: &std::path::Path) -> String {
    use sha2::{Digest, Sha256};
    let pool = SqlitePool::connect_with(SqliteConnectOptions::new().filename(db).read_only(true)).await.unwrap();
    let rows = stored_choices(&pool).await;
    pool.close().await;
    hex::encode(Sha256::digest(rows.join("\n").as_bytes()))
}

fn simulate_command(dir: &std::path::Path, extra: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_coteach"))
        .args(["simulate", "--concurrency", "2", "--mcmc-samples", "600", "--burn-in", "200", "--study"])
        .arg(repo_file("study.toml"))
        .arg("--bundle")
        .arg(dir.join("no-bundle.json"))
        .args(extra)
        .output()
        .unwrap()
}

/// The ideal learner draws nothing (issue 29): with the same seed it makes the very choices,
/// turns, decision times, strategy answers and questionnaire answers it made before bots
/// differed. The digest is that of the run of commit 2fcb06d's binary with these arguments.
#[test]
fn the_ideal_learner_makes_the_choices_it_made_before_bots_differed() {
    let dir = tempfile::tempdir().unwrap();
    let keep = dir.path().join("kept.db");
    let out = simulate_command(dir.path(), &["--learner", "ideal", "--participants", "8", "--seed", "3", "--keep-db", keep.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let digest = tokio::runtime::Runtime::new().unwrap().block_on(choices_digest(&keep));
    assert_eq!(digest, "ba0ec98b4093bc9c81bf732a7b1e05862e129d61e5ebb2139fb112c009d043f0");
}

/// Each bot draws its own parameters, stored beside its data and exported in participants.csv
/// (NA for people); the run's bots differ in what they did.
#[test]
fn differing_bots_are_stored_and_exported_with_their_parameters() {
    let dir = tempfile::tempdir().unwrap();
    let keep = dir.path().join("kept.db");
    let out = simulate_command(dir.path(), &["--participants", "8", "--seed", "5", "--keep-db", keep.to_str().unwrap(), "--out", dir.path().join("out.jsonl").to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("rationality: lognormal(median 10, sd of log 0.6)"), "{stdout}");
    let outcomes: Vec<Value> = std::fs::read_to_string(dir.path().join("out.jsonl")).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let rt = tokio::runtime::Runtime::new().unwrap();
    let stored: Vec<(String, f64, Option<i64>, f64)> = rt.block_on(async {
        let db = SqlitePool::connect_with(SqliteConnectOptions::new().filename(&keep).read_only(true)).await.unwrap();
        sqlx::query_as("SELECT p.code, b.rationality, b.memory, b.careless FROM bot_parameters b JOIN participants p ON p.id = b.participant_id ORDER BY p.id")
            .fetch_all(&db)
            .await
            .unwrap()
    });
    assert_eq!(stored.len(), 8);
    for o in &outcomes {
        let row = stored.iter().find(|r| r.0 == o["participant_id"].as_str().unwrap()).unwrap();
        assert_eq!(row.1, o["parameters"]["rationality"].as_f64().unwrap());
        assert_eq!(row.2, o["parameters"]["memory"].as_i64());
    }
    let rationalities: std::collections::BTreeSet<String> = stored.iter().map(|r| r.1.to_string()).collect();
    assert_eq!(rationalities.len(), 8, "every bot its own rationality");
    let export = dir.path().join("export");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_coteach"))
        .args(["export", "--simulated", "include", "--out"])
        .arg(&export)
        .env("COTEACH_DB", &keep)
        .env("COTEACH_STUDY", repo_file("study.toml"))
        .env("COTEACH_BUNDLE", dir.path().join("teaching.json"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut rd = csv::Reader::from_path(export.join("participants.csv")).unwrap();
    let header: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
    let col = |name: &str| header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no {name} in {header:?}"));
    let (code, rationality, careless) = (col("participant"), col("bot_rationality"), col("bot_careless"));
    let rows: Vec<csv::StringRecord> = rd.records().map(|r| r.unwrap()).collect();
    assert_eq!(rows.len(), 8);
    for r in &rows {
        let s = stored.iter().find(|s| s.0 == r[code]).unwrap();
        assert_eq!(r[rationality].parse::<f64>().unwrap(), s.1);
        assert_eq!(r[careless].parse::<f64>().unwrap(), s.3);
    }
    let codebook = std::fs::read_to_string(export.join("codebook.csv")).unwrap();
    for c in ["bot_rationality", "bot_complexity_noise", "bot_memory", "bot_plan_depth", "bot_sheet_errors", "bot_decision_ms", "bot_careless"] {
        assert!(codebook.contains(&format!("participants.csv,{c},")), "{c} in the codebook");
    }
}

/// `--power` on a tiny grid: the same seed gives the same JSON (but for the wall time), in
/// the format `preregister` reads; an empty grid, a 0 in it or no replications stop at once.
#[test]
fn power_from_the_declared_plan_repeats_for_a_seed_and_refuses_bad_grids() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("power.json");
    let args = simulate_args(&[
        "--power",
        "--grid",
        "3,6",
        "--replications",
        "20",
        "--pool",
        "6",
        "--seed",
        "2",
        "--mcmc-samples",
        "400",
        "--burn-in",
        "150",
        "--concurrency",
        "4",
        "--power-out",
        out.to_str().unwrap(),
    ]);
    let (report, table) = coteach::cli::simulate::power(&args).unwrap();
    let first: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let (_, again) = coteach::cli::simulate::power(&args).unwrap();
    let second: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let without_time = |v: &Value| {
        let mut v = v.clone();
        v.as_object_mut().unwrap().remove("seconds");
        v
    };
    assert_eq!(without_time(&first), without_time(&second), "the same seed gave another power estimate");
    assert_eq!(table.lines().skip(2).take(4).collect::<Vec<_>>(), again.lines().skip(2).take(4).collect::<Vec<_>>());
    assert!(first["seconds"].as_f64().unwrap() > 0.0);
    let version = first["study_version"].as_str().unwrap();
    assert!(version.len() == 64 && version.chars().all(|c| c.is_ascii_hexdigit()), "{version}");
    assert_eq!((first["seed"].clone(), first["replications"].clone(), first["grid"].clone()), (json!(2), json!(20), json!([3, 6])));
    assert_eq!((first["alpha"].clone(), first["correction"].clone()), (json!(0.05), json!("holm")));
    for p in ["rationality", "complexity_noise", "memory", "plan_depth", "sheet_errors", "decision_ms", "careless"] {
        assert!(first["bots"][p].is_string(), "bots.{p}");
    }
    let hs = first["hypotheses"].as_array().unwrap();
    assert_eq!(hs.iter().map(|h| h["id"].as_str().unwrap()).collect::<Vec<_>>(), ["H1", "H2", "H3"]);
    for (h, declared) in hs.iter().zip(&report.hypotheses) {
        assert_eq!(h["statement"].as_str().unwrap(), declared.statement);
        assert!(h["test"].as_str().unwrap().contains("one-sided"), "{h}");
        let support = h["support"].as_array().unwrap();
        assert_eq!(support.iter().map(|s| s["n"].as_u64().unwrap()).collect::<Vec<_>>(), [3, 6]);
        for s in support {
            let (share, low, high) = (s["share"].as_f64().unwrap(), s["low"].as_f64().unwrap(), s["high"].as_f64().unwrap());
            assert!((0.0..=1.0).contains(&share) && low <= share && share <= high && high <= 1.0, "{s}");
            assert!((share * 20.0 - (share * 20.0).round()).abs() < 1e-9, "a share of 20 replications: {share}");
        }
        // The n for 80 % is the first grid n whose share reaches it, else null.
        let first_reaching = support.iter().find(|s| s["share"].as_f64().unwrap() >= 0.8).map(|s| s["n"].clone()).unwrap_or(Value::Null);
        assert_eq!(h["n_for_80"], first_reaching, "{h}");
        assert!(h.get("n_for_90").is_some());
    }
    for (extra, says) in [
        (&["--power", "--grid", ""][..], "the power grid is empty"),
        (&["--power", "--grid", "0,10"], "0 participants per condition"),
        (&["--power", "--grid", "10,x"], "whole numbers"),
        (&["--power", "--replications", "0"], "--replications is 0"),
    ] {
        let e = coteach::cli::simulate::power(&simulate_args(extra)).unwrap_err().to_string();
        assert!(e.contains(says), "{extra:?}: {e}");
    }
    // And the command says so and stops.
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_coteach")).args(["simulate", "--power", "--grid", "", "--study"]).arg(repo_file("study.toml")).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("the power grid is empty"), "{}", String::from_utf8_lossy(&o.stderr));
}
