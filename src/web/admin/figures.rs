//! The dashboard's figures that change while the study runs: enrolment and balance with the
//! time to finish, the live monitor, the results. The dashboard shows them in place, and
//! `GET /admin/figures` (same filter) answers them alone, for `static/admin-dashboard.js`
//! to put in place of the old ones without reloading the page.

use super::FigureRow;
use crate::analysis::descriptive::{Descriptive, describe, percentile};
use crate::analysis::flow::{Flow, FlowRow};
use crate::analysis::results::Results;
use crate::api::LiveMonitor;
use crate::app::admin::FilterQuery;
use crate::app::monitor::{idle_for, live_monitor};
use crate::web::AppState;
use crate::web::auth::Admin;
use crate::web::charts::{Bar, FlowBox, bars, flow};
use crate::web::error::{ApiError, ApiResult};
use askama::Template;
use askama_web::WebTemplate;
use axum::extract::{Query, State};
use axum::response::{IntoResponse, Response};
use std::sync::Arc;

#[derive(Template, WebTemplate)]
#[template(path = "admin/dashboard_figures.html")]
pub(super) struct DashboardFigures {
    enrolment: Vec<EnrolmentRow>,
    balance_spread: u64,
    active_window: u32,
    finish: TimeToFinish,
    live: LiveMonitor,
    live_rows: Vec<LiveRow>,
    figures: Vec<Figure>,
    scale_figures: Vec<Figure>,
    n: usize,
    flow: FlowView,
    /// A pre-registration is recorded: these figures are not among its declared tests.
    exploratory: bool,
}

/// The participant flow as the dashboard shows it: the diagram, the table by condition
/// (each participant once, then every rule each broke) and the attrition test.
struct FlowView {
    svg: String,
    conditions: Vec<String>,
    rows: Vec<(String, Vec<usize>, usize)>,
    broken: Vec<(String, Vec<usize>, usize)>,
    attrition: String,
    flagged: bool,
}

/// The steps that leave the main column of the diagram.
const ASIDE: [&str; 4] = ["screened_out", "in_progress", "left_before_check", "dropped_out"];

fn flow_view(f: &Flow) -> FlowView {
    let boxes: Vec<FlowBox> = f
        .rows
        .iter()
        .filter(|r| !r.step.starts_with("excluded_") || r.total > 0)
        .map(|r| FlowBox { label: r.label.clone(), n: r.total, aside: ASIDE.contains(&r.step.as_str()) || r.step.starts_with("excluded_") })
        .collect();
    let table = |rows: &[FlowRow]| rows.iter().map(|r| (r.label.clone(), r.by_condition.clone(), r.total)).collect();
    let a = &f.attrition;
    let attrition = match (a.test, a.statistic, a.p) {
        ("chi_square", Some(x), Some(p)) => format!(
            "Dropouts by condition: {:?} of {:?} who went on to the rounds; chi-square({}) = {x:.2}, p = {}",
            a.dropped,
            a.dropped.iter().zip(&a.finished).map(|(d, f)| d + f).collect::<Vec<_>>(),
            a.df.unwrap_or(0.0),
            p_text(p)
        ),
        ("fisher_exact", _, Some(p)) => format!(
            "Dropouts by condition: {:?} of {:?} who went on to the rounds; an expected count is below 5, so Fisher's exact test: p = {}",
            a.dropped,
            a.dropped.iter().zip(&a.finished).map(|(d, f)| d + f).collect::<Vec<_>>(),
            p_text(p)
        ),
        _ => "Dropouts by condition: nothing to compare yet (no dropouts, or fewer than two conditions with participants).".into(),
    };
    FlowView { svg: flow("Participant flow", &boxes), conditions: f.conditions.clone(), rows: table(&f.rows), broken: table(&f.broken), attrition, flagged: a.flagged }
}

fn p_text(p: f64) -> String {
    if p < 0.001 { "< .001".into() } else { format!("{p:.3}") }
}

