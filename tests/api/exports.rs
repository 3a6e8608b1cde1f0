//! The complete export of #13: the data package validates against its own files, the
//! practice is flagged, and the files for paying on the platform hold exactly the finished
//! participants while no platform id leaves the confidential folder.

use crate::common::*;
use reqwest::StatusCode;
use serde_json::{Value, json};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Enrols a participant with a platform id and returns their client and participant code.
async fn enrol_with_pid(app: &TestApp, pid: &str) -> (Client, String) {
    let enrolment = api::Enrolment { study_id: Some("STUDY1".into()), session_id: Some(format!("SESSION{pid}")), ..consenting_as(pid) };
    let (st, v) = app.client(None).call(Call::Enrol(&enrolment)).await;
    assert_eq!(st, StatusCode::CREATED, "{v}");
    (app.client(v["token"].as_str()), v["participant_id"].as_str().unwrap().to_string())
}

fn export(app: &TestApp, out: &Path, platform_ids: bool) {
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_coteach"));
    cmd.args(["export", "--simulated", "include", "--out"])
        .arg(out)
        .env("COTEACH_DB", app.db_path())
        .env("COTEACH_STUDY", repo_file("study.toml"))
        .env("COTEACH_BUNDLE", app.dir.path().join("teaching.json"));
    if platform_ids {
        cmd.arg("--platform-ids");
    }
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut rd = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header = rd.headers().unwrap().iter().map(String::from).collect();
    let rows = rd.records().map(|r| r.unwrap().iter().map(String::from).collect()).collect();
    (header, rows)
}

/// One cell against its Table Schema field: type, TRUE/FALSE, ISO-8601 times and levels.
fn check_cell(field: &Value, cell: &str, missing: &[Value], at: &str) {
    if missing.iter().any(|m| m == cell) {
        return;
    }
    let ok = match field["type"].as_str().unwrap() {
        "string" => true,
        "integer" => cell.parse::<i64>().is_ok(),
        "number" => cell.parse::<f64>().is_ok_and(f64::is_finite),
        "boolean" => field["trueValues"].as_array().unwrap().iter().chain(field["falseValues"].as_array().unwrap()).any(|v| v == cell),
        "datetime" => time::OffsetDateTime::parse(cell, &time::format_description::well_known::Rfc3339).is_ok() && cell.ends_with('Z'),
        t => panic!("{at}: a type the package should not use: {t}"),
    };
    assert!(ok, "{at}: {cell:?} is not a valid {}", field["type"]);
    if let Some(levels) = field["constraints"]["enum"].as_array() {
        assert!(levels.iter().any(|l| l == cell), "{at}: {cell:?} is not one of the levels {levels:?}");
    }
}

