//! The consent page: the study file's text, three checkboxes, optional demographics and the
//! recruiting platform's ids in hidden fields; the form enrols the participant. A platform id
//! that took part already continues only in the browser of its session, or with the link of
//! its platform session; a study that requires a platform id in the live phase explains that
//! it is entered from the platform instead of showing the form.

use super::{PageMeta, cookie_participant, error_page, render, step_url};
use crate::api::Enrolment;
use crate::app::AppError;
use crate::app::enrolment::{Proof, Return, admitted_platform_id, enrol, normalised_platform_id, returning};
use crate::store::ParticipantRow;
use crate::study::{DemographicKind, Stage};
use crate::web::AppState;
use crate::web::auth::{PARTICIPANT_COOKIE, set_cookie};
use crate::web::limits::ClientIp;
use crate::web::participants::held_token_hash;
use askama::Template;
use axum::extract::{Form, Query, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Redirect, Response};
use serde_json::{Map, Value};
use std::collections::HashMap;
use std::sync::Arc;

pub struct DemographicField {
    pub id: String,
    pub label: String,
    pub number: bool,
    pub choices: Vec<(String, bool)>,
    pub value: String,
}

#[derive(Template)]
#[template(path = "participant/consent.html")]
pub struct ConsentPage {
    pub page: PageMeta,
    pub paragraphs: Vec<String>,
    pub minutes: u32,
    pub prolific_pid: String,
    pub study_id: String,
    pub session_id: String,
    pub demographics: Vec<DemographicField>,
    pub adult: bool,
    pub read: bool,
    pub agree: bool,
    pub error: Option<String>,
    /// Why this visitor cannot consent here, shown instead of the form.
    pub entry: Option<Entry>,
}

/// Why the consent form is not shown: in the study's words, with what to do.
pub struct Entry {
    pub id: &'static str,
    pub heading: String,
    pub message: String,
}

/// A returning participant of a platform id, in a browser that does not hold their session.
#[derive(Template)]
#[template(path = "participant/resume.html")]
pub struct ResumePage {
    pub page: PageMeta,
    pub prolific_pid: String,
    /// The platform session of the entry link: the proof, sent again with the form.
    pub session_id: String,
    /// Where they resume, in words ("Round 2 of 4: the game").
    pub at: String,
}

#[derive(Template)]
#[template(path = "participant/declined.html")]
pub struct DeclinedPage {
    pub page: PageMeta,
}

/// Blank-line separated paragraphs; single line breaks inside a paragraph are spaces.
pub fn paragraphs(text: &str) -> Vec<String> {
    text.split("\n\n").map(|p| p.split_whitespace().collect::<Vec<_>>().join(" ")).filter(|p| !p.is_empty()).collect()
}

fn field<'a>(q: &'a HashMap<String, String>, names: &[&str]) -> &'a str {
    names.iter().find_map(|n| q.get(*n)).map(String::as_str).unwrap_or("")
}

fn consent_page(state: &AppState, q: &HashMap<String, String>, error: Option<String>) -> ConsentPage {
    let demographics = state
        .study
        .demographics
        .iter()
        .map(|d| {
            let value = q.get(&format!("demo_{}", d.id)).cloned().unwrap_or_default();
            let (number, choices) = match &d.kind {
                DemographicKind::Number => (true, Vec::new()),
                DemographicKind::Choice(c) => (false, c.iter().map(|c| (c.clone(), *c == value)).collect()),
            };
            DemographicField { id: d.id.clone(), label: d.label.clone(), number, choices, value }
        })
        .collect();
    let on = |k: &str| q.get(k).is_some_and(|v| !v.is_empty());
    ConsentPage {
        page: PageMeta::new(state, None, "Information and consent"),
        paragraphs: paragraphs(&state.study.consent),
        minutes: state.study.estimated_minutes,
        prolific_pid: field(q, &["PROLIFIC_PID", "prolific_pid"]).to_string(),
        study_id: field(q, &["STUDY_ID", "study_id"]).to_string(),
        session_id: field(q, &["SESSION_ID", "session_id"]).to_string(),
        demographics,
        adult: on("adult"),
        read: on("read"),
        agree: on("agree"),
        error,
        entry: None,
    }
}

/// The recruiting platform, as a participant knows it.
fn platform(state: &AppState) -> &'static str {
    if state.study.on_prolific() { "Prolific" } else { "the recruiting platform" }
}

