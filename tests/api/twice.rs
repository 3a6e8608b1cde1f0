//! Every state-changing request sent twice at the same moment (a double click, a client
//! that retries before the first answer came back): one success and one 409, or the same
//! idempotent answer twice; never a 5xx, and the rows are as after one request.

use crate::common::*;
use reqwest::StatusCode;
use serde_json::Value;

const PARTICIPANTS: usize = 20;

/// The two answers of one pair: at least one is `ok`; the other is the same answer or a 409.
fn one_success(what: &str, pair: [(StatusCode, Value); 2], ok: StatusCode) -> Value {
    for (st, v) in &pair {
        assert!(!st.is_server_error(), "{what}: {st} {v}");
    }
    let [a, b] = pair;
    match (a.0 == ok, b.0 == ok) {
        (true, true) => {
            assert_eq!(a.1, b.1, "{what}: both succeeded, so both answers are the same");
            a.1
        }
        (true, false) | (false, true) => {
            let (win, lose) = if a.0 == ok { (a, b) } else { (b, a) };
            assert_eq!(lose.0, StatusCode::CONFLICT, "{what}: {}", lose.1);
            assert_eq!(lose.1["error"]["code"], "wrong_stage", "{what}: {}", lose.1);
            win.1
        }
        (false, false) => panic!("{what}: neither succeeded: {} {} / {} {}", a.0, a.1, b.0, b.1),
    }
}

async fn call_twice(c: &Client, call: Call<'_>, ok: StatusCode) -> Value {
    let pair = tokio::join!(c.call(call), c.call(call));
    one_success(&call.path(), [pair.0, pair.1], ok)
}

/// A whole run with every state-changing request doubled; returns the completion code.
async fn run_doubled(c: &Client, study: &coteach::study::Study) -> String {
    call_twice(c, Call::StartGame(Game::Practice), StatusCode::OK).await;
    let last = play_game(c, study, Game::Practice, "practice", Play::Optimal).await;
    assert_eq!(last["performance_ratio"], 1.0);
    if let Some(plan) = &study.comprehension {
        let (_, check) = c.call(Call::Comprehension).await;
        let answers = coteach::api::client::right_answers(&serde_json::from_value(check).unwrap(), plan);
        let r = call_twice(c, Call::AnswerComprehension(&answers), StatusCode::OK).await;
        assert_eq!(r["passed"], true, "{r}");
    }
    let (_, me) = c.call(Call::Me).await;
    let configurations = configurations(c).await;
    for r in me["rounds"].as_array().unwrap() {
        let i = r["index"].as_u64().unwrap() as usize;
        let cfg = configurations[i].as_str();
        let (st, t) = c.call(Call::Teaching(i)).await;
        assert_eq!(st, StatusCode::OK, "{t}");
        if t["kind"] == "demonstrations" {
            for (j, d) in wire::<api::TeachingMaterial>(&t).demonstrations().iter().enumerate() {
                // A play's events happen once each (a second start would be a second play).
                let (start, end) = api::client::whole_play(j as i64, d.steps.len());
                for e in [start, end] {
                    let (st, v) = c.call(Call::Play(i, &e)).await;
                    assert_eq!(st, StatusCode::NO_CONTENT, "{v}");
                }
                call_twice(c, Call::Viewed(i, &viewing(j as i64)), StatusCode::NO_CONTENT).await;
            }
        }
        call_twice(c, Call::StartGame(Game::Round(i)), StatusCode::OK).await;
        play_game(c, study, Game::Round(i), cfg, Play::Optimal).await;
        let option = option_for(c, study, i, cfg).await;
        call_twice(c, Call::ChooseStrategy(i, &choosing(option)), StatusCode::NO_CONTENT).await;
    }
    call_twice(c, Call::AnswerSurvey(&answering(all_answers(study, 5))), StatusCode::NO_CONTENT).await;
    let done = call_twice(c, Call::Complete, StatusCode::OK).await;
    done["completion_code"].as_str().unwrap().to_string()
}

#[tokio::test]
async fn every_state_change_sent_twice_at_once_succeeds_once() {
    let app = spawn_app().await;
    let mut runs = Vec::new();
    for _ in 0..PARTICIPANTS {
        let (c, v) = app.enrol().await;
        let study = app.study.clone();
        let code = v["participant_id"].as_str().unwrap().to_string();
        runs.push(tokio::spawn(async move { (code, run_doubled(&c, &study).await) }));
    }
    let mut completed = Vec::new();
    for r in runs {
        completed.push(r.await.unwrap());
    }
    let db = app.db().await;
    let rounds = app.study.configurations.len() as i64;
    for (code, completion_code) in completed {
        let (condition, stored_code, games, strategy, survey, views): (String, Option<String>, i64, i64, i64, i64) = sqlx::query_as(
            "SELECT p.condition, p.completion_code,
                    (SELECT COUNT(*) FROM games g WHERE g.participant_id = p.id),
                    (SELECT COUNT(*) FROM strategy_answers s WHERE s.participant_id = p.id),
                    (SELECT COUNT(*) FROM survey_answers a WHERE a.participant_id = p.id),
                    (SELECT COUNT(*) FROM demonstration_views v WHERE v.participant_id = p.id)
             FROM participants p WHERE p.code = ? AND p.stage = 'done'",
        )
        .bind(&code)
        .fetch_one(&db)
        .await
        .unwrap();
        assert_eq!(stored_code.as_deref(), Some(completion_code.as_str()), "{code}: the code the participant was given is the stored one");
        assert_eq!(games, rounds + 1, "{code}: practice and one game a round");
        assert_eq!(strategy, rounds, "{code}");
        assert_eq!(survey as usize, app.study.survey.items.len(), "{code}");
        // As in a_full_run_works_in_every_condition: one row per demonstration, or per score sheet.
        assert_eq!(views, if condition == "explicit" { 4 } else { 6 }, "{code} ({condition})");
    }
    let off: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM games g WHERE g.turn != (SELECT COUNT(*) FROM turns t WHERE t.game_id = g.id)").fetch_one(&db).await.unwrap();
    assert_eq!(off, 0, "every game's turn count matches its stored turns");
}
