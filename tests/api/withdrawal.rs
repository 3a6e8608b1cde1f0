//! Issue 34: a withdrawal arrives as a platform id. The admin side finds the participant by it
//! (page and API), deletes them from the page or from `coteach delete` while the server runs,
//! and a finisher's payment line outlives the deletion until paid. And a study too large is
//! refused when it is read, in under a second.

use crate::common::*;
use coteach::startup::Application;
use reqwest::StatusCode;
use std::time::{Duration, Instant};

/// Enrols a person with a platform id and plays everything to the end; their code and token.
async fn finisher(app: &TestApp, pid: &str) -> (Client, String) {
    let (st, v) = app.client(None).call(Call::Enrol(&consenting_as(pid))).await;
    assert_eq!(st, StatusCode::CREATED, "{v}");
    let enrolled: api::Enrolled = wire(&v);
    let c = app.client(Some(&enrolled.token));
    run_participant(&c, &app.study, Play::Optimal).await;
    (c, enrolled.participant_id)
}

async fn page(app: &TestApp, path: &str) -> (StatusCode, String) {
    let r = app.http.get(format!("{}{path}", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap();
    (r.status(), r.text().await.unwrap())
}

async fn payment_files(app: &TestApp) -> (String, String) {
    (page(app, "/admin/export/prolific_approvals.csv").await.1, page(app, "/admin/export/prolific_bonuses.csv").await.1)
}

async fn withdrawn_lines(app: &TestApp) -> i64 {
    let db = app.db().await;
    let n = sqlx::query_scalar("SELECT COUNT(*) FROM withdrawn_payments").fetch_one(&db).await.unwrap();
    db.close().await;
    n
}

/// `coteach delete` as the experimenter runs it; on a blocking thread, since the server it
/// may call runs on this test's runtime.
async fn coteach_delete(app: &TestApp, args: &[&str], token: Option<&str>) -> std::process::Output {
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_coteach"));
    cmd.arg("delete").args(args).env("COTEACH_DB", app.db_path()).env("COTEACH_STUDY", repo_file("study.toml")).env_remove("COTEACH_URL").env_remove("COTEACH_ADMIN_TOKEN");
    if let Some(t) = token {
        cmd.env("COTEACH_ADMIN_TOKEN", t);
    }
    tokio::task::spawn_blocking(move || cmd.output().unwrap()).await.unwrap()
}

#[tokio::test]
async fn the_participant_list_page_finds_a_participant_by_platform_id_and_shows_no_other_id() {
    let app = spawn_app().await;
    let (_a, code_a) = finisher(&app, "pid_withdraws_1").await;
    let (_b, code_b) = finisher(&app, "pid_stays_2").await;

    // As the message may give it: other case, spaces around.
    let (st, html) = page(&app, "/admin/participants?platform_id=%20PID_Withdraws_1%20").await;
    assert_eq!(st, StatusCode::OK);
    assert!(html.contains(&format!("/admin/participants/{code_a}/delete")), "{html}");
    assert!(!html.contains(&code_b), "only the participant of that id");
    assert!(html.contains("PID_Withdraws_1"), "the id typed is shown back");
    assert!(!html.contains("pid_withdraws_1") && !html.contains("pid_stays_2"), "no stored id is shown");

    // Exact matches only: a prefix finds nobody, and says so.
    let (_, html) = page(&app, "/admin/participants?platform_id=pid_withdraws").await;
    assert!(html.contains("No participant enrolled with the platform id"), "{html}");
    assert!(!html.contains(&code_a) && !html.contains(&code_b));
    // Without the search, everyone, and no platform id.
    let (_, html) = page(&app, "/admin/participants").await;
    assert!(html.contains(&code_a) && html.contains(&code_b));
    assert!(!html.contains("pid_withdraws_1") && !html.contains("pid_stays_2"));
}

#[tokio::test]
async fn the_admin_api_finds_a_participant_by_platform_id_and_deletes_them() {
    let app = spawn_app().await;
    let adm = app.client(Some(ADMIN_TOKEN));
    let (c, code) = finisher(&app, "pid_api_1").await;
    let _ = finisher(&app, "pid_api_2").await;

    let (st, v) = adm.get("/api/v1/admin/participants?platform_id=PID_API_1").await;
    assert_eq!(st, StatusCode::OK);
    let found: Vec<&str> = v["participants"].as_array().unwrap().iter().map(|p| p["participant_id"].as_str().unwrap()).collect();
    assert_eq!(found, vec![code.as_str()]);
    assert!(!v.to_string().contains("pid_api"), "the answer holds no platform id: {v}");
    let (_, v) = adm.get("/api/v1/admin/participants?platform_id=pid_nobody").await;
    assert_eq!(v["participants"], serde_json::json!([]));

    // Deleting needs the admin.
    let (st, _) = app.client(None).post(&format!("/api/v1/admin/participants/{code}/delete"), serde_json::json!({})).await;
    assert_eq!(st, StatusCode::UNAUTHORIZED);
    let (st, v) = adm.post(&format!("/api/v1/admin/participants/{code}/delete"), serde_json::json!({"reason": "withdrawal by message"})).await;
    assert_eq!((st, v["deleted"].as_str()), (StatusCode::OK, Some(code.as_str())));
    let (st, _) = adm.post(&format!("/api/v1/admin/participants/{code}/delete"), serde_json::json!({})).await;
    assert_eq!(st, StatusCode::NOT_FOUND);
    let (_, v) = adm.get("/api/v1/admin/participants?platform_id=pid_api_1").await;
    assert_eq!(v["participants"], serde_json::json!([]));
    let (st, _) = c.call(Call::Me).await;
    assert_eq!(st, StatusCode::UNAUTHORIZED, "the server forgot the deleted participant's token");
}

#[tokio::test]
async fn deleting_a_finisher_from_the_page_keeps_their_payment_line_until_paid() {
    let app = spawn_app().await;
    let (_a, code) = finisher(&app, "pid_paid_later").await;
    let (_b, _) = finisher(&app, "pid_stays").await;
    let (approvals_before, bonuses_before) = payment_files(&app).await;
    let line_of = |text: &str, pid: &str| text.lines().find(|l| l.starts_with(pid)).map(str::to_string);
    let approval = line_of(&approvals_before, "pid_paid_later").expect("listed before");
    let bonus = line_of(&bonuses_before, "pid_paid_later").expect("a bonus before");
    assert!(approval.contains("APPROVE"), "{approval}");

    // From the search to the confirmation, as the experimenter goes.
    let (_, html) = page(&app, "/admin/participants?platform_id=pid_paid_later").await;
    assert!(html.contains(&format!("/admin/participants/{code}/delete")));
    let (st, html) = page(&app, &format!("/admin/participants/{code}/delete")).await;
    assert_eq!(st, StatusCode::OK);
    assert!(html.contains("prolific_approvals.csv") && html.contains("--paid"), "the page says the payment line stays");
    let http = reqwest::Client::builder().redirect(reqwest::redirect::Policy::none()).build().unwrap();
    let post = http
        .post(format!("{}/admin/participants/{code}/delete", app.base))
        .bearer_auth(ADMIN_TOKEN)
        .header("origin", app.base.clone())
        .header("content-type", "application/x-www-form-urlencoded")
        .body(format!("confirm={code}&reason=withdrawal"))
        .send()
        .await
        .unwrap();
    assert_eq!(post.status(), StatusCode::SEE_OTHER);
    let (_, html) = page(&app, "/admin/participants?platform_id=pid_paid_later").await;
    assert!(html.contains("No participant enrolled with the platform id"));

    // The same lines in both payment files, the other finisher's unchanged; nothing else of them.
    let (approvals, bonuses) = payment_files(&app).await;
    assert_eq!(line_of(&approvals, "pid_paid_later"), Some(approval));
    assert_eq!(line_of(&bonuses, "pid_paid_later"), Some(bonus));
    assert_eq!(line_of(&approvals, "pid_stays"), line_of(&approvals_before, "pid_stays"));
    assert_eq!((approvals.lines().count(), bonuses.lines().count()), (approvals_before.lines().count(), bonuses_before.lines().count()));
    assert_eq!(withdrawn_lines(&app).await, 1);
    let (_, ids) = page(&app, "/admin/export/platform_ids_CONFIDENTIAL.csv").await;
    assert!(!ids.contains("pid_paid_later") && !ids.contains(&code));

    // Paid: the line goes, by the id as typed; a second time there is nothing to remove.
    let out = coteach_delete(&app, &["--prolific-pid", "PID_PAID_LATER", "--paid"], None).await;
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(!coteach_delete(&app, &["--prolific-pid", "pid_paid_later", "--paid"], None).await.status.success());
    let (approvals, bonuses) = payment_files(&app).await;
    assert!(line_of(&approvals, "pid_paid_later").is_none() && line_of(&bonuses, "pid_paid_later").is_none());
    assert_eq!(withdrawn_lines(&app).await, 0);
}

/// A participant who had not finished is owed nothing: no payment line.
#[tokio::test]
async fn deleting_an_unfinished_participant_keeps_no_payment_line() {
    let app = spawn_app().await;
    let (st, v) = app.client(None).call(Call::Enrol(&consenting_as("pid_midway"))).await;
    assert_eq!(st, StatusCode::CREATED);
    let enrolled: api::Enrolled = wire(&v);
    finish_practice(&app.client(Some(&enrolled.token)), &app.study).await;
    let (st, _) = app.client(Some(ADMIN_TOKEN)).post(&format!("/api/v1/admin/participants/{}/delete", enrolled.participant_id), serde_json::json!({})).await;
    assert_eq!(st, StatusCode::OK);
    assert_eq!(withdrawn_lines(&app).await, 0);
}

#[tokio::test]
async fn coteach_delete_works_through_the_running_server_by_platform_id_and_by_code() {
    // The server holds the database's lock, as `serve` does.
    let app = spawn_app_with(|c| c.exclusive = true).await;
    let (c, code) = finisher(&app, "pid_cli_1").await;
    let (c2, code2) = finisher(&app, "pid_cli_2").await;

    // Without the admin token it says what it needs, and deletes nothing.
    let out = coteach_delete(&app, &["--prolific-pid", "pid_cli_1"], None).await;
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("admin token") && err.contains(&app.base), "{err}");
    assert_eq!(c.call(Call::Me).await.0, StatusCode::OK);
    // A wrong token is refused by the server.
    let out = coteach_delete(&app, &["--prolific-pid", "pid_cli_1"], Some("not-the-admin-token-at-all")).await;
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("refused the admin token"));

    let out = coteach_delete(&app, &["--prolific-pid", "PID_CLI_1", "--reason", "e-mail of 2026-12-20"], Some(ADMIN_TOKEN)).await;
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(said.contains(&code) && said.contains("through the server"), "{said}");
    // The server itself deleted them: their token is no one's, their rows are gone.
    assert_eq!(c.call(Call::Me).await.0, StatusCode::UNAUTHORIZED);
    let (st, _) = app.client(Some(ADMIN_TOKEN)).get(&format!("/api/v1/admin/participants/{code}")).await;
    assert_eq!(st, StatusCode::NOT_FOUND);
    let db = app.db().await;
    let audit: Vec<(String, Option<String>)> = sqlx::query_as("SELECT participant, reason FROM audit_log WHERE action = 'delete'").fetch_all(&db).await.unwrap();
    db.close().await;
    assert_eq!(audit, vec![(code.clone(), Some("e-mail of 2026-12-20".to_string()))]);
    // A second time: nobody has that id any more.
    let out = coteach_delete(&app, &["--prolific-pid", "pid_cli_1"], Some(ADMIN_TOKEN)).await;
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no participant with that platform id"));

    // By participant code too.
    let out = coteach_delete(&app, &["--participant", &code2], Some(ADMIN_TOKEN)).await;
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(c2.call(Call::Me).await.0, StatusCode::UNAUTHORIZED);
    assert!(!coteach_delete(&app, &["--participant", &code2], Some(ADMIN_TOKEN)).await.status.success());

    // Both finishers are still paid; the server kept serving others throughout.
    let (approvals, bonuses) = payment_files(&app).await;
    for pid in ["pid_cli_1", "pid_cli_2"] {
        assert!(approvals.lines().any(|l| l.starts_with(pid) && l.contains("APPROVE")), "{approvals}");
        assert!(bonuses.lines().any(|l| l.starts_with(pid)), "{bonuses}");
    }
    let (_, _) = app.enrol().await;
}

