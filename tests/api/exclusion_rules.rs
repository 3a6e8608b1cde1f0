//! The study's declared exclusion rules over HTTP (issue 27): each rule fires at its bound
//! and not before, the exclusions reach the participant list, the exports and the Prolific
//! approvals, and the participant flow's counts agree with the database.

use crate::common::*;
use coteach::api::client::{Call, Game};
use coteach::api::{ComprehensionAnswers, ComprehensionCheck};
use reqwest::StatusCode;
use serde_json::{Value, json};

/// The shipped study keeping only the exclusion rules named.
fn keeping_rules(text: String, keep: &[&str]) -> String {
    let mut out = String::new();
    let mut block: Vec<&str> = vec![];
    let flush = |block: &mut Vec<&str>, out: &mut String| {
        let is_rule = block.first().is_some_and(|l| l.trim() == "[[exclusions]]");
        let kept = !is_rule || block.iter().any(|l| keep.iter().any(|k| l.trim() == format!("id = \"{k}\"")));
        if kept {
            for l in block.iter() {
                out.push_str(l);
                out.push('\n');
            }
        }
        block.clear();
    };
    for line in text.lines() {
        if line.starts_with('[') {
            flush(&mut block, &mut out);
        }
        block.push(line);
    }
    flush(&mut block, &mut out);
    out
}

/// The tests post `viewed` without watching: the page's too-fast check off, as in every test.
fn unwatched_ok(text: String) -> String {
    text.replacen("\nmin_step_ms = 500\n", "\nmin_step_ms = 0\n", 1)
}

/// Questionnaire answers: the scale items varied (never one answer everywhere) unless
/// `same` is given, the attention items passed unless `failed` of them are failed.
fn survey(app: &TestApp, same: Option<i64>, failed: usize) -> Value {
    let mut attention_seen = 0;
    let answers = app
        .study
        .survey
        .items
        .iter()
        .enumerate()
        .map(|(i, item)| {
            let v = match &item.attention {
                Some(pass) => {
                    attention_seen += 1;
                    // 7 passes neither shipped attention item.
                    if attention_seen <= failed { 7 } else { pass[0] }
                }
                None => same.unwrap_or(1 + (i as i64 % 7)),
            };
            (item.id.clone(), json!(v))
        })
        .collect();
    Value::Object(answers)
}

/// A participant with a Prolific id, through the whole study: every round's turns decided
/// in `decision_ms`, the questionnaire answered with `answers`.
async fn participant(app: &TestApp, n: u32, decision_ms: f64, answers: Value) -> Client {
    let pid = format!("{:024x}", 0x5f00_0000_u64 + n as u64);
    let c = app.client(None);
    let (st, v) = c.call(Call::Enrol(&consenting_as(&pid))).await;
    assert_eq!(st, StatusCode::CREATED, "{v}");
    let c = app.client(Some(v["token"].as_str().unwrap()));
    finish_practice(&c, &app.study).await;
    let (_, me) = c.call(Call::Me).await;
    for r in me["rounds"].as_array().unwrap() {
        let i = r["index"].as_u64().unwrap() as usize;
        let cfg = r["configuration"].as_str().unwrap();
        watch_teaching(&c, i).await;
        let (st, g) = c.call(Call::StartGame(Game::Round(i))).await;
        assert_eq!(st, StatusCode::OK, "{g}");
        play_game_ms(&c, &app.study, Game::Round(i), cfg, Play::Optimal, decision_ms).await;
        let (st, _) = c.call(Call::Strategy(i)).await;
        assert_eq!(st, StatusCode::OK);
        let (st, v) = c.call(Call::ChooseStrategy(i, &choosing(cfg))).await;
        assert_eq!(st, StatusCode::NO_CONTENT, "{v}");
    }
    let (st, _) = c.call(Call::Survey).await;
    assert_eq!(st, StatusCode::OK);
    let (st, v) = c.call(Call::AnswerSurvey(&answering(answers))).await;
    assert_eq!(st, StatusCode::NO_CONTENT, "{v}");
    let (st, done) = c.call(Call::Complete).await;
    assert_eq!(st, StatusCode::OK, "{done}");
    c
}

/// The rules each participant broke, by participant code, as the admin API lists them.
async fn excluded_by(app: &TestApp) -> std::collections::BTreeMap<String, Vec<String>> {
    let admin = app.client(Some(ADMIN_TOKEN));
    let (st, list) = admin.get("/api/v1/admin/participants").await;
    assert_eq!(st, StatusCode::OK, "{list}");
    list["participants"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p["participant_id"].as_str().unwrap().to_string(), p["excluded_by"].as_array().unwrap().iter().map(|r| r.as_str().unwrap().to_string()).collect()))
        .collect()
}

async fn code_of(c: &Client) -> String {
    let (_, me) = c.call(Call::Me).await;
    me["participant_id"].as_str().unwrap().to_string()
}

