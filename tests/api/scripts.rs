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
    reviewer_numbers(script, server, who);
}

/// The secondary model and its likelihood-ratio test, the scales' alpha and the ceiling
/// shares: every one of them to 1e-6.
fn reviewer_numbers(script: &Value, server: &Value, who: &str) {
    for k in ["ml_deviance", "ml_tau2"] {
        close(&script["model"][k], &server["model"][k], 1e-6, &format!("{who} model {k}"));
    }
    let (ia, ib) = (&script["interaction"], &server["interaction"]);
    assert_eq!(ia.is_null(), ib.is_null(), "{who}: interaction test {ia} vs {ib}");
    if !ib.is_null() {
        for k in ["chi2", "df", "p"] {
            close(&ia["likelihood_ratio"][k], &ib["likelihood_ratio"][k], 1e-6, &format!("{who} interaction LRT {k}"));
        }
        let (ma, mb) = (&ia["model"], &ib["model"]);
        assert_eq!((&ma["n_observations"], &ma["n_groups"]), (&mb["n_observations"], &mb["n_groups"]), "{who}: interaction model size");
        let (fa, fb) = (ma["fixed"].as_array().unwrap(), mb["fixed"].as_array().unwrap());
        assert_eq!(fa.iter().map(|f| &f["term"]).collect::<Vec<_>>(), fb.iter().map(|f| &f["term"]).collect::<Vec<_>>(), "{who}: interaction model terms");
        for (x, y) in fa.iter().zip(fb) {
            let term = y["term"].as_str().unwrap();
            for k in ["estimate", "se", "z", "p", "ci_low", "ci_high"] {
                close(&x[k], &y[k], 1e-6, &format!("{who} interaction {term}.{k}"));
            }
            if who == "analysis.R" {
                assert_eq!(x["df"].is_null(), y["df"].is_null(), "{who} interaction {term}.df");
                for k in ["df", "p_satterthwaite"] {
                    close(&x[k], &y[k], 1e-6, &format!("{who} interaction {term}.{k}"));
                }
            }
        }
        for k in ["tau2", "sigma2", "icc", "ml_deviance", "ml_tau2"] {
            close(&ma[k], &mb[k], 1e-6, &format!("{who} interaction model {k}"));
        }
    }
    let scales = script["reliability"].as_array().unwrap_or_else(|| panic!("{who}: no reliability"));
    for b in server["reliability"].as_array().unwrap() {
        let scale = b["scale"].as_str().unwrap();
        let a = scales.iter().find(|a| a["scale"] == scale).unwrap_or_else(|| panic!("{who}: no alpha of {scale}"));
        assert_eq!((&a["items"], &a["n"]), (&b["items"], &b["n"]), "{who} {scale}: items and respondents");
        assert_eq!(a["alpha"].is_null(), b["alpha"].is_null(), "{who} {scale}: alpha");
        for k in ["alpha", "ci_low", "ci_high"] {
            close(&a["alpha"][k], &b["alpha"][k], 1e-6, &format!("{who} {scale} alpha.{k}"));
        }
    }
    let ceiling = script["ceiling"].as_array().unwrap_or_else(|| panic!("{who}: no ceiling"));
    for b in server["conditions"].as_array().unwrap().iter().filter(|c| c["rounds"].as_u64() > Some(0)) {
        let c = b["condition"].as_str().unwrap();
        let a = ceiling.iter().find(|a| a["condition"] == c).unwrap_or_else(|| panic!("{who}: no ceiling of {c}"));
        assert_eq!(a["rounds"], b["rounds"], "{who} {c}: rounds");
        close(&a["ceiling_share"], &b["ceiling_share"], 1e-12, &format!("{who} {c} ceiling share"));
    }
}

