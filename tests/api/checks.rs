//! The comprehension check after the practice (issue 27): a pass on the second attempt, a
//! participant screened out, the stage and attempt rules, answers sent twice at once.

use crate::common::*;
use coteach::api::client::{Call, Game, right_answers};
use coteach::api::{ComprehensionAnswers, ComprehensionCheck};
use reqwest::StatusCode;
use serde_json::Value;
use std::collections::BTreeMap;

async fn practised(app: &TestApp) -> Client {
    let (c, _) = app.enrol().await;
    let (st, _) = c.call(Call::StartGame(Game::Practice)).await;
    assert_eq!(st, StatusCode::OK);
    play_game(&c, &app.study, Game::Practice, "practice", Play::Optimal).await;
    c
}

async fn check_of(c: &Client) -> ComprehensionCheck {
    let (st, v) = c.call(Call::Comprehension).await;
    assert_eq!(st, StatusCode::OK, "{v}");
    serde_json::from_value(v).unwrap()
}

/// Every question of the attempt answered wrongly.
fn wrong_answers(app: &TestApp, check: &ComprehensionCheck) -> ComprehensionAnswers {
    let plan = app.study.comprehension.as_ref().unwrap();
    let answers = check.items.iter().map(|q| (q.id.clone(), ((plan.items.iter().find(|i| i.id == q.id).unwrap().correct + 1) % q.options.len()) as u32)).collect();
    ComprehensionAnswers { attempt: check.attempt, answers }
}

async fn stage_of(c: &Client) -> String {
    let (_, me) = c.call(Call::Me).await;
    me["stage"].as_str().unwrap().to_string()
}

#[tokio::test]
async fn a_participant_who_answers_wrongly_once_passes_on_the_second_attempt() {
    let app = spawn_app().await;
    let plan = app.study.comprehension.clone().unwrap();
    let c = practised(&app).await;
    assert_eq!(stage_of(&c).await, "comprehension");
    let first = check_of(&c).await;
    assert_eq!((first.attempt, first.attempts_left, first.items.len()), (1, 2, plan.items.len()));
    assert!(first.items.iter().all(|q| q.section.is_none()), "no section before a wrong answer");
    // The first question wrong, the others right.
    let mut answers = right_answers(&first, &plan);
    let missed = plan.items[0].id.clone();
    answers.answers.insert(missed.clone(), ((plan.items[0].correct + 1) % plan.items[0].options.len()) as u32);
    let (st, r) = c.call(Call::AnswerComprehension(&answers)).await;
    assert_eq!(st, StatusCode::OK, "{r}");
    assert_eq!((r["passed"].as_bool(), r["screened_out"].as_bool(), r["attempts_left"].as_u64()), (Some(false), Some(false), Some(1)));
    assert_eq!(r["wrong"], serde_json::json!([missed]));
    assert_eq!(stage_of(&c).await, "comprehension");
    // The second attempt asks the missed question only, with the section that explains it.
    let second = check_of(&c).await;
    assert_eq!((second.attempt, second.attempts_left), (2, 1));
    assert_eq!(second.items.iter().map(|q| q.id.as_str()).collect::<Vec<_>>(), [missed.as_str()]);
    let section = second.items[0].section.as_ref().expect("the section is shown again");
    assert_eq!((section.id.as_str(), section.screen), (plan.items[0].section.as_str(), 3));
    let (st, r) = c.call(Call::AnswerComprehension(&right_answers(&second, &plan))).await;
    assert_eq!((st, r["passed"].as_bool()), (StatusCode::OK, Some(true)), "{r}");
    assert_eq!(stage_of(&c).await, "teaching");
    // Stored: every answer of every attempt, with its correctness and time.
    let db = app.db().await;
    let rows: Vec<(i64, String, i64, bool, Option<i64>)> =
        sqlx::query_as("SELECT attempt, item_id, answer, correct, ms FROM comprehension_answers ORDER BY attempt, item_id").fetch_all(&db).await.unwrap();
    assert_eq!(rows.len(), plan.items.len() + 1);
    assert_eq!(rows.iter().filter(|r| !r.3).count(), 1);
    assert!(rows.iter().all(|r| r.4.is_some_and(|ms| ms >= 0)), "{rows:?}");
    // Once passed, the check is over: another attempt is refused at the stage.
    let (st, e) = c.call(Call::AnswerComprehension(&ComprehensionAnswers { attempt: 3, answers: BTreeMap::new() })).await;
    assert_eq!((st, e["error"]["code"].as_str()), (StatusCode::CONFLICT, Some("wrong_stage")));
}