async fn csv(app: &TestApp, file: &str) -> Vec<std::collections::HashMap<String, String>> {
    let r = reqwest::Client::new().get(format!("{}/admin/export/{file}?simulated=include", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK, "{file}");
    let text = r.text().await.unwrap();
    let mut rd = csv::Reader::from_reader(text.as_bytes());
    let header: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
    rd.records().map(|r| header.iter().cloned().zip(r.unwrap().iter().map(String::from)).collect()).collect()
}

#[tokio::test]
async fn each_rule_fires_at_its_bound_and_not_before_and_the_flow_counts_match_the_database() {
    let (app, _dir) = app_with_study(|s| keeping_rules(unwatched_ok(s), &["attention", "rushed_games", "straightlining"])).await;
    assert_eq!(app.study.exclusions.iter().map(|r| r.id.as_str()).collect::<Vec<_>>(), ["attention", "rushed_games", "straightlining"]);
    // At the bounds, on the side that keeps: one attention item failed (the rule needs 2),
    // a median decision of 300 ms (the rule is below 300), one scale answer different.
    let careful = participant(&app, 1, 300.0, survey(&app, None, 1)).await;
    let mut nearly_same = survey(&app, Some(4), 0);
    let first_scale_item = app.study.survey.items.iter().find(|i| !i.is_attention()).unwrap().id.clone();
    nearly_same[&first_scale_item] = json!(5);
    let one_different = participant(&app, 2, 800.0, nearly_same).await;
    // Over each bound by the least step.
    let inattentive = participant(&app, 3, 800.0, survey(&app, None, 2)).await;
    let hasty = participant(&app, 4, 299.0, survey(&app, None, 0)).await;
    let straight = participant(&app, 5, 800.0, survey(&app, Some(4), 0)).await;
    // Every rule at once: counted under the first (attention), listed under all three.
    let careless = participant(&app, 6, 100.0, survey(&app, Some(4), 2)).await;

    let by = excluded_by(&app).await;
    let rules_of = |c: &str| by[c].clone();
    assert_eq!(rules_of(&code_of(&careful).await), Vec::<String>::new());
    assert_eq!(rules_of(&code_of(&one_different).await), Vec::<String>::new());
    assert_eq!(rules_of(&code_of(&inattentive).await), ["attention"]);
    assert_eq!(rules_of(&code_of(&hasty).await), ["rushed_games"]);
    assert_eq!(rules_of(&code_of(&straight).await), ["straightlining"]);
    assert_eq!(rules_of(&code_of(&careless).await), ["attention", "rushed_games", "straightlining"]);

    // The participant's page names the rule, the measured value and the bound.
    let admin = app.client(Some(ADMIN_TOKEN));
    let (_, d) = admin.get(&format!("/api/v1/admin/participants/{}", code_of(&hasty).await)).await;
    assert_eq!(d["rule_exclusions"][0]["rule"], "rushed_games");
    assert_eq!((d["rule_exclusions"][0]["value"].as_f64(), d["rule_exclusions"][0]["bound"].as_str()), (Some(299.0), Some("below 300")));
    let page =
        reqwest::Client::new().get(format!("{}/admin/participants/{}", app.base, code_of(&hasty).await)).bearer_auth(ADMIN_TOKEN).send().await.unwrap().text().await.unwrap();
    assert!(page.contains("rushed_games") && page.contains("Measured 299, bound below 300"), "{page}");

    // One screened out by the comprehension check, one still at the practice.
    let (gone, _) = app.enrol().await;
    let (st, _) = gone.call(Call::StartGame(Game::Practice)).await;
    assert_eq!(st, StatusCode::OK);
    play_game(&gone, &app.study, Game::Practice, "practice", Play::Optimal).await;
    let plan = app.study.comprehension.clone().unwrap();
    for _ in 0..plan.max_attempts {
        let (_, check) = gone.call(Call::Comprehension).await;
        let check: ComprehensionCheck = serde_json::from_value(check).unwrap();
        let answers = check.items.iter().map(|q| (q.id.clone(), ((plan.items.iter().find(|i| i.id == q.id).unwrap().correct + 1) % q.options.len()) as u32)).collect();
        let (st, r) = gone.call(Call::AnswerComprehension(&ComprehensionAnswers { attempt: check.attempt, answers })).await;
        assert_eq!(st, StatusCode::OK, "{r}");
    }
    let (_, me) = gone.call(Call::Me).await;
    assert_eq!(me["stage"], "screened_out");
    let _still_practising = app.enrol().await;

    // The flow against the database.
    let (st, flow) = admin.get("/api/v1/admin/flow").await;
    assert_eq!(st, StatusCode::OK, "{flow}");
    let total = |rows: &Value, step: &str| rows.as_array().unwrap().iter().find(|r| r["step"] == step).unwrap_or_else(|| panic!("{step} in {rows}"))["total"].as_u64().unwrap();
    let db = app.db().await;
    let count = |sql: &'static str| {
        let db = db.clone();
        async move { sqlx::query_scalar::<_, i64>(sql).fetch_one(&db).await.unwrap() as u64 }
    };
    assert_eq!(total(&flow["rows"], "consented"), count("SELECT COUNT(*) FROM participants").await);
    assert_eq!(total(&flow["rows"], "consented"), 8);
    assert_eq!(total(&flow["rows"], "screened_out"), count("SELECT COUNT(*) FROM participants WHERE stage = 'screened_out'").await);
    assert_eq!(total(&flow["rows"], "screened_out"), 1);
    assert_eq!(total(&flow["rows"], "finished"), count("SELECT COUNT(*) FROM participants WHERE completed_at IS NOT NULL").await);
    assert_eq!(total(&flow["rows"], "finished"), 6);
    assert_eq!(total(&flow["rows"], "in_progress"), 1);
    assert_eq!(total(&flow["rows"], "started_round_1"), 6);
    // Each participant once, under the first rule broken; every rule in the second table.
    assert_eq!(total(&flow["rows"], "excluded_attention"), 2);
    assert_eq!(total(&flow["rows"], "excluded_rushed_games"), 1);
    assert_eq!(total(&flow["rows"], "excluded_straightlining"), 1);
    assert_eq!(total(&flow["rows"], "excluded_attention"), count("SELECT COUNT(*) FROM rule_exclusions WHERE rank = 0").await);
    assert_eq!(total(&flow["broken"], "broke_attention"), count("SELECT COUNT(*) FROM rule_exclusions WHERE rule = 'attention'").await);
    assert_eq!(total(&flow["broken"], "broke_rushed_games"), 2);
    assert_eq!(total(&flow["broken"], "broke_straightlining"), 2);
    assert_eq!(total(&flow["rows"], "analysed"), 2);
    let per_condition: u64 =
        flow["rows"].as_array().unwrap().iter().find(|r| r["step"] == "consented").unwrap()["by_condition"].as_array().unwrap().iter().map(|n| n.as_u64().unwrap()).sum();
    assert_eq!(per_condition, 8);
    // The analysis keeps the same two.
    let (_, results) = admin.get("/api/v1/admin/results").await;
    assert_eq!(results["n"], 2, "{results}");

    // Applying the rules again changes nothing; a manual exclusion moves one analysed
    // participant to excluded_manual.
    let (st, r) = admin.post("/api/v1/admin/exclusions/apply", json!({})).await;
    assert_eq!((st, r["changed"].as_u64()), (StatusCode::OK, Some(0)), "{r}");
    let (st, _) = admin.post(&format!("/api/v1/admin/participants/{}/exclusion", code_of(&careful).await), json!({"excluded": true, "reason": "asked to be left out"})).await;
    assert_eq!(st, StatusCode::NO_CONTENT);
    let (_, flow) = admin.get("/api/v1/admin/flow").await;
    assert_eq!((total(&flow["rows"], "excluded_manual"), total(&flow["rows"], "analysed")), (1, 1));
    // The rule exclusions are audited, one line per rule newly broken.
    assert_eq!(count("SELECT COUNT(*) FROM audit_log WHERE action = 'exclude' AND reason LIKE 'rule %'").await, count("SELECT COUNT(*) FROM rule_exclusions").await);

    // The exports: flow.csv as the API, participants.csv's excluded_by, the approvals.
    let flow_csv = csv(&app, "flow.csv").await;
    let analysed = flow_csv.iter().find(|r| r["table"] == "flow" && r["step"] == "analysed" && r["condition"] == "all").unwrap();
    assert_eq!(analysed["n"], "1");
    let people = csv(&app, "participants.csv").await;
    let careless_code = code_of(&careless).await;
    let row = people.iter().find(|r| r["participant"] == careless_code).unwrap();
    assert_eq!((row["excluded"].as_str(), row["excluded_by"].as_str()), ("TRUE", "attention"));
    assert_eq!(row["rules_broken"], "attention|rushed_games|straightlining");
    let approvals = csv(&app, "prolific_approvals.csv").await;
    let statuses: Vec<&str> = approvals.iter().map(|r| r["status"].as_str()).collect();
    assert_eq!(statuses.iter().filter(|s| **s == "REVIEW").count(), 5, "{approvals:?}");
    assert_eq!(statuses.iter().filter(|s| **s == "APPROVE").count(), 1, "{approvals:?}");
}

#[tokio::test]
async fn the_shipped_rules_on_the_time_measures_exclude_a_participant_who_hurried() {
    // The tests' participants finish in well under a second: under every time rule.
    let (app, _dir) = app_with_study(unwatched_ok).await;
    let c = participant(&app, 7, 800.0, survey(&app, None, 0)).await;
    let by = excluded_by(&app).await;
    let rules = &by[&code_of(&c).await];
    for rule in ["too_fast", "rushed_strategy"] {
        assert!(rules.iter().any(|r| r == rule), "{rule} in {rules:?}");
    }
    for rule in ["attention", "rushed_games", "straightlining"] {
        assert!(!rules.iter().any(|r| r == rule), "{rule} not in {rules:?}");
    }
    let admin = app.client(Some(ADMIN_TOKEN));
    let (_, d) = admin.get(&format!("/api/v1/admin/participants/{}", code_of(&c).await)).await;
    let too_fast = d["rule_exclusions"].as_array().unwrap().iter().find(|r| r["rule"] == "too_fast").unwrap().clone();
    assert!(too_fast["value"].as_f64().unwrap() < 1.0 && too_fast["bound"] == "below 3", "{too_fast}");
}
