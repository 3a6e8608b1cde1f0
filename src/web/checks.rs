//! The comprehension check after the practice.

use super::auth::Participant;
use super::error::ApiResult;
use super::{AppState, json_body};
use crate::api::{ComprehensionCheck, ComprehensionResult};
use crate::app::checks;
use axum::body::Bytes;
use axum::extract::State;
use axum::http::HeaderMap;
use axum::routing::get;
use axum::{Json, Router};
use std::sync::Arc;

pub fn router() -> Router<Arc<AppState>> {
    Router::new().route("/api/v1/checks/comprehension", get(get_check).post(post_check))
}

async fn get_check(State(s): State<Arc<AppState>>, Participant(p): Participant) -> ApiResult<Json<ComprehensionCheck>> {
    Ok(Json(checks::check(&s, &p).await?))
}

async fn post_check(State(s): State<Arc<AppState>>, Participant(p): Participant, headers: HeaderMap, body: Bytes) -> ApiResult<Json<ComprehensionResult>> {
    Ok(Json(checks::answer(&s, &p, || json_body(&headers, &body)).await?))
}
