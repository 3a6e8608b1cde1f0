//! Refusals that need no socket, through `tower::ServiceExt::oneshot` on the router itself:
//! fast, and without a client address (so rate limits do not apply).

use crate::common::*;
use axum::body::Body;
use axum::http::{Method, Request, StatusCode, header};
use coteach::startup::build_state;
use serde_json::Value;
use tower::ServiceExt;

async fn router(dir: &std::path::Path) -> axum::Router {
    let (state, _) = build_state(&config(dir)).await.unwrap();
    coteach::web::app(state)
}

async fn send(app: &axum::Router, method: Method, path: &str, content_type: Option<&str>, body: impl Into<Body>) -> (StatusCode, axum::http::HeaderMap, Value) {
    let mut r = Request::builder().method(method).uri(path);
    if let Some(ct) = content_type {
        r = r.header(header::CONTENT_TYPE, ct);
    }
    let res = app.clone().oneshot(r.body(body.into()).unwrap()).await.unwrap();
    let (parts, body) = res.into_parts();
    let bytes = axum::body::to_bytes(body, usize::MAX).await.unwrap();
    let v = if bytes.is_empty() { Value::Null } else { serde_json::from_slice(&bytes).unwrap_or(Value::String(String::from_utf8_lossy(&bytes).into())) };
    (parts.status, parts.headers, v)
}

fn is_refusal((st, headers, v): (StatusCode, axum::http::HeaderMap, Value), status: StatusCode, code: &str) {
    assert!(headers.get(header::CONTENT_TYPE).is_some_and(|c| c.to_str().unwrap().starts_with("application/json")), "{v}");
    refused((st, v), status, code);
}

#[tokio::test]
async fn the_router_refuses_without_a_socket() {
    let dir = tempfile::tempdir().unwrap();
    let app = router(dir.path()).await;
    is_refusal(send(&app, Method::GET, "/api/v1/nothing-here", None, Body::empty()).await, StatusCode::NOT_FOUND, "not_found");
    is_refusal(send(&app, Method::GET, "/api/v1/me", None, Body::empty()).await, StatusCode::UNAUTHORIZED, "unauthorized");
    is_refusal(send(&app, Method::GET, "/api/v1/admin/summary", None, Body::empty()).await, StatusCode::UNAUTHORIZED, "unauthorized");
    is_refusal(send(&app, Method::GET, "/admin/export/participants.csv", None, Body::empty()).await, StatusCode::UNAUTHORIZED, "unauthorized");
    is_refusal(send(&app, Method::DELETE, "/api/v1/participants", None, Body::empty()).await, StatusCode::METHOD_NOT_ALLOWED, "method_not_allowed");
    is_refusal(send(&app, Method::POST, "/api/v1/participants", Some("text/plain"), "{\"consent\": true}").await, StatusCode::UNSUPPORTED_MEDIA_TYPE, "unsupported_media_type");
    is_refusal(send(&app, Method::POST, "/api/v1/participants", Some("application/json"), "{}").await, StatusCode::UNPROCESSABLE_ENTITY, "consent_required");
    let big = format!("{{\"consent\": true, \"pad\": \"{}\"}}", "x".repeat(coteach::web::BODY_LIMIT));
    is_refusal(send(&app, Method::POST, "/api/v1/participants", Some("application/json"), big).await, StatusCode::PAYLOAD_TOO_LARGE, "payload_too_large");
}

#[tokio::test]
async fn every_answer_carries_the_security_headers() {
    let dir = tempfile::tempdir().unwrap();
    let app = router(dir.path()).await;
    for path in ["/healthz", "/api/v1/me", "/", "/no-such-page"] {
        let (_, headers, _) = send(&app, Method::GET, path, None, Body::empty()).await;
        assert_eq!(headers.get(header::CONTENT_SECURITY_POLICY).unwrap(), coteach::web::CONTENT_SECURITY_POLICY, "{path}");
        assert_eq!(headers.get(header::X_FRAME_OPTIONS).unwrap(), "DENY", "{path}");
    }
}
