//! After each game the strategy question; at the end the questionnaire and completion.

use super::auth::Participant;
use super::error::ApiResult;
use super::{AppState, round_param};
use crate::api::{Completion, StrategyQuestion, Survey};
use crate::app::body::RequestBody;
use crate::app::questions;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::routing::{get, post};
use axum::{Json, Router};
use std::sync::Arc;

pub fn router() -> Router<Arc<AppState>> {
    Router::new()
        .route("/api/v1/rounds/{round}/strategy", get(get_strategy).post(post_strategy))
        .route("/api/v1/survey", get(get_survey).post(post_survey))
        .route("/api/v1/complete", post(complete))
}

async fn get_strategy(State(s): State<Arc<AppState>>, Participant(p): Participant, Path(round): Path<String>) -> ApiResult<Json<StrategyQuestion>> {
    Ok(Json(questions::strategy_question(&s, &p, round_param(&round)?).await?))
}

async fn post_strategy(State(s): State<Arc<AppState>>, Participant(p): Participant, Path(round): Path<String>, body: RequestBody) -> ApiResult<StatusCode> {
    questions::post_strategy(&s, &p, round_param(&round)?, || body.json()).await?;
    Ok(StatusCode::NO_CONTENT)
}

async fn get_survey(State(s): State<Arc<AppState>>, Participant(p): Participant) -> ApiResult<Json<Survey>> {
    Ok(Json(questions::questionnaire(&s, &p).await?))
}

async fn post_survey(State(s): State<Arc<AppState>>, Participant(p): Participant, body: RequestBody) -> ApiResult<StatusCode> {
    questions::post_survey(&s, &p, || body.json()).await?;
    Ok(StatusCode::NO_CONTENT)
}

async fn complete(State(s): State<Arc<AppState>>, Participant(p): Participant) -> ApiResult<Json<Completion>> {
    Ok(Json(questions::finish(&s, &p).await?))
}
