//! What every request passes through on its way in and out: its span, the body limit, a
//! place among those in flight, the timeout, SPEC's JSON error body for refusals made outside
//! the handlers, and the security headers.
//!
//! One middleware with one future rather than a layer for each: as seven nested layers
//! (tower-http's trace, compression, timeout and body limit, three `from_fn`s) they cost a
//! sixth of the server's CPU per turn at 500 participants (docs/benchmarks.md), each with a
//! clone of the route, a boxed future or a wrapped body of its own for every request.

use super::AppState;
use super::error::ApiError;
use axum::body::Body;
use axum::extract::{Request, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use std::sync::Arc;
use std::time::Duration;
use tracing::Instrument;

/// Requests carry small JSON bodies; anything larger is refused (413).
pub const BODY_LIMIT: usize = 64 * 1024;

/// A request still unanswered after this (its place in the queue included) gets 408.
pub const REQUEST_TIMEOUT: Duration = Duration::from_secs(30);

/// No inline scripts or styles anywhere: every script and stylesheet is a file under
/// /static, so the CSP can forbid everything else.
pub const CONTENT_SECURITY_POLICY: &str = "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; font-src 'self'; connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'self'; object-src 'none'";

/// Paths whose clients read SPEC's JSON error body, also for the framework's refusals.
pub fn is_api(path: &str) -> bool {
    path.starts_with("/api/") || path.starts_with("/admin/export/")
}

pub async fn envelope(State(s): State<Arc<AppState>>, req: Request, next: Next) -> Response {
    let api = is_api(req.uri().path());
    // The method and the path only: query strings carry platform ids.
    let span = tracing::debug_span!("request", method = %req.method(), path = %req.uri().path());
    let answer = async move {
        if declared_length(&req).is_some_and(|n| n > BODY_LIMIT as u64) {
            return StatusCode::PAYLOAD_TOO_LARGE.into_response();
        }
        // A body without a length (chunked) is cut off where it passes the limit; the
        // extractor reading it then answers 413.
        let req = req.map(|b| Body::new(http_body_util::Limited::new(b, BODY_LIMIT)));
        let started = std::time::Instant::now();
        let r = match tokio::time::timeout(REQUEST_TIMEOUT, super::overload::in_turn(&s, req, next)).await {
            Ok(r) => r,
            Err(_) => StatusCode::REQUEST_TIMEOUT.into_response(),
        };
        tracing::debug!(status = r.status().as_u16(), ms = started.elapsed().as_secs_f64() * 1e3, "answered");
        r
    }
    .instrument(span)
    .await;
    with_security_headers(if api { as_json_error(answer) } else { answer })
}

fn declared_length(req: &Request) -> Option<u64> {
    req.headers().get(header::CONTENT_LENGTH)?.to_str().ok()?.parse().ok()
}

/// A refusal without a JSON body (the body limit, a wrong method, the timeout, axum's own
/// extractors) becomes SPEC's error body; answers that are JSON already pass unchanged.
fn as_json_error(r: Response) -> Response {
    let status = r.status();
    if !(status.is_client_error() || status.is_server_error()) {
        return r;
    }
    let is_json = r.headers().get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok()).is_some_and(|v| v.starts_with("application/json"));
    if is_json {
        return r;
    }
    let (code, message) = match status {
        StatusCode::PAYLOAD_TOO_LARGE => ("payload_too_large", format!("request bodies are at most {BODY_LIMIT} bytes")),
        StatusCode::METHOD_NOT_ALLOWED => ("method_not_allowed", "this endpoint does not take that method".to_string()),
        StatusCode::UNSUPPORTED_MEDIA_TYPE => ("unsupported_media_type", "send the body as Content-Type: application/json".to_string()),
        StatusCode::REQUEST_TIMEOUT => ("timeout", "the request took too long".to_string()),
        StatusCode::NOT_FOUND => ("not_found", "no such endpoint".to_string()),
        s if s.is_server_error() => ("internal", "something went wrong on the server; please try again".to_string()),
        _ => ("bad_request", "the request could not be understood".to_string()),
    };
    ApiError::new(status, code, message).into_response()
}

fn with_security_headers(mut r: Response) -> Response {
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
