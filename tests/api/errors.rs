//! Every 4xx path of SPEC's API table: the right status and code, and no row changed.

use crate::common::*;
use reqwest::StatusCode;
use serde_json::json;

const CONFLICT: StatusCode = StatusCode::CONFLICT;
const INVALID: StatusCode = StatusCode::UNPROCESSABLE_ENTITY;

#[tokio::test]
async fn enrolment_without_consent_or_with_a_bad_body_is_refused() {
    let app = spawn_app().await;
    let anon = app.client(None);
    let before = snapshot(&app).await;
    refused(anon.post("/api/v1/participants", json!({})).await, INVALID, "consent_required");
    refused(anon.post("/api/v1/participants", json!({"consent": false})).await, INVALID, "consent_required");
    refused(anon.post("/api/v1/participants", json!({"consent": "yes"})).await, INVALID, "invalid_body");
    refused(anon.post("/api/v1/participants", json!({"consent": true, "is_admin": true})).await, INVALID, "invalid_body");
    refused(anon.post("/api/v1/participants", json!({"consent": true, "prolific_pid": "x'; DROP TABLE participants;--"})).await, INVALID, "invalid_body");
    refused(anon.post_raw("/api/v1/participants", "application/json", "{\"consent\": tru").await, INVALID, "invalid_body");
    refused(anon.post_raw("/api/v1/participants", "text/plain", "{\"consent\": true}").await, StatusCode::UNSUPPORTED_MEDIA_TYPE, "unsupported_media_type");
    refused(anon.post("/api/v1/participants", json!({"consent": true, "demographics": {"age": 400}})).await, INVALID, "invalid_body");
    refused(anon.call(Call::Me).await, StatusCode::UNAUTHORIZED, "unauthorized");
    refused(app.client(Some("forged-token")).call(Call::Me).await, StatusCode::UNAUTHORIZED, "unauthorized");
    refused(anon.get("/api/v1/admin/summary").await, StatusCode::UNAUTHORIZED, "unauthorized");
    refused(app.client(Some("not-the-admin-token")).get("/api/v1/admin/summary").await, StatusCode::UNAUTHORIZED, "unauthorized");
    assert_eq!(snapshot(&app).await, before);
}

#[tokio::test]
async fn steps_out_of_order_are_wrong_stage() {
    let app = spawn_app().await;
    let (c, _) = app.enrol().await;
    let before = snapshot(&app).await;
    // In the practice: nothing of the rounds, the survey or completion.
    refused(c.call(Call::Teaching(0)).await, CONFLICT, "wrong_stage");
    refused(c.call(Call::StartGame(Game::Round(0))).await, CONFLICT, "wrong_stage");
    refused(c.call(Call::Game(Game::Round(0))).await, CONFLICT, "wrong_stage");
    refused(c.call(Call::Viewed(0, &viewing(0))).await, CONFLICT, "wrong_stage");
    refused(c.call(Call::Strategy(0)).await, CONFLICT, "wrong_stage");
    refused(c.call(Call::ChooseStrategy(0, &choosing("divide_by_kind"))).await, CONFLICT, "wrong_stage");
    refused(c.call(Call::Survey).await, CONFLICT, "wrong_stage");
    refused(c.call(Call::AnswerSurvey(&answering(json!({})))).await, CONFLICT, "wrong_stage");
    refused(c.call(Call::Complete).await, CONFLICT, "wrong_stage");
    // The stage is checked before the body: garbage for a step that is not current is 409.
    refused(c.post_raw("/api/v1/rounds/0/game/turns", "application/json", "not json").await, CONFLICT, "wrong_stage");
    refused(c.call(Call::Turn(Game::Round(0), &a_turn(0, "duck"))).await, CONFLICT, "wrong_stage");
    // The practice game must be started before a turn.
    refused(c.call(Call::Turn(Game::Practice, &a_turn(0, "duck"))).await, CONFLICT, "wrong_stage");
    refused(c.call(Call::Game(Game::Practice)).await, CONFLICT, "wrong_stage");
    assert_eq!(snapshot(&app).await, before);

    finish_practice(&c, &app.study).await;
    let before = snapshot(&app).await;
    // Round 1 before round 0; the practice once it is over.
    refused(c.call(Call::Teaching(1)).await, CONFLICT, "wrong_stage");
    refused(c.call(Call::StartGame(Game::Practice)).await, CONFLICT, "wrong_stage");
    refused(c.call(Call::StartGame(Game::Round(0))).await, CONFLICT, "wrong_stage");
    refused(c.get("/api/v1/rounds/abc/teaching").await, StatusCode::NOT_FOUND, "not_found");
    assert_eq!(snapshot(&app).await, before);
}

