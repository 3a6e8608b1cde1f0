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
pub mod overload;
pub mod pages;
pub mod participants;
pub mod questions;
pub mod serve;
pub mod teaching;

use crate::app::{AppError, AppResult, Context};
use crate::store::Store;
use crate::study::Study;
use crate::study::bundle::Bundle;
use axum::Router;
use error::ApiError;
use std::sync::Arc;

pub use crate::app::{position, require_stage};

/// The use cases' context and what only HTTP needs, built once at start-up.
pub struct AppState {
    pub app: Context,
    pub admin_token_hash: String,
    pub secure_cookies: bool,
    /// Behind a reverse proxy: the client address comes from its forwarded header.
    pub trust_proxy: bool,
    pub limits: limits::RateLimits,
    pub health: health::WriteProbe,
    pub in_flight: overload::InFlight,
}

impl AppState {
    pub fn new(study: Study, bundle: Bundle, store: Store, admin_token_hash: String, secure_cookies: bool, seed: Option<u64>) -> Self {
        AppState { app: Context::new(study, bundle, store, seed), admin_token_hash, secure_cookies, trust_proxy: false, limits: limits::RateLimits::default(), health: health::WriteProbe::default(), in_flight: overload::InFlight::default() }
    }
}

impl AsRef<Context> for AppState {
    fn as_ref(&self) -> &Context {
        &self.app
    }
}

// Handlers hand the state to the use cases as their context.
impl std::ops::Deref for AppState {
    type Target = Context;
    fn deref(&self) -> &Context {
        &self.app
    }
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
        .layer(axum::middleware::from_fn_with_state(state.clone(), overload::limit))
        .with_state(state)
        .layer(tower_http::limit::RequestBodyLimitLayer::new(BODY_LIMIT))
        .layer(tower_http::timeout::TimeoutLayer::with_status_code(axum::http::StatusCode::REQUEST_TIMEOUT, std::time::Duration::from_secs(30)))
        // Outside the limit and the timeout, so that their refusals get the JSON body too.
        .layer(axum::middleware::from_fn(json_errors))
        .layer(axum::middleware::map_response(security_headers))
        // gzip or brotli, as the client accepts (pages, JSON and static files alike).
        .layer(tower_http::compression::CompressionLayer::new().compress_when({
            use tower_http::compression::predicate::{DefaultPredicate, NotForContentType, Predicate};
            DefaultPredicate::new().and(NotForContentType::const_new("application/zip"))
        }))
        // Spans name the method and the path only: query strings carry platform ids.
        .layer(tower_http::trace::TraceLayer::new_for_http().make_span_with(|r: &axum::http::Request<axum::body::Body>| {
            tracing::debug_span!("request", method = %r.method(), path = %r.uri().path())
        }))
}

/// Requests carry small JSON bodies; anything larger is refused (413).
pub const BODY_LIMIT: usize = 64 * 1024;

async fn not_found(axum::extract::State(state): axum::extract::State<Arc<AppState>>, uri: axum::http::Uri) -> axum::response::Response {
    use axum::response::IntoResponse;
    if uri.path().starts_with("/api/") || uri.path().starts_with("/admin/export/") {
        ApiError::not_found("no such endpoint").into_response()
    } else {
        // In the site's style, with the way back.
        pages::error_page(&state, ApiError::not_found("This page does not exist."))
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
pub fn json_body<T: serde::de::DeserializeOwned>(headers: &axum::http::HeaderMap, body: &[u8]) -> AppResult<T> {
    let ct = headers.get(axum::http::header::CONTENT_TYPE).and_then(|v| v.to_str().ok()).unwrap_or("");
    let is_json = ct.split(';').next().is_some_and(|m| m.trim().eq_ignore_ascii_case("application/json"));
    if !is_json {
        return Err(AppError::NotJson("send the body as Content-Type: application/json".into()));
    }
    serde_json::from_slice(body).map_err(|e| AppError::invalid("invalid_body", format!("the request body is not valid: {e}")))
}

/// A round number from the path; anything but a small non-negative integer is no round.
pub fn round_param(raw: &str) -> Result<i64, ApiError> {
    raw.parse::<u16>().map(i64::from).map_err(|_| ApiError::not_found(format!("there is no round {raw:?}")))
}
