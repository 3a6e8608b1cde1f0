//! Enrolment and the participant's own view.

use super::AppState;
use super::auth::{PARTICIPANT_COOKIE, Participant, bearer, cookie, hash_token, set_cookie};
use super::error::{ApiError, ApiResult};
use super::limits::ClientIp;
use crate::api::{Enrolled, Enrolment, Me};
use crate::app::body::RequestBody;
use crate::app::enrolment::{Proof, enrol, me_of, rounds};
use axum::extract::State;
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use std::sync::Arc;

pub fn router() -> Router<Arc<AppState>> {
    Router::new().route("/api/v1/participants", post(create)).route("/api/v1/me", get(me))
}

/// The hash of the participant token a request holds (bearer, else the session cookie).
pub fn held_token_hash(headers: &HeaderMap) -> Option<String> {
    bearer(headers).or_else(|| cookie(headers, PARTICIPANT_COOKIE)).filter(|t| !t.is_empty() && t.len() <= 128).map(|t| hash_token(&t))
}

async fn create(State(state): State<Arc<AppState>>, ClientIp(ip): ClientIp, headers: HeaderMap, body: RequestBody) -> ApiResult<Response> {
    let e: Enrolment = body.json()?;
    let token_hash = held_token_hash(&headers);
    let proof = Proof { session_id: e.session_id.as_deref(), token_hash: token_hash.as_deref() };
    // A platform id returning with its proof resumes a participant: not a new enrolment, not limited.
    if let Some(ip) = ip
        && !crate::app::sessions::is_returning(&state, e.prolific_pid.as_deref(), proof).await
        && let Err(wait) = state.limits.participant_creation.allow(ip)
    {
        return Err(ApiError::too_many("too many new participants from this address; wait a minute", wait));
    }
    let done = enrol(&state, &e, token_hash.as_deref()).await?;
    let p = &done.participant;
    let body = Enrolled { participant_id: p.code.clone(), token: done.token.clone(), condition: p.condition.clone(), rounds: rounds(p) };
    let status = if done.created { StatusCode::CREATED } else { StatusCode::OK };
    let cookie = set_cookie(PARTICIPANT_COOKIE, &done.token, state.secure_cookies, 30);
    Ok((status, [(header::SET_COOKIE, cookie)], Json(body)).into_response())
}

async fn me(State(state): State<Arc<AppState>>, Participant(p): Participant) -> Json<Me> {
    Json(me_of(&state, &p))
}
