//! Whole participant runs through the JSON API, checked against the stored rows.

use crate::common::*;
use reqwest::StatusCode;
use std::collections::BTreeMap;

#[tokio::test]
async fn a_full_run_works_in_every_condition() {
    let app = spawn_app().await;
    let mut conditions = Vec::new();
    for _ in 0..4 {
        let (c, v) = app.enrol().await;
        conditions.push(v["condition"].as_str().unwrap().to_string());
        let me = run_participant(&c, &app.study, Play::Optimal).await;
        assert_eq!(me["progress"], 1.0);
    }
    conditions.sort();
    // Four arrivals, each to the emptiest condition: one in each.
    assert_eq!(conditions, ["easy", "explicit", "hard", "medium"]);

    let db = app.db().await;
    let per: Vec<(String, i64, i64, i64, i64)> = sqlx::query_as(
        "SELECT p.condition,
                (SELECT COUNT(*) FROM games g WHERE g.participant_id = p.id AND g.done = 1),
                (SELECT COUNT(*) FROM strategy_answers s WHERE s.participant_id = p.id AND s.correct = 1),
                (SELECT COUNT(*) FROM survey_answers a WHERE a.participant_id = p.id),
                (SELECT COUNT(*) FROM demonstration_views v WHERE v.participant_id = p.id)
         FROM participants p WHERE p.completed_at IS NOT NULL AND p.stage = 'done' ORDER BY p.condition",
    )
    .fetch_all(&db)
    .await
    .unwrap();
    assert_eq!(per.len(), 4);
    for (cond, games, correct, survey, views) in &per {
        assert_eq!(*games, 5, "{cond}: practice + 4 rounds");
        assert_eq!(*correct, 4, "{cond}");
        assert_eq!(*survey as usize, app.study.survey.items.len(), "{cond}");
        let expect_views = match cond.as_str() {
            // One score-sheet view per round.
            "explicit" => 4,
            // divide_by_kind 3 + robot_leads 1 + human_solo 1 + robot_solo 1 at k >= 2.
            _ => 6,
        };
        assert_eq!(*views, expect_views, "{cond}");
    }
    // Every round game was played optimally: ratio 1.0, score = optimal.
    let ratios: Vec<(String, f64, f64, f64)> =
        sqlx::query_as("SELECT configuration, score, optimal_score, performance_ratio FROM games WHERE round >= 0").fetch_all(&db).await.unwrap();
    assert_eq!(ratios.len(), 16);
    for (cfg, score, optimal, ratio) in ratios {
        assert_eq!(ratio, 1.0, "{cfg}");
        assert_eq!(score, optimal);
        let expect = match cfg.as_str() {
            "divide_by_kind" => 15.0,
            _ => 9.0,
        };
        assert_eq!(optimal, expect, "{cfg}");
    }
    // Each turn row's score is the running sum of its game's rewards.
    let turns: Vec<(i64, i64, f64, f64)> = sqlx::query_as("SELECT game_id, turn, reward, score FROM turns ORDER BY game_id, turn").fetch_all(&db).await.unwrap();
    let mut running: BTreeMap<i64, f64> = BTreeMap::new();
    for (g, _, reward, score) in &turns {
        let s = running.entry(*g).or_default();
        *s += reward;
        assert!((*s - score).abs() < 1e-9);
    }
    // Platform ids were not given: none stored.
    let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM platform_ids").fetch_one(&db).await.unwrap();
    assert_eq!(n, 0);
}

