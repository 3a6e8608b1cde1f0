//! The analysis a reviewer expects, through the API and the page: completers only, the
//! attrition table, one-sided hypotheses with Holm's adjustment, the mixed model with its
//! residual figure, the interaction test, the scales' alpha and the ceiling.

use crate::common::*;
use reqwest::StatusCode;

#[tokio::test]
async fn results_use_completers_and_list_the_partial_participants_apart() {
    let app = spawn_app().await;
    let mut finished = 0;
    // Two per condition, one greedy and one optimal player in each, so that every condition
    // has a spread and every hypothesis its primary test (assignment order is random).
    let mut seen = std::collections::HashSet::new();
    for _ in 0..8 {
        let (c, v) = app.enrol().await;
        let first = seen.insert(v["condition"].as_str().unwrap().to_string());
        run_participant(&c, &app.study, if first { Play::Greedy } else { Play::Optimal }).await;
        finished += 1;
    }
    // One stops after the practice game: counted as started, in no figure or test.
    let (stopper, v) = app.enrol().await;
    finish_practice(&stopper, &app.study).await;
    let stopper_code = v["participant_id"].as_str().unwrap().to_string();
    let stopper_condition = v["condition"].as_str().unwrap().to_string();

    let admin = app.client(Some(ADMIN_TOKEN));
    let (st, r) = admin.get("/api/v1/admin/results").await;
    assert_eq!(st, StatusCode::OK, "{r}");
    assert_eq!(r["n"], finished);
    let started: u64 = r["attrition"].as_array().unwrap().iter().map(|a| a["started"].as_u64().unwrap()).sum();
    let done: u64 = r["attrition"].as_array().unwrap().iter().map(|a| a["finished"].as_u64().unwrap()).sum();
    assert_eq!((started, done), (finished + 1, finished));
    let row = r["attrition"].as_array().unwrap().iter().find(|a| a["condition"] == stopper_condition.as_str()).unwrap();
    assert_eq!(row["in_progress"], 1, "seen within the active window: not yet a dropout");
    assert_eq!(r["partial"].as_array().unwrap().len(), 1);
    assert_eq!(r["partial"][0]["code"], stopper_code.as_str());
    let figures_n: u64 = r["conditions"].as_array().unwrap().iter().map(|c| c["performance_ratio"]["n"].as_u64().unwrap()).sum();
    assert_eq!(figures_n, finished);
    // Every hypothesis says its one-sided test; H1-H3 share a Holm family.
    for h in r["hypotheses"].as_array().unwrap() {
        assert!(h["test"].as_str().unwrap().contains("one-sided"), "{h}");
        if let Some(p) = h["primary"].as_object() {
            assert!(p["p_adjusted"].as_f64().unwrap() >= p["p_one_sided"].as_f64().unwrap());
        }
    }
    let model = &r["model"];
    assert_eq!(model["n_observations"], finished * app.study.configurations.len() as u64);
    assert_eq!(model["n_groups"], finished);
    assert!(model["icc"].as_f64().unwrap() >= 0.0 && model["icc"].as_f64().unwrap() <= 1.0);

    let html = reqwest::Client::new().get(format!("{}/admin/analysis", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap().text().await.unwrap();
    assert!(html.contains("Primary model: linear mixed model (REML)"));
    assert!(html.contains("Attrition by condition"));
    assert!(html.contains(&format!("/admin/participants/{stopper_code}")), "the partial participant is listed");
    assert!(html.contains("p (Holm)") && html.contains("95% CI"));
    // What a reviewer asks for besides: the residuals of the primary model, the interaction's
    // likelihood-ratio test (3 conditions x 3 configurations beyond the references), alpha
    // per scale and the ceiling by condition.
    let lr = &r["interaction"]["likelihood_ratio"];
    assert_eq!(lr["df"], 9.0, "{}", r["interaction"]);
    assert!(lr["chi2"].as_f64().unwrap() >= 0.0 && (0.0..=1.0).contains(&lr["p"].as_f64().unwrap()));
    assert_eq!(r["interaction"]["model"]["fixed"].as_array().unwrap().len(), model["fixed"].as_array().unwrap().len() + 9);
    let figure = html.split(r#"<svg class="chart residuals""#).nth(1).expect("the residual figure").split("</svg>").next().unwrap();
    assert_eq!(figure.matches("<circle").count() as u64, finished * app.study.configurations.len() as u64, "a point per round");
    assert!(figure.contains(r#"class="zero""#) && figure.contains("fitted performance ratio") && figure.contains("residual"));
    assert!(html.contains("Secondary model: condition × configuration interaction") && html.contains("Likelihood-ratio test: χ²(9) = "), "the interaction test");
    assert!(html.contains("Cronbach's α") && html.contains("at the ceiling") && html.contains("df (Satterthwaite)"));
}
