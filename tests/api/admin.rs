//! The admin summary against a dataset the test made.

use crate::common::*;
use reqwest::StatusCode;

#[tokio::test]
async fn summary_counts_and_performance() {
    let app = spawn_app().await;
    let mut done = Vec::new();
    for i in 0..5 {
        let (c, v) = app.enrol().await;
        if i < 3 {
            run_participant(&c, &app.study, if i == 0 { Play::Greedy } else { Play::Optimal }).await;
            done.push(v["condition"].as_str().unwrap().to_string());
        }
    }
    let admin = app.client(Some(ADMIN_TOKEN));
    let (st, s) = admin.get("/api/v1/admin/summary").await;
    assert_eq!(st, StatusCode::OK, "{s}");
    assert_eq!(s["participants"], 5);
    let conds = s["conditions"].as_array().unwrap();
    assert_eq!(conds.len(), 4);
    let total: u64 = conds.iter().map(|c| c["total"].as_u64().unwrap()).sum();
    let completed: u64 = conds.iter().map(|c| c["completed"].as_u64().unwrap()).sum();
    let active: u64 = conds.iter().map(|c| c["active"].as_u64().unwrap()).sum();
    assert_eq!((total, completed, active), (5, 3, 2));
    assert!(s["balance"]["spread"].as_u64().unwrap() <= 1);
    // The ratios the summary reports are those of the stored games.
    let db = app.db().await;
    for c in conds {
        let name = c["condition"].as_str().unwrap();
        let ratios: Vec<f64> = sqlx::query_scalar(
            "SELECT AVG(g.performance_ratio) FROM games g JOIN participants p ON p.id = g.participant_id
             WHERE p.condition = ? AND g.round >= 0 AND g.performance_ratio IS NOT NULL GROUP BY p.id",
        )
        .bind(name)
        .fetch_all(&db)
        .await
        .unwrap();
        assert_eq!(c["performance_ratio"]["n"], ratios.len());
        if let Some(&r) = ratios.first() {
            assert!((c["performance_ratio"]["mean"].as_f64().unwrap() - r).abs() < 1e-12);
        }
    }
}
