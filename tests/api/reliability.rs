//! Faults: the server killed with SIGKILL under load, a database that is locked, full,
//! missing or unwritable, a broken study file, a stale teaching bundle, a backup taken
//! while the server writes.

use crate::common::*;
use crate::restart::{ServerProcess, start_server, start_server_with};
use rand::{Rng, SeedableRng};
use reqwest::StatusCode;
use serde_json::{Value, json};
use sqlx::sqlite::{SqliteConnectOptions, SqlitePool};
use std::collections::BTreeMap;
use std::process::Command;
use std::sync::{Arc, RwLock};
use std::time::{Duration, Instant};

/// An acknowledged turn: what the client was told.
#[derive(Clone, Debug)]
struct Ack {
    code: String,
    round: i64,
    turn: u64,
    answer: Value,
}

/// A bot that survives a server that comes and goes: every step is derived from `/me`, every
/// request is retried after a connection failure, and a 409 means "look again".
struct CrashBot {
    base: Arc<RwLock<String>>,
    http: reqwest::Client,
    token: String,
    code: String,
    rng: rand_chacha::ChaCha8Rng,
    acks: Vec<Ack>,
    /// The shipped study's comprehension check, answered right.
    check: Option<coteach::study::plan::Comprehension>,
}

impl CrashBot {
    async fn send(&self, call: Call<'_>) -> (StatusCode, Value) {
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let base = self.base.read().unwrap().clone();
            let rb = api::client::Client::new(self.http.clone(), &base).with_token(&self.token).request(call).timeout(Duration::from_secs(5));
            if let Ok(r) = rb.send().await {
                let st = r.status();
                if let Ok(text) = r.text().await {
                    return (st, if text.is_empty() { Value::Null } else { serde_json::from_str(&text).unwrap_or(Value::Null) });
                }
            }
            assert!(Instant::now() < deadline, "the server did not come back");
            tokio::time::sleep(Duration::from_millis(30)).await;
        }
    }

    async fn play_game(&mut self, game: Game, round: i64) {
        let (_, mut g) = self.send(Call::StartGame(game)).await;
        if !g["turn"].is_u64() {
            let (_, got) = self.send(Call::Game(game)).await;
            g = got;
        }
        while g["done"] == false {
            let legal: Vec<String> =
                std::iter::once("none".to_string()).chain(g["counts"].as_object().unwrap().iter().filter(|(_, c)| c.as_u64().unwrap() > 0).map(|(k, _)| k.clone())).collect();
            let action = legal[self.rng.random_range(0..legal.len())].clone();
            let turn = g["turn"].as_u64().unwrap();
            let (st, a) = self.send(Call::Turn(game, &a_turn(turn, action))).await;
            if st == StatusCode::OK {
                self.acks.push(Ack { code: self.code.clone(), round, turn, answer: a.clone() });
            }
            // Whatever happened (a lost answer, a restart), the game state says where we are.
            let (st, now) = self.send(Call::Game(game)).await;
            assert_eq!(st, StatusCode::OK, "{now}");
            g = now;
        }
    }

    async fn run(mut self) -> Vec<Ack> {
        loop {
            let (st, me) = self.send(Call::Me).await;
            assert_eq!(st, StatusCode::OK, "{me}");
            let round = me["round"].as_i64().unwrap_or(0);
            let (i, game) = (round as usize, Game::Round(round as usize));
            match me["stage"].as_str().unwrap() {
                // Starting the practice at the instructions moves on to it.
                "instructions" | "practice" => self.play_game(Game::Practice, -1).await,
                "teaching" => {
                    let (_, t) = self.send(Call::Teaching(i)).await;
                    for (j, d) in t["demonstrations"].as_array().into_iter().flatten().enumerate() {
                        let (start, end) = api::client::whole_play(j as i64, d["steps"].as_array().map_or(0, |s| s.len()));
                        self.send(Call::Play(i, &start)).await;
                        self.send(Call::Play(i, &end)).await;
                        self.send(Call::Viewed(i, &viewing(j as i64))).await;
                    }
                    self.play_game(game, round).await;
                }
                "game" => self.play_game(game, round).await,
                "strategy" => {
                    let (_, o) = self.send(Call::Strategy(i)).await;
                    if let Some(id) = o["options"][0]["id"].as_str() {
                        self.send(Call::ChooseStrategy(i, &choosing(id))).await;
                    }
                }
                "survey" => {
                    let (_, s) = self.send(Call::Survey).await;
                    let answers: serde_json::Map<String, Value> = s["items"].as_array().into_iter().flatten().map(|i| (i["id"].as_str().unwrap().to_string(), json!(4))).collect();
                    self.send(Call::AnswerSurvey(&answering(answers))).await;
                }
                "completion" => {
                    self.send(Call::Complete).await;
                }
                "comprehension" => {
                    let (_, q) = self.send(Call::Comprehension).await;
                    if let (Ok(q), Some(plan)) = (serde_json::from_value::<api::ComprehensionCheck>(q), &self.check) {
                        self.send(Call::AnswerComprehension(&api::client::right_answers(&q, plan))).await;
                    }
                }
                "done" => return self.acks,
                other => panic!("unknown stage {other}"),
            }
        }
    }
}

