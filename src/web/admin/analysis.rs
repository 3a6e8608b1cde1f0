//! `GET /admin/analysis`: the hypotheses with their tests, the mixed model with its
//! residuals and the interaction test, the scales' reliability, the ceiling, attrition and
//! the participants who stopped part-way.

use super::{AdminPage, FigureRow};
use crate::analysis::mixed::FixedEffect;
use crate::analysis::results::{AttritionRow, Hypothesis, PartialParticipant, Results};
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

struct FixedRow {
    term: String,
    estimate: String,
    se: String,
    z: String,
    p: String,
    ci: String,
    /// Satterthwaite's df and the t test's p; a dash on the boundary (no participant variance).
    df: String,
    p_t: String,
}

impl FixedRow {
    fn of(f: &FixedEffect) -> Self {
        FixedRow {
            term: f.term.clone(),
            estimate: format!("{:.4}", f.estimate),
            se: format!("{:.4}", f.se),
            z: format!("{:.3}", f.z),
            p: p_value(f.p),
            ci: format!("[{:.4}, {:.4}]", f.ci_low, f.ci_high),
            df: super::fmt(f.df, 1),
            p_t: f.p_satterthwaite.map(p_value).unwrap_or_else(|| "–".into()),
        }
    }
}

struct ModelView {
    formula: String,
    observations: usize,
    participants: usize,
    fixed: Vec<FixedRow>,
    tau2: String,
    sigma2: String,
    icc: String,
    reml: String,
    /// The reference condition: the first of the models' order with finished rounds.
    reference: String,
    /// Residuals against fitted values (with the participants' predicted intercepts), SVG.
    residual_figure: String,
}

struct InteractionView {
    formula: String,
    statistic: String,
    p: String,
    deviances: String,
    /// The interaction's terms only: the main effects are the primary model's business.
    fixed: Vec<FixedRow>,
    tau2: String,
    sigma2: String,
}

struct ReliabilityRow {
    scale: String,
    items: usize,
    n: usize,
    alpha: String,
}

struct CeilingRow {
    condition: String,
    rounds: usize,
    share: String,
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
    interaction: Option<InteractionView>,
    reliability: Vec<ReliabilityRow>,
    ceiling: Vec<CeilingRow>,
    stopping_stages: Vec<String>,
    attrition: Vec<AttritionRow>,
    partial: Vec<PartialParticipant>,
    /// The recorded pre-registration, when there is one: it labels what is confirmatory.
    prereg: Option<super::Preregistered>,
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
        fixed: m.fixed.iter().map(FixedRow::of).collect(),
        reference: crate::analysis::results::model_conditions(&s.study)
            .into_iter()
            .find(|c| r.conditions.iter().any(|rc| &rc.condition == c && rc.performance_ratio.n > 0))
            .unwrap_or_default(),
        tau2: format!("{:.5}", m.tau2),
        sigma2: format!("{:.5}", m.sigma2),
        icc: format!("{:.3}", m.icc),
        reml: format!("{:.3}", m.reml_criterion),
        residual_figure: crate::web::charts::residuals("Residuals against fitted values", "fitted performance ratio", "residual (ratio - fitted)", &m.residuals),
    });
    let (interaction, reliability, ceiling) = reviewer_views(r);
    let prereg = super::preregistered(&s, &q).await?;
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
        interaction,
        reliability,
        ceiling,
        stopping_stages,
        attrition: r.attrition.clone(),
        partial: r.partial.clone(),
        prereg,
    }
    .into_response())
}

/// The interaction test, the scales' reliability and the ceiling shares, as the page shows them.
fn reviewer_views(r: &Results) -> (Option<InteractionView>, Vec<ReliabilityRow>, Vec<CeilingRow>) {
    let interaction = r.interaction.as_ref().map(|i| {
        let primary = r.model.as_ref().map(|m| m.ml_deviance).unwrap_or(f64::NAN);
        InteractionView {
            formula: i.model.formula.clone(),
            statistic: format!("χ²({:.0}) = {:.3}", i.likelihood_ratio.df, i.likelihood_ratio.chi2),
            p: p_value(i.likelihood_ratio.p),
            deviances: format!("{primary:.3} (primary) and {:.3} (with the interaction)", i.model.ml_deviance),
            fixed: i.model.fixed.iter().filter(|f| f.term.contains(':')).map(FixedRow::of).collect(),
            tau2: format!("{:.5}", i.model.tau2),
            sigma2: format!("{:.5}", i.model.sigma2),
        }
    });
    let reliability = r
        .reliability
        .iter()
        .map(|s| ReliabilityRow {
            scale: s.scale.clone(),
            items: s.items,
            n: s.n,
            alpha: s.alpha.as_ref().map(|a| format!("{:.3} [{:.3}, {:.3}]", a.alpha, a.ci_low, a.ci_high)).unwrap_or_else(|| "–".into()),
        })
        .collect();
    let ceiling = r
        .conditions
        .iter()
        .map(|c| CeilingRow { condition: c.condition.clone(), rounds: c.rounds, share: c.ceiling_share.map(|s| format!("{:.1} %", 100.0 * s)).unwrap_or_else(|| "–".into()) })
        .collect();
    (interaction, reliability, ceiling)
}
