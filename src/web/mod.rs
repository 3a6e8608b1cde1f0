//! HTTP: the JSON API of SPEC section 4, the participant pages and the admin side.
//! Each module owns one resource and its `Router`; `app` merges them.

pub mod admin;
pub mod assets;
pub mod auth;
pub mod charts;
pub mod checks;
pub mod envelope;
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

use crate::app::Context;
use crate::store::Store;
use crate::study::Study;
use crate::study::bundle::Bundle;
use axum::Router;
use error::ApiError;
use std::sync::Arc;

pub use crate::app::{position, require_stage};
pub use envelope::{BODY_LIMIT, CONTENT_SECURITY_POLICY};

/// The use cases' context and what only HTTP needs, built once at start-up.
pub struct AppState {
    pub app: Context,
    pub admin_token_hash: String,
    /// Every request is taken to have come over HTTPS (`Secure` cookies, HSTS).
    pub secure_cookies: bool,
    /// The reverse proxies whose forwarded headers (client address, protocol) are believed.
    pub trust_proxy: limits::TrustedProxies,
    /// Time a request's body has to arrive (`COTEACH_BODY_TIMEOUT_S`).
    pub body_timeout: std::time::Duration,
    pub limits: limits::RateLimits,
    pub health: health::WriteProbe,
    pub in_flight: overload::InFlight,
}

impl AppState {
    pub fn new(study: Study, bundle: Bundle, store: Store, admin_token_hash: String, secure_cookies: bool, seed: Option<u64>) -> Self {
        AppState {
            app: Context::new(study, bundle, store, seed),
            admin_token_hash,
            secure_cookies,
            trust_proxy: limits::TrustedProxies::default(),
            body_timeout: envelope::DEFAULT_BODY_TIMEOUT,
            limits: limits::RateLimits::default(),
            health: health::WriteProbe::default(),
            in_flight: overload::InFlight::default(),
        }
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
        // The participant API's answers are a few hundred bytes of JSON, sent at every turn:
        // compressing them would cost more than it saves. Pages, static files, teaching sets
        // and the admin side are compressed (gzip or brotli, as the client accepts).
        .merge(participants::router())
        .merge(games::router())
        .merge(questions::router())
        .merge(checks::router())
        .merge(teaching::router().layer(compression()))
        .merge(admin::router().layer(compression()))
        .merge(pages::router().layer(compression()))
        .fallback(not_found)
        .layer(axum::middleware::from_fn_with_state(state.clone(), envelope::envelope))
        .with_state(state)
}

fn compression() -> tower_http::compression::CompressionLayer<impl tower_http::compression::Predicate> {
    use tower_http::compression::predicate::{DefaultPredicate, NotForContentType, Predicate};
    tower_http::compression::CompressionLayer::new().compress_when(DefaultPredicate::new().and(NotForContentType::const_new("application/zip")))
}

async fn not_found(axum::extract::State(state): axum::extract::State<Arc<AppState>>, uri: axum::http::Uri) -> axum::response::Response {
    use axum::response::IntoResponse;
    if envelope::is_api(uri.path()) {
        ApiError::not_found("no such endpoint").into_response()
    } else {
        // In the site's style, with the way back.
        pages::error_page(&state, ApiError::not_found("This page does not exist."))
    }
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

/// A round number from the path; anything but a small non-negative integer is no round.
pub fn round_param(raw: &str) -> Result<i64, ApiError> {
    raw.parse::<u16>().map(i64::from).map_err(|_| ApiError::not_found(format!("there is no round {raw:?}")))
}
