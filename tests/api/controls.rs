//! Conditions as teaching methods: the example study with controls (docs/examples/controls.toml)
//! served as declared: machine-taught demonstrations, the same with the score sheet, random
//! demonstrations drawn per participant and round, the score sheet, and no teaching.

use crate::common::*;
use coteach::api::{self, client::Call};
use coteach::simulate::driver;
use coteach::simulate::{BotKind, SimConfig};
use coteach::study::Study;
use coteach::study::bundle::Bundle;
use reqwest::StatusCode;
use serde_json::Value;

/// The example study as the tests run it: no wait per step, no exclusion rules.
async fn controls_app(seed: Option<u64>) -> (TestApp, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(repo_file("docs/examples/controls.toml")).unwrap();
    let text = without_exclusions(&text.replacen("\nmin_step_ms = 500\n", "\nmin_step_ms = 0\n", 1));
    let path = dir.path().join("controls.toml");
    std::fs::write(&path, text).unwrap();
    (
        spawn_app_with(|a| {
            a.study = path;
            a.seed = seed;
        })
        .await,
        dir,
    )
}

fn bundle(study: &Study) -> Bundle {
    coteach::study::bundle::compute(study, study.k_max, |_, _| {}).unwrap().0
}

/// A demonstration's context as its counts in the study's kind order.
fn counts(study: &Study, d: &coteach::study::bundle::DemonstrationJson) -> Vec<u8> {
    study.kinds.names().iter().map(|k| d.counts[k].as_u64().unwrap() as u8).collect()
}