impl DashboardFigures {
    /// What a screen reader is told when the enrolment part changed.
    fn enrolment_summary(&self) -> String {
        let started: u64 = self.enrolment.iter().map(|r| r.total).sum();
        let completed: u64 = self.enrolment.iter().map(|r| r.completed).sum();
        format!("Enrolment: {started} started, {completed} completed, balance spread {}; time to finish: median {}, n = {}", self.balance_spread, self.finish.median, self.finish.n)
    }
}

struct EnrolmentRow {
    condition: String,
    complexity: String,
    total: u64,
    active: u64,
    completed: u64,
    abandoned: u64,
    excluded: u64,
    simulated: u64,
    stages: String,
}

/// How long the finished participants took from enrolment to their completion code.
struct TimeToFinish {
    n: usize,
    median: String,
    p90: String,
}

/// The median and 90th percentile of the time to finish, as the dashboard says them.
fn time_to_finish(seconds: &[f64]) -> TimeToFinish {
    let shown = |s: Option<f64>| s.filter(|s| s.is_finite()).map(|s| idle_for(s.round() as i64)).unwrap_or_else(|| "–".into());
    TimeToFinish { n: seconds.len(), median: shown(describe(seconds).median), p90: shown(Some(percentile(seconds, 0.9))) }
}

struct Figure {
    svg: String,
    rows: Vec<FigureRow>,
}

/// A row of the live monitor as the page shows it.
struct LiveRow {
    code: String,
    condition: String,
    stage: String,
    round: String,
    idle_for: String,
    idle: bool,
    simulated: bool,
    excluded: bool,
}

fn live_rows(m: &LiveMonitor) -> Vec<LiveRow> {
    m.participants
        .iter()
        .map(|p| LiveRow {
            code: p.participant_id.clone(),
            condition: p.condition.clone(),
            stage: p.stage.clone(),
            round: p.round.map(|r| (r + 1).to_string()).unwrap_or_default(),
            idle_for: idle_for(p.seconds_since_last_action),
            idle: p.idle,
            simulated: p.simulated,
            excluded: p.excluded,
        })
        .collect()
}

fn figure(title: &str, y_label: &str, rows: Vec<(String, Descriptive)>, y_min: f64, y_max: f64) -> Figure {
    let bars_data: Vec<Bar> = rows.iter().map(|(l, d)| Bar { label: l.clone(), mean: d.mean, ci: d.ci_low.zip(d.ci_high), n: d.n }).collect();
    Figure { svg: bars(title, y_label, &bars_data, y_min, y_max), rows: rows.iter().map(|(label, d)| FigureRow::of(label.clone(), d)).collect() }
}

/// Fig. 4 and 5, then Fig. 6 for each questionnaire scale.
fn charts(s: &AppState, r: &Results) -> (Vec<Figure>, Vec<Figure>) {
    let main = vec![
        figure(
            "Fig. 4: performance ratio by condition (mean, 95% CI)",
            "team score / optimal",
            r.conditions.iter().map(|c| (c.condition.clone(), c.performance_ratio)).collect(),
            0.0,
            1.0,
        ),
        figure(
            "Fig. 5: strategy identification accuracy (mean, 95% CI)",
            "share correct",
            r.conditions.iter().map(|c| (c.condition.clone(), c.strategy_accuracy)).collect(),
            0.0,
            1.0,
        ),
    ];
    let scales = s
        .study
        .survey
        .scales()
        .iter()
        .map(|scale| {
            let rows = r.conditions.iter().map(|c| (c.condition.clone(), c.scales.iter().find(|(n, _)| n == scale).map(|x| x.1).unwrap_or(describe(&[])))).collect();
            figure(
                &format!("Fig. 6: {} (reverse items scored)", scale.replace('_', " ")),
                &format!("{}-{} scale", s.study.survey.min, s.study.survey.max),
                rows,
                s.study.survey.min as f64,
                s.study.survey.max as f64,
            )
        })
        .collect();
    (main, scales)
}

