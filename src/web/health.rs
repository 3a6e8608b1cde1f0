use super::AppState;
use super::error::ApiResult;
use axum::extract::State;
use axum::routing::get;
use axum::{Json, Router};
use crate::api::Health;
use std::sync::Arc;

pub fn router() -> Router<Arc<AppState>> {
    Router::new().route("/healthz", get(healthz))
}

async fn healthz(State(s): State<Arc<AppState>>) -> ApiResult<Json<Health>> {
    s.store.ping().await?;
    Ok(Json(Health { status: "ok".into(), study_hash: s.study.hash.clone() }))
}
