//! A round's teaching material and the record of which demonstrations were watched.

use super::auth::Participant;
use super::error::ApiResult;
use super::{AppState, round_param};
use crate::api::TeachingMaterial;
use crate::app::body::RequestBody;
use crate::app::teaching::{read_teaching, record_play, record_viewed};
use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::routing::{get, post};
use axum::{Json, Router};
use std::sync::Arc;

pub fn router() -> Router<Arc<AppState>> {
    Router::new()
        .route("/api/v1/rounds/{round}/teaching", get(teaching))
        .route("/api/v1/rounds/{round}/teaching/viewed", post(viewed))
        .route("/api/v1/rounds/{round}/teaching/plays", post(plays))
        .route("/api/v1/rounds/{round}/teaching/painted", post(painted))
}

async fn painted(State(state): State<Arc<AppState>>, Participant(p): Participant, Path(round): Path<String>) -> ApiResult<StatusCode> {
    crate::app::teaching::painted(&state, &p, round_param(&round)?).await?;
    Ok(StatusCode::NO_CONTENT)
}

async fn teaching(State(state): State<Arc<AppState>>, Participant(p): Participant, Path(round): Path<String>) -> ApiResult<Json<TeachingMaterial>> {
    Ok(Json(read_teaching(&state, &p, round_param(&round)?).await?))
}

async fn viewed(State(state): State<Arc<AppState>>, Participant(p): Participant, Path(round): Path<String>, body: RequestBody) -> ApiResult<StatusCode> {
    record_viewed(&state, &p, round_param(&round)?, || body.json()).await?;
    Ok(StatusCode::NO_CONTENT)
}

async fn plays(State(state): State<Arc<AppState>>, Participant(p): Participant, Path(round): Path<String>, body: RequestBody) -> ApiResult<StatusCode> {
    record_play(&state, &p, round_param(&round)?, || body.json()).await?;
    Ok(StatusCode::NO_CONTENT)
}