fn kill9(server: &mut ServerProcess) {
    // SIGKILL: no shutdown hook runs, nothing is flushed but what each commit wrote.
    server.child.kill().unwrap();
    server.child.wait().unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kill_9_under_load_loses_no_acknowledged_turn() {
    let dir = tempfile::tempdir().unwrap();
    // 64 bots enrol from one address at once: more than one lab's minute (the default limit).
    let bots_allowed = [("COTEACH_CREATE_PER_MINUTE", "1000")];
    let mut server = start_server_with(dir.path(), &[], &bots_allowed);
    let base = Arc::new(RwLock::new(server.base.clone()));
    let http = reqwest::Client::new();
    let mut bots = Vec::new();
    for i in 0..64u64 {
        let (st, v) = Client::new(server.base.clone(), None, http.clone()).call(Call::Enrol(&api::Enrolment { simulated: true, ..consenting() })).await;
        assert_eq!(st, StatusCode::CREATED);
        bots.push(CrashBot {
            base: base.clone(),
            http: http.clone(),
            token: v["token"].as_str().unwrap().into(),
            code: v["participant_id"].as_str().unwrap().into(),
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(i),
            acks: vec![],
            check: coteach::study::Study::from_path(&repo_file("study.toml")).unwrap().comprehension,
        });
    }
    let tasks: Vec<_> = bots.into_iter().map(|b| tokio::spawn(b.run())).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(99);
    let mut kills = 0;
    while kills < 6 {
        tokio::time::sleep(Duration::from_millis(rng.random_range(80..400))).await;
        kill9(&mut server);
        kills += 1;
        server = tokio::task::spawn_blocking({
            let d = dir.path().to_path_buf();
            move || start_server_with(&d, &[], &bots_allowed)
        })
        .await
        .unwrap();
        *base.write().unwrap() = server.base.clone();
    }
    let mut acks = Vec::new();
    for t in tasks {
        acks.extend(tokio::time::timeout(Duration::from_secs(120), t).await.expect("bots finish").unwrap());
    }
    kill9(&mut server);
    assert!(acks.len() > 64 * 10, "only {} acknowledged turns", acks.len());

    let db = SqlitePool::connect_with(SqliteConnectOptions::new().filename(dir.path().join("study.db"))).await.unwrap();
    let check: String = sqlx::query_scalar("PRAGMA integrity_check").fetch_one(&db).await.unwrap();
    assert_eq!(check, "ok");
    let stored: Vec<(String, i64, i64, String)> =
        sqlx::query_as("SELECT p.code, g.round, t.turn, t.answer FROM turns t JOIN games g ON g.id = t.game_id JOIN participants p ON p.id = g.participant_id")
            .fetch_all(&db)
            .await
            .unwrap();
    let mut by_key: BTreeMap<(String, i64, i64), Vec<Value>> = BTreeMap::new();
    for (code, round, turn, answer) in stored {
        by_key.entry((code, round, turn)).or_default().push(serde_json::from_str(&answer).unwrap());
    }
    for a in &acks {
        let rows = by_key.get(&(a.code.clone(), a.round, a.turn as i64)).unwrap_or_else(|| panic!("acknowledged turn missing: {a:?}"));
        assert_eq!(rows.len(), 1, "stored exactly once: {a:?}");
        assert_eq!(rows[0], a.answer, "stored as acknowledged");
    }
    let done: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM participants WHERE stage = 'done' AND completed_at IS NOT NULL").fetch_one(&db).await.unwrap();
    assert_eq!(done, 64, "every participant continued to completion");
    // Each game's turn counter agrees with its stored turns.
    let off: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM games g WHERE g.turn != (SELECT COUNT(*) FROM turns t WHERE t.game_id = g.id)").fetch_one(&db).await.unwrap();
    assert_eq!(off, 0);
    eprintln!("crash test: {kills} kills, {} acknowledged turns, all stored once", acks.len());
}

fn serve_expecting_failure(envs: &[(&str, String)]) -> String {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_coteach"));
    cmd.arg("serve").env("COTEACH_BIND", "127.0.0.1:0").env("COTEACH_ADMIN_TOKEN", ADMIN_TOKEN);
    for (k, v) in envs {
        cmd.env(k, v);
    }
    let out = cmd.output().unwrap();
    assert!(!out.status.success(), "serve should refuse to start");
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!err.contains("panicked"), "{err}");
    err
}

