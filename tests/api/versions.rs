//! Study versions (each participant served under their own), phases and withdrawal.

use crate::common::*;
use coteach::game::{Solver, TIE_TOLERANCE};
use coteach::startup::{Application, VersionChanged};
use reqwest::StatusCode;
use serde_json::{Value, json};
use std::collections::BTreeMap;

fn admin(app: &TestApp) -> Client {
    Client::new(app.base.clone(), Some(ADMIN_TOKEN.into()), reqwest::Client::new())
}

/// The study file with one questionnaire item's text changed.
fn changed_study(dir: &std::path::Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string(repo_file("study.toml")).unwrap();
    let study = coteach::study::Study::parse(&text).unwrap();
    let item = &study.survey.items[0];
    let needle = format!("text = \"{}\"", item.text);
    assert!(text.contains(&needle), "the first item's text is written as {needle}");
    let changed = text.replacen(&needle, "text = \"A question asked differently.\"", 1);
    let path = dir.join("changed.toml");
    std::fs::write(&path, changed).unwrap();
    path
}

#[tokio::test]
async fn a_changed_study_file_is_refused_and_new_version_accepted() {
    let app = spawn_app().await;
    let (_c, _) = app.enrol().await;
    let changed = changed_study(app.dir.path());
    let item = app.study.survey.items[0].id.clone();

    // In-process start (as `serve`): refused with what changed and the two ways on.
    let mut config = config(app.dir.path());
    config.study = changed.clone();
    config.bundle = app.dir.path().join("changed.json");
    let err = Application::build(config.clone()).await.err().expect("refused");
    let refusal = err.downcast_ref::<VersionChanged>().expect("a version refusal");
    assert_eq!(refusal.stored_participants, 1);
    assert!(refusal.changes.iter().any(|c| c.starts_with(&format!("survey item {item}: text"))), "{:?}", refusal.changes);
    let message = err.to_string();
    assert!(message.contains("--new-version") && message.contains("COTEACH_NEW_VERSION=1") && message.contains("new database"), "{message}");

    // The command line exits with status 2 and says the same.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_coteach"))
        .args(["serve", "--bind", "127.0.0.1:0", "--admin-token", ADMIN_TOKEN])
        .arg("--db")
        .arg(app.db_path())
        .arg("--study")
        .arg(&changed)
        .arg("--bundle")
        .arg(app.dir.path().join("changed.json"))
        .env_remove("COTEACH_NEW_VERSION")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains(&format!("survey item {item}: text")) && stderr.contains("--new-version"), "{stderr}");
    // COTEACH_NEW_VERSION takes 1/0, true/false, yes/no: a false value refuses as above, a
    // true one gets past the flags (here to a study file that is not there).
    let serve_with = |value: &str, study: &std::path::Path| {
        std::process::Command::new(env!("CARGO_BIN_EXE_coteach"))
            .args(["serve", "--bind", "127.0.0.1:0", "--admin-token", ADMIN_TOKEN])
            .arg("--db")
            .arg(app.db_path())
            .arg("--study")
            .arg(study)
            .arg("--bundle")
            .arg(app.dir.path().join("changed.json"))
            .env("COTEACH_NEW_VERSION", value)
            .output()
            .unwrap()
    };
    for value in ["0", "false", "no"] {
        let out = serve_with(value, &changed);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{value}: {stderr}");
        assert!(stderr.contains(&format!("survey item {item}: text")), "COTEACH_NEW_VERSION={value}: {stderr}");
    }
    let missing = app.dir.path().join("no-such-study.toml");
    for value in ["1", "true", "yes"] {
        let out = serve_with(value, &missing);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && !stderr.contains("invalid value") && stderr.contains("no-such-study.toml"), "COTEACH_NEW_VERSION={value}: {stderr}");
    }

    // --new-version registers the new version in the same database.
    config.new_version = true;
    let second = Application::build(config).await.expect("accepted with --new-version");
    let new_version = second.state().version.clone();
    assert_ne!(new_version, app_version(&app).await);
    let addr = second.address();
    tokio::spawn(async move { second.run_until_stopped(std::future::pending()).await.unwrap() });
    let db = app.db().await;
    let versions: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM study_versions").fetch_one(&db).await.unwrap();
    assert_eq!(versions, 2);
    // New participants run the new version; the dashboard's default is the current version.
    let c2 = Client::new(format!("http://{addr}"), None, reqwest::Client::new());
    let (st, _) = c2.call(Call::Enrol(&consenting())).await;
    assert_eq!(st, StatusCode::CREATED);
    let adm = Client::new(format!("http://{addr}"), Some(ADMIN_TOKEN.into()), reqwest::Client::new());
    let (_, now) = adm.get("/api/v1/admin/summary").await;
    assert_eq!(now["participants"], 1, "{now}");
    let (_, all) = adm.get("/api/v1/admin/summary?version=all").await;
    assert_eq!(all["participants"], 2, "{all}");
    let old = app_version(&app).await;
    let (_, before) = adm.get(&format!("/api/v1/admin/summary?version={}", &old[..12])).await;
    assert_eq!(before["participants"], 1, "{before}");
    let csv = adm.http.get(format!("http://{addr}/admin/export/participants.csv?version=all")).bearer_auth(ADMIN_TOKEN).send().await.unwrap().text().await.unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "study_version").expect("study_version column");
    let mut seen: Vec<String> = csv.lines().skip(1).map(|l| l.split(',').nth(col).unwrap().to_string()).collect();
    seen.sort();
    let mut want = vec![old, new_version];
    want.sort();
    assert_eq!(seen, want);
    // The same file again starts without the flag: the version is registered.
    let again = Application::build(crate::common::config(app.dir.path())).await;
    assert!(again.is_ok(), "the first version is still registered: {:?}", again.err());
}

