//! HTTP: the JSON API of SPEC section 4, the participant pages and the admin side.
//! Each module owns one resource and its `Router`; `app` merges them.

pub mod admin;
pub mod admin_pages;
pub mod auth;
pub mod charts;
pub mod error;
pub mod games;
pub mod health;
pub mod limits;
pub mod pages;
pub mod participants;
pub mod questions;
pub mod teaching;

use crate::game::{PolicyTable, Solver, TIE_TOLERANCE};
use crate::store::{ParticipantRow, Store};
use crate::study::bundle::{Bundle, Level};
use crate::study::{Configuration, Position, Stage, Study, balanced_latin_square};
use axum::Router;
use error::ApiError;
use std::collections::HashMap;
use std::sync::Arc;

/// Everything a request handler may need, built once at start-up.
pub struct AppState {
    pub study: Study,
    pub bundle: Bundle,
    /// `pi*` of each configuration (and the practice) over its game context: the robot.
    pub robots: HashMap<String, PolicyTable>,
    pub store: Store,
    pub admin_token_hash: String,
    pub latin_square: Vec<Vec<usize>>,
    pub secure_cookies: bool,
    pub limits: limits::RateLimits,
    /// Drives assignment ties and option orders: seeded for reproducible pilots and bots,
    /// from the OS otherwise. Tokens never come from it.
    pub study_rng: std::sync::Mutex<rand_chacha::ChaCha8Rng>,
}

impl AppState {
    pub fn new(study: Study, bundle: Bundle, store: Store, admin_token_hash: String, secure_cookies: bool, seed: Option<u64>) -> Self {
        use rand_chacha::rand_core::SeedableRng;
        let robots = std::iter::once(&study.practice)
            .chain(&study.configurations)
            .map(|c| (c.name.clone(), Solver::covering([&c.game]).solve(&c.weights, study.gamma, TIE_TOLERANCE)))
            .collect();
        let latin_square = balanced_latin_square(study.configurations.len());
        let study_rng = std::sync::Mutex::new(match seed {
            Some(s) => rand_chacha::ChaCha8Rng::seed_from_u64(s),
            None => rand_chacha::ChaCha8Rng::from_os_rng(),
        });
        AppState { study, bundle, robots, store, admin_token_hash, latin_square, secure_cookies, limits: limits::RateLimits::default(), study_rng }
    }

    /// The configuration a participant plays in round `round`.
    pub fn round_configuration(&self, p: &ParticipantRow, round: i64) -> Result<&Configuration, ApiError> {
        let names = p.rounds();
        let name = usize::try_from(round)
            .ok()
            .and_then(|r| names.get(r))
            .ok_or_else(|| ApiError::not_found(format!("there is no round {round}; rounds are 0 to {}", names.len().saturating_sub(1))))?;
        self.study.configuration(name).ok_or_else(|| ApiError::internal("round configuration", format!("configuration {name} missing from study")))
    }

    /// The teaching set a participant sees in a round, or `None` in the explicit condition.
    pub fn teaching_level(&self, p: &ParticipantRow, cfg: &Configuration) -> Option<&Level> {
        let k = self.study.condition(&p.condition)?.complexity?;
        self.bundle.level(&cfg.name, k)
    }
}

pub fn position(p: &ParticipantRow) -> Position {
    Position { stage: Stage::parse(&p.stage).unwrap_or(Stage::Practice), round: p.round.max(0) as u32 }
}

/// A request for a step other than the current one is refused before its body is read.
pub fn require_stage(p: &ParticipantRow, stage: Stage, round: Option<i64>) -> Result<(), ApiError> {
    let here = position(p);
    let round_ok = round.is_none_or(|r| r == here.round as i64);
    if here.stage == stage && round_ok {
        return Ok(());
    }
    let at = if here.stage.has_round() { format!("{} of round {}", here.stage.as_str(), here.round) } else { here.stage.as_str().to_string() };
    let want = match round {
        Some(r) => format!("{} of round {r}", stage.as_str()),
        None => stage.as_str().to_string(),
    };
    Err(ApiError::wrong_stage(format!("this is the {want} step, but the participant is at {at}")))
}

pub fn app(state: Arc<AppState>) -> Router {
    Router::new()
        .merge(health::router())
        .merge(participants::router())
        .merge(teaching::router())
        .merge(games::router())
        .merge(questions::router())
        .merge(admin::router())
        .merge(admin_pages::router())
        .merge(pages::router())
        .fallback(not_found)
        .with_state(state)
        .layer(tower_http::limit::RequestBodyLimitLayer::new(BODY_LIMIT))
        .layer(tower_http::timeout::TimeoutLayer::with_status_code(axum::http::StatusCode::REQUEST_TIMEOUT, std::time::Duration::from_secs(30)))
        // Outside the limit and the timeout, so that their refusals get the JSON body too.
        .layer(axum::middleware::from_fn(json_errors))
        .layer(axum::middleware::map_response(security_headers))
        // Spans name the method and the path only: query strings carry platform ids.
        .layer(tower_http::trace::TraceLayer::new_for_http().make_span_with(|r: &axum::http::Request<axum::body::Body>| {
            tracing::debug_span!("request", method = %r.method(), path = %r.uri().path())
        }))
}

