//! The interactive game: start it, read it, play a turn.

use super::auth::{Participant, Token, hash_token};
use super::error::ApiResult;
use super::{AppState, round_param};
use crate::api::{GameState, TurnAnswer};
use crate::app::body::RequestBody;
use crate::app::games::{self, PRACTICE};
use axum::extract::{Path, State};
use axum::routing::post;
use axum::{Json, Router};
use std::sync::Arc;

pub fn router() -> Router<Arc<AppState>> {
    Router::new()
        .route("/api/v1/practice/game", post(start_practice).get(get_practice))
        .route("/api/v1/practice/game/turns", post(turn_practice))
        .route("/api/v1/rounds/{round}/game", post(start_round).get(get_round))
        .route("/api/v1/rounds/{round}/game/turns", post(turn_round))
}

async fn get_practice(State(s): State<Arc<AppState>>, Token(token): Token) -> ApiResult<Json<GameState>> {
    Ok(Json(games::game(&s, &hash_token(&token), PRACTICE).await?))
}

async fn get_round(State(s): State<Arc<AppState>>, Token(token): Token, Path(round): Path<String>) -> ApiResult<Json<GameState>> {
    let round = round_param(&round)?;
    Ok(Json(games::game(&s, &hash_token(&token), round).await?))
}

async fn start_practice(State(s): State<Arc<AppState>>, Participant(p): Participant) -> ApiResult<Json<GameState>> {
    Ok(Json(games::start_practice(&s, &p).await?))
}

async fn start_round(State(s): State<Arc<AppState>>, Participant(p): Participant, Path(round): Path<String>) -> ApiResult<Json<GameState>> {
    Ok(Json(games::start_round(&s, &p, round_param(&round)?).await?))
}

async fn turn_practice(State(s): State<Arc<AppState>>, Token(token): Token, body: RequestBody) -> ApiResult<Json<TurnAnswer>> {
    Ok(Json(games::play(&s, &hash_token(&token), PRACTICE, || body.json()).await?))
}

async fn turn_round(State(s): State<Arc<AppState>>, Token(token): Token, Path(round): Path<String>, body: RequestBody) -> ApiResult<Json<TurnAnswer>> {
    let round = round_param(&round)?;
    Ok(Json(games::play(&s, &hash_token(&token), round, || body.json()).await?))
}