#[test]
fn start_up_refusals_are_clear() {
    let dir = tempfile::tempdir().unwrap();
    let study = repo_file("study.toml").display().to_string();
    let bundle = dir.path().join("teaching.json").display().to_string();
    // The database's directory does not exist.
    let err =
        serve_expecting_failure(&[("COTEACH_STUDY", study.clone()), ("COTEACH_BUNDLE", bundle.clone()), ("COTEACH_DB", dir.path().join("no/such/dir/x.db").display().to_string())]);
    assert!(err.contains("does not exist"), "{err}");
    // A read-only place (procfs refuses new files even to root).
    let err = serve_expecting_failure(&[("COTEACH_STUDY", study.clone()), ("COTEACH_BUNDLE", bundle.clone()), ("COTEACH_DB", "/proc/coteach-test.db".into())]);
    assert!(err.contains("cannot open the database"), "{err}");
    // The database path is a directory.
    let err = serve_expecting_failure(&[("COTEACH_STUDY", study.clone()), ("COTEACH_BUNDLE", bundle.clone()), ("COTEACH_DB", dir.path().display().to_string())]);
    assert!(err.contains("cannot open the database"), "{err}");
    // A broken study file: refused with its line and field.
    let broken = dir.path().join("broken.toml");
    let text = std::fs::read_to_string(repo_file("study.toml")).unwrap().replacen("weights = [3, 1, 1, 3, -1]", "weights = [3, 1, 1]", 1);
    std::fs::write(&broken, &text).unwrap();
    let line = text[..text.find("weights = [3, 1, 1]").unwrap()].matches('\n').count() + 1;
    let err = serve_expecting_failure(&[
        ("COTEACH_STUDY", broken.display().to_string()),
        ("COTEACH_BUNDLE", bundle.clone()),
        ("COTEACH_DB", dir.path().join("a.db").display().to_string()),
    ]);
    assert!(err.contains(&format!("line {line}, field `configurations[0].weights`")), "{err}");
    // A study file that is not there.
    let err = serve_expecting_failure(&[
        ("COTEACH_STUDY", dir.path().join("none.toml").display().to_string()),
        ("COTEACH_BUNDLE", bundle),
        ("COTEACH_DB", dir.path().join("a.db").display().to_string()),
    ]);
    assert!(err.contains("cannot read"), "{err}");
}

#[tokio::test]
async fn a_stale_teaching_bundle_is_recomputed() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("teaching.json");
    std::fs::write(&path, r#"{"study_hash": "0000", "configurations": []}"#).unwrap();
    let mut server = start_server(dir.path());
    let text = std::fs::read_to_string(&path).unwrap();
    let study = coteach::study::Study::from_path(&repo_file("study.toml")).unwrap();
    let b: coteach::study::bundle::Bundle = serde_json::from_str(&text).unwrap();
    assert_eq!(b.study_hash, study.hash);
    assert_eq!(b.configurations.len(), 4);
    let (st, _) = Client::new(server.base.clone(), None, reqwest::Client::new()).call(Call::Health).await;
    assert_eq!(st, StatusCode::OK);
    server.child.kill().unwrap();
    server.child.wait().unwrap();
}

