//! Group commit and live games in memory (issue 14): a turn is answered only once the
//! batch holding it has committed, a batch that cannot commit leaves nothing behind (in the
//! database or in the server's memory), and one database file has one server.

use crate::common::*;
use crate::restart::{serve_command, start_server, start_server_with};
use reqwest::StatusCode;
use serde_json::Value;
use sqlx::sqlite::{SqliteConnectOptions, SqlitePool};
use std::collections::HashMap;

#[test]
fn a_second_server_on_the_same_database_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let mut first = start_server(dir.path());
    let out = serve_command(dir.path(), &[]).output().unwrap();
    assert!(!out.status.success(), "a second server on the same file must not start");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("another coteach process is serving"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    // A killed server leaves no lock behind: the OS drops it with the process.
    first.child.kill().unwrap();
    first.child.wait().unwrap();
    let mut again = start_server(dir.path());
    again.child.kill().unwrap();
    again.child.wait().unwrap();
}

/// One participant's practice game, played until the server refuses a turn.
async fn play_until_refused(c: Client, study: coteach::study::Study) -> (String, Vec<(u64, String)>, Option<(StatusCode, Value)>) {
    let (_, me) = c.call(Call::Me).await;
    let code = me["participant_id"].as_str().unwrap_or_default().to_string();
    let mut acked = Vec::new();
    let (st, g) = c.call(Call::StartGame(Game::Practice)).await;
    if st != StatusCode::OK {
        return (code, acked, Some((st, g)));
    }
    let g: coteach::api::GameState = wire(&g);
    let (mut counts, mut steps_left, mut turn) = (g.counts, g.steps_left as u32, g.turn as u64);
    loop {
        let action = choose(&study, "practice", &counts, steps_left, Play::Optimal);
        let (st, a) = c.call(Call::Turn(Game::Practice, &a_turn_ms(turn, &action, 700.0))).await;
        if st != StatusCode::OK {
            return (code, acked, Some((st, a)));
        }
        acked.push((turn, action));
        let answer: coteach::api::TurnAnswer = wire(&a);
        if answer.done {
            return (code, acked, None);
        }
        (counts, steps_left, turn) = (answer.counts, answer.steps_left, turn + 1);
    }
}

#[tokio::test]
async fn a_batch_that_cannot_commit_leaves_nothing_in_the_database_or_in_memory() {
    let dir = tempfile::tempdir().unwrap();
    // Room for the schema, the study version's kept file and bundle (about 68 pages in all)
    // and a few dozen participants' rows, not for all their turns.
    let mut server = start_server_with(dir.path(), &[], &[("COTEACH_MAX_PAGES", "70")]);
    let anon = Client::new(server.base.clone(), None, reqwest::Client::new());
    let study = coteach::study::Study::from_path(&repo_file("study.toml")).unwrap();
    let mut clients = Vec::new();
    for _ in 0..400 {
        let (st, v) = anon.call(Call::Enrol(&consenting())).await;
        if st != StatusCode::CREATED {
            assert_eq!(st, StatusCode::SERVICE_UNAVAILABLE, "{v}");
            break;
        }
        clients.push(anon.with_token(Some(v["token"].as_str().unwrap().to_string())));
    }
    assert!(clients.len() >= 8, "the cap leaves room for some participants ({})", clients.len());
    // Everyone plays at once, so that the refused turns share batches with others.
    let runs = futures::future::join_all(clients.iter().cloned().map(|c| tokio::spawn(play_until_refused(c, study.clone())))).await;
    let runs: Vec<_> = runs.into_iter().map(Result::unwrap).collect();
    let refused: Vec<_> = runs.iter().filter_map(|r| r.2.clone()).collect();
    assert!(!refused.is_empty(), "the database filled up while they played");
    for (st, e) in &refused {
        assert_eq!(*st, StatusCode::SERVICE_UNAVAILABLE, "{e}");
        assert_eq!(e["error"]["code"], "unavailable", "{e}");
    }
    let db = SqlitePool::connect_with(SqliteConnectOptions::new().filename(dir.path().join("study.db")).read_only(true)).await.unwrap();
    let rows: Vec<(String, i64, String)> =
        sqlx::query_as("SELECT p.code, t.turn, t.human FROM turns t JOIN games g ON g.id = t.game_id JOIN participants p ON p.id = g.participant_id WHERE g.round = -1")
            .fetch_all(&db)
            .await
            .unwrap();
    let mut stored: HashMap<String, Vec<(u64, String)>> = HashMap::new();
    for (code, turn, human) in rows {
        stored.entry(code).or_default().push((turn as u64, human));
    }
    for (c, (code, acked, _)) in clients.iter().zip(&runs) {
        let mut s = stored.remove(code).unwrap_or_default();
        s.sort();
        // Acknowledged means stored; refused means not stored (the lost batch undid it).
        assert_eq!(&s, acked, "participant {code}: stored turns are exactly the acknowledged ones");
        // The game as the server holds it in memory agrees with the database.
        let (st, g) = c.call(Call::Game(Game::Practice)).await;
        if st == StatusCode::OK && g["done"] == false {
            assert_eq!(g["turn"].as_u64(), Some(acked.len() as u64), "participant {code}: the live game did not move on a turn that was not stored: {g}");
            assert_eq!(g["history"].as_array().map(|h| h.len()), Some(acked.len()), "{g}");
        }
    }
    let off: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM games g WHERE g.turn != (SELECT COUNT(*) FROM turns t WHERE t.game_id = g.id)").fetch_one(&db).await.unwrap();
    assert_eq!(off, 0, "each game's turn counter agrees with its stored turns");
    let check: String = sqlx::query_scalar("PRAGMA integrity_check").fetch_one(&db).await.unwrap();
    assert_eq!(check, "ok");
    server.child.kill().unwrap();
    server.child.wait().unwrap();
}
