//! The experimenter's JSON API (`/api/v1/admin/...`): the summary, results, live monitor,
//! participant list (searchable by platform id) and detail, exclusion and deletion, each
//! answering SPEC's JSON.

use crate::api::{Exclusion, LiveMonitor, ParticipantDetail};
use crate::app::admin::{FilterQuery, delete_participant, participant_detail, participant_list, set_exclusion};
use crate::app::body::RequestBody;
use crate::app::figures::{AnswerKey, FigureKey, answer};
use crate::app::monitor::live_monitor;
use crate::web::AppState;
use crate::web::auth::Admin;
use crate::web::error::ApiResult;
use axum::extract::{Path, Query, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use std::sync::Arc;

pub(super) fn router() -> Router<Arc<AppState>> {
    Router::new()
        .route("/api/v1/admin/summary", get(summary_api))
        .route("/api/v1/admin/results", get(results_api))
        .route("/api/v1/admin/live", get(live_api))
        .route("/api/v1/admin/flow", get(flow_api))
        .route("/api/v1/admin/exclusions/apply", post(apply_rules_api))
        .route("/api/v1/admin/participants", get(participants_api))
        .route("/api/v1/admin/participants/{code}", get(participant_api))
        .route("/api/v1/admin/participants/{code}/exclusion", post(exclusion_api))
        .route("/api/v1/admin/participants/{code}/delete", post(delete_api))
}

/// A cached answer's JSON, as `Json` would have written it.
async fn cached(s: &Arc<AppState>, key: AnswerKey) -> ApiResult<Response> {
    let a = answer(s, key).await?;
    Ok(([(header::CONTENT_TYPE, "application/json")], a.json.clone()).into_response())
}

async fn summary_api(State(s): State<Arc<AppState>>, _: Admin, Query(q): Query<FilterQuery>) -> ApiResult<Response> {
    cached(&s, AnswerKey::Summary(FigureKey::of(&q))).await
}

async fn results_api(State(s): State<Arc<AppState>>, _: Admin, Query(q): Query<FilterQuery>) -> ApiResult<Response> {
    cached(&s, AnswerKey::Results(FigureKey::of(&q))).await
}

/// The participant flow of the filter's selection (version, phase, simulated).
async fn flow_api(State(s): State<Arc<AppState>>, _: Admin, Query(q): Query<FilterQuery>) -> ApiResult<Response> {
    cached(&s, AnswerKey::Flow(FigureKey::of(&q))).await
}

/// Applies the study's exclusion rules again to everyone who finished; how many changed.
async fn apply_rules_api(State(s): State<Arc<AppState>>, _: Admin) -> ApiResult<Json<serde_json::Value>> {
    let changed = crate::app::exclusions::reapply(&s).await?;
    Ok(Json(serde_json::json!({ "changed": changed })))
}

async fn participants_api(State(s): State<Arc<AppState>>, _: Admin, Query(q): Query<FilterQuery>) -> ApiResult<Response> {
    match AnswerKey::participants(&q) {
        Some(key) => cached(&s, key).await,
        None => Ok(Json(participant_list(&s, &q).await?).into_response()),
    }
}

async fn live_api(State(s): State<Arc<AppState>>, _: Admin) -> ApiResult<Json<LiveMonitor>> {
    Ok(Json(live_monitor(&s).await?))
}

async fn participant_api(State(s): State<Arc<AppState>>, _: Admin, Path(code): Path<String>) -> ApiResult<Json<ParticipantDetail>> {
    Ok(Json(participant_detail(&s, &code).await?))
}

async fn exclusion_api(State(s): State<Arc<AppState>>, _: Admin, Path(code): Path<String>, body: RequestBody) -> ApiResult<StatusCode> {
    let e: Exclusion = body.json()?;
    set_exclusion(&s, &code, &e).await?;
    Ok(StatusCode::NO_CONTENT)
}

/// A deletion asked for over the API (`coteach delete` beside a running server): the
/// participant code in the path is the confirmation.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Deletion {
    reason: Option<String>,
}

async fn delete_api(State(s): State<Arc<AppState>>, _: Admin, Path(code): Path<String>, body: RequestBody) -> ApiResult<Json<serde_json::Value>> {
    let d: Deletion = body.json()?;
    let deleted = delete_participant(&s, &code, d.reason.as_deref()).await?;
    Ok(Json(serde_json::json!({ "deleted": deleted })))
}
