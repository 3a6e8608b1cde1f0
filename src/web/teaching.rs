//! A round's teaching: the demonstrations of the participant's complexity, or the score
//! sheet in the explicit condition; and the record of which demonstrations were watched.

use super::auth::Participant;
use super::error::{ApiError, ApiResult};
use super::{AppState, json_body, position, require_stage, round_param};
use crate::study::{Configuration, Stage, Study};
use axum::body::Bytes;
use axum::extract::{Path, State};
use axum::http::{HeaderMap, StatusCode};
use axum::routing::{get, post};
use axum::{Json, Router};
use crate::api::{PerKind, Rewards, TeachingMaterial, Viewed};
use std::sync::Arc;

/// The score sheet's marker in `demonstration_views`.
pub const SCORE_SHEET: i64 = -1;

pub fn router() -> Router<Arc<AppState>> {
    Router::new()
        .route("/api/v1/rounds/{round}/teaching", get(teaching))
        .route("/api/v1/rounds/{round}/teaching/viewed", post(viewed))
}

pub fn score_sheet(study: &Study, cfg: &Configuration) -> TeachingMaterial {
    let names = study.kinds.names();
    let per_agent = |f: &dyn Fn(usize) -> f64| PerKind::new(names, (0..names.len()).map(f));
    TeachingMaterial::ScoreSheet {
        configuration: cfg.name.clone(),
        rewards: Rewards { human: per_agent(&|i| cfg.weights.human(i)), robot: per_agent(&|i| cfg.weights.robot(i)) },
        step_cost: cfg.weights.step_cost(),
    }
}

/// The teaching material of a round, as the API and the pages show it.
pub fn material(state: &AppState, p: &crate::store::ParticipantRow, round: i64) -> ApiResult<TeachingMaterial> {
    let cfg = state.round_configuration(p, round)?;
    Ok(match state.teaching_level(p, cfg) {
        Some(level) => TeachingMaterial::Demonstrations { configuration: cfg.name.clone(), k: level.k, demonstrations: level.demonstrations.clone() },
        None => score_sheet(&state.study, cfg),
    })
}

async fn teaching(State(state): State<Arc<AppState>>, Participant(p): Participant, Path(round): Path<String>) -> ApiResult<Json<TeachingMaterial>> {
    let round = round_param(&round)?;
    // The score sheet stays visible during the game; demonstrations may be reviewed then too.
    if require_stage(&p, Stage::Teaching, Some(round)).is_err() {
        require_stage(&p, Stage::Game, Some(round))?;
    }
    let body = material(&state, &p, round)?;
    if matches!(body, TeachingMaterial::ScoreSheet { .. }) && position(&p).stage == Stage::Teaching {
        let mut tx = state.store.begin().await?;
        tx.record_view(p.id, round, SCORE_SHEET).await?;
        tx.commit().await?;
    }
    Ok(Json(body))
}

async fn viewed(State(state): State<Arc<AppState>>, Participant(p): Participant, Path(round): Path<String>, headers: HeaderMap, body: Bytes) -> ApiResult<StatusCode> {
    let round = round_param(&round)?;
    require_stage(&p, Stage::Teaching, Some(round))?;
    let v: Viewed = json_body(&headers, &body)?;
    let cfg = state.round_configuration(&p, round)?;
    let Some(level) = state.teaching_level(&p, cfg) else {
        return Err(ApiError::invalid("no_demonstrations", "this condition shows a score sheet, not demonstrations"));
    };
    if v.demonstration < 0 || v.demonstration as usize >= level.demonstrations.len() {
        return Err(ApiError::invalid("invalid_body", format!("demonstration must be between 0 and {}", level.demonstrations.len() - 1)));
    }
    let mut tx = state.store.begin().await?;
    tx.record_view(p.id, round, v.demonstration).await?;
    tx.commit().await?;
    Ok(StatusCode::NO_CONTENT)
}
