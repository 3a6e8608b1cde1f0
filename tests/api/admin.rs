//! The admin summary against a dataset the test made.

use crate::common::*;
use reqwest::StatusCode;

#[tokio::test]
async fn the_summary_counts_participants_and_their_performance() {
    let app = spawn_app().await;
    let mut done = Vec::new();
    for i in 0..5 {
        let (c, v) = app.enrol().await;
        if i < 3 {
            run_participant(&c, &app.study, if i == 0 { Play::Greedy } else { Play::Optimal }).await;
            done.push(v["condition"].as_str().unwrap().to_string());
        } else {
            // Stops after one round game, played badly: not a finisher, so not in the means.
            finish_practice(&c, &app.study).await;
            let cfg = configurations(&c).await[0].clone();
            watch_teaching(&c, 0).await;
            let (st, g) = c.call(Call::StartGame(Game::Round(0))).await;
            assert_eq!(st, StatusCode::OK, "{g}");
            play_game(&c, &app.study, Game::Round(0), &cfg, Play::Greedy).await;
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
    // The ratios the summary reports are those of the finishers' stored games.
    let db = app.db().await;
    for c in conds {
        let name = c["condition"].as_str().unwrap();
        let ratios: Vec<f64> = sqlx::query_scalar(
            "SELECT AVG(g.performance_ratio) FROM games g JOIN participants p ON p.id = g.participant_id
             WHERE p.condition = ? AND p.stage IN ('completion', 'done') AND g.round >= 0 AND g.performance_ratio IS NOT NULL GROUP BY p.id",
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

fn no_redirects() -> reqwest::Client {
    reqwest::Client::builder().redirect(reqwest::redirect::Policy::none()).build().unwrap()
}

#[tokio::test]
async fn every_admin_route_refuses_strangers() {
    let app = spawn_app().await;
    let (c, v) = app.enrol().await;
    let code = v["participant_id"].as_str().unwrap();
    let http = no_redirects();
    let participant_token = c.token.clone().unwrap();
    for path in [
        "/api/v1/admin/summary".to_string(),
        "/api/v1/admin/results".into(),
        "/api/v1/admin/participants".into(),
        "/api/v1/admin/flow".into(),
        format!("/api/v1/admin/participants/{code}"),
        "/admin/export/participants.csv".into(),
        "/admin/export/rounds.csv".into(),
        "/admin/export/turns.csv".into(),
        "/admin/export/survey.csv".into(),
        "/admin/export/codebook.csv".into(),
        "/admin/export/platform_ids_CONFIDENTIAL.csv".into(),
        "/admin/export/coteach-export.zip".into(),
    ] {
        for token in [None, Some("wrong-token"), Some(participant_token.as_str())] {
            let mut rb = http.get(format!("{}{path}", app.base));
            if let Some(t) = token {
                rb = rb.bearer_auth(t);
            }
            let r = rb.send().await.unwrap();
            assert_eq!(r.status(), StatusCode::UNAUTHORIZED, "{path} with {token:?}");
            let body: serde_json::Value = r.json().await.unwrap();
            assert_eq!(body["error"]["code"], "unauthorized");
        }
    }
    let r = http.post(format!("{}/api/v1/admin/participants/{code}/exclusion", app.base)).json(&serde_json::json!({"excluded": true, "reason": "x"})).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
    // Pages for people send strangers to the login page.
    for path in ["/admin", "/admin/teaching", "/admin/participants", "/admin/analysis", &format!("/admin/participants/{code}")] {
        let r = http.get(format!("{}{path}", app.base)).send().await.unwrap();
        assert_eq!(r.status(), StatusCode::SEE_OTHER, "{path}");
        let to = r.headers()["location"].to_str().unwrap();
        assert!(to.starts_with("/admin/login?next="), "{to}");
    }
    let r = http.post(format!("{}/admin/participants/{code}/exclusion", app.base)).form(&[("excluded", "1"), ("reason", "x")]).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
    let db = app.db().await;
    let excluded: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM participants WHERE excluded = 1").fetch_one(&db).await.unwrap();
    assert_eq!(excluded, 0);
}

#[tokio::test]
async fn login_sets_a_cookie_that_opens_the_pages() {
    let app = spawn_app().await;
    let http = no_redirects();
    let origin = app.base.clone();
    let r = http.post(format!("{}/admin/login", app.base)).header("origin", &origin).form(&[("token", "nope"), ("next", "/admin")]).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
    assert!(r.headers().get("set-cookie").is_none());
    // Without an Origin from this site: refused before the token is even looked at.
    let r = http.post(format!("{}/admin/login", app.base)).header("origin", "https://evil.example").form(&[("token", ADMIN_TOKEN)]).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::FORBIDDEN);
    let r = http.post(format!("{}/admin/login", app.base)).header("origin", &origin).form(&[("token", ADMIN_TOKEN), ("next", "//evil.example/")]).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    assert_eq!(r.headers()["location"], "/admin", "no open redirect");
    let cookie = r.headers()["set-cookie"].to_str().unwrap().to_string();
    assert!(cookie.contains("HttpOnly") && cookie.contains("SameSite=Strict"), "{cookie}");
    let pair = cookie.split(';').next().unwrap().to_string();
    for path in ["/admin", "/admin/teaching", "/admin/participants", "/admin/analysis"] {
        let r = http.get(format!("{}{path}", app.base)).header("cookie", &pair).send().await.unwrap();
        assert_eq!(r.status(), StatusCode::OK, "{path}");
        let html = r.text().await.unwrap();
        assert!(html.contains("coteach admin"), "{path}");
    }
    let r = http.get(format!("{}/admin/teaching", app.base)).header("cookie", &pair).send().await.unwrap();
    let html = r.text().await.unwrap();
    assert!(html.contains("divide_by_kind · easy (k = 2)"));
    assert_eq!(html.matches("class=\"player-host\"").count(), 12, "4 configurations x 3 demonstration conditions");
}

/// Mean and standard error computed here, independently of the server's code.
fn mean_se(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0);
    (m, (var / n).sqrt())
}

#[tokio::test]
async fn results_exclusion_and_exports_match_the_database() {
    let app = spawn_app().await;
    let mut codes = Vec::new();
    for i in 0..8 {
        let (c, v) = app.enrol().await;
        let play = if i % 3 == 0 { Play::Greedy } else { Play::Optimal };
        run_participant(&c, &app.study, play).await;
        codes.push(v["participant_id"].as_str().unwrap().to_string());
    }
    let admin = app.client(Some(ADMIN_TOKEN));
    // Exclude one with a reason a spreadsheet would run as a formula.
    let (st, _) = admin.post(&format!("/api/v1/admin/participants/{}/exclusion", codes[1]), serde_json::json!({"excluded": true, "reason": "=HYPERLINK(\"http://x\")"})).await;
    assert_eq!(st, StatusCode::NO_CONTENT);
    let (st, e) = admin.post(&format!("/api/v1/admin/participants/{}/exclusion", codes[2]), serde_json::json!({"excluded": true})).await;
    assert_eq!((st, e["error"]["code"].as_str()), (StatusCode::UNPROCESSABLE_ENTITY, Some("reason_required")));

    let db = app.db().await;
    let (st, r) = admin.get("/api/v1/admin/results").await;
    assert_eq!(st, StatusCode::OK, "{r}");
    for c in r["conditions"].as_array().unwrap() {
        let name = c["condition"].as_str().unwrap();
        let ratios: Vec<f64> = sqlx::query_scalar(
            "SELECT AVG(g.performance_ratio) FROM games g JOIN participants p ON p.id = g.participant_id
             WHERE p.condition = ? AND p.excluded = 0 AND g.round >= 0 GROUP BY p.id ORDER BY p.id",
        )
        .bind(name)
        .fetch_all(&db)
        .await
        .unwrap();
        assert_eq!(c["performance_ratio"]["n"], ratios.len(), "{name}");
        if ratios.len() >= 2 {
            let (m, se) = mean_se(&ratios);
            assert!((c["performance_ratio"]["mean"].as_f64().unwrap() - m).abs() < 1e-12, "{name}");
            assert!((c["performance_ratio"]["se"].as_f64().unwrap() - se).abs() < 1e-12, "{name}");
        }
        // Strategy accuracy: every answer named the configuration.
        if !ratios.is_empty() {
            assert_eq!(c["strategy_accuracy"]["mean"], 1.0);
        }
    }
    assert_eq!(r["n"], 7, "the excluded participant is left out");
    // The dashboard's figure tables show the same numbers.
    let html = reqwest::Client::new().get(format!("{}/admin", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap().text().await.unwrap();
    for c in r["conditions"].as_array().unwrap() {
        if let Some(m) = c["performance_ratio"]["mean"].as_f64() {
            let cell = format!("<td>{}</td><td>{}</td><td>{:.3}</td>", c["condition"].as_str().unwrap(), c["performance_ratio"]["n"], m);
            assert!(html.contains(&cell), "dashboard lacks {cell}");
        }
    }
    assert!(html.contains("<svg class=\"chart\""), "figures drawn as SVG");
    let h1 = &r["hypotheses"][0];
    assert_eq!(h1["id"], "H1");
    assert_eq!(h1["exploratory"], true);

    // Each CSV parses, has the codebook's columns, and its rows match the database.
    let http = reqwest::Client::new();
    let get = |name: &str| {
        let url = format!("{}/admin/export/{name}", app.base);
        let http = http.clone();
        async move {
            let r = http.get(url).bearer_auth(ADMIN_TOKEN).send().await.unwrap();
            assert_eq!(r.status(), StatusCode::OK);
            assert!(r.headers()["content-type"].to_str().unwrap().starts_with("text/csv"));
            r.text().await.unwrap()
        }
    };
    let codebook = get("codebook.csv").await;
    let mut cb = csv::Reader::from_reader(codebook.as_bytes());
    assert_eq!(cb.headers().unwrap().iter().collect::<Vec<_>>(), ["file", "column", "type", "description", "levels"]);
    let entries: Vec<csv::StringRecord> = cb.records().map(|r| r.unwrap()).collect();
    let counts = |q: &'static str| {
        let db = db.clone();
        async move { sqlx::query_scalar::<_, i64>(q).fetch_one(&db).await.unwrap() as usize }
    };
    let expected_rows = [
        ("participants.csv", counts("SELECT COUNT(*) FROM participants").await),
        // The practice games and their turns are in the tables too, flagged.
        ("rounds.csv", counts("SELECT COUNT(*) FROM games").await),
        ("turns.csv", counts("SELECT COUNT(*) FROM turns").await),
        ("survey.csv", counts("SELECT COUNT(*) FROM survey_answers").await),
    ];
    for (file, n) in expected_rows {
        let text = get(file).await;
        let mut rd = csv::Reader::from_reader(text.as_bytes());
        let header: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
        let documented: Vec<String> = entries.iter().filter(|e| &e[0] == file).map(|e| e[1].to_string()).collect();
        assert_eq!(header, documented, "{file}: header = codebook");
        let rows: Vec<csv::StringRecord> = rd.records().map(|r| r.unwrap()).collect();
        assert_eq!(rows.len(), n, "{file}");
        assert!(rows.iter().all(|r| r.len() == header.len()));
        // No platform id, no token in any analysis export.
        assert!(!text.contains("PROLIFIC") && !text.contains(app.client(None).base.as_str()));
        if file == "participants.csv" {
            let col = header.iter().position(|h| h == "exclusion_reason").unwrap();
            let code_col = header.iter().position(|h| h == "participant").unwrap();
            let row = rows.iter().find(|r| r[code_col] == codes[1]).unwrap();
            assert_eq!(&row[col], "'=HYPERLINK(\"http://x\")", "formula neutralised");
            let stored: Vec<String> = sqlx::query_scalar("SELECT code FROM participants ORDER BY id").fetch_all(&db).await.unwrap();
            let exported: Vec<String> = rows.iter().map(|r| r[code_col].to_string()).collect();
            assert_eq!(exported, stored);
        }
        if file == "turns.csv" {
            let stored: Vec<(String, String, f64)> = sqlx::query_as("SELECT t.human, t.robot, t.reward FROM turns t ORDER BY t.game_id, t.turn").fetch_all(&db).await.unwrap();
            let h = header.iter().position(|c| c == "human").unwrap();
            let rb = header.iter().position(|c| c == "robot").unwrap();
            let rw = header.iter().position(|c| c == "reward").unwrap();
            for (row, (human, robot, reward)) in rows.iter().zip(&stored) {
                assert_eq!((&row[h], &row[rb]), (human.as_str(), robot.as_str()));
                assert!((row[rw].parse::<f64>().unwrap() - reward).abs() < 1e-9);
            }
            // Optimal play: every human move is the optimal one; greedy play is not.
            let ok = header.iter().position(|c| c == "human_optimal").unwrap();
            assert!(rows.iter().any(|r| &r[ok] == "FALSE") && rows.iter().any(|r| &r[ok] == "TRUE"));
        }
        if file == "survey.csv" {
            let raw = header.iter().position(|c| c == "raw").unwrap();
            let scored = header.iter().position(|c| c == "scored").unwrap();
            let rev = header.iter().position(|c| c == "reverse").unwrap();
            let attention = header.iter().position(|c| c == "attention").unwrap();
            // An attention item is scored in no scale.
            for r in rows.iter().filter(|r| r[attention] == *"FALSE") {
                let (a, b): (i64, i64) = (r[raw].parse().unwrap(), r[scored].parse().unwrap());
                assert_eq!(b, if &r[rev] == "TRUE" { 8 - a } else { a });
            }
        }
    }
    // The zip holds the four tables and the codebook.
    let r = http.get(format!("{}/admin/export/coteach-export.zip", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    let bytes = r.bytes().await.unwrap();
    assert_eq!(&bytes[..2], b"PK");
    for name in ["participants.csv", "rounds.csv", "turns.csv", "survey.csv", "codebook.csv"] {
        assert!(bytes.windows(name.len()).any(|w| w == name.as_bytes()), "{name} in the zip");
    }
}

#[tokio::test]
async fn the_export_command_writes_the_same_files() {
    let app = spawn_app().await;
    let (c, _) = app.enrol().await;
    run_participant(&c, &app.study, Play::Optimal).await;
    let out = app.dir.path().join("export");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_coteach"))
        .args(["export", "--out"])
        .arg(&out)
        .env("COTEACH_DB", app.db_path())
        .env("COTEACH_STUDY", repo_file("study.toml"))
        .env("COTEACH_BUNDLE", app.dir.path().join("teaching.json"))
        .output()
        .unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    let http = reqwest::Client::new();
    for name in ["participants.csv", "rounds.csv", "turns.csv", "survey.csv", "codebook.csv"] {
        let file = std::fs::read_to_string(out.join(name)).unwrap();
        let served = http.get(format!("{}/admin/export/{name}", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap().text().await.unwrap();
        // Nothing happened between the two exports, so every cell is the same.
        assert_eq!(file.lines().count(), served.lines().count(), "{name}");
        assert_eq!(file.lines().next(), served.lines().next(), "{name} header");
        for (i, (a, b)) in file.lines().zip(served.lines()).enumerate() {
            assert_eq!(a, b, "{name} line {}", i + 1);
        }
    }
    assert!(out.join("coteach-export.zip").exists());
}
