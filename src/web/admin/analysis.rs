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
    /// The declared test in words, its one-sided comparisons, the hypothesis's test, then the
    /// robustness checks.
    test: String,
    comparisons: Vec<ComparisonRow>,
    primary: Option<PrimaryRow>,
    tests: Vec<TestRow>,
    exploratory: bool,
}

struct ComparisonRow {
    test: String,
    estimate: String,
    statistic: String,
    p: String,
    effect: String,
}

struct PrimaryRow {
    estimate: String,
    statistic: String,
    p: String,
    p_adjusted: String,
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
    /// The study's correction and level, e.g. "Holm" and "0.05".
    correction: String,
    alpha: String,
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
    let several = h.comparisons.len() > 1;
    for c in &h.comparisons {
        let Some(t) = &c.two_groups else { continue };
        let of = if several { format!(", {}", c.test) } else { String::new() };
        tests.push(TestRow {
            name: format!("Welch's t (two-sided, participants pooled{of})"),
            statistic: format!("t({:.1}) = {:.3}", t.welch_df, t.welch_t),
            p: p_value(t.welch_p),
            effect: format!("Hedges' g = {:.3}", t.hedges_g),
        });
        tests.push(TestRow {
            name: format!("Mann-Whitney U (participants pooled{of})"),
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
    let comparisons = h
        .comparisons
        .iter()
        .map(|c| ComparisonRow {
            test: c.test.clone(),
            estimate: c.contrast.map(|t| format!("{:.3} [{:.3}, {:.3}]", t.estimate, t.ci_low, t.ci_high)).unwrap_or_else(|| "–".into()),
            statistic: c.contrast.map(|t| format!("t({:.1}) = {:.3}", t.df, t.t)).unwrap_or_else(|| "–".into()),
            p: c.contrast.map(|t| p_value(t.p_one_sided)).unwrap_or_else(|| "–".into()),
            effect: c
                .effect
                .map(|e| format!("{} = {:.3} [{:.3}, {:.3}]", if e.kind == "hedges_g" { "Hedges' g" } else { "standardised contrast" }, e.estimate, e.ci_low, e.ci_high))
                .unwrap_or_else(|| "–".into()),
        })
        .collect();
    let primary = h.primary.map(|t| PrimaryRow {
        estimate: format!("{:.3} [{:.3}, {:.3}]", t.estimate, t.ci_low, t.ci_high),
        statistic: format!("t({:.1}) = {:.3}", t.df, t.t),
        p: p_value(t.p_one_sided),
        p_adjusted: t.p_adjusted.map(p_value).unwrap_or_else(|| "–".into()),
        verdict: h.verdict().into(),
        as_predicted: t.as_predicted,
    });
    HypothesisView {
        id: h.id.clone(),
        claim: h.claim.clone(),
        measure: h.measure.clone(),
        test: h.test.clone(),
        comparisons,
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
        correction: match r.correction {
            crate::study::plan::Correction::Holm => "Holm".into(),
            crate::study::plan::Correction::Bonferroni => "Bonferroni".into(),
            crate::study::plan::Correction::None => "none".into(),
        },
        alpha: format!("{}", r.alpha),
        hypotheses: r.hypotheses.iter().map(hypothesis_view).collect(),
        model,
        stopping_stages,
        attrition: r.attrition.clone(),
        partial: r.partial.clone(),
    }
    .into_response())
}