#[tokio::test]
async fn forty_concurrent_arrivals_stay_balanced() {
    let app = spawn_app().await;
    let mut tasks = Vec::new();
    for _ in 0..40 {
        let c = app.client(None);
        tasks.push(tokio::spawn(async move { c.call(Call::Enrol(&consenting())).await }));
    }
    let mut by_condition: BTreeMap<String, usize> = BTreeMap::new();
    for t in tasks {
        let (st, v) = t.await.unwrap();
        assert_eq!(st, StatusCode::CREATED);
        *by_condition.entry(v["condition"].as_str().unwrap().into()).or_default() += 1;
    }
    assert_eq!(by_condition.len(), 4);
    let max = by_condition.values().max().unwrap();
    let min = by_condition.values().min().unwrap();
    assert!(max - min <= 1, "{by_condition:?}");
    let db = app.db().await;
    let stored: Vec<(String, i64)> = sqlx::query_as("SELECT condition, COUNT(*) FROM participants GROUP BY condition").fetch_all(&db).await.unwrap();
    let stored: BTreeMap<String, usize> = stored.into_iter().map(|(c, n)| (c, n as usize)).collect();
    assert_eq!(stored, by_condition);
    // Latin-square rows go round within each condition: 10 participants, 4 rows.
    let rows: Vec<(String, i64, i64)> = sqlx::query_as("SELECT condition, latin_row, COUNT(*) FROM participants GROUP BY condition, latin_row").fetch_all(&db).await.unwrap();
    for (cond, _, n) in rows {
        assert!((2..=3).contains(&n), "{cond}: {n}");
    }
}

#[tokio::test]
async fn bad_play_scores_below_optimal() {
    let app = spawn_app().await;
    let (c, _) = app.enrol().await;
    run_participant(&c, &app.study, Play::Greedy).await;
    let db = app.db().await;
    let ratios: Vec<(String, f64, f64)> = sqlx::query_as("SELECT configuration, score, performance_ratio FROM games WHERE round >= 0").fetch_all(&db).await.unwrap();
    assert_eq!(ratios.len(), 4);
    assert!(ratios.iter().all(|r| r.2 <= 1.0 + 1e-12));
    assert!(ratios.iter().any(|r| r.2 < 0.99), "{ratios:?}");
    // An idle human scores below optimal in round 0, whichever configuration the Latin
    // square puts first: no configuration is won by waiting.
    let (c, v) = app.enrol().await;
    finish_practice(&c, &app.study).await;
    let rounds = v["rounds"].as_array().unwrap();
    let first = rounds[0]["configuration"].as_str().unwrap();
    watch_teaching(&c, 0).await;
    c.call(Call::StartGame(Game::Round(0))).await;
    let last = play_game(&c, &app.study, Game::Round(0), first, Play::Idle).await;
    assert!(last["performance_ratio"].as_f64().unwrap() < 1.0, "{last}");
}

#[tokio::test]
async fn duplicate_and_out_of_order_turns_are_answered_as_spec_says() {
    let app = spawn_app().await;
    let (c, _) = app.enrol().await;
    c.call(Call::StartGame(Game::Practice)).await;
    let g = Game::Practice;
    // A future turn.
    let (st, e) = c.call(Call::Turn(g, &a_turn(1, "duck"))).await;
    assert_eq!((st, e["error"]["code"].as_str()), (StatusCode::CONFLICT, Some("wrong_turn")));
    let (st, first) = c.call(Call::Turn(g, &a_turn_ms(0, "duck", 1200.0))).await;
    assert_eq!(st, StatusCode::OK);
    // The same turn again: the same answer, nothing stored twice.
    let (st, again) = c.call(Call::Turn(g, &a_turn_ms(0, "duck", 999.0))).await;
    assert_eq!(st, StatusCode::OK);
    assert_eq!(first, again);
    // The same turn with another action: refused.
    let (st, e) = c.call(Call::Turn(g, &a_turn(0, "lego"))).await;
    assert_eq!((st, e["error"]["code"].as_str()), (StatusCode::CONFLICT, Some("wrong_turn")));
    // A stale turn two behind. (Turn 1: the robot reaches for the last duck too: a collision.)
    let (_, collided) = c.call(Call::Turn(g, &a_turn(1, "duck"))).await;
    assert_eq!(collided["collision"], true, "{collided}");
    let (st, e) = c.call(Call::Turn(g, &a_turn(0, "duck"))).await;
    assert_eq!((st, e["error"]["code"].as_str()), (StatusCode::CONFLICT, Some("wrong_turn")));
    let db = app.db().await;
    let rows: Vec<(i64, String, Option<f64>)> = sqlx::query_as("SELECT turn, human, decision_ms FROM turns ORDER BY turn").fetch_all(&db).await.unwrap();
    assert_eq!(rows, vec![(0, "duck".into(), Some(1200.0)), (1, "duck".into(), None)]);
    let (turn, shown, received): (i64, String, String) =
        sqlx::query_as("SELECT g.turn, t.shown_at, t.received_at FROM games g JOIN turns t ON t.game_id = g.id WHERE t.turn = 0").fetch_one(&db).await.unwrap();
    assert_eq!(turn, 2);
    assert!(shown <= received);
    // Many copies of the same turn at once still store it once.
    let mut tasks = Vec::new();
    for _ in 0..8 {
        let c = c.clone();
        tasks.push(tokio::spawn(async move { c.call(Call::Turn(Game::Practice, &a_turn(2, "none"))).await }));
    }
    let mut answers = Vec::new();
    for task in tasks {
        let (st, a) = task.await.unwrap();
        assert_eq!(st, StatusCode::OK, "{a}");
        answers.push(a);
    }
    assert!(answers.windows(2).all(|w| w[0] == w[1]));
    let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM turns WHERE turn = 2").fetch_one(&db).await.unwrap();
    assert_eq!(n, 1);
    // That was the last step of the practice: the final answer carries the ratio, and a
    // resend after the stage moved on still gets it.
    assert_eq!(answers[0]["done"], true);
    assert!(answers[0]["performance_ratio"].is_number());
    let (st, again) = c.call(Call::Turn(g, &a_turn(2, "none"))).await;
    assert_eq!(st, StatusCode::OK);
    assert_eq!(again, answers[0]);
    let (st, e) = c.call(Call::Turn(g, &a_turn(3, "none"))).await;
    assert_eq!((st, e["error"]["code"].as_str()), (StatusCode::CONFLICT, Some("wrong_stage")));
}