/// Requests carry small JSON bodies; anything larger is refused (413).
pub const BODY_LIMIT: usize = 64 * 1024;

async fn not_found(uri: axum::http::Uri) -> axum::response::Response {
    use axum::response::IntoResponse;
    if uri.path().starts_with("/api/") || uri.path().starts_with("/admin/export/") {
        ApiError::not_found("no such endpoint").into_response()
    } else {
        (axum::http::StatusCode::NOT_FOUND, axum::response::Html("<!doctype html><meta charset=\"utf-8\"><title>Not found</title><p>This page does not exist. <a href=\"/study\">Back to the study</a></p>")).into_response()
    }
}

/// API clients always get SPEC's JSON error body, also for refusals made by the framework
/// (a body over the limit, a wrong method, a timeout) rather than by a handler.
async fn json_errors(req: axum::extract::Request, next: axum::middleware::Next) -> axum::response::Response {
    use axum::http::{StatusCode, header};
    use axum::response::IntoResponse;
    let api = req.uri().path().starts_with("/api/") || req.uri().path().starts_with("/admin/export/");
    let r = next.run(req).await;
    let status = r.status();
    let is_json = r.headers().get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok()).is_some_and(|v| v.starts_with("application/json"));
    if !api || is_json || !(status.is_client_error() || status.is_server_error()) {
        return r;
    }
    let (code, message) = match status {
        StatusCode::PAYLOAD_TOO_LARGE => ("payload_too_large", format!("request bodies are at most {} bytes", BODY_LIMIT)),
        StatusCode::METHOD_NOT_ALLOWED => ("method_not_allowed", "this endpoint does not take that method".to_string()),
        StatusCode::UNSUPPORTED_MEDIA_TYPE => ("unsupported_media_type", "send the body as Content-Type: application/json".to_string()),
        StatusCode::REQUEST_TIMEOUT => ("timeout", "the request took too long".to_string()),
        StatusCode::NOT_FOUND => ("not_found", "no such endpoint".to_string()),
        s if s.is_server_error() => ("internal", "something went wrong on the server; please try again".to_string()),
        _ => ("bad_request", "the request could not be understood".to_string()),
    };
    ApiError::new(status, code, message).into_response()
}

/// No inline scripts or styles anywhere: every script and stylesheet is a file under
/// /static, so the CSP can forbid everything else.
pub const CONTENT_SECURITY_POLICY: &str = "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; font-src 'self'; connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'self'; object-src 'none'";

async fn security_headers(mut r: axum::response::Response) -> axum::response::Response {
    use axum::http::{HeaderValue, header};
    let h = r.headers_mut();
    h.insert(header::CONTENT_SECURITY_POLICY, HeaderValue::from_static(CONTENT_SECURITY_POLICY));
    h.insert(header::X_CONTENT_TYPE_OPTIONS, HeaderValue::from_static("nosniff"));
    h.insert(header::REFERRER_POLICY, HeaderValue::from_static("no-referrer"));
    h.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    if !h.contains_key(header::CACHE_CONTROL) {
        h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    }
    r
}

/// CSRF protection for browser form posts: the Origin (or, failing that, the Referer) must
/// be this server. SameSite=Lax cookies are the second line.
pub fn same_origin(headers: &axum::http::HeaderMap) -> Result<(), ApiError> {
    use axum::http::header;
    let host = headers.get(header::HOST).and_then(|v| v.to_str().ok()).unwrap_or("");
    let origin = headers
        .get(header::ORIGIN)
        .or_else(|| headers.get(header::REFERER))
        .and_then(|v| v.to_str().ok())
        .ok_or_else(|| ApiError::new(axum::http::StatusCode::FORBIDDEN, "cross_origin", "this form must be sent from the study's own pages"))?;
    let rest = origin.split_once("://").map(|(_, r)| r).unwrap_or("");
    let origin_host = rest.split('/').next().unwrap_or("");
    if !host.is_empty() && origin_host.eq_ignore_ascii_case(host) {
        Ok(())
    } else {
        Err(ApiError::new(axum::http::StatusCode::FORBIDDEN, "cross_origin", "this form must be sent from the study's own pages"))
    }
}

/// Parses a JSON body into `T`, refusing other content types (415) and malformed or
/// ill-typed JSON (422) with a JSON error that says what was wrong.
pub fn json_body<T: serde::de::DeserializeOwned>(headers: &axum::http::HeaderMap, body: &[u8]) -> Result<T, ApiError> {
    let ct = headers.get(axum::http::header::CONTENT_TYPE).and_then(|v| v.to_str().ok()).unwrap_or("");
    let is_json = ct.split(';').next().is_some_and(|m| m.trim().eq_ignore_ascii_case("application/json"));
    if !is_json {
        return Err(ApiError::new(axum::http::StatusCode::UNSUPPORTED_MEDIA_TYPE, "unsupported_media_type", "send the body as Content-Type: application/json"));
    }
    serde_json::from_slice(body).map_err(|e| ApiError::invalid("invalid_body", format!("the request body is not valid: {e}")))
}

/// A round number from the path; anything but a small non-negative integer is no round.
pub fn round_param(raw: &str) -> Result<i64, ApiError> {
    raw.parse::<u16>().map(i64::from).map_err(|_| ApiError::not_found(format!("there is no round {raw:?}")))
}
