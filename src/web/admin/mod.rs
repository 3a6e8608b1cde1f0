//! The experimenter's side: the pages for people (login, dashboard with the paper's
//! figures, teaching sets, participants with replays, analysis), their forms (exclusion,
//! deletion, the phase), the JSON admin API and the exports. One file per page or action;
//! all of them call the use cases of `app::admin`. Server-rendered; charts are SVG drawn here.

mod analysis;
mod api;
mod dashboard;
mod deletion;
mod exclusion;
mod export;
mod figures;
mod login;
mod participant;
mod participants;
mod phase;
mod teaching;

use super::AppState;
use super::auth::{AdminCheck, admin_check};
use super::error::ApiError;
use crate::analysis::descriptive::Descriptive;
use axum::Router;
use axum::response::{IntoResponse, Redirect, Response};
use axum::routing::{get, post};
use std::sync::Arc;

pub fn router() -> Router<Arc<AppState>> {
    Router::new()
        .route("/admin/login", get(login::login_page).post(login::login))
        .route("/admin/logout", post(login::logout))
        .route("/admin", get(dashboard::dashboard))
        .route("/admin/figures", get(figures::figures))
        .route("/admin/teaching", get(teaching::teaching))
        .route("/admin/participants", get(participants::participants))
        .route("/admin/participants/{code}", get(participant::participant))
        .route("/admin/participants/{code}/exclusion", post(exclusion::exclusion))
        .route("/admin/participants/{code}/delete", get(deletion::delete_page).post(deletion::delete))
        .route("/admin/exclusions/apply", post(exclusion::apply_rules))
        .route("/admin/phase", post(phase::phase))
        .route("/admin/analysis", get(analysis::analysis))
        .route("/admin/export/{file}", get(export::export))
        .merge(api::router())
}

/// The experimenter on a page for people: a stranger is sent to the login page instead of
/// answering 401; an address past its limit of wrong tokens gets 429.
pub struct AdminPage;

impl axum::extract::FromRequestParts<Arc<AppState>> for AdminPage {
    type Rejection = Response;

    async fn from_request_parts(parts: &mut axum::http::request::Parts, s: &Arc<AppState>) -> Result<Self, Self::Rejection> {
        match admin_check(parts, s).await.map_err(IntoResponse::into_response)? {
            AdminCheck::Admin => Ok(AdminPage),
            AdminCheck::Limited(wait) => Err(ApiError::too_many("too many wrong admin tokens from this address; wait for the end of the minute", wait).into_response()),
            AdminCheck::Stranger => Err(Redirect::to(&format!("/admin/login?next={}", url_escape(parts.uri.path()))).into_response()),
        }
    }
}

/// A path segment or a path as it may stand in a URL: the unreserved characters and `/`
/// as they are, every other byte percent-encoded.
fn url_escape(s: &str) -> String {
    s.bytes()
        .map(|b| match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'/' | b'-' | b'_' | b'.' => (b as char).to_string(),
            _ => format!("%{b:02X}"),
        })
        .collect()
}

/// A number with `digits` decimals, or a dash for none.
fn fmt(x: Option<f64>, digits: usize) -> String {
    x.map(|v| format!("{v:.digits$}")).unwrap_or_else(|| "–".into())
}

/// One group of a figure's table (the dashboard's figures, the analysis page's hypotheses).
struct FigureRow {
    label: String,
    n: usize,
    mean: String,
    se: String,
    ci: String,
}

impl FigureRow {
    fn of(label: String, d: &Descriptive) -> Self {
        let ci = match (d.ci_low, d.ci_high) {
            (Some(l), Some(h)) => format!("[{l:.3}, {h:.3}]"),
            _ => "–".into(),
        };
        FigureRow { label, n: d.n, mean: fmt(d.mean, 3), se: fmt(d.se, 3), ci }
    }
}

/// The recorded pre-registration (`coteach preregister`) as the admin pages label their
/// analyses by it: the declared hypotheses of the pre-registered version are confirmatory,
/// everything else exploratory.
struct Preregistered {
    /// The version pre-registered, short and in full, and when.
    short: String,
    fingerprint: String,
    registered_at: String,
    /// The version the server serves now (short), and whether it is the one pre-registered.
    served: String,
    matches_served: bool,
    /// Whether the page shows the pre-registered version's participants (and no other
    /// version's): then its hypotheses are confirmatory.
    confirmatory: bool,
}

/// The pre-registration recorded in the database, compared with the version served and
/// the version the page shows; `None` when none is recorded.
async fn preregistered(s: &AppState, q: &crate::app::admin::FilterQuery) -> Result<Option<Preregistered>, ApiError> {
    let Some(text) = s.store.preregistration().await? else { return Ok(None) };
    // A record that does not parse is no pre-registration the page can compare with.
    let Ok(record) = serde_json::from_str::<crate::preregister::Record>(&text) else {
        tracing::warn!("the recorded pre-registration cannot be read; the pages show none");
        return Ok(None);
    };
    let shown = q.version(&s.version);
    let confirmatory = shown.is_some_and(|v| !v.is_empty() && record.fingerprint.starts_with(&v));
    Ok(Some(Preregistered {
        short: crate::study::version::short(&record.fingerprint).to_string(),
        served: crate::study::version::short(&s.version).to_string(),
        matches_served: record.fingerprint == s.version,
        fingerprint: record.fingerprint,
        registered_at: record.registered_at,
        confirmatory,
    }))
}
