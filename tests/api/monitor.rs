//! The live monitor: unfinished participants newest action first, with their stage and
//! round, those idle past the active window flagged, finished ones and long-gone ones out.

use crate::common::*;
use coteach::api::LiveMonitor;
use reqwest::StatusCode;
use sqlx::sqlite::{SqliteConnectOptions, SqlitePool};

#[tokio::test]
async fn the_live_monitor_shows_who_is_in_the_study_and_flags_the_idle() {
    let app = spawn_app().await;
    let (done, _) = app.enrol().await;
    run_participant(&done, &app.study, Play::Optimal).await;
    let (in_round, v_round) = app.enrol().await;
    finish_practice(&in_round, &app.study).await;
    watch_teaching(&in_round, 0).await;
    let (_, v_idle) = app.enrol().await;
    let (_, v_gone) = app.enrol().await;
    // Move two of them back in time: one idle past the 60-minute window, one past twice it.
    let db = SqlitePool::connect_with(SqliteConnectOptions::new().filename(app.db_path())).await.unwrap();
    let back = |code: String, minutes: i64| {
        let db = db.clone();
        async move {
            let t = coteach::store::minutes_ago(minutes as u32);
            sqlx::query("UPDATE participants SET last_seen_at = ? WHERE code = ?").bind(t).bind(code).execute(&db).await.unwrap();
        }
    };
    back(v_idle["participant_id"].as_str().unwrap().into(), 75).await;
    back(v_gone["participant_id"].as_str().unwrap().into(), 200).await;

    let (st, v) = app.client(Some(ADMIN_TOKEN)).get("/api/v1/admin/live").await;
    assert_eq!(st, StatusCode::OK, "{v}");
    let m: LiveMonitor = wire(&v);
    assert_eq!((m.active_window_minutes, m.active, m.idle), (60, 1, 1), "{v}");
    let codes: Vec<&str> = m.participants.iter().map(|p| p.participant_id.as_str()).collect();
    assert_eq!(codes, [v_round["participant_id"].as_str().unwrap(), v_idle["participant_id"].as_str().unwrap()], "newest first; finished and long gone left out");
    let (now, idle) = (&m.participants[0], &m.participants[1]);
    assert_eq!((now.stage.as_str(), now.round, now.idle), ("teaching", Some(0), false));
    assert!(now.seconds_since_last_action < 60);
    // Just enrolled: at the instructions, the first stage (issue 30).
    assert_eq!((idle.stage.as_str(), idle.round, idle.idle), ("instructions", None, true));
    assert!((75 * 60..76 * 60).contains(&idle.seconds_since_last_action), "{}", idle.seconds_since_last_action);

    // The dashboard shows the same, and the monitor is the experimenter's only.
    let r = app.http.get(format!("{}/admin", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap();
    let html = r.text().await.unwrap();
    let live = &html[html.find("id=\"live\"").unwrap()..];
    let live = &live[..live.find("</section>").unwrap()];
    assert!(live.contains(now.participant_id.as_str()) && live.contains(idle.participant_id.as_str()));
    assert!(live.contains("idle longer than 60 min"));
    // The export links follow the dashboard's filter.
    let r = app.http.get(format!("{}/admin?simulated=include&version=all", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap();
    let html = r.text().await.unwrap();
    for file in ["rounds.csv", "datapackage.json", "coteach-export.zip", "prolific_approvals.csv"] {
        let at = html.find(&format!("/admin/export/{file}?")).map(|i| &html[i..i + 80]);
        assert!(at.is_some_and(|a| a.contains("simulated=include&#38;version=all") || a.contains("simulated=include&amp;version=all")), "{file}: {at:?}");
    }
    let (st, _) = app.client(None).get("/api/v1/admin/live").await;
    assert_eq!(st, StatusCode::UNAUTHORIZED);
}
