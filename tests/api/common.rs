//! `spawn_app()`: the study server in-process on a free port with a fresh temp database.

pub use coteach::api;
pub use coteach::api::client::{Call, Game};
use coteach::game::{Counts, Solver, State, TIE_TOLERANCE};
use coteach::startup::{Application, Config};
use coteach::study::Study;
use reqwest::StatusCode;
use serde_json::{Value, json};
use sqlx::sqlite::{SqliteConnectOptions, SqlitePool};
use std::path::PathBuf;

pub const ADMIN_TOKEN: &str = "test-admin-token-0123456789";

pub struct TestApp {
    pub base: String,
    pub dir: tempfile::TempDir,
    pub http: reqwest::Client,
    pub study: Study,
    _server: tokio::task::JoinHandle<()>,
}

/// A file of the repository. `study.toml` is the shipped study with `min_step_ms = 0`
/// and without its exclusion rules (written once per test run): the tests post `viewed`
/// without watching and finish in milliseconds, so the too-fast check and the rules are
/// off for them, except where a test turns them on in its own copy.
pub fn repo_file(name: &str) -> PathBuf {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(name);
    if name != "study.toml" {
        return path;
    }
    static COPY: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    COPY.get_or_init(|| {
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains("\nmin_step_ms = 500\n"), "the shipped study sets min_step_ms = 500");
        let text = without_exclusions(&text.replacen("\nmin_step_ms = 500\n", "\nmin_step_ms = 0\n", 1));
        let copy = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("study-min-step-0-{}.toml", std::process::id()));
        std::fs::write(&copy, text).unwrap();
        copy
    })
    .clone()
}

/// A study file's text without its `[[exclusions]]` tables.
pub fn without_exclusions(text: &str) -> String {
    let mut out = String::new();
    let mut skipping = false;
    for line in text.lines() {
        if line.starts_with('[') {
            skipping = line.trim() == "[[exclusions]]";
        }
        if !skipping {
            out.push_str(line);
            out.push('\n');
        }
    }
    assert!(!out.contains("[[exclusions]]"));
    out
}

/// The shipped study file itself, as it is in the repository.
pub fn shipped_study() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("study.toml")
}

/// The shipped study with some lines changed, served by a fresh app.
pub async fn app_with_study(edit: impl Fn(String) -> String) -> (TestApp, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let text = edit(std::fs::read_to_string(shipped_study()).unwrap());
    let path = dir.path().join("study.toml");
    std::fs::write(&path, text).unwrap();
    (spawn_app_with(|a| a.study = path).await, dir)
}

pub fn config(dir: &std::path::Path) -> Config {
    Config::local(repo_file("study.toml"), dir.join("study.db"), dir.join("teaching.json"), ADMIN_TOKEN.into())
}

pub async fn spawn_app() -> TestApp {
    spawn_app_with(|_| {}).await
}

/// `spawn_app` with some settings changed (a seed, Secure cookies, ...).
pub async fn spawn_app_with(edit: impl FnOnce(&mut Config)) -> TestApp {
    let dir = tempfile::tempdir().unwrap();
    let mut config = config(dir.path());
    edit(&mut config);
    let application = Application::build(config).await.unwrap();
    let study = application.state().study.clone();
    let addr = application.address();
    let server = tokio::spawn(async move {
        application.run_until_stopped(std::future::pending()).await.unwrap();
    });
    TestApp { base: format!("http://{addr}"), dir, http: reqwest::Client::new(), study, _server: server }
}

impl TestApp {
    pub fn db_path(&self) -> PathBuf {
        self.dir.path().join("study.db")
    }

    /// A separate read connection to the server's database, to check stored rows.
    pub async fn db(&self) -> SqlitePool {
        SqlitePool::connect_with(SqliteConnectOptions::new().filename(self.db_path()).read_only(true)).await.unwrap()
    }