#[tokio::test]
async fn a_participant_who_fails_every_attempt_is_screened_out_and_never_counts_for_balance() {
    let (app, _dir) = app_with_study(|s| {
        s.replacen("completion_url = \"\"", "completion_url = \"https://app.prolific.com/submissions/complete?cc=DONE42\"", 1)
            .replacen("max_attempts = 2", "max_attempts = 2\nscreened_out_code = \"SCREEN7\"", 1)
            // Anonymous participants, as in a lab: on Prolific a platform id is required by default.
            .replacen("lab_mode = false", "lab_mode = false\nrequire_platform_id = false", 1)
    })
    .await;
    let c = practised(&app).await;
    let condition = {
        let (_, me) = c.call(Call::Me).await;
        me["condition"].as_str().unwrap().to_string()
    };
    for attempt in 1..=2 {
        let check = check_of(&c).await;
        assert_eq!(check.attempt, attempt);
        let (st, r) = c.call(Call::AnswerComprehension(&wrong_answers(&app, &check))).await;
        assert_eq!(st, StatusCode::OK, "{r}");
        assert_eq!(r["screened_out"].as_bool(), Some(attempt == 2), "{r}");
        if attempt == 2 {
            assert_eq!(r["completion_code"], "SCREEN7");
            assert_eq!(r["redirect_url"], "https://app.prolific.com/submissions/complete?cc=SCREEN7");
        }
    }
    assert_eq!(stage_of(&c).await, "screened_out");
    // Nothing more of the study: the check, the rounds and the completion are refused.
    for call in [Call::Comprehension, Call::Teaching(0), Call::Complete] {
        let (st, e) = c.call(call).await;
        assert_eq!((st, e["error"]["code"].as_str()), (StatusCode::CONFLICT, Some("wrong_stage")), "{}: {e}", call.path());
    }
    let (st, e) = c.call(Call::AnswerComprehension(&ComprehensionAnswers { attempt: 3, answers: BTreeMap::new() })).await;
    assert_eq!((st, e["error"]["code"].as_str()), (StatusCode::CONFLICT, Some("wrong_stage")), "{e}");
    // The page asks to return the submission, with the platform's screened-out code.
    let token = c.token.clone().unwrap();
    let page = app.http.get(format!("{}/study/screened-out", app.base)).header("cookie", format!("coteach_session={token}")).send().await.unwrap();
    let body = page.text().await.unwrap();
    assert!(body.contains("return your submission") && body.contains("SCREEN7") && body.contains("cc=SCREEN7"), "{body}");
    // Not counted for balance or the Latin square: the next participants fill the condition.
    let db = app.db().await;
    let counted: Option<i64> = sqlx::query_scalar("SELECT n FROM assigned_counts WHERE condition = ?").bind(&condition).fetch_optional(&db).await.unwrap();
    assert_eq!(counted, None, "a screened-out participant takes no place");
    let conditions = app.study.conditions.len();
    let mut got = Vec::new();
    for _ in 0..conditions {
        let (_, v) = app.enrol().await;
        got.push(v["condition"].as_str().unwrap().to_string());
    }
    assert!(got.contains(&condition), "{condition} is assigned again: {got:?}");
}

#[tokio::test]
async fn answers_outside_the_stage_or_out_of_turn_are_refused_and_a_double_counts_once() {
    let app = spawn_app().await;
    let plan = app.study.comprehension.clone().unwrap();
    let (fresh, _) = app.enrol().await;
    // Before the practice is played: the stage comes before the body.
    let (st, e) = fresh.call(Call::Comprehension).await;
    assert_eq!((st, e["error"]["code"].as_str()), (StatusCode::CONFLICT, Some("wrong_stage")));
    let raw = fresh.api.request(Call::AnswerComprehension(&ComprehensionAnswers { attempt: 1, answers: BTreeMap::new() })).body("not json").send().await.unwrap();
    assert_eq!(raw.status(), StatusCode::CONFLICT);

    let c = practised(&app).await;
    let check = check_of(&c).await;
    // A missing question, an option out of range, an unknown question: 422, nothing stored.
    let mut missing = right_answers(&check, &plan);
    missing.answers.remove(&plan.items[1].id);
    let mut out_of_range = right_answers(&check, &plan);
    out_of_range.answers.insert(plan.items[0].id.clone(), 9);
    let mut unknown = right_answers(&check, &plan);
    unknown.answers.insert("colour".into(), 0);
    for bad in [missing, out_of_range, unknown] {
        let (st, e) = c.call(Call::AnswerComprehension(&bad)).await;
        assert_eq!((st, e["error"]["code"].as_str()), (StatusCode::UNPROCESSABLE_ENTITY, Some("invalid_answers")), "{e}");
    }
    // An attempt number that is not the next one.
    let mut ahead = wrong_answers(&app, &check);
    ahead.attempt = 2;
    let (st, e) = c.call(Call::AnswerComprehension(&ahead)).await;
    assert_eq!((st, e["error"]["code"].as_str()), (StatusCode::CONFLICT, Some("wrong_attempt")));
    let db = app.db().await;
    let stored = || async { sqlx::query_scalar::<_, i64>("SELECT COUNT(*) FROM comprehension_answers").fetch_one(&db).await.unwrap() };
    assert_eq!(stored().await, 0);
    // The same wrong attempt sent twice at once: counted once, both answered alike.
    let wrong = wrong_answers(&app, &check);
    let (a, b) = tokio::join!(c.call(Call::AnswerComprehension(&wrong)), c.call(Call::AnswerComprehension(&wrong)));
    assert_eq!((a.0, b.0), (StatusCode::OK, StatusCode::OK), "{} / {}", a.1, b.1);
    assert_eq!(a.1, b.1);
    assert_eq!(a.1["attempts_left"], 1, "one attempt used, not two");
    assert_eq!(stored().await, plan.items.len() as i64);
    // Sent again later with other answers: refused, the stored attempt stands.
    let (st, e) = c.call(Call::AnswerComprehension(&right_answers(&check, &plan))).await;
    assert_eq!((st, e["error"]["code"].as_str()), (StatusCode::CONFLICT, Some("wrong_attempt")), "{e}");
    let again: Value = c.call(Call::AnswerComprehension(&wrong)).await.1;
    assert_eq!(again, a.1);
}
