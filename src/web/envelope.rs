//! What every request passes through on its way in and out: its span, its body (read whole,
//! bounded in size and time, before anything else), a place among those in flight, the
//! timeout, SPEC's JSON error body for refusals made outside the handlers, and the security
//! headers.
//!
//! One middleware with one future rather than a layer for each: as seven nested layers
//! (tower-http's trace, compression, timeout and body limit, three `from_fn`s) they cost a
//! sixth of the server's CPU per turn at 500 participants (docs/benchmarks.md), each with a
//! clone of the route, a boxed future or a wrapped body of its own for every request.

use super::AppState;
use super::error::ApiError;
use crate::app::body::RequestBody;
use axum::body::{Body, HttpBody};
use axum::extract::{FromRequest, Request, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use http_body_util::BodyExt;
use std::sync::Arc;
use std::time::Duration;
use tracing::Instrument;

/// Requests carry small JSON bodies; anything larger is refused (413).
pub const BODY_LIMIT: usize = 64 * 1024;

/// A request still unanswered after this (its place in the queue included) gets 408.
pub const REQUEST_TIMEOUT: Duration = Duration::from_secs(30);

/// Time a client has to send a request's whole body once its head arrived
/// (`COTEACH_BODY_TIMEOUT_S`). A participant's bodies are a few hundred bytes, sent at once;
/// a body still arriving after this is one sent slowly on purpose, and it holds nothing of
/// the server meanwhile but its connection.
pub const DEFAULT_BODY_TIMEOUT: Duration = Duration::from_secs(5);

/// `Strict-Transport-Security` on every answer to a request that came over HTTPS.
pub const HSTS: &str = "max-age=31536000";

/// No inline scripts or styles anywhere: every script and stylesheet is a file under
/// /static, so the CSP can forbid everything else.
pub const CONTENT_SECURITY_POLICY: &str = "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; font-src 'self'; connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'self'; object-src 'none'";

/// Paths whose clients read SPEC's JSON error body, also for the framework's refusals.
pub fn is_api(path: &str) -> bool {
    path.starts_with("/api/") || path.starts_with("/admin/export/")
}

pub async fn envelope(State(s): State<Arc<AppState>>, req: Request, next: Next) -> Response {
    let api = is_api(req.uri().path());
    let https = super::limits::came_over_https(&req, &s);
    // The method and the path only: query strings carry platform ids.
    let span = tracing::debug_span!("request", method = %req.method(), path = %req.uri().path());
    let answer = async move {
        if declared_length(&req).is_some_and(|n| n > BODY_LIMIT as u64) {
            return with_close(StatusCode::PAYLOAD_TOO_LARGE.into_response());
        }
        let started = std::time::Instant::now();
        let handled = async {
            // The whole body first: a request takes a place (and a state change the writer's
            // attention) only once it has arrived, so slowly sent bodies hold no place.
            let req = read_body(req, s.body_timeout, api).await?;
            Ok::<_, Response>(super::overload::in_turn(&s, req, next).await)
        };
        let r = match tokio::time::timeout(REQUEST_TIMEOUT, handled).await {
            Ok(Ok(r) | Err(r)) => r,
            Err(_) => StatusCode::REQUEST_TIMEOUT.into_response(),
        };
        tracing::debug!(status = r.status().as_u16(), ms = started.elapsed().as_secs_f64() * 1e3, "answered");
        r
    }
    .instrument(span)
    .await;
    with_security_headers(if api { as_json_error(answer) } else { answer }, https)
}

fn declared_length(req: &Request) -> Option<u64> {
    req.headers().get(header::CONTENT_LENGTH)?.to_str().ok()?.parse().ok()
}

/// The request with its body read whole, or the refusal: 413 past the limit (a body without
/// a length, chunked, is cut off where it passes it), 408 when it is not complete within
/// `deadline`. Either closes the connection, whose rest of the body is never read.
async fn read_body(req: Request, deadline: Duration, api: bool) -> Result<Request, Response> {
    if req.body().is_end_stream() {
        return Ok(req);
    }
    let (parts, body) = req.into_parts();
    match tokio::time::timeout(deadline, http_body_util::Limited::new(body, BODY_LIMIT).collect()).await {
        Ok(Ok(collected)) => Ok(Request::from_parts(parts, Body::from(collected.to_bytes()))),
        Ok(Err(e)) if e.downcast_ref::<http_body_util::LengthLimitError>().is_some() => Err(with_close(StatusCode::PAYLOAD_TOO_LARGE.into_response())),
        // The client went away or sent a broken body: nobody reads the answer.
        Ok(Err(_)) => Err(with_close(StatusCode::BAD_REQUEST.into_response())),
        Err(_) => {
            tracing::debug!(deadline_s = deadline.as_secs_f64(), "request body not complete in time");
            let message = format!("the request body did not arrive within {} s", deadline.as_secs_f64());
            let r = if api { ApiError::new(StatusCode::REQUEST_TIMEOUT, "body_timeout", message).into_response() } else { (StatusCode::REQUEST_TIMEOUT, message).into_response() };
            Err(with_close(r))
        }
    }
}

/// The answer, and the connection closed after it (the rest of the request is not read).
fn with_close(mut r: Response) -> Response {
    r.headers_mut().insert(header::CONNECTION, HeaderValue::from_static("close"));
    r
}

/// The body extractor of the handlers that take one: the body as the envelope read it
/// (bounded again, for a router used without the envelope), with its content type. What it
/// holds is interpreted by the use case, after the stage check.
impl<S: Send + Sync> FromRequest<S> for RequestBody {
    type Rejection = ApiError;

    async fn from_request(req: Request, _: &S) -> Result<Self, Self::Rejection> {
        let content_type = req.headers().get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok()).map(str::to_string);
        match axum::body::to_bytes(req.into_body(), BODY_LIMIT).await {
            Ok(bytes) => Ok(RequestBody::new(content_type.as_deref(), bytes)),
            Err(e) if std::error::Error::source(&e).is_some_and(|s| s.is::<http_body_util::LengthLimitError>()) => Err(too_large()),
            Err(_) => Err(ApiError::bad_request("the request body could not be read")),
        }
    }
}