#[tokio::test]
async fn a_locked_database_answers_503_and_recovers() {
    let dir = tempfile::tempdir().unwrap();
    let mut server = start_server_with(dir.path(), &[], &[("COTEACH_BUSY_TIMEOUT_MS", "300")]);
    let anon = Client::new(server.base.clone(), None, reqwest::Client::new());
    let (st, _) = anon.call(Call::Enrol(&consenting())).await;
    assert_eq!(st, StatusCode::CREATED);
    // Another process takes the write lock and holds it.
    let mut locker = hold_lock(&dir.path().join("study.db"), 3);
    let (st, e) = anon.call(Call::Enrol(&consenting())).await;
    assert_eq!(st, StatusCode::SERVICE_UNAVAILABLE, "{e}");
    assert_eq!(e["error"]["code"], "unavailable");
    let again = anon.api.request(Call::Enrol(&consenting())).send().await.unwrap();
    assert_eq!(again.status(), StatusCode::SERVICE_UNAVAILABLE);
    assert!(again.headers().contains_key(reqwest::header::RETRY_AFTER), "a temporary refusal says when to try again");
    // Health is honest: reads work, writes do not.
    let (st, h) = anon.call(Call::Health).await;
    assert_eq!(
        (st, h["status"].as_str(), h["reads"].as_str(), h["writes"].as_str()),
        (StatusCode::SERVICE_UNAVAILABLE, Some("unavailable"), Some("ok"), Some("unavailable")),
        "{h}"
    );
    locker.kill().unwrap();
    locker.wait().unwrap();
    let (st, _) = anon.call(Call::Enrol(&consenting())).await;
    assert_eq!(st, StatusCode::CREATED, "works again once the lock is gone");
    // The probe runs at most once a second: ask until its next run sees the lock gone.
    let mut healthy = false;
    for _ in 0..30 {
        let (st, h) = anon.call(Call::Health).await;
        if st == StatusCode::OK {
            assert_eq!((h["status"].as_str(), h["writes"].as_str()), (Some("ok"), Some("ok")), "{h}");
            healthy = true;
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    }
    assert!(healthy, "health recovers with the database");
    let db = SqlitePool::connect_with(SqliteConnectOptions::new().filename(dir.path().join("study.db")).read_only(true)).await.unwrap();
    let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM participants").fetch_one(&db).await.unwrap();
    assert_eq!(n, 2, "the refused arrival left nothing behind");
    server.child.kill().unwrap();
    server.child.wait().unwrap();
}

#[tokio::test]
async fn a_full_database_answers_503_and_keeps_what_it_had() {
    let dir = tempfile::tempdir().unwrap();
    // The migrations and the shipped study's version (with its kept study file and bundle)
    // need about 68 pages; 78 leaves room for a few participants only.
    let mut server = start_server_with(dir.path(), &[], &[("COTEACH_MAX_PAGES", "78")]);
    let anon = Client::new(server.base.clone(), None, reqwest::Client::new());
    let mut created = 0;
    let mut refused = None;
    for _ in 0..2000 {
        let (st, e) = anon.call(Call::Enrol(&consenting())).await;
        match st {
            StatusCode::CREATED => created += 1,
            _ => {
                refused = Some((st, e));
                break;
            }
        }
    }
    let (st, e) = refused.expect("the database filled up");
    assert_eq!(st, StatusCode::SERVICE_UNAVAILABLE, "{e}");
    assert_eq!(e["error"]["code"], "unavailable");
    assert!(created > 0);
    let (st, h) = anon.call(Call::Health).await;
    assert_eq!((st, h["writes"].as_str()), (StatusCode::SERVICE_UNAVAILABLE, Some("full")), "{h}");
    let db = SqlitePool::connect_with(SqliteConnectOptions::new().filename(dir.path().join("study.db")).read_only(true)).await.unwrap();
    let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM participants").fetch_one(&db).await.unwrap();
    assert_eq!(n, created, "every acknowledged participant is there, nothing half-written");
    let check: String = sqlx::query_scalar("PRAGMA integrity_check").fetch_one(&db).await.unwrap();
    assert_eq!(check, "ok");
    server.child.kill().unwrap();
    server.child.wait().unwrap();
}

#[tokio::test]
async fn a_backup_taken_while_the_server_writes_is_consistent() {
    let app = spawn_app().await;
    let (c, _) = app.enrol().await;
    let writer = {
        let c = c.clone();
        let study = app.study.clone();
        tokio::spawn(async move { run_participant(&c, &study, Play::Optimal).await })
    };
    let copy = app.dir.path().join("copy.db");
    let out = tokio::task::spawn_blocking({
        let db = app.db_path();
        let copy = copy.clone();
        move || Command::new(env!("CARGO_BIN_EXE_coteach")).args(["backup", "--db"]).arg(db).arg("--to").arg(copy).output().unwrap()
    })
    .await
    .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("integrity_check: ok"));
    writer.await.unwrap();
    let db = SqlitePool::connect_with(SqliteConnectOptions::new().filename(&copy).read_only(true)).await.unwrap();
    let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM participants").fetch_one(&db).await.unwrap();
    assert_eq!(n, 1);
    // Games in the copy are consistent with their turns, wherever the copy caught them.
    let off: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM games g WHERE g.turn != (SELECT COUNT(*) FROM turns t WHERE t.game_id = g.id)").fetch_one(&db).await.unwrap();
    assert_eq!(off, 0);
    // A second backup onto the same file is refused rather than overwriting it.
    let out = Command::new(env!("CARGO_BIN_EXE_coteach")).args(["backup", "--db"]).arg(app.db_path()).arg("--to").arg(&copy).output().unwrap();
    assert!(!out.status.success());
}
