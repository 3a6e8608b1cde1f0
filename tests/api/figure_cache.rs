//! The experimenter's answers are cached by the store's change counter: asked again with
//! nothing changed, they are the same; after an exclusion or an enrolment the JSON answers
//! are read again at once, and the dashboard within its refresh bound while participants play.

use crate::common::*;
use reqwest::StatusCode;
use serde_json::json;
use std::time::{Duration, Instant};

#[tokio::test]
async fn an_admin_answer_is_read_again_as_soon_as_anything_changed() {
    let app = spawn_app().await;
    let admin = app.client(Some(ADMIN_TOKEN));
    let mut codes = Vec::new();
    for _ in 0..3 {
        let (c, v) = app.enrol().await;
        run_participant(&c, &app.study, Play::Optimal).await;
        codes.push(v["participant_id"].as_str().unwrap().to_string());
    }
    let (st, first) = admin.get("/api/v1/admin/results").await;
    assert_eq!(st, StatusCode::OK);
    assert_eq!(first["n"], 3, "{first}");
    let (_, again) = admin.get("/api/v1/admin/results").await;
    assert_eq!(first, again);

    // The experimenter's exclusion shows in the next answer.
    let (st, _) = admin.post(&format!("/api/v1/admin/participants/{}/exclusion", codes[0]), json!({"excluded": true, "reason": "asked to be left out"})).await;
    assert_eq!(st, StatusCode::NO_CONTENT);
    let (_, results) = admin.get("/api/v1/admin/results").await;
    assert_eq!(results["n"], 2, "{results}");
    let (_, list) = admin.get("/api/v1/admin/participants").await;
    let excluded: Vec<&str> = list["participants"].as_array().unwrap().iter().filter(|p| p["excluded"] == true).map(|p| p["participant_id"].as_str().unwrap()).collect();
    assert_eq!(excluded, [codes[0].as_str()]);

    // So does a participant's enrolment, in the summary, the list and the flow.
    let (_, summary) = admin.get("/api/v1/admin/summary").await;
    let (_, flow) = admin.get("/api/v1/admin/flow").await;
    let (_, c) = app.enrol().await;
    let (_, after) = admin.get("/api/v1/admin/summary").await;
    assert_eq!(after["participants"].as_u64().unwrap(), summary["participants"].as_u64().unwrap() + 1, "{after}");
    let (_, list) = admin.get("/api/v1/admin/participants").await;
    assert_eq!(list["participants"].as_array().unwrap().len(), 4);
    let (_, flow_after) = admin.get("/api/v1/admin/flow").await;
    assert_ne!(flow, flow_after);
    drop(c);
}

#[tokio::test]
async fn a_turn_shows_on_the_dashboard_within_its_refresh_bound() {
    let app = spawn_app().await;
    let (first, _) = app.enrol().await;
    run_participant(&first, &app.study, Play::Optimal).await;
    let figures = || async {
        let r = app.http.get(format!("{}/admin/figures", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap();
        assert_eq!(r.status(), StatusCode::OK);
        let html = r.text().await.unwrap();
        let at = html.find("<section id=\"enrolment\" data-part data-summary=\"").unwrap();
        html[at..at + 120].to_string()
    };
    let before = figures().await;
    assert!(before.contains("Enrolment: 1 started, 1 completed"), "{before}");
    // A second participant plays to the end: their turns move the change counter.
    let (second, _) = app.enrol().await;
    run_participant(&second, &app.study, Play::Optimal).await;
    let played = Instant::now();
    loop {
        let now = figures().await;
        if now.contains("Enrolment: 2 started, 2 completed") {
            break;
        }
        // The bound is `MAX_AGE` (5 s) and one refresh behind it; a loaded machine gets slack.
        assert!(played.elapsed() < Duration::from_secs(20), "the dashboard still shows {now}");
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}
