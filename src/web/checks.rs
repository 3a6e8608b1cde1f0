//! The comprehension check after the practice.

use super::AppState;
use super::auth::Participant;
use super::error::ApiResult;
use crate::api::{ComprehensionCheck, ComprehensionResult};
use crate::app::body::RequestBody;
use crate::app::checks;
use axum::extract::State;
use axum::routing::get;
use axum::{Json, Router};
use std::sync::Arc;

pub fn router() -> Router<Arc<AppState>> {
    Router::new().route("/api/v1/checks/comprehension", get(get_check).post(post_check))
}

async fn get_check(State(s): State<Arc<AppState>>, Participant(p): Participant) -> ApiResult<Json<ComprehensionCheck>> {
    Ok(Json(checks::check(&s, &p).await?))
}

async fn post_check(State(s): State<Arc<AppState>>, Participant(p): Participant, body: RequestBody) -> ApiResult<Json<ComprehensionResult>> {
    Ok(Json(checks::answer(&s, &p, || body.json()).await?))
}
