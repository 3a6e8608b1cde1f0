//! The participant's pages (HTML, server-rendered with askama) and the static files.
//!
//! Every page belongs to one step of the study. `GET /study` sends the participant to the page
//! of their current step, and every page sends them there when it is not the current one,
//! so reloading, closing the tab or coming back later lands on the same step.
//! The browser's JavaScript talks to the JSON API with the session cookie; the forms
//! (consent, strategy, questionnaire) are plain HTML forms handled here, so they work
//! without JavaScript.

mod checks;
mod consent;
mod study;

use super::AppState;
use super::auth::{PARTICIPANT_COOKIE, cookie, hash_token};
use super::error::ApiError;
use super::position;
use crate::store::ParticipantRow;
use crate::study::{Position, Stage};
use askama::Template;
use axum::Router;
use axum::http::{HeaderMap, StatusCode};
use axum::response::{Html, IntoResponse, Redirect, Response};
use axum::routing::get;
use std::sync::Arc;

pub fn router() -> Router<Arc<AppState>> {
    Router::new()
        .route("/", get(consent::page))
        .route("/consent", get(consent::page).post(consent::submit))
        .route("/declined", get(consent::declined))
        .route("/study", get(study::home))
        .route("/study/instructions", get(|| async { Redirect::to("/study/instructions/1") }))
        .route("/study/instructions/{screen}", get(study::instructions))
        .route("/study/practice", get(study::practice))
        .route("/study/comprehension", get(checks::comprehension).post(checks::comprehension_submit))
        .route("/study/screened-out", get(checks::screened_out))
        .route("/study/rounds/{round}/teaching", get(study::teaching))
        .route("/study/rounds/{round}/game", get(study::game))
        .route("/study/rounds/{round}/strategy", get(study::strategy).post(study::strategy_submit))
        .route("/study/survey", get(study::survey).post(study::survey_submit))
        .route("/study/complete", get(study::complete))
        .route("/resume", axum::routing::post(consent::resume))
        .route("/static/{*path}", get(super::assets::serve))
}

pub use super::assets::{asset, sprite};

/// What the shared participant layout shows around every page.
pub struct PageMeta {
    pub title: String,
    pub study_title: String,
    /// Percent through the study, when the visitor is a participant.
    pub progress: Option<u32>,
    /// Where in the study, in words ("Round 2 of 4").
    pub step: String,
}

impl PageMeta {
    /// The versioned URL of a static file, for the templates.
    pub fn asset(&self, path: &str) -> String {
        asset(path)
    }
    pub fn sprite(&self) -> &'static str {
        sprite()
    }
    /// Moves the progress bar on through the steps of the practice stage (the
    /// instructions' screens, then the practice game) instead of leaving it at their start.
    pub fn with_progress_within(mut self, part: f64, flow: crate::study::Flow) -> Self {
        if let Some(pct) = self.progress {
            let next = Position { stage: Stage::Teaching, round: 0 }.progress(flow) * 100.0;
            let p = pct as f64 + (next - pct as f64) * part.clamp(0.0, 1.0);
            self.progress = Some(p.round().clamp(0.0, 100.0) as u32);
        }
        self
    }
}

impl PageMeta {
    pub fn new(state: &AppState, p: Option<&ParticipantRow>, title: impl Into<String>) -> Self {
        let (progress, step) = match p {
            Some(p) => {
                let pos = position(p);
                let rounds = p.rounds().len() as u32;
                let pct = (pos.progress(state.of(p).study.flow(rounds as usize)) * 100.0).round().clamp(0.0, 100.0) as u32;
                (Some(pct), step_label(pos, rounds))
            }
            None => (None, String::new()),
        };
        let study_title = p.map_or(&state.study, |p| &state.of(p).study).title.clone();
        PageMeta { title: title.into(), study_title, progress, step }
    }
}

pub fn step_label(pos: Position, rounds: u32) -> String {
    match pos.stage {
        Stage::Instructions | Stage::Practice | Stage::Comprehension => "Getting started".into(),
        Stage::ScreenedOut => "Finished".into(),
        Stage::Teaching | Stage::Game | Stage::Strategy => format!("Round {} of {rounds}", pos.round + 1),
        Stage::Survey => "Questionnaire".into(),
        Stage::Completion | Stage::Done => "Finished".into(),
    }
}

/// A refusal page that tells the browser (and any script) when to try again.
pub fn with_retry_after(mut r: Response, seconds: u32) -> Response {
    r.headers_mut().insert(axum::http::header::RETRY_AFTER, seconds.into());
    r
}

