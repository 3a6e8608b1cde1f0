//! The dashboard refreshes its figures by a script instead of reloading itself, from
//! `GET /admin/figures` (the experimenter's only), and shows the time to finish.

use crate::common::*;
use reqwest::StatusCode;
use sqlx::sqlite::{SqliteConnectOptions, SqlitePool};

#[tokio::test]
async fn the_dashboard_fetches_its_figures_again_instead_of_reloading() {
    let app = spawn_app().await;
    let mut finishers = Vec::new();
    for _ in 0..2 {
        let (c, v) = app.enrol().await;
        run_participant(&c, &app.study, Play::Optimal).await;
        finishers.push(v["participant_id"].as_str().unwrap().to_string());
    }
    let (in_study, _) = app.enrol().await;
    finish_practice(&in_study, &app.study).await;
    // The two finishers took 10 and 30 minutes, as the database says.
    let db = SqlitePool::connect_with(SqliteConnectOptions::new().filename(app.db_path())).await.unwrap();
    for (code, minutes) in finishers.iter().zip([10, 30]) {
        sqlx::query("UPDATE participants SET created_at = strftime('%Y-%m-%dT%H:%M:%fZ', completed_at, ?) WHERE code = ?")
            .bind(format!("-{minutes} minutes"))
            .bind(code)
            .execute(&db)
            .await
            .unwrap();
    }

    let r = app.http.get(format!("{}/admin", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    let page = r.text().await.unwrap();
    assert!(!page.contains("http-equiv"), "no meta refresh");
    assert!(page.contains("<script type=\"module\" src=\"/static/admin-dashboard.js\"></script>"));
    assert!(page.contains("id=\"figures-status\" role=\"status\""));
    // Median of 10 and 30 minutes, the 90th percentile the nearest rank.
    assert!(page.contains("median <strong>20 min 00 s</strong>, 90th percentile <strong>30 min 00 s</strong>, n = 2"), "{page}");

    let r = app.http.get(format!("{}/admin/figures", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    assert!(r.headers()["content-type"].to_str().unwrap().starts_with("text/html"));
    let fragment = r.text().await.unwrap();
    for part in ["enrolment", "live", "results"] {
        let at = format!("<section id=\"{part}\" data-part data-summary=\"");
        assert!(fragment.contains(&at) && page.contains(&at), "{part}");
    }
    assert!(fragment.contains("data-summary=\"Live monitor: 1 active, 0 idle\""), "{fragment}");
    assert!(fragment.contains("data-summary=\"Results: n = 2 completers\""), "{fragment}");
    assert!(!fragment.contains("<html") && !fragment.contains("Pareto"), "only the parts that change");
    // The page carries the parts the script fetches (the results: the live monitor's idle
    // times may have moved on by a second).
    let results = |html: &str| {
        let at = &html[html.find("<section id=\"results\"").unwrap()..];
        at[..at.find("</section>").unwrap()].to_string()
    };
    assert_eq!(results(&page), results(&fragment));

    // A stranger's fetch is refused with 401, not sent to the login page.
    let r = app.http.get(format!("{}/admin/figures", app.base)).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
}