async fn app_version(app: &TestApp) -> String {
    let db = app.db().await;
    sqlx::query_scalar("SELECT study_version FROM participants ORDER BY id LIMIT 1").fetch_one(&db).await.unwrap()
}

async fn enrol_as(app: &TestApp, simulated: bool) -> Value {
    let (st, v) = app.client(None).call(Call::Enrol(&api::Enrolment { simulated, ..consenting() })).await;
    assert_eq!(st, StatusCode::CREATED, "{v}");
    v
}

fn tally(list: &[Value]) -> BTreeMap<String, usize> {
    let mut m = BTreeMap::new();
    for v in list {
        *m.entry(v["condition"].as_str().unwrap().to_string()).or_default() += 1;
    }
    m
}

#[tokio::test]
async fn simulated_arrivals_leave_the_people_balanced() {
    let app = spawn_app().await;
    let conditions = app.study.conditions.len();
    assert_eq!(conditions, 4);
    // Two bots, then the 12 people, each person followed by a bot now and then.
    let mut people = Vec::new();
    let mut bots = vec![enrol_as(&app, true).await, enrol_as(&app, true).await];
    for i in 0..12 {
        people.push(enrol_as(&app, false).await);
        if i % 3 == 1 {
            bots.push(enrol_as(&app, true).await);
        }
    }
    let by = tally(&people);
    assert_eq!(by.len(), 4, "{by:?}");
    assert!(by.values().all(|&n| n == 3), "people: {by:?}");
    // The bots are balanced among themselves (6 bots over 4 conditions: spread at most 1).
    let b = tally(&bots);
    assert_eq!(bots.len(), 6);
    assert!(b.len() == 4 && b.values().max().unwrap() - b.values().min().unwrap() <= 1, "bots: {b:?}");
    let db = app.db().await;
    let phases: Vec<(String, i64)> = sqlx::query_as("SELECT phase, COUNT(*) FROM participants GROUP BY phase ORDER BY phase").fetch_all(&db).await.unwrap();
    assert_eq!(phases, vec![("live".to_string(), 12), ("simulated".to_string(), bots.len() as i64)]);
}