    pub fn client(&self, token: Option<&str>) -> Client {
        Client::new(self.base.clone(), token.map(str::to_string), self.http.clone())
    }

    pub async fn enrol(&self) -> (Client, Value) {
        let c = self.client(None);
        let (st, v) = c.call(Call::Enrol(&consenting())).await;
        assert_eq!(st, StatusCode::CREATED, "{v}");
        let enrolled: api::Enrolled = wire(&v);
        (self.client(Some(&enrolled.token)), v)
    }
}

/// The answers a recording client keeps: the call, and its JSON answer.
pub type Answers = std::sync::Arc<std::sync::Mutex<Vec<(String, Value)>>>;

/// The server as one participant (or nobody): the participant API's well-formed calls
/// through the crate's typed client (`call`, `api`), and raw requests (`get`, `post`, ...)
/// for the admin side and for what is malformed on purpose.
#[derive(Clone)]
pub struct Client {
    pub base: String,
    pub token: Option<String>,
    pub http: reqwest::Client,
    pub api: api::client::Client,
    /// When set, every answer of `call` is kept here (a test reads what the participant was told).
    pub answers: Option<Answers>,
}

/// An answer read as the API's wire type: a field renamed on either side fails here.
pub fn wire<T: serde::de::DeserializeOwned>(v: &Value) -> T {
    serde_json::from_value(v.clone()).unwrap_or_else(|e| panic!("{e}: {v}"))
}

async fn read(r: reqwest::Response) -> (StatusCode, Value) {
    let st = r.status();
    let text = r.text().await.unwrap();
    let v = if text.is_empty() { Value::Null } else { serde_json::from_str(&text).unwrap_or(Value::String(text)) };
    (st, v)
}

impl Client {
    pub fn new(base: String, token: Option<String>, http: reqwest::Client) -> Client {
        let mut api = api::client::Client::new(http.clone(), &base);
        api.set_token(token.clone());
        Client { base, token, http, api, answers: None }
    }
    /// The same participant, keeping every answer of `call` in `answers`.
    pub fn recording(&self) -> Client {
        Client { answers: Some(Default::default()), ..self.clone() }
    }
    /// The same server as another participant (or nobody).
    pub fn with_token(&self, token: Option<String>) -> Client {
        Client::new(self.base.clone(), token, self.http.clone())
    }
    /// A call of the participant API: the answer's status and its body as JSON.
    pub async fn call(&self, call: Call<'_>) -> (StatusCode, Value) {
        let what = format!("{call:?}");
        let a = self.api.send(call).await.unwrap();
        let (st, v) = (a.status, a.json());
        if let Some(kept) = &self.answers {
            kept.lock().unwrap().push((what, v.clone()));
        }
        (st, v)
    }
    fn auth(&self, rb: reqwest::RequestBuilder) -> reqwest::RequestBuilder {
        match &self.token {
            Some(t) => rb.bearer_auth(t),
            None => rb,
        }
    }
    pub async fn get(&self, path: &str) -> (StatusCode, Value) {
        read(self.auth(self.http.get(format!("{}{path}", self.base))).send().await.unwrap()).await
    }
    pub async fn post(&self, path: &str, body: Value) -> (StatusCode, Value) {
        read(self.auth(self.http.post(format!("{}{path}", self.base))).json(&body).send().await.unwrap()).await
    }
    pub async fn post_raw(&self, path: &str, content_type: &str, body: impl Into<reqwest::Body>) -> (StatusCode, Value) {
        read(self.auth(self.http.post(format!("{}{path}", self.base))).header("content-type", content_type).body(body).send().await.unwrap()).await
    }
}

/// The enrolment of a person who consents, and nothing else.
pub fn consenting() -> api::Enrolment {
    api::Enrolment { consent: Some(true), ..Default::default() }
}

/// The enrolment of a person who consents with a platform id.
pub fn consenting_as(prolific_pid: &str) -> api::Enrolment {
    api::Enrolment { prolific_pid: Some(prolific_pid.into()), ..consenting() }
}