#[tokio::test]
async fn turns_are_refused_in_spec_order() {
    let app = spawn_app().await;
    let (c, _) = app.enrol().await;
    c.call(Call::StartGame(Game::Practice)).await;
    let t = "/api/v1/practice/game/turns";
    let g = Game::Practice;
    let before = snapshot(&app).await;
    // Body shape and action word: 422, whatever the turn number.
    refused(c.post_raw(t, "application/json", "{").await, INVALID, "invalid_body");
    refused(c.post(t, json!({"action": "duck"})).await, INVALID, "invalid_body");
    refused(c.post(t, json!({"turn": "0", "action": "duck"})).await, INVALID, "invalid_body");
    refused(c.post(t, json!({"turn": -1, "action": "duck"})).await, INVALID, "invalid_body");
    refused(c.post(t, json!({"turn": 0, "action": "duck", "cheat": 1})).await, INVALID, "invalid_body");
    refused(c.call(Call::Turn(g, &a_turn(7, "cup"))).await, INVALID, "invalid_action");
    refused(c.call(Call::Turn(g, &a_turn(0, "DUCK"))).await, INVALID, "invalid_action");
    refused(c.call(Call::Turn(g, &a_turn_ms(0, "duck", -5.0))).await, INVALID, "invalid_body");
    refused(c.post_raw(t, "text/plain", "{\"turn\":0,\"action\":\"duck\"}").await, StatusCode::UNSUPPORTED_MEDIA_TYPE, "unsupported_media_type");
    // Then the turn number, then legality.
    refused(c.call(Call::Turn(g, &a_turn(5, "duck"))).await, CONFLICT, "wrong_turn");
    assert_eq!(snapshot(&app).await, before);
    // The practice has 1 lego: after the robot's or the human's lego is gone, lego is illegal.
    let (st, a) = c.call(Call::Turn(g, &a_turn(0, "lego"))).await;
    assert_eq!(st, StatusCode::OK, "{a}");
    let before = snapshot(&app).await;
    if a["counts"]["lego"] == 0 {
        refused(c.call(Call::Turn(g, &a_turn(1, "lego"))).await, INVALID, "illegal_action");
    }
    assert_eq!(snapshot(&app).await, before);
}