/// The table (three kinds, 200 of each, horizon 6) is refused by `serve` and `teach`
/// in under a second, naming the configuration, its size and the bound; the shipped study is not.
#[tokio::test]
async fn a_study_of_two_hundred_objects_of_three_kinds_is_refused_in_under_a_second() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(repo_file("study.toml"))
        .unwrap()
        .replace("kinds = [\"duck\", \"lego\"]", "kinds = [\"duck\", \"lego\", \"cup\"]")
        .replace("weights = [1, 1, 1, 1, -0.5]", "weights = [1, 1, 1, 1, 1, 1, -0.5]")
        .replace("game = { duck = 2, lego = 1 }", "game = { duck = 2, lego = 1, cup = 1 }")
        .replace("weights = [3, 1, 1, 3, -1]", "weights = [3, 1, 1, 1, 3, 1, -1]")
        .replace("weights = [-1, 1, 3, 2, -1]", "weights = [-1, 1, 1, 3, 2, 1, -1]")
        .replace("weights = [2, 2, -2, -2, -0.5]", "weights = [2, 2, 2, -2, -2, -2, -0.5]")
        .replace("weights = [-2, -2, 2, 2, -0.5]", "weights = [-2, -2, -2, 2, 2, 2, -0.5]")
        .replacen("game = { duck = 3, lego = 3 }", "game = { duck = 200, lego = 200, cup = 200 }", 1)
        .replace("game = { duck = 3, lego = 3 }", "game = { duck = 3, lego = 3, cup = 3 }");
    let big = dir.path().join("big.toml");
    std::fs::write(&big, text).unwrap();
    let wanted = ["divide_by_kind", "duck 200, lego 200, cup 200, horizon 6", "105,567,813 states", "bound of 2,000,000 states", "max_teaching_states"];

    let started = Instant::now();
    let refused = Application::build(coteach::startup::Config { study: big.clone(), ..config(dir.path()) }).await;
    let took = started.elapsed();
    let message = format!("{:#}", refused.err().expect("refused"));
    assert!(took < Duration::from_secs(1), "serve took {took:?}");
    for part in wanted {
        assert!(message.contains(part), "{part} in: {message}");
    }
    assert!(!dir.path().join("study.db").exists(), "refused before the database was opened");

    let started = Instant::now();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_coteach")).args(["teach", "--study"]).arg(&big).arg("--bundle").arg(dir.path().join("t.json")).output().unwrap();
    let took = started.elapsed();
    assert_eq!(out.status.code(), Some(1));
    assert!(took < Duration::from_secs(1), "teach took {took:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    for part in wanted {
        assert!(err.contains(part), "{part} in: {err}");
    }
    assert!(!dir.path().join("t.json").exists());

    // The shipped study is computed, with its estimate and progress.
    let out =
        std::process::Command::new(env!("CARGO_BIN_EXE_coteach")).args(["teach", "--study"]).arg(shipped_study()).arg("--bundle").arg(dir.path().join("s.json")).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("computing 16 teaching sets: largest game table 225 states"), "{err}");
    assert!(err.contains("teaching sets of robot_solo done (16/16"), "{err}");
    assert!(dir.path().join("s.json").exists());
}