#[tokio::test]
async fn pilot_and_live_participants_are_balanced_apart() {
    let app = spawn_app().await;
    let adm = admin(&app);
    let switch = |phase: &'static str| {
        let http = reqwest::Client::builder().redirect(reqwest::redirect::Policy::none()).build().unwrap();
        let base = app.base.clone();
        async move {
            let r = http
                .post(format!("{base}/admin/phase"))
                .bearer_auth(ADMIN_TOKEN)
                .header("origin", base.clone())
                .header("content-type", "application/x-www-form-urlencoded")
                .body(format!("phase={phase}"))
                .send()
                .await
                .unwrap();
            assert_eq!(r.status(), StatusCode::SEE_OTHER);
        }
    };
    // A form post from another site is refused (the CSRF check of every admin form).
    let r = reqwest::Client::new()
        .post(format!("{}/admin/phase", app.base))
        .bearer_auth(ADMIN_TOKEN)
        .header("origin", "https://evil.example")
        .header("content-type", "application/x-www-form-urlencoded")
        .body("phase=pilot")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::FORBIDDEN);
    switch("pilot").await;
    // 3 pilots: three conditions get one each.
    let mut pilots = Vec::new();
    for _ in 0..3 {
        pilots.push(enrol_as(&app, false).await);
    }
    switch("live").await;
    // 8 live people: 2 per condition, whatever the pilots filled.
    let mut live = Vec::new();
    for _ in 0..8 {
        live.push(enrol_as(&app, false).await);
    }
    let p = tally(&pilots);
    assert_eq!(p.len(), 3, "pilots: {p:?}");
    let l = tally(&live);
    assert!(l.len() == 4 && l.values().all(|&n| n == 2), "live: {l:?}");
    let db = app.db().await;
    let phases: Vec<(String, i64)> = sqlx::query_as("SELECT phase, COUNT(*) FROM participants GROUP BY phase ORDER BY phase").fetch_all(&db).await.unwrap();
    assert_eq!(phases, vec![("live".to_string(), 8), ("pilot".to_string(), 3)]);
    let switches: Vec<(String,)> = sqlx::query_as("SELECT phase FROM phase_switches ORDER BY id").fetch_all(&db).await.unwrap();
    assert_eq!(switches, vec![("pilot".to_string(),), ("live".to_string(),)]);
    let audit: Vec<(String, Option<String>, Option<String>)> = sqlx::query_as("SELECT action, participant, phase FROM audit_log ORDER BY id").fetch_all(&db).await.unwrap();
    assert_eq!(audit, vec![("phase".into(), None, Some("pilot".into())), ("phase".into(), None, Some("live".into()))]);
    // The analysis and summary default to live people; pilots on request.
    let (_, s) = adm.get("/api/v1/admin/summary").await;
    assert_eq!(s["participants"], 8, "{s}");
    let (_, s) = adm.get("/api/v1/admin/summary?phase=pilot").await;
    assert_eq!(s["participants"], 3, "{s}");
    let (_, s) = adm.get("/api/v1/admin/summary?phase=all").await;
    assert_eq!(s["participants"], 11, "{s}");
    // The participants export names each one's phase, and holds the phases the dashboard's
    // filter shows: live people by default, every phase with ?phase=all.
    let phases = |query: &'static str| {
        let (http, base) = (adm.http.clone(), app.base.clone());
        async move {
            let csv = http.get(format!("{base}/admin/export/participants.csv{query}")).bearer_auth(ADMIN_TOKEN).send().await.unwrap().text().await.unwrap();
            let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
            let col = header.iter().position(|h| *h == "phase").expect("phase column");
            let mut n: BTreeMap<String, usize> = BTreeMap::new();
            for l in csv.lines().skip(1) {
                *n.entry(l.split(',').nth(col).unwrap().to_string()).or_default() += 1;
            }
            n
        }
    };
    assert_eq!(phases("?phase=all").await, BTreeMap::from([("live".to_string(), 8), ("pilot".to_string(), 3)]));
    assert_eq!(phases("").await, BTreeMap::from([("live".to_string(), 8)]));
    // The dashboard shows the phase and the switch.
    let page = adm.http.get(format!("{}/admin", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap().text().await.unwrap();
    assert!(page.contains("Phase: live") && page.contains("action=\"/admin/phase\""), "dashboard");
}

async fn row_counts(app: &TestApp) -> BTreeMap<String, i64> {
    let db = app.db().await;
    let tables: Vec<String> = sqlx::query_scalar("SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%' ORDER BY name").fetch_all(&db).await.unwrap();
    let mut out = BTreeMap::new();
    for t in tables {
        let n: i64 = sqlx::query_scalar(sqlx::AssertSqlSafe(format!("SELECT COUNT(*) FROM \"{t}\""))).fetch_one(&db).await.unwrap();
        out.insert(t, n);
    }
    db.close().await;
    out
}

/// Enrols a person with a platform id who plays everything to the end.
async fn full_participant(app: &TestApp, pid: &str) -> (Client, String) {
    let (st, v) = app.client(None).call(Call::Enrol(&api::Enrolment { study_id: Some("S1".into()), session_id: Some("X1".into()), ..consenting_as(pid) })).await;
    assert_eq!(st, StatusCode::CREATED, "{v}");
    let enrolled: coteach::api::Enrolled = wire(&v);
    let c = app.client(Some(&enrolled.token));
    // A second session of the same platform id (the same platform session, in another
    // browser): a second token row.
    let (st, _) = app.client(None).call(Call::Enrol(&api::Enrolment { session_id: Some("X1".into()), ..consenting_as(pid) })).await;
    assert_eq!(st, StatusCode::OK);
    run_participant(&c, &app.study, Play::Optimal).await;
    (c, v["participant_id"].as_str().unwrap().to_string())
}

#[tokio::test]
async fn deleting_a_participant_removes_every_row_and_writes_the_audit_line() {
    let app = spawn_app().await;
    let adm = admin(&app);
    // Someone else, half-way through, who must keep every row.
    let (other, _) = app.enrol().await;
    finish_practice(&other, &app.study).await;
    let before = row_counts(&app).await;
    let (c, code) = full_participant(&app, "PID_WITHDRAWS").await;
    // Excluded and included again first: two audit lines that stay.
    let (st, _) = adm.post(&format!("/api/v1/admin/participants/{code}/exclusion"), json!({"excluded": true, "reason": "test"})).await;
    assert_eq!(st, StatusCode::NO_CONTENT);
    let (st, _) = adm.post(&format!("/api/v1/admin/participants/{code}/exclusion"), json!({"excluded": false})).await;
    assert_eq!(st, StatusCode::NO_CONTENT);
    let during = row_counts(&app).await;
    for t in ["participants", "platform_ids", "sessions", "demonstration_views", "games", "turns", "strategy_answers", "survey_answers"] {
        assert!(during[t] > before[t], "{t}: the participant has rows ({} -> {})", before[t], during[t]);
    }

    // The page asks for confirmation; a wrong code deletes nothing.
    let http = reqwest::Client::builder().redirect(reqwest::redirect::Policy::none()).build().unwrap();
    let page = http.get(format!("{}/admin/participants/{code}/delete", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap();
    assert_eq!(page.status(), StatusCode::OK);
    assert!(page.text().await.unwrap().contains("cannot be undone"));
    let post = |confirm: String| {
        let (http, base, code) = (http.clone(), app.base.clone(), code.clone());
        async move {
            http.post(format!("{base}/admin/participants/{code}/delete"))
                .bearer_auth(ADMIN_TOKEN)
                .header("origin", base.clone())
                .header("content-type", "application/x-www-form-urlencoded")
                .body(format!("confirm={confirm}&reason=withdrawal+requested"))
                .send()
                .await
                .unwrap()
                .status()
        }
    };
    assert_eq!(post("PWRONG".into()).await, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(row_counts(&app).await, during);
    assert_eq!(post(code.clone()).await, StatusCode::SEE_OTHER);

    // Every table is as before the participant came, but for the three audit lines and the
    // finisher's payment line (kept until paid).
    let after = row_counts(&app).await;
    assert_eq!(after.keys().collect::<Vec<_>>(), before.keys().collect::<Vec<_>>());
    for (t, n) in &after {
        let want = before[t] + if t == "audit_log" { 3 } else { i64::from(t == "withdrawn_payments") };
        assert_eq!(*n, want, "{t}: {} before, {} with the participant, {n} after", before[t], during[t]);
    }
    let db = app.db().await;
    type AuditLine = (String, Option<String>, Option<String>, Option<String>);
    let audit: Vec<AuditLine> = sqlx::query_as("SELECT action, participant, phase, reason FROM audit_log ORDER BY id").fetch_all(&db).await.unwrap();
    assert_eq!(
        audit,
        vec![
            ("exclude".into(), Some(code.clone()), Some("live".into()), Some("test".into())),
            ("include".into(), Some(code.clone()), Some("live".into()), None),
            ("delete".into(), Some(code.clone()), Some("live".into()), Some("withdrawal requested".into())),
        ]
    );
    // In no export but the audit log, in no figure.
    for file in ["participants.csv", "rounds.csv", "turns.csv", "survey.csv", "platform_ids_CONFIDENTIAL.csv"] {
        let csv =
            http.get(format!("{}/admin/export/{file}?simulated=include&version=all&phase=all", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap().text().await.unwrap();
        assert!(!csv.contains(&code) && !csv.contains("PID_WITHDRAWS"), "{file}");
    }
    let audit_csv = http.get(format!("{}/admin/export/audit.csv", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap().text().await.unwrap();
    assert_eq!(audit_csv.lines().next(), Some("at,action,participant,phase,reason"));
    assert_eq!(audit_csv.lines().filter(|l| l.contains(&code)).count(), 3);
    let codebook = http.get(format!("{}/admin/export/codebook.csv", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap().text().await.unwrap();
    assert!(codebook.lines().any(|l| l.starts_with("audit.csv,action,")), "codebook covers audit.csv");
    let (_, s) = adm.get("/api/v1/admin/summary?simulated=include").await;
    assert_eq!(s["participants"], 1, "{s}");
    let (st, _) = adm.get(&format!("/api/v1/admin/participants/{code}")).await;
    assert_eq!(st, StatusCode::NOT_FOUND);
    // Their token, known to the server's memory of tokens since their first request, is no
    // one's any more.
    let (st, _) = c.call(Call::Me).await;
    assert_eq!(st, StatusCode::UNAUTHORIZED, "a deleted participant's token is refused");

    // The same platform id coming back is a new participant.
    let (st, v) = app.client(None).call(Call::Enrol(&consenting_as("PID_WITHDRAWS"))).await;
    assert_eq!(st, StatusCode::CREATED, "{v}");
    assert_ne!(v["participant_id"].as_str().unwrap(), code);
}

#[tokio::test]
async fn the_delete_command_removes_a_participant_by_platform_id() {
    let app = spawn_app().await;
    let before = row_counts(&app).await;
    let (_c, code) = full_participant(&app, "PID_CLI").await;
    let run = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_coteach"))
            .arg("delete")
            .args(args)
            .env("COTEACH_DB", app.db_path())
            .env("COTEACH_STUDY", repo_file("study.toml"))
            .output()
            .unwrap()
    };
    let out = run(&["--prolific-pid", "PID_NOBODY"]);
    assert!(!out.status.success());
    let out = run(&["--prolific-pid", "PID_CLI", "--reason", "e-mail of 2026-12-15"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains(&code));
    let after = row_counts(&app).await;
    for (t, n) in &after {
        assert_eq!(*n, before[t] + i64::from(t == "audit_log" || t == "withdrawn_payments"), "{t}");
    }
    // By participant code too; an unknown one is an error.
    let (_c, code2) = full_participant(&app, "PID_CLI2").await;
    assert!(run(&["--participant", &code2]).status.success());
    assert!(!run(&["--participant", &code2]).status.success());
    let after = row_counts(&app).await;
    for (t, n) in &after {
        assert_eq!(*n, before[t] + 2 * i64::from(t == "audit_log" || t == "withdrawn_payments"), "{t}");
    }
}

/// A participant mid-study when the study file changes finishes under the version they
/// enrolled in: the robot, the optimal scores and the questionnaire's wording of that
/// version, and the export labels and words their rows as it. New participants run the new one.
#[tokio::test]
async fn a_participant_mid_study_finishes_under_the_version_they_enrolled_in() {
    let app = spawn_app().await;
    let v1 = app.study.clone();
    let (a, _) = app.enrol().await;
    finish_practice(&a, &v1).await;

    // v2: one configuration's weights and one item's wording changed.
    let text = std::fs::read_to_string(repo_file("study.toml")).unwrap();
    let (old_weights, new_weights) = ("weights = [3, 1, 1, 3, -1]", "weights = [4, 1, 1, 4, -1]");
    let item = v1.survey.items[0].clone();
    let old_text = format!("text = \"{}\"", item.text);
    assert!(text.contains(old_weights) && text.contains(&old_text));
    let v2_text = text.replacen(old_weights, new_weights, 1).replacen(&old_text, "text = \"A question asked differently.\"", 1);
    let v2_path = app.dir.path().join("v2.toml");
    std::fs::write(&v2_path, &v2_text).unwrap();
    let v2 = coteach::study::Study::parse(&v2_text).unwrap();
    let optimal = |s: &coteach::study::Study, name: &str| {
        let cfg = s.configuration(name).unwrap();
        Solver::covering([&cfg.game]).solve(&cfg.weights, s.gamma, TIE_TOLERANCE).value(&cfg.game.start())
    };
    let (o1, o2) = (optimal(&v1, "divide_by_kind"), optimal(&v2, "divide_by_kind"));
    assert_ne!(o1, o2, "the change must change the configuration's optimal score");

    let mut config = config(app.dir.path());
    config.study = v2_path;
    config.bundle = app.dir.path().join("v2.json");
    config.new_version = true;
    let second = Application::build(config).await.expect("v2 with --new-version");
    let v2_version = second.state().version.clone();
    let v1_version = app_version(&app).await;
    assert_ne!(v1_version, v2_version);
    let base = format!("http://{}", second.address());
    tokio::spawn(async move { second.run_until_stopped(std::future::pending()).await.unwrap() });
    let a = Client::new(base.clone(), a.token.clone(), reqwest::Client::new());
    let adm = Client::new(base.clone(), Some(ADMIN_TOKEN.into()), reqwest::Client::new());

    // The dashboard says who is still running on the older version, and how.
    let dashboard = adm.http.get(format!("{base}/admin")).bearer_auth(ADMIN_TOKEN).send().await.unwrap().text().await.unwrap();
    assert!(dashboard.contains("1 still taking part, under this version"), "{dashboard}");

    // A plays every round on the v2 server, as v1's robot and v1's optimal scores have it.
    let configurations = configurations(&a).await;
    let mut played_divide = false;
    for (i, cfg) in configurations.iter().enumerate() {
        watch_teaching(&a, i).await;
        let (st, g) = a.call(Call::StartGame(Game::Round(i))).await;
        assert_eq!(st, StatusCode::OK, "{g}");
        let last = play_game(&a, &v1, Game::Round(i), cfg, Play::Optimal).await;
        assert_eq!(last["optimal_score"].as_f64().unwrap(), optimal(&v1, cfg), "{cfg}: {last}");
        assert_eq!(last["performance_ratio"], 1.0, "v1's optimal play is optimal for v1's robot: {cfg}");
        played_divide |= cfg == "divide_by_kind";
        let (st, v) = a.call(Call::ChooseStrategy(i, &choosing(option_for(&a, &v1, i, cfg).await))).await;
        assert_eq!(st, StatusCode::NO_CONTENT, "{v}");
    }
    assert!(played_divide);
    let (st, survey) = a.call(Call::Survey).await;
    assert_eq!(st, StatusCode::OK, "{survey}");
    let asked = survey["items"].as_array().unwrap().iter().find(|i| i["id"] == item.id.as_str()).unwrap()["text"].clone();
    assert_eq!(asked, item.text.as_str(), "A reads v1's wording");
    let (st, v) = a.call(Call::AnswerSurvey(&answering(all_answers(&v1, 5)))).await;
    assert_eq!(st, StatusCode::NO_CONTENT, "{v}");
    let (st, done) = a.call(Call::Complete).await;
    assert_eq!(st, StatusCode::OK, "{done}");

    // A new participant runs v2 and reads its wording.
    let (st, b) = Client::new(base.clone(), None, reqwest::Client::new()).call(Call::Enrol(&consenting())).await;
    assert_eq!(st, StatusCode::CREATED, "{b}");
    let b = Client::new(base.clone(), b["token"].as_str().map(str::to_string), reqwest::Client::new());
    finish_practice(&b, &v2).await;
    let (st, survey_b) = adm.get("/api/v1/admin/summary").await;
    assert_eq!((st, survey_b["participants"].as_i64()), (StatusCode::OK, Some(1)), "the dashboard's default is v2's participants: {survey_b}");

    // The export: A's rows under v1 with v1's optimal score; items.csv words each version
    // as its own participants read it, with full fingerprints.
    let csv = |file: &str| {
        let (adm, base) = (adm.clone(), base.clone());
        let file = file.to_string();
        async move { adm.http.get(format!("{base}/admin/export/{file}?version=all")).bearer_auth(ADMIN_TOKEN).send().await.unwrap().text().await.unwrap() }
    };
    let rows = |text: &str| -> Vec<BTreeMap<String, String>> {
        let mut r = csv::ReaderBuilder::new().from_reader(text.as_bytes());
        let header: Vec<String> = r.headers().unwrap().iter().map(str::to_string).collect();
        r.records().map(|x| header.iter().cloned().zip(x.unwrap().iter().map(str::to_string)).collect()).collect()
    };
    let rounds = rows(&csv("rounds.csv").await);
    let divide = rounds.iter().find(|r| r["configuration"] == "divide_by_kind").expect("A's divide_by_kind round");
    assert_eq!(divide["study_version"], v1_version);
    assert_eq!(divide["optimal_score"].parse::<f64>().unwrap(), o1);
    let items = rows(&csv("items.csv").await);
    let wording = |version: &str| items.iter().find(|r| r["item"] == item.id && r["study_version"] == version).map(|r| r["text"].clone());
    assert_eq!(wording(&v1_version).as_deref(), Some(item.text.as_str()));
    assert_eq!(wording(&v2_version).as_deref(), Some("A question asked differently."));
    assert!(items.iter().all(|r| r["study_version"].len() == 64), "full fingerprints");
    let only_v1 = rows(&adm.http.get(format!("{base}/admin/export/items.csv?version={}", &v1_version[..12])).bearer_auth(ADMIN_TOKEN).send().await.unwrap().text().await.unwrap());
    assert_eq!(only_v1.len(), v1.survey.items.len());
    assert!(only_v1.iter().all(|r| r["study_version"] == v1_version), "a v1-only export names v1 in full");
    // A's answers are scored on v1's questionnaire.
    let survey = rows(&csv("survey.csv").await);
    assert!(survey.iter().filter(|r| r["study_version"] == v1_version).count() == v1.survey.items.len());

    // After A finished, the dashboard has no one left on v1.
    let dashboard = adm.http.get(format!("{base}/admin")).bearer_auth(ADMIN_TOKEN).send().await.unwrap().text().await.unwrap();
    assert!(!dashboard.contains("still taking part"), "{dashboard}");
}