/// The page for a platform id that took part already, to a visitor who does not prove to be
/// its participant: nothing of that participant is shown, nothing is changed.
fn taken_part(state: &AppState) -> Response {
    let entry = Entry {
        id: "taken-part",
        heading: "This ID has already taken part".into(),
        message: format!(
            "The participant ID in this link has already been used to take part in this study, in another session. Each person takes part once. If you started the study and want to continue, open it again from {} in the browser you started it in. If that does not work, or you think this is a mistake, contact the researchers through {}'s message system and name this study, “{}”.",
            platform(state),
            platform(state),
            state.study.title
        ),
    };
    render(StatusCode::CONFLICT, &ConsentPage { entry: Some(entry), ..consent_page(state, &HashMap::new(), None) })
}

/// The page instead of the form when the study admits nobody without a valid platform id.
fn entry_refused(state: &AppState, code: &str) -> Response {
    let entry = if code == "platform_id_required" {
        Entry {
            id: "enter-from-platform",
            heading: format!("Please start from {}", platform(state)),
            message: format!(
                "This study must be entered from its page on {}: the link there tells us who you are, so that you can be paid. Please go back to {} and open the study from there.",
                platform(state),
                platform(state)
            ),
        }
    } else {
        Entry {
            id: "invalid-platform-id",
            heading: "This link is not valid".into(),
            message: format!("The participant ID in this link is not a valid {} ID. Please go back to {} and open the study from there again.", platform(state), platform(state)),
        }
    };
    render(StatusCode::FORBIDDEN, &ConsentPage { entry: Some(entry), ..consent_page(state, &HashMap::new(), None) })
}

/// Where a participant stands, in words for the welcome back.
fn resume_at(state: &AppState, p: &ParticipantRow) -> String {
    let pos = crate::web::position(p);
    let rounds = p.rounds().len() as u32;
    let what = match pos.stage {
        Stage::Instructions => "the instructions".to_string(),
        Stage::Practice => "the practice game".to_string(),
        Stage::Comprehension => "the questions on the game's rules".to_string(),
        Stage::ScreenedOut => "the end of the study".to_string(),
        Stage::Teaching => format!("round {} of {rounds}, before its game", pos.round + 1),
        Stage::Game => format!("the game of round {} of {rounds}", pos.round + 1),
        Stage::Strategy => format!("the question after round {} of {rounds}", pos.round + 1),
        Stage::Survey => "the questionnaire".to_string(),
        Stage::Completion | Stage::Done => "the end of the study, with your completion code".to_string(),
    };
    let _ = state;
    what
}

/// `GET /` and `GET /consent`: a participant who already has a session goes to their step,
/// unless the entry link names another platform id: one browser never merges two people.
/// A known platform id is welcomed back only with the proof of its own session (the entry
/// link's platform session, or this browser's participant token); without it, the page says
/// the id took part already. An unknown one gets consent, if the study admits it.
pub async fn page(State(state): State<Arc<AppState>>, headers: HeaderMap, Query(q): Query<HashMap<String, String>>) -> Response {
    let pid = field(&q, &["PROLIFIC_PID", "prolific_pid"]).trim().to_string();
    let session_id = field(&q, &["SESSION_ID", "session_id"]).trim().to_string();
    let session = match cookie_participant(&state, &headers).await {
        Ok(s) => s,
        Err(e) => return error_page(&state, e),
    };
    if let Some(p) = &session {
        let same = if pid.is_empty() {
            true
        } else {
            match state.store.platform_id_of(p.id).await {
                Ok(own) => own.is_some() && own == normalised_platform_id(Some(&pid)).ok().flatten(),
                Err(e) => return error_page(&state, e),
            }
        };
        if same {
            return match step_url(&state, p).await {
                Ok(url) => Redirect::to(&url).into_response(),
                Err(e) => error_page(&state, e),
            };
        }
    }
    if !pid.is_empty() {
        let token_hash = held_token_hash(&headers);
        let proof = Proof { session_id: Some(session_id.as_str()).filter(|s| !s.is_empty()), token_hash: token_hash.as_deref() };
        match returning(&state, &pid, proof).await {
            Ok(Return::Proven(p)) => {
                let t = ResumePage { page: PageMeta::new(&state, None, "Welcome back"), prolific_pid: pid, session_id, at: resume_at(&state, &p) };
                return render(StatusCode::OK, &t);
            }
            Ok(Return::Unproven) => return taken_part(&state),
            // A malformed id is refused below, as the study's rule says.
            Ok(Return::Unknown) | Err(AppError::Invalid { .. }) => {}
            Err(e) => return error_page(&state, e),
        }
    }
    let phase = match state.store.phase().await {
        Ok(phase) => phase,
        Err(e) => return error_page(&state, e),
    };
    if let Err(AppError::Invalid { code, .. }) = admitted_platform_id(&state.study, phase, Some(&pid)) {
        return entry_refused(&state, code);
    }
    render(StatusCode::OK, &consent_page(&state, &q, None))
}