/// The figures of the filter: the cached statistics, the live monitor and the time to finish.
pub(super) async fn shown(s: &Arc<AppState>, q: &FilterQuery) -> ApiResult<DashboardFigures> {
    let f = crate::app::figures::figures(s, crate::app::figures::FigureKey::of(q)).await?;
    let (summary, r) = (&f.summary, &f.results);
    let enrolment = summary
        .conditions
        .iter()
        .map(|c| EnrolmentRow {
            condition: c.condition.clone(),
            complexity: c.complexity.map(|k| format!("k = {k}")).unwrap_or_else(|| "score sheet".into()),
            total: c.total as u64,
            active: c.active as u64,
            completed: c.completed as u64,
            abandoned: c.abandoned as u64,
            excluded: c.excluded as u64,
            simulated: c.simulated as u64,
            stages: c.by_stage.iter().map(|(k, v)| format!("{k} {v}")).collect::<Vec<_>>().join(" · "),
        })
        .collect();
    let (figures, scale_figures) = charts(s, r);
    let live = live_monitor(s).await?;
    let finish = time_to_finish(&f.finish_seconds);
    Ok(DashboardFigures {
        enrolment,
        balance_spread: summary.balance.spread as u64,
        active_window: s.study.active_window_minutes,
        finish,
        live_rows: live_rows(&live),
        live,
        figures,
        scale_figures,
        n: r.n,
        flow: flow_view(&f.flow),
        exploratory: super::preregistered(s, q).await?.is_some(),
    })
}

/// `GET /admin/figures`: the dashboard's changing parts alone. A stranger gets 401 rather
/// than the login page, so that the script can say the session ended.
pub(super) async fn figures(State(s): State<Arc<AppState>>, _: Admin, Query(q): Query<FilterQuery>) -> Result<Response, ApiError> {
    Ok(shown(&s, &q).await?.into_response())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::app::figures::finish_seconds;
    use crate::store::ParticipantRow;
    use crate::study::{Phase, Stage};

    fn finished(id: i64, minutes: i64, simulated: bool, phase: Phase) -> ParticipantRow {
        ParticipantRow {
            id,
            code: format!("P{id}"),
            condition: "explicit".into(),
            latin_row: 0,
            round_order: vec![],
            option_seed: 0,
            stage: Stage::Done,
            round: 0,
            demographics: "{}".into(),
            simulated,
            excluded: false,
            exclusion_reason: None,
            completion_code: Some("C".into()),
            created_at: "2026-12-15T10:00:00.000Z".into(),
            last_seen_at: "2026-12-15T11:00:00.000Z".into(),
            completed_at: Some(format!("2026-12-15T{:02}:{:02}:00.000Z", 10 + minutes / 60, minutes % 60)),
            study_version: Some("abc".into()),
            phase,
        }
    }

    #[test]
    fn the_time_to_finish_counts_the_finished_of_the_version_and_phase_shown() {
        let mut v: Vec<ParticipantRow> = (1..=10).map(|i| finished(i, 10 + i, false, Phase::Live)).collect();
        // Not shown by default: a bot, a pilot, another version, someone still at work.
        v.push(finished(11, 1, true, Phase::Simulated));
        v.push(finished(12, 2, false, Phase::Pilot));
        v.push(ParticipantRow { study_version: Some("def".into()), ..finished(13, 3, false, Phase::Live) });
        v.push(ParticipantRow { completed_at: None, stage: Stage::Survey, ..finished(14, 4, false, Phase::Live) });
        let of = |q: &FilterQuery| {
            let in_scope: Vec<ParticipantRow> = v.iter().filter(|p| q.in_scope("abc", p)).cloned().collect();
            time_to_finish(&finish_seconds(&in_scope, q.simulated()))
        };
        let t = of(&FilterQuery::default());
        // 11..=20 minutes: the median between 15 and 16, the 90th percentile the nearest rank.
        assert_eq!((t.n, t.median.as_str(), t.p90.as_str()), (10, "15 min 30 s", "19 min 00 s"));
        let all = FilterQuery { simulated: Some("include".into()), phase: Some("all".into()), version: Some("all".into()), ..Default::default() };
        assert_eq!(of(&all).n, 13);
        let none = time_to_finish(&[]);
        assert_eq!((none.n, none.median.as_str(), none.p90.as_str()), (0, "–", "–"));
    }
}
