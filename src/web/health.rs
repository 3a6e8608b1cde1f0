use super::AppState;
use super::error::ApiResult;
use axum::extract::State;
use axum::routing::get;
use axum::{Json, Router};
use serde_json::{Value, json};
use std::sync::Arc;

pub fn router() -> Router<Arc<AppState>> {
    Router::new().route("/healthz", get(healthz))
}

async fn healthz(State(s): State<Arc<AppState>>) -> ApiResult<Json<Value>> {
    s.store.ping().await?;
    Ok(Json(json!({"status": "ok", "study_hash": s.study.hash})))
}
