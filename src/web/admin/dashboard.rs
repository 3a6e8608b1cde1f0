//! `GET /admin`: the dashboard. Its filters (people or bots, phase, study version), the
//! phase switch, the figures that change while the study runs (`figures`), the Pareto
//! front of the teaching sets and the exports under the page's filter.

use super::AdminPage;
use crate::app::admin::FilterQuery;
use crate::web::AppState;
use crate::web::charts::{Series, lines};
use crate::web::error::ApiError;
use askama::Template;
use askama_web::WebTemplate;
use axum::extract::{Query, State};
use axum::response::{IntoResponse, Response};
use std::sync::Arc;

#[derive(Template, WebTemplate)]
#[template(path = "admin/dashboard.html")]
struct DashboardPage {
    title: String,
    simulated: String,
    /// The study's phase for new people (pilot or live).
    phase: String,
    /// The phase shown ("" for the default: everyone but pilots).
    phase_shown: String,
    /// The version shown ("" for the current one, "all", or a fingerprint).
    version_shown: String,
    /// Registered versions: short fingerprint, full fingerprint, registered at, participants,
    /// current, and for an older one whose participants are still taking part, how they are served.
    versions: Vec<(String, String, String, i64, bool, String)>,
    /// `figures::DashboardFigures` rendered: what the page's script fetches again.
    figures: String,
    pareto: Vec<ParetoTable>,
    exports: Vec<ExportLink>,
    /// The recorded pre-registration, when there is one.
    prereg: Option<super::Preregistered>,
}

struct ParetoTable {
    configuration: String,
    svg: String,
    rows: Vec<(u8, usize, usize, usize, usize, String)>,
}

/// A download on the dashboard, under the same filter as the page's statistics.
struct ExportLink {
    href: String,
    name: &'static str,
    note: &'static str,
}

/// The dashboard's filter as the exports take it: the participants (people, bots) and the
/// study version shown. Exports hold every phase, in their `phase` column.
fn export_query(simulated: &str, version: Option<&str>) -> String {
    match version.filter(|v| !v.is_empty() && v.chars().all(|c| c.is_ascii_alphanumeric())) {
        Some(v) => format!("simulated={simulated}&version={v}"),
        None => format!("simulated={simulated}"),
    }
}

fn export_links(query: &str) -> Vec<ExportLink> {
    use crate::export::{Table, ZIP_NAME, datapackage};
    let link = |name: &'static str, note: &'static str| ExportLink { href: format!("/admin/export/{name}?{query}"), name, note };
    let mut v: Vec<ExportLink> = Table::ANALYSIS.iter().map(|t| link(t.file_name(), "")).collect();
    v.push(link(datapackage::FILE_NAME, "the codebook as a Frictionless Data Package: every column's type and factor levels"));
    v.push(link(ZIP_NAME, "all of the above with analysis.py and analysis.R"));
    for t in Table::CONFIDENTIAL {
        v.push(link(t.file_name(), "CONFIDENTIAL: recruiting-platform ids, for paying participants only; keep apart from the data"));
    }
    v
}

/// Fig. 2: per configuration, the teaching sets' length and steps by complexity.
fn pareto(s: &AppState) -> Vec<ParetoTable> {
    s.bundle
        .configurations
        .iter()
        .map(|c| {
            let series = vec![
                Series { label: "teaching-set length".into(), points: c.pareto.iter().map(|p| (p.k as f64, p.length as f64)).collect() },
                Series { label: "demonstrated steps".into(), points: c.pareto.iter().map(|p| (p.k as f64, p.steps as f64)).collect() },
            ];
            ParetoTable {
                configuration: c.name.clone(),
                svg: lines(&format!("Fig. 2: {}", c.name), "complexity k (objects per kind at most)", "count", &series),
                rows: c.pareto.iter().map(|p| (p.k, p.length, p.steps, p.target, p.uncovered, format!("{:.3}", p.loss_max))).collect(),
            }
        })
        .collect()
}

pub(super) async fn dashboard(State(s): State<Arc<AppState>>, _: AdminPage, Query(q): Query<FilterQuery>) -> Result<Response, ApiError> {
    let filter = q.simulated();
    let figures = super::figures::shown(&s, &q).await?.render().map_err(|e| ApiError::internal("dashboard figures", e))?;
    let phase = s.store.phase().await?.as_str().to_string();
    let prereg = super::preregistered(&s, &q).await?;
    let versions = s
        .store
        .versions()
        .await?
        .into_iter()
        .map(|v| {
            let current = v.fingerprint == s.version;
            let running = match (current, v.unfinished) {
                (true, _) | (_, 0) => String::new(),
                _ if s.older.contains_key(&v.fingerprint) => format!("{} still taking part, under this version", v.unfinished),
                _ => format!("{} still taking part, under the current version (this version's study file was not kept)", v.unfinished),
            };
            (crate::study::version::short(&v.fingerprint).to_string(), v.fingerprint.clone(), v.registered_at, v.participants, current, running)
        })
        .collect();
    Ok(DashboardPage {
        title: s.study.title.clone(),
        simulated: filter.as_str().into(),
        phase,
        phase_shown: q.phase.clone().unwrap_or_default(),
        version_shown: q.version.clone().unwrap_or_default(),
        versions,
        figures,
        pareto: pareto(&s),
        exports: export_links(&export_query(filter.as_str(), q.version.as_deref())),
        prereg,
    }
    .into_response())
}