/// Downloads the exports and the scripts into `dir`, runs both scripts and returns the
/// server's results and the two scripts' under the same participant filter.
async fn server_and_scripts(app: &TestApp, simulated: &str, dir: &std::path::Path) -> (Value, Value, Value) {
    let admin = app.client(Some(ADMIN_TOKEN));
    let (_, server) = admin.get(&format!("/api/v1/admin/results?simulated={simulated}")).await;
    let http = reqwest::Client::new();
    for name in ["participants.csv", "rounds.csv", "survey.csv", "datapackage.json", "analysis.py", "analysis.R"] {
        let r = http.get(format!("{}/admin/export/{name}?simulated=include", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap();
        assert_eq!(r.status(), 200, "{name}");
        std::fs::write(dir.join(name), r.bytes().await.unwrap()).unwrap();
    }
    let run = |program: &str, script: &str| {
        let out = Command::new(program).arg(dir.join(script)).arg(dir).args(["--simulated", simulated, "--json"]).output().unwrap();
        assert!(out.status.success(), "{script}: {}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice::<Value>(&out.stdout).unwrap_or_else(|e| panic!("{script}: {e}\n{}", String::from_utf8_lossy(&out.stdout)))
    };
    (server, run("python3", "analysis.py"), run("Rscript", "analysis.R"))
}

/// Runs both scripts and compares them with the server's results.
pub(crate) async fn scripts_agree_with_the_server(app: &TestApp, simulated: &str) -> Value {
    let dir = tempfile::tempdir().unwrap();
    let (server, python, r) = server_and_scripts(app, simulated, dir.path()).await;
    compare(&python, &server, "analysis.py");
    compare(&r, &server, "analysis.R");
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

/// Twenty people and two dropouts, with a participant effect written into the stored ratios
/// (see the test below).
async fn people_who_differ() -> TestApp {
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
    // The offsets above are the same in every round of a participant: a configuration effect
    // that differs between participants gives the interaction test something to find.
    sqlx::query("UPDATE games SET performance_ratio = performance_ratio - 0.02 * ((participant_id * length(configuration) + unicode(configuration)) % 3) WHERE round >= 0 AND performance_ratio IS NOT NULL")
        .execute(&db)
        .await
        .unwrap();
    // The same for the questionnaire: each participant a level, each item a wobble about it
    // (reversed items answered the other way round), so that the scales have a reliability.
    for item in app.study.survey.items.iter().filter(|i| !i.is_attention()) {
        sqlx::query(
            "UPDATE survey_answers SET value = CASE WHEN ?1 THEN 8 - (1 + participant_id * 3 % 5 + participant_id * unicode(substr(item_id, -1)) % 3) \
             ELSE 1 + participant_id * 3 % 5 + participant_id * unicode(substr(item_id, -1)) % 3 END WHERE item_id = ?2",
        )
        .bind(item.reverse)
        .bind(&item.id)
        .execute(&db)
        .await
        .unwrap();
    }
    db.close().await;
    // The server caches its figures by the changes it commits itself: one more arrival
    // through it, so that nothing it read before the rows were edited behind its back is
    // served again.
    let _ = app.enrol().await;
    app
}

/// People with a participant effect (tau2 > 0, the mixed model away from its boundary) and a
/// dropout. Played games give each participant the same few ratios, so a per-participant
/// offset and a per-round wobble are written into the stored ratios: the server and the
/// exports both read those rows, which is all this test compares.
#[tokio::test]
async fn the_scripts_reproduce_the_results_of_people_who_differ() {
    let app = people_who_differ().await;
    let server = scripts_agree_with_the_server(&app, "exclude").await;
    assert_eq!(server["n"], 20);
    assert!(server["model"]["tau2"].as_f64().unwrap() > 0.0, "{}", server["model"]);
    assert!(server["interaction"]["model"]["tau2"].as_f64().unwrap() > 0.0, "{}", server["interaction"]);
    assert!(server["reliability"].as_array().unwrap().iter().any(|s| !s["alpha"].is_null()), "{}", server["reliability"]);
}

/// The largest absolute difference between the server and each script, per kind of number.
#[derive(Default)]
struct Table {
    rows: Vec<Row>,
}

/// A kind of number: its name, how many, the server's first, the largest difference of each script.
type Row = (String, usize, f64, Option<f64>, Option<f64>);

impl Table {
    /// Adds one number: the server's, the scripts' (`Null` when a script does not compute it).
    fn add(&mut self, row: &str, server: &Value, python: &Value, r: &Value) {
        let Some(s) = server.as_f64() else { return };
        let i = self.rows.iter().position(|x| x.0 == row).unwrap_or_else(|| {
            self.rows.push((row.to_string(), 0, s, None, None));
            self.rows.len() - 1
        });
        let x = &mut self.rows[i];
        x.1 += 1;
        for (script, max) in [(python, &mut x.3), (r, &mut x.4)] {
            if let Some(v) = script.as_f64() {
                let d = (v - s).abs();
                *max = Some(max.map_or(d, |m: f64| m.max(d)));
            }
        }
    }
    fn print(&self) {
        println!("| number | count | first value (server) | max abs diff, statsmodels/scipy | max abs diff, lme4/lmerTest |");
        println!("|---|---:|---:|---:|---:|");
        let f = |d: Option<f64>| d.map_or("–".to_string(), |d| format!("{d:.1e}"));
        for (row, n, first, py, r) in &self.rows {
            println!("| {row} | {n} | {first:.6} | {} | {} |", f(*py), f(*r));
        }
    }
}

fn term<'a>(fixed: &'a Value, name: &Value) -> &'a Value {
    fixed.as_array().and_then(|f| f.iter().find(|x| &x["term"] == name)).unwrap_or(&Value::Null)
}

fn by<'a>(list: &'a Value, key: &str, name: &Value) -> &'a Value {
    list.as_array().and_then(|f| f.iter().find(|x| &x[key] == name)).unwrap_or(&Value::Null)
}