#[tokio::test]
async fn a_returning_prolific_participant_resumes() {
    let app = spawn_app().await;
    let anon = app.client(None);
    let body = api::Enrolment { study_id: Some("S1".into()), session_id: Some("X9".into()), ..consenting_as("5f1a2b3c4d") };
    let (st, first) = anon.call(Call::Enrol(&body)).await;
    assert_eq!(st, StatusCode::CREATED);
    let c = app.client(first["token"].as_str());
    c.call(Call::StartGame(Game::Practice)).await;
    c.call(Call::Turn(Game::Practice, &a_turn(0, "duck"))).await;
    let (st, back) = anon.call(Call::Enrol(&body)).await;
    assert_eq!(st, StatusCode::OK, "{back}");
    assert_eq!(back["participant_id"], first["participant_id"]);
    assert_eq!(back["condition"], first["condition"]);
    assert_eq!(back["rounds"], first["rounds"]);
    let c2 = app.client(back["token"].as_str());
    let (_, g) = c2.call(Call::Game(Game::Practice)).await;
    assert_eq!(g["turn"], 1);
    let db = app.db().await;
    let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM participants").fetch_one(&db).await.unwrap();
    assert_eq!(n, 1);
    let ids: (String, String, Option<String>, String) = sqlx::query_as("SELECT prolific_pid, study_id, session_id, session_hash FROM platform_ids").fetch_one(&db).await.unwrap();
    // The platform session is kept only as its hash: what proves a return is never stored.
    assert_eq!(ids, ("5f1a2b3c4d".into(), "S1".into(), None, sha256_hex("X9")));
    // The participant's own row holds no platform id.
    let code: String = sqlx::query_scalar("SELECT code FROM participants").fetch_one(&db).await.unwrap();
    assert_ne!(code, "5f1a2b3c4d");
}

