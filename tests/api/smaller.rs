//! The participant list's phase (column, filter, the page and the JSON list), and the smaller
//! things of issue 34: the bundle file left to the server that serves it, a missing field
//! named with its configuration, and `simulate` saying which study file it needs.

use crate::common::*;
use coteach::startup::Application;
use reqwest::StatusCode;
use std::collections::BTreeSet;

async fn switch_phase(app: &TestApp, phase: &str) {
    let http = reqwest::Client::builder().redirect(reqwest::redirect::Policy::none()).build().unwrap();
    let r = http
        .post(format!("{}/admin/phase", app.base))
        .bearer_auth(ADMIN_TOKEN)
        .header("origin", app.base.clone())
        .header("content-type", "application/x-www-form-urlencoded")
        .body(format!("phase={phase}"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
}

async fn enrol_code(app: &TestApp, e: &api::Enrolment) -> String {
    let (st, v) = app.client(None).call(Call::Enrol(e)).await;
    assert_eq!(st, StatusCode::CREATED, "{v}");
    v["participant_id"].as_str().unwrap().to_string()
}

async fn admin_html(app: &TestApp, path: &str) -> String {
    let r = reqwest::Client::new().get(format!("{}{path}", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK, "{path}");
    r.text().await.unwrap()
}

#[tokio::test]
async fn the_participant_list_and_page_show_and_filter_the_phase() {
    let app = spawn_app().await;
    switch_phase(&app, "pilot").await;
    let pilot = enrol_code(&app, &consenting()).await;
    switch_phase(&app, "live").await;
    let live = enrol_code(&app, &consenting()).await;
    let bot = enrol_code(&app, &api::Enrolment { simulated: true, ..consenting() }).await;
    let admin = app.client(Some(ADMIN_TOKEN));

    // The JSON list: each entry's phase, and ?phase= as the dashboard's filter reads it.
    let listed = |phase: &'static str| {
        let admin = admin.clone();
        async move {
            let path = if phase.is_empty() { "/api/v1/admin/participants".to_string() } else { format!("/api/v1/admin/participants?phase={phase}") };
            let (st, v) = admin.get(&path).await;
            assert_eq!(st, StatusCode::OK, "{v}");
            let list: api::ParticipantList = wire(&v);
            list.participants.into_iter().map(|p| (p.participant_id, p.phase)).collect::<BTreeSet<_>>()
        }
    };
    let everyone: BTreeSet<(String, String)> = [(pilot.clone(), "pilot".into()), (live.clone(), "live".into()), (bot.clone(), "simulated".into())].into();
    assert_eq!(listed("").await, everyone, "the list shows every phase by default");
    assert_eq!(listed("all").await, everyone);
    assert_eq!(listed("pilot").await, [(pilot.clone(), "pilot".to_string())].into());
    assert_eq!(listed("live").await, [(live.clone(), "live".to_string())].into());
    assert_eq!(listed("simulated").await, [(bot.clone(), "simulated".to_string())].into());

    // The page: a phase column, the filter with the phase chosen, the same rows as the API.
    let page = admin_html(&app, "/admin/participants").await;
    assert!(page.contains("<th>phase</th>") && page.contains("<select name=\"phase\">"), "{page}");
    assert!(page.contains("<option value=\"all\" selected>"), "{page}");
    for (code, phase) in &everyone {
        assert!(page.contains(&format!("{code}</a></td><td>{phase}</td>")), "{code} as {phase}: {page}");
    }
    let page = admin_html(&app, "/admin/participants?phase=pilot").await;
    assert!(page.contains("<option value=\"pilot\" selected>"), "{page}");
    assert!(page.contains(&format!("{pilot}</a></td><td>pilot</td>")) && !page.contains(&live) && !page.contains(&bot), "{page}");
    let page = admin_html(&app, "/admin/participants?phase=simulated").await;
    assert!(page.contains(&bot) && !page.contains(&pilot) && !page.contains(&live), "{page}");

    // The participant's page and detail say their phase.
    let page = admin_html(&app, &format!("/admin/participants/{pilot}")).await;
    assert!(page.contains("<th>phase</th><td>pilot</td>"), "{page}");
    let (st, d) = admin.get(&format!("/api/v1/admin/participants/{bot}")).await;
    assert_eq!(st, StatusCode::OK);
    assert_eq!(wire::<api::ParticipantDetail>(&d).phase, "simulated");
}

/// A refused `serve` (another study file on a database of the running study) and an export
/// for another study file leave the running server's teaching bundle as it was.
#[tokio::test]
async fn only_the_server_that_serves_a_bundle_writes_it() {
    let app = spawn_app().await;
    let c = app.client(None);
    let (st, v) = c.call(Call::Enrol(&consenting())).await;
    assert_eq!(st, StatusCode::CREATED, "{v}");
    let bundle = app.dir.path().join("teaching.json");
    let served = std::fs::read(&bundle).expect("the server wrote its bundle");

    // Another study file: its participants' version differs, so serve refuses it.
    let other = app.dir.path().join("other.toml");
    let text = std::fs::read_to_string(repo_file("study.toml")).unwrap();
    std::fs::write(&other, text.replacen("weights = [3, 1, 1, 3, -1]", "weights = [3, 1, 1, 2, -1]", 1)).unwrap();
    let mut refused = config(app.dir.path());
    refused.study = other.clone();
    let e = Application::build(refused).await.err().expect("another version is refused");
    assert!(e.downcast_ref::<coteach::startup::VersionChanged>().is_some(), "{e}");
    assert_eq!(std::fs::read(&bundle).unwrap(), served, "the refused serve wrote no bundle");

    // An export for the other study file computes its bundle without writing it.
    let out = app.dir.path().join("export");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_coteach"))
        .args(["export", "--version", "all", "--out"])
        .arg(&out)
        .env("COTEACH_DB", app.db_path())
        .env("COTEACH_STUDY", &other)
        .env("COTEACH_BUNDLE", &bundle)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read(&bundle).unwrap(), served, "the export wrote no bundle");
}

/// Without a study file, `simulate --url` says that it needs the server's study file and
/// how to pass it, instead of only that ./study.toml cannot be read.
#[test]
fn simulate_without_a_study_file_says_what_to_pass() {
    use clap::Parser;
    let argv = ["coteach", "simulate", "--study", "/nonexistent/study.toml", "--url", "http://127.0.0.1:9", "--participants", "1"];
    let coteach::cli::Command::Simulate(args) = coteach::cli::Cli::try_parse_from(argv).unwrap().command else { panic!("not simulate") };
    let e = coteach::cli::simulate::run(args).unwrap_err().to_string();
    assert!(e.contains("/nonexistent/study.toml") && e.contains("the server at http://127.0.0.1:9") && e.contains("--study"), "{e}");
}