/// A turn without a decision time.
pub fn a_turn<T: TryInto<u32, Error: std::fmt::Debug>>(turn: T, action: impl Into<String>) -> api::TurnRequest {
    api::TurnRequest { turn: turn.try_into().unwrap(), action: action.into(), decision_ms: None }
}

pub fn a_turn_ms<T: TryInto<u32, Error: std::fmt::Debug>>(turn: T, action: impl Into<String>, decision_ms: f64) -> api::TurnRequest {
    api::TurnRequest { decision_ms: Some(decision_ms), ..a_turn(turn, action) }
}

/// A demonstration watched to its end, without its time and speed.
pub fn viewing(demonstration: i64) -> api::Viewed {
    api::Viewed { demonstration, watched_ms: None, speed: None }
}

pub fn choosing(choice: impl Into<String>) -> api::StrategyChoice {
    api::StrategyChoice { choice: choice.into() }
}

/// Questionnaire answers from a JSON object of item id to answer.
pub fn answering(answers: impl serde::Serialize) -> api::SurveyAnswers {
    match serde_json::to_value(answers).unwrap() {
        Value::Object(answers) => api::SurveyAnswers { answers },
        other => panic!("answers are an object, not {other}"),
    }
}

/// How the simulated human plays a game.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Play {
    /// The human half of `pi*`: with the robot's half, the optimal score.
    Optimal,
    /// Always the first kind still on the table, whatever it costs.
    Greedy,
    /// Always waits.
    Idle,
}

pub fn choose(study: &Study, configuration: &str, counts: &api::PerKind<u8>, steps_left: u32, play: Play) -> String {
    let kinds = &study.kinds;
    let counts: Vec<u8> = kinds.names().iter().map(|k| *counts.get(k).unwrap()).collect();
    match play {
        Play::Idle => "none".into(),
        Play::Greedy => kinds.names().iter().zip(&counts).find(|(_, c)| **c > 0).map(|(k, _)| k.clone()).unwrap(),
        Play::Optimal => {
            let cfg = study.configuration(configuration).unwrap();
            let table = Solver::covering([&cfg.game]).solve(&cfg.weights, study.gamma, TIE_TOLERANCE);
            let s = State { counts: Counts(counts), steps_left };
            kinds.action_name(table.policy(&s).unwrap().human).to_string()
        }
    }
}

/// Plays a started game to its end; returns the last answer.
pub async fn play_game(c: &Client, study: &Study, game: Game, configuration: &str, play: Play) -> Value {
    play_game_ms(c, study, game, configuration, play, 800.0).await
}

/// Plays a started game to its end, reporting `decision_ms` for every turn.
pub async fn play_game_ms(c: &Client, study: &Study, game: Game, configuration: &str, play: Play, decision_ms: f64) -> Value {
    let (st, g) = c.call(Call::Game(game)).await;
    assert_eq!(st, StatusCode::OK, "{g}");
    let g: api::GameState = wire(&g);
    let (mut counts, mut steps_left, mut turn) = (g.counts, g.steps_left as u32, g.turn as u64);
    loop {
        let action = choose(study, configuration, &counts, steps_left, play);
        let (st, a) = c.call(Call::Turn(game, &a_turn_ms(turn, action, decision_ms))).await;
        assert_eq!(st, StatusCode::OK, "{a}");
        assert_eq!(a["turn"], turn);
        let answer: api::TurnAnswer = wire(&a);
        if answer.done {
            return a;
        }
        (counts, steps_left, turn) = (answer.counts, answer.steps_left, turn + 1);
    }
}