/// Prints the comparison table of docs/analysis-check.md: every number the analysis reports,
/// the server's against statsmodels/scipy (analysis.py) and lme4/lmerTest (analysis.R), on
/// the data set of people who differ. Run it with
/// `PATH=/work/main/target/py/bin:$PATH cargo test --release --test api scripts::the_comparison_table -- --ignored --nocapture`.
#[tokio::test]
#[ignore = "prints the table of docs/analysis-check.md"]
async fn the_comparison_table_of_every_reported_number() {
    let app = people_who_differ().await;
    let dir = tempfile::tempdir().unwrap().keep();
    eprintln!("exports and scripts in {}", dir.display());
    let (s, py, r) = server_and_scripts(&app, "exclude", &dir).await;
    compare(&py, &s, "analysis.py");
    compare(&r, &s, "analysis.R");
    let mut t = Table::default();
    let null = Value::Null;
    for (i, c) in s["conditions"].as_array().unwrap().iter().enumerate() {
        let (a, b) = (&py["conditions"][i], &r["conditions"][i]);
        for (part, label) in [("performance_ratio", "performance ratio"), ("strategy_accuracy", "strategy accuracy")] {
            for k in ["mean", "sd", "ci_low", "ci_high"] {
                t.add(&format!("condition {label}: {}", if k == "mean" || k == "sd" { k } else { "95% CI bounds" }), &c[part][k], &a[part][k], &b[part][k]);
            }
        }
        for pair in c["scales"].as_array().unwrap() {
            let scale = pair[0].as_str().unwrap();
            for k in ["mean", "ci_low", "ci_high"] {
                t.add(
                    &format!("condition scale means and 95% CIs ({} scales)", c["scales"].as_array().unwrap().len()),
                    &pair[1][k],
                    &a["scales"][scale][k],
                    &b["scales"][scale][k],
                );
            }
        }
    }
    for (i, h) in s["hypotheses"].as_array().unwrap().iter().enumerate() {
        let (a, b) = (&py["hypotheses"][i], &r["hypotheses"][i]);
        for (j, c) in h["comparisons"].as_array().unwrap().iter().enumerate() {
            let (x, y) = (&a["comparisons"][j], &b["comparisons"][j]);
            for (k, label) in [
                ("estimate", "contrast estimate"),
                ("ci_low", "contrast 95% CI"),
                ("ci_high", "contrast 95% CI"),
                ("t", "contrast t"),
                ("df", "contrast df (Satterthwaite)"),
                ("p_one_sided", "contrast one-sided p"),
            ] {
                t.add(label, &c["contrast"][k], &x["contrast"][k], &y["contrast"][k]);
            }
            for (k, label) in [("estimate", "Hedges' g / standardised contrast"), ("se", "effect size SE"), ("ci_low", "effect size 95% CI"), ("ci_high", "effect size 95% CI")] {
                t.add(label, &c["effect"][k], &x["effect"][k], &y["effect"][k]);
            }
            for (k, label) in [
                ("welch_t", "Welch t (robustness)"),
                ("welch_df", "Welch df"),
                ("welch_p", "Welch p"),
                ("mann_whitney_u", "Mann-Whitney U"),
                ("mann_whitney_p", "Mann-Whitney p"),
                ("rank_biserial", "rank-biserial r"),
            ] {
                t.add(label, &c["two_groups"][k], &x["two_groups"][k], &y["two_groups"][k]);
            }
        }
        t.add("hypothesis p (largest one-sided)", &h["primary"]["p_one_sided"], &a["primary"]["p_one_sided"], &b["primary"]["p_one_sided"]);
        t.add("hypothesis p (Holm)", &h["primary"]["p_adjusted"], &a["primary"]["p_adjusted"], &b["primary"]["p_adjusted"]);
        for (k, label) in [("anova_f", "ANOVA F"), ("anova_p", "ANOVA p"), ("eta_squared", "eta squared"), ("kruskal_h", "Kruskal-Wallis H"), ("kruskal_p", "Kruskal-Wallis p")] {
            t.add(label, &h["many_groups"][k], &a["many_groups"][k], &b["many_groups"][k]);
        }
    }
    for (model, label) in [("model", "primary model"), ("interaction", "interaction model")] {
        let (m, a, b) =
            if model == "model" { (&s["model"], &py["model"], &r["model"]) } else { (&s["interaction"]["model"], &py["interaction"]["model"], &r["interaction"]["model"]) };
        for f in m["fixed"].as_array().unwrap() {
            let (x, y) = (term(&a["fixed"], &f["term"]), term(&b["fixed"], &f["term"]));
            for (k, what) in [
                ("estimate", "fixed effects"),
                ("se", "SEs"),
                ("ci_low", "Wald 95% CIs"),
                ("ci_high", "Wald 95% CIs"),
                ("p", "Wald p"),
                ("df", "Satterthwaite df"),
                ("p_satterthwaite", "Satterthwaite p"),
            ] {
                // statsmodels has no Satterthwaite df: the R script's column only.
                let x = if k == "df" || k == "p_satterthwaite" { &null } else { &x[k] };
                t.add(&format!("{label}: {what}"), &f[k], x, &y[k]);
            }
        }
        for (k, what) in [
            ("tau2", "participant variance (REML)"),
            ("sigma2", "residual variance (REML)"),
            ("icc", "ICC"),
            ("ml_deviance", "ML deviance"),
            ("ml_tau2", "participant variance (ML)"),
        ] {
            t.add(&format!("{label}: {what}"), &m[k], &a[k], &b[k]);
        }
    }
    for k in ["chi2", "df", "p"] {
        t.add(
            &format!("interaction likelihood-ratio {k}"),
            &s["interaction"]["likelihood_ratio"][k],
            &py["interaction"]["likelihood_ratio"][k],
            &r["interaction"]["likelihood_ratio"][k],
        );
    }
    for sc in s["reliability"].as_array().unwrap() {
        let (x, y) = (by(&py["reliability"], "scale", &sc["scale"]), by(&r["reliability"], "scale", &sc["scale"]));
        t.add("Cronbach's alpha", &sc["alpha"]["alpha"], &x["alpha"]["alpha"], &y["alpha"]["alpha"]);
        t.add("alpha: Feldt 95% CI", &sc["alpha"]["ci_low"], &x["alpha"]["ci_low"], &y["alpha"]["ci_low"]);
        t.add("alpha: Feldt 95% CI", &sc["alpha"]["ci_high"], &x["alpha"]["ci_high"], &y["alpha"]["ci_high"]);
    }
    for c in s["conditions"].as_array().unwrap() {
        let (x, y) = (by(&py["ceiling"], "condition", &c["condition"]), by(&r["ceiling"], "condition", &c["condition"]));
        t.add("ceiling share by condition", &c["ceiling_share"], &x["ceiling_share"], &y["ceiling_share"]);
    }
    println!("n = {} completers, {} rounds, {} participants in the model", s["n"], s["model"]["n_observations"], s["model"]["n_groups"]);
    t.print();
}
