//! The analysis scripts shipped with the exports (`analysis.py`, `analysis.R`) reproduce the
//! server's results from the CSV files alone: run on an exported simulated study, their
//! numbers equal `/api/v1/admin/results` to 1e-6 (the mixed model to 1e-4).

use crate::common::*;
use coteach::simulate::driver;
use coteach::simulate::{BotKind, SimConfig};
use serde_json::Value;
use std::process::Command;

fn close(a: &Value, b: &Value, tol: f64, what: &str) {
    match (a.as_f64(), b.as_f64()) {
        (Some(x), Some(y)) => assert!((x - y).abs() <= tol * (1.0 + y.abs()), "{what}: script {x} vs server {y}"),
        _ => assert!(a.is_null() == b.is_null() || (a.as_f64().is_none() && b.is_null()), "{what}: script {a} vs server {b}"),
    }
}

fn same_descriptive(script: &Value, server: &Value, what: &str) {
    assert_eq!(script["n"], server["n"], "{what}: n");
    for k in ["mean", "sd", "se", "median", "ci_low", "ci_high"] {
        close(&script[k], &server[k], 1e-6, &format!("{what}.{k}"));
    }
}

fn compare(script: &Value, server: &Value, who: &str) {
    assert_eq!(script["n"], server["n"], "{who}: completers");
    let (ha, hb) = (script["hypotheses"].as_array().unwrap(), server["hypotheses"].as_array().unwrap());
    assert_eq!(ha.len(), hb.len(), "{who}: the declared hypotheses");
    for (a, b) in script["conditions"].as_array().unwrap().iter().zip(server["conditions"].as_array().unwrap()) {
        assert_eq!(a["condition"], b["condition"], "{who}: condition order");
        let c = b["condition"].as_str().unwrap();
        same_descriptive(&a["performance_ratio"], &b["performance_ratio"], &format!("{who} {c} ratio"));
        same_descriptive(&a["strategy_accuracy"], &b["strategy_accuracy"], &format!("{who} {c} accuracy"));
        for pair in b["scales"].as_array().unwrap() {
            let scale = pair[0].as_str().unwrap();
            same_descriptive(&a["scales"][scale], &pair[1], &format!("{who} {c} {scale}"));
        }
    }
    for (a, b) in script["hypotheses"].as_array().unwrap().iter().zip(server["hypotheses"].as_array().unwrap()) {
        let id = b["id"].as_str().unwrap();
        assert_eq!(a["id"], b["id"]);
        for (ga, gb) in a["groups"].as_array().unwrap().iter().zip(b["groups"].as_array().unwrap()) {
            same_descriptive(ga, &gb[1], &format!("{who} {id} group {}", gb[0]));
        }
        assert_eq!(a["primary"].is_null(), b["primary"].is_null(), "{who} {id}: primary test");
        if !b["primary"].is_null() {
            for k in ["estimate", "ci_low", "ci_high", "t", "df", "p_one_sided", "p_adjusted"] {
                close(&a["primary"][k], &b["primary"][k], 1e-6, &format!("{who} {id} primary {k}"));
            }
            assert_eq!(a["primary"]["as_predicted"], b["primary"]["as_predicted"]);
        }
        assert_eq!(a["supported"], b["supported"], "{who} {id}: supported");
        let (ca, cb) = (a["comparisons"].as_array().unwrap(), b["comparisons"].as_array().unwrap());
        assert_eq!(ca.len(), cb.len(), "{who} {id}: comparisons");
        for (x, y) in ca.iter().zip(cb) {
            let test = y["test"].as_str().unwrap();
            assert_eq!(x["test"], y["test"], "{who} {id}");
            let (wa, wb) = (x["weights"].as_array().unwrap(), y["weights"].as_array().unwrap());
            assert_eq!(wa.len(), wb.len(), "{who} {id} {test}: weights");
            for (u, v) in wa.iter().zip(wb) {
                assert_eq!(u[0], v[0], "{who} {id} {test}: weighted condition");
                close(&u[1], &v[1], 1e-12, &format!("{who} {id} {test}: weight"));
            }
            for (part, keys) in [
                ("contrast", &["estimate", "ci_low", "ci_high", "t", "df", "p_one_sided"][..]),
                ("effect", &["estimate", "se", "ci_low", "ci_high", "df"][..]),
                ("two_groups", &["welch_t", "welch_df", "welch_p", "hedges_g", "mann_whitney_u", "mann_whitney_p", "rank_biserial"][..]),
            ] {
                assert_eq!(x[part].is_null(), y[part].is_null(), "{who} {id} {test}: {part}");
                for k in keys {
                    if !y[part].is_null() {
                        close(&x[part][k], &y[part][k], 1e-6, &format!("{who} {id} {test} {part}.{k}"));
                    }
                }
            }
            assert_eq!(x["effect"]["kind"], y["effect"]["kind"], "{who} {id} {test}");
        }
        assert_eq!(a["many_groups"].is_null(), b["many_groups"].is_null(), "{who} {id}: many_groups");
        if !b["many_groups"].is_null() {
            for k in ["anova_f", "anova_p", "eta_squared", "kruskal_h", "kruskal_p", "epsilon_squared"] {
                close(&a["many_groups"][k], &b["many_groups"][k], 1e-6, &format!("{who} {id} many_groups.{k}"));
            }
        }
    }
    let (ma, mb) = (&script["model"], &server["model"]);
    assert_eq!(ma["n_observations"], mb["n_observations"]);
    assert_eq!(ma["n_groups"], mb["n_groups"]);
    let fixed_a = ma["fixed"].as_array().unwrap();
    let fixed_b = mb["fixed"].as_array().unwrap();
    assert_eq!(fixed_a.len(), fixed_b.len(), "{who}: model terms");
    for fb in fixed_b {
        let term = fb["term"].as_str().unwrap();
        let fa = fixed_a.iter().find(|f| f["term"] == term).unwrap_or_else(|| panic!("{who}: no term {term}"));
        for k in ["estimate", "se", "ci_low", "ci_high"] {
            close(&fa[k], &fb[k], 1e-4, &format!("{who} model {term}.{k}"));
        }
        // Satterthwaite's df as lmerTest computes them (R only; statsmodels has none).
        if who == "analysis.R" {
            assert_eq!(fa["df"].is_null(), fb["df"].is_null(), "{who} model {term}.df: {} vs {}", fa["df"], fb["df"]);
            for k in ["df", "p_satterthwaite"] {
                close(&fa[k], &fb[k], 1e-4, &format!("{who} model {term}.{k}"));
            }
        }
    }
    for k in ["tau2", "sigma2", "icc"] {
        close(&ma[k], &mb[k], 1e-4, &format!("{who} model {k}"));
    }
}