/// Watches a round's teaching as its condition requires: each demonstration played from its
/// first step to its last (its start and end events), then reported viewed.
pub async fn watch_teaching(c: &Client, round: usize) -> Value {
    let (st, t) = c.call(Call::Teaching(round)).await;
    assert_eq!(st, StatusCode::OK, "{t}");
    {
        for (j, d) in wire::<api::TeachingMaterial>(&t).demonstrations().iter().enumerate() {
            let (start, end) = api::client::whole_play(j as i64, d.steps.len());
            for e in [start, end] {
                let (st, v) = c.call(Call::Play(round, &e)).await;
                assert_eq!(st, StatusCode::NO_CONTENT, "{v}");
            }
            let (st, v) = c.call(Call::Viewed(round, &viewing(j as i64))).await;
            assert_eq!(st, StatusCode::NO_CONTENT, "{v}");
        }
    }
    t
}

/// The configuration of each of a participant's rounds, from the experimenter's side (a
/// participant's own answers do not name them).
pub async fn configurations(c: &Client) -> Vec<String> {
    let (st, me) = c.call(Call::Me).await;
    assert_eq!(st, StatusCode::OK, "{me}");
    let admin = c.with_token(Some(ADMIN_TOKEN.into()));
    let (st, d) = admin.get(&format!("/api/v1/admin/participants/{}", me["participant_id"].as_str().unwrap())).await;
    assert_eq!(st, StatusCode::OK, "{d}");
    wire::<api::ParticipantDetail>(&d).rounds.into_iter().map(|r| r.configuration).collect()
}

/// The id of the strategy option that reads `configuration`'s sentence, at the round's
/// strategy question.
pub async fn option_for(c: &Client, study: &Study, round: usize, configuration: &str) -> String {
    let (st, q) = c.call(Call::Strategy(round)).await;
    assert_eq!(st, StatusCode::OK, "{q}");
    let sentence = &study.configuration(configuration).unwrap_or_else(|| panic!("no configuration {configuration}")).strategy;
    wire::<api::StrategyQuestion>(&q).options.into_iter().find(|o| &o.text == sentence).unwrap_or_else(|| panic!("no option reads {sentence:?}: {q}")).id
}

pub async fn finish_practice(c: &Client, study: &Study) {
    let (st, g) = c.call(Call::StartGame(Game::Practice)).await;
    assert_eq!(st, StatusCode::OK, "{g}");
    let last = play_game(c, study, Game::Practice, "practice", Play::Optimal).await;
    assert_eq!(last["performance_ratio"], 1.0);
    pass_comprehension(c, study).await;
}

/// Answers the comprehension check right, when the study has one (the tests know the rules).
pub async fn pass_comprehension(c: &Client, study: &Study) {
    let Some(plan) = &study.comprehension else { return };
    let (st, check) = c.call(Call::Comprehension).await;
    assert_eq!(st, StatusCode::OK, "{check}");
    let check: coteach::api::ComprehensionCheck = serde_json::from_value(check).unwrap();
    let (st, r) = c.call(Call::AnswerComprehension(&coteach::api::client::right_answers(&check, plan))).await;
    assert_eq!((st, r["passed"].as_bool()), (StatusCode::OK, Some(true)), "{r}");
}

pub fn all_answers(study: &Study, value: i64) -> Value {
    Value::Object(study.survey.items.iter().map(|i| (i.id.clone(), json!(value))).collect())
}

/// Runs a participant from the practice to the completion step (survey answered).
pub async fn run_to_completion_step(c: &Client, study: &Study, play: Play) {
    finish_practice(c, study).await;
    let (_, me) = c.call(Call::Me).await;
    let configurations = configurations(c).await;
    for r in me["rounds"].as_array().unwrap() {
        let i = r["index"].as_u64().unwrap() as usize;
        let cfg = configurations[i].as_str();
        watch_teaching(c, i).await;
        let (st, g) = c.call(Call::StartGame(Game::Round(i))).await;
        assert_eq!(st, StatusCode::OK, "{g}");
        play_game(c, study, Game::Round(i), cfg, play).await;
        let (st, opts) = c.call(Call::Strategy(i)).await;
        assert_eq!(st, StatusCode::OK, "{opts}");
        let (st, v) = c.call(Call::ChooseStrategy(i, &choosing(option_for(c, study, i, cfg).await))).await;
        assert_eq!(st, StatusCode::NO_CONTENT, "{v}");
    }
    let (st, _) = c.call(Call::Survey).await;
    assert_eq!(st, StatusCode::OK);
    let (st, v) = c.call(Call::AnswerSurvey(&answering(all_answers(study, 5)))).await;
    assert_eq!(st, StatusCode::NO_CONTENT, "{v}");
}