/// `POST /resume`: a returning platform id continues where they left off, with a new
/// session in this browser and without consenting again, once the form shows the proof again.
pub async fn resume(State(state): State<Arc<AppState>>, headers: HeaderMap, Form(fields): Form<Vec<(String, String)>>) -> Response {
    if let Err(e) = crate::web::same_origin(&headers) {
        return error_page(&state, e);
    }
    let value = |k: &str| fields.iter().find(|(n, _)| n == k).map(|(_, v)| v.trim().to_string()).unwrap_or_default();
    let (pid, session_id) = (value("prolific_pid"), value("session_id"));
    let token_hash = held_token_hash(&headers);
    let proof = Proof { session_id: Some(session_id.as_str()).filter(|s| !s.is_empty()), token_hash: token_hash.as_deref() };
    match crate::app::enrolment::resume(&state, &pid, proof).await {
        Ok(Some(done)) => {
            let cookie = set_cookie(PARTICIPANT_COOKIE, &done.token, state.secure_cookies, 30);
            ([(header::SET_COOKIE, cookie)], Redirect::to("/study")).into_response()
        }
        Ok(None) => Redirect::to("/").into_response(),
        Err(AppError::AlreadyTakenPart(_)) => taken_part(&state),
        Err(e) => error_page(&state, e),
    }
}

/// `POST /consent`: checks the origin and the three boxes, enrols, sets the session cookie.
pub async fn submit(State(state): State<Arc<AppState>>, ClientIp(ip): ClientIp, headers: HeaderMap, Form(fields): Form<Vec<(String, String)>>) -> Response {
    if let Err(e) = crate::web::same_origin(&headers) {
        return error_page(&state, e);
    }
    let q: HashMap<String, String> = fields.into_iter().collect();
    let on = |k: &str| q.get(k).is_some_and(|v| !v.is_empty());
    if !(on("adult") && on("read") && on("agree")) {
        let t = consent_page(&state, &q, Some("To take part, please tick all three boxes. If you do not want to take part, choose “No, I do not want to take part”.".into()));
        return render(StatusCode::UNPROCESSABLE_ENTITY, &t);
    }
    let token_hash = held_token_hash(&headers);
    let proof = Proof { session_id: q.get("session_id").map(String::as_str), token_hash: token_hash.as_deref() };
    let returning = crate::app::sessions::is_returning(&state, q.get("prolific_pid").map(String::as_str), proof).await;
    if let Some(ip) = ip.filter(|_| !returning)
        && let Err(wait) = state.limits.participant_creation.allow(ip)
    {
        let t = consent_page(&state, &q, Some("Too many people started the study from this address in the last minute. Please wait a minute and try again.".into()));
        return super::with_retry_after(render(StatusCode::TOO_MANY_REQUESTS, &t), wait);
    }
    let demographics: Map<String, Value> = state
        .study
        .demographics
        .iter()
        .filter_map(|d| {
            let v = q.get(&format!("demo_{}", d.id))?.trim();
            (!v.is_empty()).then(|| (d.id.clone(), Value::from(v)))
        })
        .collect();
    let given = |k: &str| Some(q.get(k).cloned().unwrap_or_default()).filter(|s| !s.is_empty());
    let e = Enrolment { consent: Some(true), prolific_pid: given("prolific_pid"), study_id: given("study_id"), session_id: given("session_id"), demographics, simulated: false };
    match enrol(&state, &e, token_hash.as_deref()).await {
        Ok(done) => {
            let cookie = set_cookie(PARTICIPANT_COOKIE, &done.token, state.secure_cookies, 30);
            ([(header::SET_COOKIE, cookie)], Redirect::to("/study")).into_response()
        }
        Err(AppError::AlreadyTakenPart(_)) => taken_part(&state),
        Err(AppError::Invalid { code: code @ ("platform_id_required" | "invalid_platform_id"), .. }) => entry_refused(&state, code),
        Err(AppError::Invalid { message, field, .. }) => {
            let msg = match field.and_then(|id| state.study.demographics.iter().find(|d| d.id == id)) {
                Some(d) => format!("Please check “{}”: that answer is not possible. You may also leave it empty.", d.label),
                None => message,
            };
            render(StatusCode::UNPROCESSABLE_ENTITY, &consent_page(&state, &q, Some(msg)))
        }
        Err(e) => error_page(&state, e),
    }
}

pub async fn declined(State(state): State<Arc<AppState>>) -> Response {
    render(StatusCode::OK, &DeclinedPage { page: PageMeta::new(&state, None, "Thank you") })
}