/// Downloads the exports and the scripts, runs both scripts and compares them with the
/// server's results under the same participant filter.
async fn scripts_agree_with_the_server(app: &TestApp, simulated: &str) -> Value {
    let admin = app.client(Some(ADMIN_TOKEN));
    let (_, server) = admin.get(&format!("/api/v1/admin/results?simulated={simulated}")).await;
    let dir = tempfile::tempdir().unwrap();
    let http = reqwest::Client::new();
    for name in ["participants.csv", "rounds.csv", "survey.csv", "datapackage.json", "analysis.py", "analysis.R"] {
        let r = http.get(format!("{}/admin/export/{name}?simulated=include", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap();
        assert_eq!(r.status(), 200, "{name}");
        std::fs::write(dir.path().join(name), r.bytes().await.unwrap()).unwrap();
    }
    let run = |program: &str, script: &str| {
        let out = Command::new(program).arg(dir.path().join(script)).arg(dir.path()).args(["--simulated", simulated, "--json"]).output().unwrap();
        assert!(out.status.success(), "{script}: {}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice::<Value>(&out.stdout).unwrap_or_else(|e| panic!("{script}: {e}\n{}", String::from_utf8_lossy(&out.stdout)))
    };
    compare(&run("python3", "analysis.py"), &server, "analysis.py");
    compare(&run("Rscript", "analysis.R"), &server, "analysis.R");
    server
}

/// Bounded-learner bots: no participant differs from another by construction, so REML puts
/// the participant variance on its boundary (0), where the scripts must agree too.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_scripts_reproduce_the_results_of_a_simulated_study() {
    let app = spawn_app_with(|a| a.seed = Some(3)).await;
    let config = SimConfig { participants: 40, seed: 3, bot: BotKind::Learner, concurrency: 8, ..SimConfig::default() };
    driver::run(&app.base, &app.study, &config, |_| {}).await.unwrap();
    let server = scripts_agree_with_the_server(&app, "only").await;
    assert_eq!(server["n"], 40);
    assert!(server["hypotheses"].as_array().unwrap().iter().all(|h| !h["primary"].is_null()), "every test ran");
}

/// People with a participant effect (tau2 > 0, the mixed model away from its boundary) and a
/// dropout. Played games give each participant the same few ratios, so a per-participant
/// offset and a per-round wobble are written into the stored ratios: the server and the
/// exports both read those rows, which is all this test compares.
#[tokio::test]
async fn the_scripts_reproduce_the_results_of_people_who_differ() {
    let app = spawn_app().await;
    for i in 0..20 {
        let (c, _) = app.enrol().await;
        let play = if i % 5 == 0 { Play::Greedy } else { Play::Optimal };
        run_participant(&c, &app.study, play).await;
    }
    let (stopper, _) = app.enrol().await;
    finish_practice(&stopper, &app.study).await;
    let db = sqlx::SqlitePool::connect_with(sqlx::sqlite::SqliteConnectOptions::new().filename(app.db_path())).await.unwrap();
    sqlx::query("UPDATE games SET performance_ratio = performance_ratio - 0.07 * (participant_id * 7 % 5) - 0.013 * ((id * 3 + round) % 4) WHERE round >= 0 AND performance_ratio IS NOT NULL")
        .execute(&db)
        .await
        .unwrap();
    db.close().await;
    let server = scripts_agree_with_the_server(&app, "exclude").await;
    assert_eq!(server["n"], 20);
    assert!(server["model"]["tau2"].as_f64().unwrap() > 0.0, "{}", server["model"]);
}