/// Runs a participant through the whole study with the given play; returns the /me at the end.
pub async fn run_participant(c: &Client, study: &Study, play: Play) -> Value {
    run_to_completion_step(c, study, play).await;
    let (st, done) = c.call(Call::Complete).await;
    assert_eq!(st, StatusCode::OK, "{done}");
    assert_eq!(wire::<api::Completion>(&done).completion_code.len(), 8);
    let (_, me) = c.call(Call::Me).await;
    let _: api::Me = wire(&me);
    assert_eq!(me["stage"], "done");
    assert_eq!(me["completion_code"], done["completion_code"]);
    me
}

/// Every row that a refused request must leave as it was, as one comparable value.
pub async fn snapshot(app: &TestApp) -> Vec<Option<String>> {
    let db = app.db().await;
    let queries = [
        "SELECT group_concat(id||'|'||stage||'|'||round||'|'||last_seen_at||'|'||ifnull(completion_code,'')||'|'||excluded, ';') FROM participants",
        "SELECT group_concat(id||'|'||turn||'|'||counts||'|'||score||'|'||done||'|'||state_shown_at, ';') FROM games",
        "SELECT group_concat(game_id||'|'||turn||'|'||human||'|'||answer, ';') FROM turns",
        "SELECT group_concat(participant_id||'|'||round||'|'||demonstration, ';') FROM demonstration_views",
        "SELECT group_concat(participant_id||'|'||round||'|'||choice, ';') FROM strategy_answers",
        "SELECT group_concat(participant_id||'|'||item_id||'|'||value, ';') FROM survey_answers",
        "SELECT CAST(COUNT(*) AS TEXT) FROM sessions",
        "SELECT CAST(COUNT(*) AS TEXT) FROM platform_ids",
    ];
    let mut out = Vec::new();
    for q in queries {
        out.push(sqlx::query_scalar::<_, Option<String>>(q).fetch_one(&db).await.unwrap());
    }
    db.close().await;
    out
}

/// SHA-256 in hex, as the server hashes tokens and platform sessions.
pub fn sha256_hex(s: &str) -> String {
    use sha2::Digest;
    hex::encode(sha2::Sha256::digest(s.as_bytes()))
}

/// Asserts the status and error code of a refused request.
pub fn refused(got: (StatusCode, Value), status: StatusCode, code: &str) {
    assert_eq!(got.0, status, "{}", got.1);
    assert_eq!(got.1["error"]["code"], code, "{}", got.1);
    assert!(got.1["error"]["message"].as_str().is_some_and(|m| !m.is_empty()));
}

/// Another process takes the database's write lock and holds it for `seconds`; returns once
/// the lock is held.
pub fn hold_lock(db: &std::path::Path, seconds: u64) -> std::process::Child {
    use std::io::{BufRead, BufReader};
    let mut locker = std::process::Command::new("python3")
        .args([
            "-c",
            &format!(
                "import sqlite3,sys,time; c=sqlite3.connect(sys.argv[1], isolation_level=None); c.execute('BEGIN EXCLUSIVE'); print('locked', flush=True); time.sleep({seconds})"
            ),
        ])
        .arg(db)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut l = String::new();
    BufReader::new(locker.stdout.as_mut().unwrap()).read_line(&mut l).unwrap();
    assert_eq!(l.trim(), "locked");
    locker
}