#[tokio::test]
async fn teaching_matches_the_bundle_and_opens_the_game() {
    let app = spawn_app().await;
    // Enrol until a demonstration condition and the explicit one are both seen.
    let mut seen = BTreeMap::new();
    while seen.len() < 4 {
        let (c, v) = app.enrol().await;
        seen.insert(v["condition"].as_str().unwrap().to_string(), (c, v));
    }
    let (c, v) = &seen["easy"];
    finish_practice(c, &app.study).await;
    let cfg = v["rounds"][0]["configuration"].as_str().unwrap();
    let (_, t) = c.call(Call::Teaching(0)).await;
    assert_eq!(t["kind"], "demonstrations");
    let n = t["demonstrations"].as_array().unwrap().len();
    let expect = if cfg == "divide_by_kind" { 3 } else { 1 };
    assert_eq!(n, expect, "{cfg} at k = 2");
    let d0 = &t["demonstrations"][0];
    assert!(d0["counts"]["duck"].is_u64() && d0["steps"][0]["human"].is_string());
    // The game stays shut until every demonstration was watched.
    let (st, e) = c.call(Call::StartGame(Game::Round(0))).await;
    assert_eq!((st, e["error"]["code"].as_str()), (StatusCode::CONFLICT, Some("wrong_stage")));
    watch_teaching(c, 0).await;
    let (st, g) = c.call(Call::StartGame(Game::Round(0))).await;
    assert_eq!(st, StatusCode::OK);
    let (st, g2) = c.call(Call::StartGame(Game::Round(0))).await;
    assert_eq!((st, &g2), (StatusCode::OK, &g), "starting twice is the same game");

    let (c, v) = &seen["explicit"];
    finish_practice(c, &app.study).await;
    let (st, e) = c.call(Call::StartGame(Game::Round(0))).await;
    assert_eq!(st, StatusCode::CONFLICT, "{e}");
    let (_, t) = c.call(Call::Teaching(0)).await;
    assert_eq!(t["kind"], "score_sheet");
    let cfg = app.study.configuration(v["rounds"][0]["configuration"].as_str().unwrap()).unwrap();
    assert_eq!(t["rewards"]["human"]["duck"], cfg.weights.human(0));
    assert_eq!(t["rewards"]["robot"]["lego"], cfg.weights.robot(1));
    assert_eq!(t["step_cost"], cfg.weights.step_cost());
    let (st, _) = c.call(Call::StartGame(Game::Round(0))).await;
    assert_eq!(st, StatusCode::OK);
    // The sheet stays available during the game.
    let (st, _) = c.call(Call::Teaching(0)).await;
    assert_eq!(st, StatusCode::OK);
}

#[tokio::test]
async fn strategy_options_are_shuffled_per_participant_and_stable() {
    let app = spawn_app().await;
    let (c, _) = app.enrol().await;
    finish_practice(&c, &app.study).await;
    watch_teaching(&c, 0).await;
    c.call(Call::StartGame(Game::Round(0))).await;
    let (_, me) = c.call(Call::Me).await;
    let cfg = me["rounds"][0]["configuration"].as_str().unwrap();
    play_game(&c, &app.study, Game::Round(0), cfg, Play::Optimal).await;
    let (_, a) = c.call(Call::Strategy(0)).await;
    let (_, b) = c.call(Call::Strategy(0)).await;
    assert_eq!(a, b);
    let texts: Vec<&str> = a["options"].as_array().unwrap().iter().map(|o| o["text"].as_str().unwrap()).collect();
    assert_eq!(texts.len(), 4);
    let mut sorted = texts.clone();
    sorted.sort();
    let mut expect: Vec<&str> = app.study.configurations.iter().map(|c| c.strategy.as_str()).collect();
    expect.sort();
    assert_eq!(sorted, expect);
    let wrong = app.study.configurations.iter().find(|c| c.name != cfg).unwrap().name.clone();
    let (st, _) = c.call(Call::ChooseStrategy(0, &choosing(&wrong))).await;
    assert_eq!(st, StatusCode::NO_CONTENT);
    let db = app.db().await;
    let (choice, correct, order): (String, bool, String) = sqlx::query_as("SELECT choice, correct, option_order FROM strategy_answers").fetch_one(&db).await.unwrap();
    assert_eq!((choice, correct), (wrong, false));
    let ids: Vec<String> = serde_json::from_str(&order).unwrap();
    let shown: Vec<&str> = a["options"].as_array().unwrap().iter().map(|o| o["id"].as_str().unwrap()).collect();
    assert_eq!(ids, shown);
    let (_, me) = c.call(Call::Me).await;
    assert_eq!((me["stage"].as_str(), me["round"].as_u64()), (Some("teaching"), Some(1)));
}