#[tokio::test]
async fn teaching_strategy_and_survey_refuse_what_is_not_allowed() {
    let app = spawn_app().await;
    // Find a demonstration-condition participant.
    let c = loop {
        let (c, v) = app.enrol().await;
        if v["condition"] != "explicit" {
            break c;
        }
    };
    finish_practice(&c, &app.study).await;
    let before = snapshot(&app).await;
    refused(c.call(Call::Viewed(0, &viewing(99))).await, INVALID, "invalid_body");
    refused(c.call(Call::Viewed(0, &viewing(-1))).await, INVALID, "invalid_body");
    refused(c.post("/api/v1/rounds/0/teaching/viewed", json!({"demo": 0})).await, INVALID, "invalid_body");
    assert_eq!(snapshot(&app).await, before);
    watch_teaching(&c, 0).await;
    c.call(Call::StartGame(Game::Round(0))).await;
    let configurations = configurations(&c).await;
    let cfg = configurations[0].clone();
    // Mid-game, the strategy question is not open yet.
    refused(c.call(Call::Strategy(0)).await, CONFLICT, "wrong_stage");
    play_game(&c, &app.study, Game::Round(0), &cfg, Play::Optimal).await;
    let before = snapshot(&app).await;
    refused(c.call(Call::ChooseStrategy(0, &choosing("nonsense"))).await, INVALID, "invalid_choice");
    refused(c.post("/api/v1/rounds/0/strategy", json!({"choice": 3})).await, INVALID, "invalid_body");
    refused(c.call(Call::ChooseStrategy(0, &choosing("practice"))).await, INVALID, "invalid_choice");
    assert_eq!(snapshot(&app).await, before);
    // Through the remaining rounds to the survey.
    c.call(Call::ChooseStrategy(0, &choosing(option_for(&c, &app.study, 0, &cfg).await))).await;
    for (i, cfg) in configurations.iter().enumerate().skip(1) {
        watch_teaching(&c, i).await;
        c.call(Call::StartGame(Game::Round(i))).await;
        play_game(&c, &app.study, Game::Round(i), cfg, Play::Optimal).await;
        c.call(Call::ChooseStrategy(i, &choosing(option_for(&c, &app.study, i, cfg).await))).await;
    }
    let before = snapshot(&app).await;
    let mut answers = all_answers(&app.study, 4);
    let first = app.study.survey.items[0].id.clone();
    let mut missing = answers.clone();
    missing.as_object_mut().unwrap().remove(&first);
    refused(c.call(Call::AnswerSurvey(&answering(&missing))).await, INVALID, "invalid_answers");
    answers[&first] = json!(8);
    refused(c.call(Call::AnswerSurvey(&answering(&answers))).await, INVALID, "invalid_answers");
    answers[&first] = json!(0);
    refused(c.call(Call::AnswerSurvey(&answering(&answers))).await, INVALID, "invalid_answers");
    answers[&first] = json!(3.5);
    refused(c.call(Call::AnswerSurvey(&answering(&answers))).await, INVALID, "invalid_answers");
    answers[&first] = json!(3);
    answers["no_such_item"] = json!(3);
    refused(c.call(Call::AnswerSurvey(&answering(&answers))).await, INVALID, "invalid_answers");
    refused(c.call(Call::Complete).await, CONFLICT, "wrong_stage");
    assert_eq!(snapshot(&app).await, before);
    let (st, _) = c.call(Call::AnswerSurvey(&answering(all_answers(&app.study, 4)))).await;
    assert_eq!(st, StatusCode::NO_CONTENT);
    let (st, done) = c.call(Call::Complete).await;
    assert_eq!(st, StatusCode::OK);
    // A replayed completion changes nothing; the code stays readable from /me.
    let before = snapshot(&app).await;
    refused(c.call(Call::Complete).await, CONFLICT, "wrong_stage");
    refused(c.call(Call::AnswerSurvey(&answering(all_answers(&app.study, 1)))).await, CONFLICT, "wrong_stage");
    assert_eq!(snapshot(&app).await, before);
    let (_, me) = c.call(Call::Me).await;
    assert_eq!(me["completion_code"], done["completion_code"]);
}

#[tokio::test]
async fn participants_cannot_touch_each_other() {
    let app = spawn_app().await;
    let (a, va) = app.enrol().await;
    let (b, vb) = app.enrol().await;
    a.call(Call::StartGame(Game::Practice)).await;
    a.call(Call::Turn(Game::Practice, &a_turn(0, "duck"))).await;
    // B sees only its own state and its own (unstarted) practice.
    let (_, me) = b.call(Call::Me).await;
    assert_eq!(me["participant_id"], vb["participant_id"]);
    refused(b.call(Call::Game(Game::Practice)).await, CONFLICT, "wrong_stage");
    let (_, ga) = a.call(Call::Game(Game::Practice)).await;
    assert_eq!(ga["turn"], 1);
    assert_ne!(va["token"], vb["token"]);
}