/// Renders a template with a status; a template error is logged and answered with a plain page.
pub fn render<T: Template>(status: StatusCode, t: &T) -> Response {
    match t.render() {
        Ok(body) => (status, Html(body)).into_response(),
        Err(e) => {
            tracing::error!(error = %e, "template rendering failed");
            (StatusCode::INTERNAL_SERVER_ERROR, Html("<!doctype html><title>Error</title><p>Something went wrong on the server; please reload the page.</p>")).into_response()
        }
    }
}

#[derive(Template)]
#[template(path = "participant/error.html")]
pub struct ErrorPage {
    pub page: PageMeta,
    pub heading: String,
    pub message: String,
}

/// An API error as a page for people.
pub fn error_page(state: &AppState, e: impl Into<ApiError>) -> Response {
    let e: ApiError = e.into();
    let heading = if e.status.is_server_error() { "Something went wrong" } else { "This page is not available" };
    let t = ErrorPage { page: PageMeta::new(state, None, heading), heading: heading.into(), message: e.message };
    render(e.status, &t)
}

/// The participant of the session cookie, if any.
pub async fn cookie_participant(state: &AppState, headers: &HeaderMap) -> Result<Option<ParticipantRow>, ApiError> {
    let Some(token) = cookie(headers, PARTICIPANT_COOKIE) else { return Ok(None) };
    if token.is_empty() || token.len() > 128 {
        return Ok(None);
    }
    Ok(crate::app::enrolment::participant_of_token(state, &hash_token(&token)).await?)
}

/// The page of the participant's current step.
pub async fn step_url(state: &AppState, p: &ParticipantRow) -> Result<String, ApiError> {
    let pos = position(p);
    Ok(match pos.stage {
        Stage::Instructions => "/study/instructions/1".into(),
        Stage::Comprehension => "/study/comprehension".into(),
        Stage::ScreenedOut => "/study/screened-out".into(),
        Stage::Practice => {
            if crate::app::games::practice_started(state, p).await? {
                "/study/practice".into()
            } else {
                "/study/instructions/1".into()
            }
        }
        Stage::Teaching => format!("/study/rounds/{}/teaching", pos.round),
        Stage::Game => format!("/study/rounds/{}/game", pos.round),
        Stage::Strategy => format!("/study/rounds/{}/strategy", pos.round),
        Stage::Survey => "/study/survey".into(),
        Stage::Completion | Stage::Done => "/study/complete".into(),
    })
}

/// The participant when `here` accepts their position; otherwise the response that sends
/// them where they belong (the consent page without a session).
pub async fn participant_at(state: &AppState, headers: &HeaderMap, here: impl Fn(Position) -> bool) -> Result<ParticipantRow, Response> {
    let p = match cookie_participant(state, headers).await {
        Ok(Some(p)) => p,
        Ok(None) => return Err(Redirect::to("/").into_response()),
        Err(e) => return Err(error_page(state, e)),
    };
    if here(position(&p)) {
        return Ok(p);
    }
    match step_url(state, &p).await {
        Ok(url) => Err(Redirect::to(&url).into_response()),
        Err(e) => Err(error_page(state, e)),
    }
}

/// JSON for a `<script type="application/json">` block: nothing in it can close the element.
pub fn script_json<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_string(v).unwrap_or_default().replace('<', "\\u003c").replace('>', "\\u003e").replace('&', "\\u0026")
}

/// Points as a person reads them: "+3", "−1", "0", "−0.5".
pub fn points(x: f64) -> String {
    let r = (x * 100.0).round() / 100.0;
    let body = if r.fract() == 0.0 { format!("{}", r.abs() as i64) } else { format!("{}", r.abs()) };
    if r > 0.0 {
        format!("+{body}")
    } else if r < 0.0 {
        format!("\u{2212}{body}")
    } else {
        "0".into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_read_naturally() {
        assert_eq!(points(3.0), "+3");
        assert_eq!(points(-1.0), "\u{2212}1");
        assert_eq!(points(-0.5), "\u{2212}0.5");
        assert_eq!(points(0.0), "0");
    }

    #[test]
    fn script_json_cannot_close_the_script() {
        let v: std::collections::BTreeMap<&str, &str> = [("t", "</script><b>&")].into();
        let s = script_json(&v);
        assert!(!s.contains('<') && !s.contains('>') && !s.contains('&'));
        assert_eq!(serde_json::from_str::<std::collections::BTreeMap<String, String>>(&s).unwrap()["t"], v["t"]);
    }
}