async fn page(app: &TestApp, token: &str, path: &str) -> String {
    let r = reqwest::Client::new().get(format!("{}{path}", app.base)).header("cookie", format!("coteach_session={token}")).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK, "{path}");
    r.text().await.unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn each_condition_teaches_by_its_method() {
    let (app, _dir) = controls_app(None).await;
    let study = app.study.clone();
    let names: Vec<(&str, &str)> = study.conditions.iter().map(|c| (c.name.as_str(), c.method.word())).collect();
    assert_eq!(names, [("easy", "demonstrations"), ("easy_with_sheet", "demonstrations_and_sheet"), ("random_easy", "random"), ("explicit", "score_sheet"), ("untaught", "none")]);
    let bundle = bundle(&study);
    let db = app.db().await;
    let mut seen = Vec::new();
    // Balance gives five enrolments the five conditions.
    for _ in 0..5 {
        let (c, v) = app.enrol().await;
        let enrolled: api::Enrolled = wire(&v);
        let condition = enrolled.condition.clone();
        seen.push(condition.clone());
        finish_practice(&c, &study).await;
        let cfg = configurations(&c).await[0].clone();
        let scot = bundle.level(&cfg, 2).unwrap();
        let (st, t) = c.call(Call::Teaching(0)).await;
        assert_eq!(st, StatusCode::OK, "{t}");
        let m: api::TeachingMaterial = wire(&t);
        let id: i64 = sqlx::query_scalar("SELECT id FROM participants WHERE code = ?").bind(&enrolled.participant_id).fetch_one(&db).await.unwrap();
        let draws: Vec<(i64, String)> = sqlx::query_as("SELECT round, contexts FROM random_draws WHERE participant_id = ? ORDER BY round").bind(id).fetch_all(&db).await.unwrap();
        let teaching_page = page(&app, &enrolled.token, "/study/rounds/0/teaching").await;
        match condition.as_str() {
            "easy" => {
                assert_eq!(m.kind(), "demonstrations");
                assert_eq!(m.demonstrations(), scot.demonstrations.as_slice());
                assert!(m.sheet().is_none() && draws.is_empty());
            }
            "easy_with_sheet" => {
                assert_eq!(m.kind(), "demonstrations_and_sheet");
                assert_eq!(m.demonstrations(), scot.demonstrations.as_slice());
                let w = &study.configuration(&cfg).unwrap().weights;
                assert_eq!(m.sheet().map(|(r, cost)| (r.human.get(&study.kinds.names()[0]).copied(), cost)), Some((Some(w.human(0)), w.step_cost())));
                assert!(teaching_page.contains(r#"id="player""#) && teaching_page.contains("score sheet below"), "{teaching_page}");
            }
            "random_easy" => {
                assert_eq!(m.kind(), "demonstrations");
                // As many as the machine-taught set, from contexts of at most 2 of each kind.
                assert_eq!(m.demonstrations().len(), scot.demonstrations.len());
                let shown: Vec<Vec<u8>> = m.demonstrations().iter().map(|d| counts(&study, d)).collect();
                assert!(shown.iter().all(|c| c.iter().all(|&n| n <= 2) && c.iter().any(|&n| n > 0)), "{shown:?}");
                // Drawn at enrolment, one draw per round, and the one served.
                assert_eq!(draws.len(), study.configurations.len());
                assert_eq!(serde_json::from_str::<Vec<Vec<u8>>>(&draws[0].1).unwrap(), shown);
                let (_, again) = c.call(Call::Teaching(0)).await;
                assert_eq!(again, t, "the same draw on every read");
            }
            "explicit" => {
                assert_eq!(m.kind(), "score_sheet");
                assert!(m.demonstrations().is_empty() && !teaching_page.contains(r#"id="player""#));
            }
            "untaught" => {
                assert_eq!(t, serde_json::json!({"kind": "none"}));
                assert!(teaching_page.contains("nothing to watch"), "{teaching_page}");
                assert!(!teaching_page.contains(r#"id="player""#) && !teaching_page.contains("score-sheet"));
            }
            other => panic!("condition {other}"),
        }
        // With demonstrations, the game waits for them; without, it opens at once.
        let (st, g) = c.call(Call::StartGame(api::client::Game::Round(0))).await;
        if m.demonstrations().is_empty() {
            assert_eq!(st, StatusCode::OK, "{condition}: {g}");
        } else {
            assert_eq!((st, g["error"]["code"].as_str()), (StatusCode::CONFLICT, Some("wrong_stage")), "{condition}: {g}");
            watch_teaching(&c, 0).await;
            let (st, g) = c.call(Call::StartGame(api::client::Game::Round(0))).await;
            assert_eq!(st, StatusCode::OK, "{condition}: {g}");
        }
        let game_page = page(&app, &enrolled.token, "/study/rounds/0/game").await;
        assert_eq!(game_page.contains("game-sheet"), m.sheet().is_some(), "{condition}: the sheet beside the game");
        play_game(&c, &study, api::client::Game::Round(0), &cfg, Play::Optimal).await;
        let (_, q) = c.call(Call::Strategy(0)).await;
        let question = q["question"].as_str().unwrap().to_string();
        let expected = match condition.as_str() {
            "explicit" => "Which strategy did the score sheet of this round reward most?",
            "untaught" => "Which strategy was the robot following in this round?",
            _ => "Which strategy was the robot teaching you in this round?",
        };
        assert_eq!(question, expected, "{condition}");
    }
    seen.sort();
    assert_eq!(seen, ["easy", "easy_with_sheet", "explicit", "random_easy", "untaught"]);
}

/// Simulated participants through the whole example study; the analysis tests its four
/// declared hypotheses over the five conditions, and the export says what each round showed.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn simulated_participants_run_the_study_with_controls_end_to_end() {
    let (app, _dir) = controls_app(Some(5)).await;
    let study = app.study.clone();
    let config = SimConfig { participants: 25, seed: 5, bot: BotKind::Learner, concurrency: 8, ..SimConfig::default() };
    let report = driver::run(&app.base, &study, &config, |_| {}).await.unwrap();
    assert_eq!(report.outcomes.len(), 25);
    let admin = app.client(Some(ADMIN_TOKEN));
    let (st, r) = admin.get("/api/v1/admin/results?simulated=include").await;
    assert_eq!(st, StatusCode::OK, "{r}");
    let conditions: Vec<(&str, u64)> =
        r["conditions"].as_array().unwrap().iter().map(|c| (c["condition"].as_str().unwrap(), c["performance_ratio"]["n"].as_u64().unwrap())).collect();
    assert_eq!(conditions, [("easy", 5), ("easy_with_sheet", 5), ("random_easy", 5), ("explicit", 5), ("untaught", 5)]);
    let ids: Vec<&str> = r["hypotheses"].as_array().unwrap().iter().map(|h| h["id"].as_str().unwrap()).collect();
    assert_eq!(ids, ["H1", "H2", "H3", "H4"]);
    // Untaught bots know only their prior: they do worse than those shown the sheet.
    let mean = |name: &str| r["conditions"].as_array().unwrap().iter().find(|c| c["condition"] == name).unwrap()["performance_ratio"]["mean"].as_f64().unwrap();
    assert!(mean("untaught") < mean("explicit") - 0.2, "{r}");

    let csv = reqwest::Client::new().get(format!("{}/admin/export/rounds.csv?simulated=include", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap().text().await.unwrap();
    let mut rd = csv::Reader::from_reader(csv.as_bytes());
    let header = rd.headers().unwrap().clone();
    let col = |name: &str| header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name}"));
    let db = app.db().await;
    let mut methods = std::collections::BTreeMap::new();
    for row in rd.records() {
        let row = row.unwrap();
        if &row[col("practice")] == "TRUE" {
            continue;
        }
        let (condition, method, shown, contexts, seed) =
            (&row[col("condition")], &row[col("teaching")], &row[col("demonstrations")], &row[col("demonstrated_contexts")], &row[col("draw_seed")]);
        *methods.entry((condition.to_string(), method.to_string())).or_insert(0) += 1;
        match method {
            "none" | "score_sheet" => assert_eq!((shown, contexts, seed), ("0", "NA", "NA"), "{row:?}"),
            "random" => {
                let (stored_seed, stored): (i64, String) =
                    sqlx::query_as("SELECT d.seed, d.contexts FROM random_draws d JOIN participants p ON p.id = d.participant_id WHERE p.code = ? AND d.round = ?")
                        .bind(&row[col("participant")])
                        .bind(row[col("round")].parse::<i64>().unwrap())
                        .fetch_one(&db)
                        .await
                        .unwrap();
                assert_eq!(seed, stored_seed.to_string());
                let stored: Vec<Vec<u8>> = serde_json::from_str(&stored).unwrap();
                let cells: Vec<String> = stored.iter().map(|c| study.kinds.names().iter().zip(c).map(|(k, n)| format!("{k}={n}")).collect::<Vec<_>>().join(" ")).collect();
                assert_eq!(contexts, cells.join("|"));
                assert_eq!(shown, stored.len().to_string());
            }
            _ => assert!(contexts != "NA" && seed == "NA", "{row:?}"),
        }
    }
    let expected: std::collections::BTreeMap<(String, String), i32> =
        [("easy", "demonstrations"), ("easy_with_sheet", "demonstrations_and_sheet"), ("explicit", "score_sheet"), ("random_easy", "random"), ("untaught", "none")]
            .into_iter()
            .map(|(c, m)| ((c.to_string(), m.to_string()), 20))
            .collect();
    assert_eq!(methods, expected);
    let page = reqwest::Client::new().get(format!("{}/admin/teaching", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap().text().await.unwrap();
    assert!(page.contains("drawn per participant and round") && page.contains("no teaching"), "the teaching page names each condition's method");
    let _: Value = r;
}

/// A study file written before conditions named their method keeps its design and its
/// version fingerprint: the shipped file's short form parses to the same conditions.
#[test]
fn the_short_form_of_conditions_is_the_same_design() {
    let shipped = std::fs::read_to_string(shipped_study()).unwrap();
    let short = shipped.replace(
        "easy = { method = \"demonstrations\", complexity = 2 }\nmedium = { method = \"demonstrations\", complexity = 3 }\nhard = { method = \"demonstrations\", complexity = 4 }\nexplicit = { method = \"score_sheet\" }\n",
        "easy = 2\nmedium = 3\nhard = 4\n",
    );
    assert_ne!(short, shipped, "the shipped file lists its conditions with their methods");
    let (a, b) = (Study::parse(&shipped).unwrap(), Study::parse(&short).unwrap());
    assert_eq!(a.conditions, b.conditions);
    let bundle = bundle(&a);
    assert_eq!(coteach::study::version::version(&a, &bundle).0, coteach::study::version::version(&b, &bundle).0);
}

/// The shipped scripts on the export of the study with controls: the same numbers as the
/// server, with its reference condition (the score sheet: no demonstrations) and its order.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_scripts_reproduce_the_results_of_the_study_with_controls() {
    let (app, _dir) = controls_app(Some(7)).await;
    let config = SimConfig { participants: 20, seed: 7, bot: BotKind::Learner, concurrency: 8, ..SimConfig::default() };
    driver::run(&app.base, &app.study, &config, |_| {}).await.unwrap();
    let server = crate::scripts::scripts_agree_with_the_server(&app, "only").await;
    assert_eq!(server["n"], 20);
    let terms: Vec<&str> = server["model"]["fixed"].as_array().unwrap().iter().map(|f| f["term"].as_str().unwrap()).collect();
    assert!(terms.contains(&"conditionuntaught") && !terms.contains(&"conditionexplicit"), "explicit is the reference: {terms:?}");
}