#[tokio::test]
async fn the_data_package_validates_against_its_own_files_and_platform_ids_stay_confidential() {
    let app = spawn_app().await;
    let study = &app.study;
    let pids: Vec<String> = (0..6).map(|i| format!("PIDX{i:02}aa{}", i * 7)).collect();
    let mut codes = Vec::new();
    for (i, pid) in pids.iter().enumerate() {
        let (c, code) = enrol_with_pid(&app, pid).await;
        match i {
            // Two stop early: one after the practice, one in the middle of round 0.
            4 => finish_practice(&c, study).await,
            5 => {
                finish_practice(&c, study).await;
                watch_teaching(&c, 0).await;
            }
            _ => {
                run_participant(&c, study, if i % 2 == 0 { Play::Optimal } else { Play::Greedy }).await;
            }
        }
        codes.push(code);
    }
    // One without a platform id, and one finished participant excluded.
    let (c, _) = app.enrol().await;
    run_participant(&c, study, Play::Optimal).await;
    // One who leaves a demonstration once before playing it through, which marks it watched.
    let replayer = loop {
        let (c, v) = app.enrol().await;
        if v["condition"] == "explicit" {
            continue;
        }
        finish_practice(&c, study).await;
        let (st, _) = c.call(Call::Teaching(0)).await;
        assert_eq!(st, StatusCode::OK);
        // Left after a second, then played again to its last step, then reported viewed.
        use api::PlayEventKind::{End, Start};
        let play = |event, watched_ms, speed, reached_end| api::PlayEvent { demonstration: 0, event, watched_ms, speed, reached_end };
        for event in
            [play(Start, None, None, None), play(End, Some(1000), Some(1.0), Some(false)), play(Start, None, Some(1.5), None), play(End, Some(2400), Some(1.5), Some(true))]
        {
            let (st, v) = c.call(Call::Play(0, &event)).await;
            assert!(st.is_success(), "{st} {v}");
        }
        let (st, viewed) = c.call(Call::Viewed(0, &api::Viewed { demonstration: 0, watched_ms: Some(2400), speed: Some(1.5) })).await;
        assert_eq!(st, StatusCode::NO_CONTENT, "{viewed}");
        break v["participant_id"].as_str().unwrap().to_string();
    };
    let admin = app.client(Some(ADMIN_TOKEN));
    let (st, v) = admin.post(&format!("/api/v1/admin/participants/{}/exclusion", codes[1]), json!({"excluded": true, "reason": "failed the attention check"})).await;
    assert_eq!(st, StatusCode::NO_CONTENT, "{v}");

    let out = app.dir.path().join("export");
    export(&app, &out, true);

    // Every CSV beside the package is one of its resources, and every resource is a file.
    let package: Value = serde_json::from_str(&std::fs::read_to_string(out.join("datapackage.json")).unwrap()).unwrap();
    assert_eq!(package["profile"], "tabular-data-package");
    let resources = package["resources"].as_array().unwrap();
    let listed: BTreeSet<String> = resources.iter().map(|r| r["path"].as_str().unwrap().to_string()).collect();
    let on_disk: BTreeSet<String> = std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).filter(|n| n.ends_with(".csv")).collect();
    assert_eq!(listed, on_disk);
    for want in
        ["participants.csv", "rounds.csv", "turns.csv", "survey.csv", "items.csv", "teaching_views.csv", "teaching_plays.csv", "stage_events.csv", "audit.csv", "codebook.csv"]
    {
        assert!(listed.contains(want), "{want}");
    }
    let mut cells = 0usize;
    for r in resources {
        let path = out.join(r["path"].as_str().unwrap());
        let fields = r["schema"]["fields"].as_array().unwrap();
        let missing = r["schema"]["missingValues"].as_array().unwrap();
        let (header, rows) = read_csv(&path);
        let names: Vec<&str> = fields.iter().map(|f| f["name"].as_str().unwrap()).collect();
        assert_eq!(header, names, "{}: header = schema fields", r["path"]);
        assert!(!rows.is_empty(), "{} has rows", r["path"]);
        assert!(fields.iter().all(|f| !f["description"].as_str().unwrap().is_empty()));
        for (i, row) in rows.iter().enumerate() {
            assert_eq!(row.len(), fields.len());
            for (cell, f) in row.iter().zip(fields) {
                check_cell(f, cell, missing, &format!("{} line {} column {}", r["path"], i + 2, f["name"]));
                cells += 1;
            }
        }
    }
    assert!(cells > 3_000, "{cells} cells checked");
    // And by the reference implementation of the standard (installed by tests/run.sh).
    let v = std::process::Command::new("frictionless").args(["validate", "--json"]).arg(out.join("datapackage.json")).output().expect("frictionless (pip install frictionless)");
    let report: Value = serde_json::from_slice(&v.stdout).unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&v.stdout)));
    assert_eq!(report["valid"], true, "{:#}", report["tasks"]);
    assert_eq!(report["tasks"].as_array().unwrap().len(), resources.len());

    // Every factor of the codebook has its levels, in the CSV codebook as in the package.
    let (cb_header, cb) = read_csv(&out.join("codebook.csv"));
    assert_eq!(cb_header, ["file", "column", "type", "description", "levels"]);
    for row in &cb {
        assert_eq!(row[2] == "factor", row[4] != "NA", "{row:?}: levels exactly for factors");
    }
    for r in resources {
        for f in r["schema"]["fields"].as_array().unwrap() {
            let row = cb.iter().find(|c| c[0] == r["path"].as_str().unwrap() && c[1] == f["name"].as_str().unwrap()).unwrap();
            if let Some(levels) = f["constraints"]["enum"].as_array() {
                let joined = levels.iter().map(|l| l.as_str().unwrap()).collect::<Vec<_>>().join("|");
                assert_eq!(row[4], joined);
            } else {
                assert_ne!(row[2], "factor", "{row:?}: a factor without levels in the package");
            }
        }
    }

    // The practice games and turns are there, flagged, with round NA.
    let db = app.db().await;
    let (h, rounds) = read_csv(&out.join("rounds.csv"));
    let col = |h: &[String], n: &str| h.iter().position(|c| c == n).unwrap();
    let practice: Vec<&Vec<String>> = rounds.iter().filter(|r| r[col(&h, "practice")] == "TRUE").collect();
    let stored_practice: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM games WHERE round < 0").fetch_one(&db).await.unwrap();
    assert_eq!(practice.len() as i64, stored_practice);
    assert!(practice.iter().all(|r| r[col(&h, "round")] == "NA" && r[col(&h, "configuration")] == "practice"));
    let all_games: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM games").fetch_one(&db).await.unwrap();
    assert_eq!(rounds.len() as i64, all_games);
    // Strategy answers carry the order the options were shown in and the answer time.
    let answered: Vec<&Vec<String>> = rounds.iter().filter(|r| r[col(&h, "strategy_choice")] != "NA").collect();
    let stored: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM strategy_answers").fetch_one(&db).await.unwrap();
    assert_eq!(answered.len() as i64, stored);
    for r in &answered {
        let options: BTreeSet<&str> = r[col(&h, "strategy_options")].split('|').collect();
        assert!(options.contains(r[col(&h, "configuration")].as_str()) && options.len() >= 2, "{r:?}");
        assert!(r[col(&h, "strategy_answer_ms")].parse::<f64>().unwrap() >= 0.0);
    }
    let (th, turns) = read_csv(&out.join("turns.csv"));
    let stored_turns: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM turns").fetch_one(&db).await.unwrap();
    assert_eq!(turns.len() as i64, stored_turns);
    assert!(turns.iter().any(|t| t[col(&th, "practice")] == "TRUE"));
    // Views: a row per demonstration served or score sheet shown, with its plays; each play
    // and each stage entered in a row of its own.
    let (vh, views) = read_csv(&out.join("teaching_views.csv"));
    let served: i64 =
        sqlx::query_scalar("SELECT (SELECT COUNT(*) FROM demonstration_serves) + (SELECT COUNT(*) FROM demonstration_views WHERE demonstration < 0)").fetch_one(&db).await.unwrap();
    assert_eq!(views.len() as i64, served);
    let watched = views.iter().filter(|v| v[col(&vh, "viewed_at")] != "NA").count() as i64;
    let stored_views: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM demonstration_views").fetch_one(&db).await.unwrap();
    assert_eq!(watched, stored_views);
    let played = views.iter().find(|v| v[0] == replayer && v[col(&vh, "round")] == "0" && v[col(&vh, "demonstration")] == "0").unwrap();
    assert_eq!(played[col(&vh, "plays")], "2");
    assert_eq!((played[col(&vh, "complete_plays")].as_str(), played[col(&vh, "watched_ms")].as_str()), ("1", "3400"));
    assert!(played[col(&vh, "served_to_viewed_ms")].parse::<f64>().unwrap() >= 0.0);
    let (ph_, plays) = read_csv(&out.join("teaching_plays.csv"));
    // Every `viewed` follows a complete play; the replayer's first play was left.
    let stored_plays: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM demonstration_plays").fetch_one(&db).await.unwrap();
    assert_eq!(plays.len() as i64, stored_plays);
    let plays: Vec<&Vec<String>> = plays.iter().filter(|p| p[0] == replayer && p[col(&ph_, "round")] == "0" && p[col(&ph_, "demonstration")] == "0").collect();
    assert_eq!(plays.iter().map(|p| (p[col(&ph_, "play")].as_str(), p[col(&ph_, "complete")].as_str())).collect::<Vec<_>>(), [("1", "FALSE"), ("2", "TRUE")]);
    let (sh, stages) = read_csv(&out.join("stage_events.csv"));
    let stored_events: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM stage_events").fetch_one(&db).await.unwrap();
    assert_eq!(stages.len() as i64, stored_events);
    let finisher = &codes[0];
    let path: Vec<String> = stages
        .iter()
        .filter(|e| &e[0] == finisher)
        .map(|e| format!("{}{}", e[col(&sh, "stage")], if e[col(&sh, "round")] == "NA" { String::new() } else { e[col(&sh, "round")].clone() }))
        .collect();
    // Issue 30: the instructions are a stage of their own, the first.
    assert_eq!(path.first().map(String::as_str), Some("instructions"));
    assert_eq!(path.last().map(String::as_str), Some("done"));
    assert!(path.contains(&"teaching0".to_string()) && path.contains(&"strategy3".to_string()) && path.contains(&"survey".to_string()), "{path:?}");
    // The questionnaire's order as shown.
    let (qh, answers) = read_csv(&out.join("survey.csv"));
    let mine: Vec<&Vec<String>> = answers.iter().filter(|a| &a[0] == finisher).collect();
    let mut positions: Vec<usize> = mine.iter().map(|a| a[col(&qh, "shown_position")].parse().unwrap()).collect();
    positions.sort();
    assert_eq!(positions, (1..=study.survey.items.len()).collect::<Vec<_>>());
    let (_, items) = read_csv(&out.join("items.csv"));
    assert_eq!(items.len(), study.survey.items.len());
    assert_eq!(items[0][2], study.survey.items[0].text);
    // Completion codes, as the participants were given them.
    let (ph, people) = read_csv(&out.join("participants.csv"));
    let given: BTreeMap<String, Option<String>> =
        sqlx::query_as::<_, (String, Option<String>)>("SELECT code, completion_code FROM participants").fetch_all(&db).await.unwrap().into_iter().collect();
    for p in &people {
        let code = given[&p[col(&ph, "participant")]].clone().unwrap_or_else(|| "NA".into());
        assert_eq!(p[col(&ph, "completion_code")], code);
    }

    // The platform's files: exactly the finished participants who came with a platform id.
    let conf = out.join("confidential");
    let finished: Vec<(String, String, bool, Option<f64>)> = sqlx::query_as(
        "SELECT x.prolific_pid, p.completion_code, p.excluded,
            (SELECT AVG(g.performance_ratio) FROM games g WHERE g.participant_id = p.id AND g.round >= 0) AS ratio
         FROM platform_ids x JOIN participants p ON p.id = x.participant_id WHERE p.completed_at IS NOT NULL ORDER BY p.id",
    )
    .fetch_all(&db)
    .await
    .unwrap();
    assert_eq!(finished.len(), 4);
    let (ah, approvals) = read_csv(&conf.join("prolific_approvals.csv"));
    assert_eq!(ah, ["participant_id", "status", "reason", "completion_code"]);
    assert_eq!(approvals.len(), finished.len());
    for (a, (pid, cc, excluded, _)) in approvals.iter().zip(&finished) {
        assert_eq!((&a[0], &a[3]), (pid, cc));
        if *excluded {
            assert_eq!((a[1].as_str(), a[2].as_str()), ("REVIEW", "failed the attention check"));
        } else {
            assert_eq!((a[1].as_str(), a[2].as_str()), ("APPROVE", "NA"));
        }
    }
    // Bonuses: Prolific's `id,amount` lines, no header; the rule recomputed here.
    let bonuses = std::fs::read_to_string(conf.join("prolific_bonuses.csv")).unwrap();
    let expected: Vec<String> = finished
        .iter()
        .filter(|f| !f.2)
        .filter_map(|(pid, _, _, ratio)| {
            let cents = ((ratio.unwrap() * 100.0 * 0.02).min(1.5) * 100.0 + 1e-6).floor() as i64;
            (cents > 0).then(|| format!("{pid},{}.{:02}", cents / 100, cents % 100))
        })
        .collect();
    assert_eq!(bonuses.lines().collect::<Vec<_>>(), expected);
    // Three finished participants are not excluded; greedy play may earn nothing.
    assert!(expected.len() >= 2, "{expected:?}");
    let (_, ids) = read_csv(&conf.join("platform_ids_CONFIDENTIAL.csv"));
    assert_eq!(ids.len(), pids.len());

    // No platform id (nor the platform's study or session id) anywhere outside confidential/,
    // the zip's entries included.
    let mut outside: Vec<(String, String)> = Vec::new();
    for e in std::fs::read_dir(&out).unwrap() {
        let e = e.unwrap();
        if e.file_type().unwrap().is_file() && !e.file_name().to_string_lossy().ends_with(".zip") {
            outside.push((e.file_name().into_string().unwrap(), std::fs::read_to_string(e.path()).unwrap()));
        }
    }
    let mut zip = zip::ZipArchive::new(std::fs::File::open(out.join("coteach-export.zip")).unwrap()).unwrap();
    let mut in_zip = BTreeSet::new();
    for i in 0..zip.len() {
        let mut f = zip.by_index(i).unwrap();
        let name = f.name().unwrap().to_string();
        in_zip.insert(name.clone());
        let mut s = String::new();
        std::io::Read::read_to_string(&mut f, &mut s).unwrap();
        outside.push((format!("zip:{name}"), s));
    }
    assert!(in_zip.contains("datapackage.json") && in_zip.contains("items.csv") && in_zip.contains("analysis.R"), "{in_zip:?}");
    assert!(in_zip.iter().all(|n| !n.contains("confidential") && !n.contains("prolific") && !n.contains("platform")), "{in_zip:?}");
    for (name, text) in &outside {
        for pid in &pids {
            assert!(!text.contains(pid.as_str()), "{pid} in {name}");
        }
        assert!(!text.contains("STUDY1") && !text.contains("SESSIONPIDX"), "platform study or session id in {name}");
    }

    // Without --platform-ids there is no confidential folder at all.
    let plain = app.dir.path().join("plain");
    export(&app, &plain, false);
    assert!(!plain.join("confidential").exists());
    // The server gives the same package and the platform's files to the experimenter.
    let (st, served) = admin.get("/admin/export/datapackage.json?simulated=include").await;
    assert_eq!(st, StatusCode::OK);
    assert_eq!(served["resources"], package["resources"]);
    let r = app.http.get(format!("{}/admin/export/prolific_approvals.csv", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.text().await.unwrap(), std::fs::read_to_string(conf.join("prolific_approvals.csv")).unwrap());
}