fn too_large() -> ApiError {
    ApiError::new(StatusCode::PAYLOAD_TOO_LARGE, "payload_too_large", format!("request bodies are at most {BODY_LIMIT} bytes"))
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
        StatusCode::PAYLOAD_TOO_LARGE => (too_large().code, too_large().message),
        StatusCode::METHOD_NOT_ALLOWED => ("method_not_allowed", "this endpoint does not take that method".to_string()),
        StatusCode::UNSUPPORTED_MEDIA_TYPE => ("unsupported_media_type", "send the body as Content-Type: application/json".to_string()),
        StatusCode::REQUEST_TIMEOUT => ("timeout", "the request took too long".to_string()),
        StatusCode::NOT_FOUND => ("not_found", "no such endpoint".to_string()),
        s if s.is_server_error() => ("internal", "something went wrong on the server; please try again".to_string()),
        _ => ("bad_request", "the request could not be understood".to_string()),
    };
    let mut answer = ApiError::new(status, code, message).into_response();
    if let Some(close) = r.headers().get(header::CONNECTION) {
        answer.headers_mut().insert(header::CONNECTION, close.clone());
    }
    answer
}

fn with_security_headers(mut r: Response, https: bool) -> Response {
    let h = r.headers_mut();
    if https {
        h.insert(header::STRICT_TRANSPORT_SECURITY, HeaderValue::from_static(HSTS));
        secure_cookies(h);
    }
    h.insert(header::CONTENT_SECURITY_POLICY, HeaderValue::from_static(CONTENT_SECURITY_POLICY));
    h.insert(header::X_CONTENT_TYPE_OPTIONS, HeaderValue::from_static("nosniff"));
    h.insert(header::REFERRER_POLICY, HeaderValue::from_static("no-referrer"));
    h.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    if !h.contains_key(header::CACHE_CONTROL) {
        h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    }
    r
}

/// Every cookie of an answer sent over HTTPS is `Secure`, whoever set it.
fn secure_cookies(h: &mut axum::http::HeaderMap) {
    let secure = |v: &HeaderValue| v.to_str().is_ok_and(|c| c.split(';').skip(1).any(|a| a.trim().eq_ignore_ascii_case("secure")));
    if h.get_all(header::SET_COOKIE).iter().all(secure) {
        return;
    }
    let cookies: Vec<HeaderValue> = h.get_all(header::SET_COOKIE).iter().cloned().collect();
    h.remove(header::SET_COOKIE);
    for c in cookies {
        let c = if secure(&c) { c } else { HeaderValue::from_str(&format!("{}; Secure", c.to_str().unwrap_or_default())).unwrap_or(c) };
        h.append(header::SET_COOKIE, c);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn over_https_every_cookie_is_secure_once() {
        let mut h = axum::http::HeaderMap::new();
        h.append(header::SET_COOKIE, HeaderValue::from_static("a=1; Path=/; HttpOnly"));
        h.append(header::SET_COOKIE, HeaderValue::from_static("b=2; Path=/; Secure"));
        secure_cookies(&mut h);
        let got: Vec<&str> = h.get_all(header::SET_COOKIE).iter().map(|v| v.to_str().unwrap()).collect();
        assert_eq!(got, ["a=1; Path=/; HttpOnly; Secure", "b=2; Path=/; Secure"]);
        // A cookie value that merely contains the word is not taken for the attribute.
        let mut h = axum::http::HeaderMap::new();
        h.append(header::SET_COOKIE, HeaderValue::from_static("secure=1; Path=/"));
        secure_cookies(&mut h);
        assert_eq!(h[header::SET_COOKIE], "secure=1; Path=/; Secure");
    }
}
