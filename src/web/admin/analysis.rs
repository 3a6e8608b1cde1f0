//! `GET /admin/analysis`: the hypotheses with their tests, the mixed model, attrition and
//! the participants who stopped part-way.

use super::{AdminPage, FigureRow};
use crate::analysis::results::{AttritionRow, Hypothesis, PartialParticipant};
use crate::app::admin::FilterQuery;
use crate::web::AppState;
use crate::web::error::ApiError;
use askama::Template;
use askama_web::WebTemplate;
use axum::extract::{Query, State};
use axum::response::{IntoResponse, Response};
use std::sync::Arc;

struct TestRow {
    name: String,
    statistic: String,
    p: String,
    effect: String,
}

struct HypothesisView {
    id: String,
    claim: String,
    measure: String,
    groups: Vec<FigureRow>,
    /// The one-sided test in the hypothesis's direction, then the robustness checks.
    primary: Option<PrimaryRow>,
    tests: Vec<TestRow>,
    exploratory: bool,
}

struct PrimaryRow {
    test: String,
    estimate: String,
    statistic: String,
    p: String,
    p_holm: String,
    verdict: String,
    as_predicted: bool,
}

struct ModelView {
    formula: String,
    observations: usize,
    participants: usize,
    fixed: Vec<(String, String, String, String, String, String)>,
    tau2: String,
    sigma2: String,
    icc: String,
    reml: String,
}

#[derive(Template, WebTemplate)]
#[template(path = "admin/analysis.html")]
struct AnalysisPage {
    title: String,
    simulated: String,
    n: usize,
    hypotheses: Vec<HypothesisView>,
    model: Option<ModelView>,
    stopping_stages: Vec<String>,
    attrition: Vec<AttritionRow>,
    partial: Vec<PartialParticipant>,
}

fn p_value(p: f64) -> String {
    if p < 0.001 { "< .001".into() } else { format!("{p:.3}") }
}

fn hypothesis_view(h: &Hypothesis) -> HypothesisView {
    let mut tests = Vec::new();
    if let Some(t) = &h.two_groups {
        tests.push(TestRow {
            name: "Welch's t (two-sided)".into(),
            statistic: format!("t({:.1}) = {:.3}", t.welch_df, t.welch_t),
            p: p_value(t.welch_p),
            effect: format!("Hedges' g = {:.3}", t.hedges_g),
        });
        tests.push(TestRow {
            name: "Mann-Whitney U".into(),
            statistic: format!("U = {:.1}", t.mann_whitney_u),
            p: p_value(t.mann_whitney_p),
            effect: format!("rank-biserial r = {:.3}", t.rank_biserial),
        });
    }
    if let Some(m) = &h.many_groups {
        tests.push(TestRow {
            name: "one-way ANOVA".into(),
            statistic: format!("F({:.0}, {:.0}) = {:.3}", m.anova_df_between, m.anova_df_within, m.anova_f),
            p: p_value(m.anova_p),
            effect: format!("η² = {:.3}", m.eta_squared),
        });
        tests.push(TestRow {
            name: "Kruskal-Wallis".into(),
            statistic: format!("H({:.0}) = {:.3}", m.kruskal_df, m.kruskal_h),
            p: p_value(m.kruskal_p),
            effect: format!("ε² = {:.3}", m.epsilon_squared),
        });
    }
    let primary = h.primary.map(|t| PrimaryRow {
        test: h.test.into(),
        estimate: format!("{:.3} [{:.3}, {:.3}]", t.estimate, t.ci_low, t.ci_high),
        statistic: format!("t({:.1}) = {:.3}", t.df, t.t),
        p: p_value(t.p_one_sided),
        p_holm: t.p_holm.map(p_value).unwrap_or_else(|| "–".into()),
        verdict: h.verdict().into(),
        as_predicted: t.as_predicted,
    });
    HypothesisView {
        id: h.id.into(),
        claim: h.claim.into(),
        measure: h.measure.into(),
        groups: h.groups.iter().map(|(l, d)| FigureRow::of(l.clone(), d)).collect(),
        primary,
        tests,
        exploratory: h.exploratory,
    }
}

pub(super) async fn analysis(State(s): State<Arc<AppState>>, _: AdminPage, Query(q): Query<FilterQuery>) -> Result<Response, ApiError> {
    let filter = q.simulated();
    let f = crate::app::figures::figures(&s, crate::app::figures::FigureKey::of(&q)).await?;
    let r = &f.results;
    let model = r.model.as_ref().map(|m| ModelView {
        formula: m.formula.clone(),
        observations: m.n_observations,
        participants: m.n_groups,
        fixed: m
            .fixed
            .iter()
            .map(|f| (f.term.clone(), format!("{:.4}", f.estimate), format!("{:.4}", f.se), format!("{:.3}", f.z), p_value(f.p), format!("[{:.4}, {:.4}]", f.ci_low, f.ci_high)))
            .collect(),
        tau2: format!("{:.5}", m.tau2),
        sigma2: format!("{:.5}", m.sigma2),
        icc: format!("{:.3}", m.icc),
        reml: format!("{:.3}", m.reml_criterion),
    });
    let stopping_stages = r.attrition.first().map(|a| a.stopped.iter().map(|(s, _)| s.clone()).collect()).unwrap_or_default();
    Ok(AnalysisPage {
        title: s.study.title.clone(),
        simulated: filter.as_str().into(),
        n: r.n,
        hypotheses: r.hypotheses.iter().map(hypothesis_view).collect(),
        model,
        stopping_stages,
        attrition: r.attrition.clone(),
        partial: r.partial.clone(),
    }
    .into_response())
}
