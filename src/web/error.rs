//! The one error type of the web layer: a status, a machine-readable code and a sentence.
//! Internal errors are logged with their cause and answered without it.

use crate::app::AppError;
use crate::store::StoreError;
use axum::Json;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};

/// Seconds a client is asked to wait before sending a refused request again.
pub const RETRY_AFTER_SECONDS: u32 = 1;

#[derive(Debug)]
pub struct ApiError {
    pub status: StatusCode,
    pub code: &'static str,
    pub message: String,
    /// Sent as `Retry-After` when the refusal is temporary.
    pub retry_after: Option<u32>,
}

pub type ApiResult<T> = Result<T, ApiError>;

impl ApiError {
    pub fn new(status: StatusCode, code: &'static str, message: impl Into<String>) -> Self {
        ApiError { status, code, message: message.into(), retry_after: None }
    }
    pub fn wrong_stage(message: impl Into<String>) -> Self {
        Self::new(StatusCode::CONFLICT, "wrong_stage", message)
    }
    pub fn wrong_turn(message: impl Into<String>) -> Self {
        Self::new(StatusCode::CONFLICT, "wrong_turn", message)
    }
    pub fn invalid(code: &'static str, message: impl Into<String>) -> Self {
        Self::new(StatusCode::UNPROCESSABLE_ENTITY, code, message)
    }
    pub fn bad_request(message: impl Into<String>) -> Self {
        Self::new(StatusCode::BAD_REQUEST, "bad_request", message)
    }
    pub fn unauthorized(message: impl Into<String>) -> Self {
        Self::new(StatusCode::UNAUTHORIZED, "unauthorized", message)
    }
    pub fn not_found(message: impl Into<String>) -> Self {
        Self::new(StatusCode::NOT_FOUND, "not_found", message)
    }
    pub fn too_many(message: impl Into<String>, retry_after: u32) -> Self {
        let mut a = Self::new(StatusCode::TOO_MANY_REQUESTS, "rate_limited", message);
        a.retry_after = Some(retry_after);
        a
    }
    pub fn internal(context: &str, err: impl std::fmt::Display) -> Self {
        tracing::error!(%err, "internal error: {context}");
        Self::new(StatusCode::INTERNAL_SERVER_ERROR, "internal", "something went wrong on the server; please try again")
    }
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        match e {
            // Busy, locked, full or read-only: a temporary refusal, not a bug.
            e @ (StoreError::Unavailable(_) | StoreError::Full(_) | StoreError::BatchLost { .. }) => {
                tracing::error!(err = %e, "database unavailable");
                let mut a = Self::new(StatusCode::SERVICE_UNAVAILABLE, "unavailable", "the study database is temporarily unavailable; please retry in a moment");
                a.retry_after = Some(RETRY_AFTER_SECONDS);
                a
            }
            e @ StoreError::Conflict(_) => {
                tracing::warn!(err = %e, "write refused by a constraint");
                Self::new(StatusCode::CONFLICT, "conflict", "this was stored already by another request")
            }
            StoreError::StaleTurn => Self::wrong_turn("this turn was played already"),
            StoreError::NotFound => Self::not_found("no such record"),
            e => Self::internal("database", e),
        }
    }
}

impl From<AppError> for ApiError {
    fn from(e: AppError) -> Self {
        match e {
            AppError::WrongStage(m) => Self::wrong_stage(m),
            AppError::WrongTurn(m) => Self::wrong_turn(m),
            AppError::TooFast(m) => Self::new(StatusCode::CONFLICT, "too_fast", m),
            AppError::WrongAttempt(m) => Self::new(StatusCode::CONFLICT, "wrong_attempt", m),
            AppError::AlreadyTakenPart(m) => Self::new(StatusCode::CONFLICT, "already_taken_part", m),
            AppError::Invalid { code, message, .. } => Self::invalid(code, message),
            AppError::NotJson(m) => Self::new(StatusCode::UNSUPPORTED_MEDIA_TYPE, "unsupported_media_type", m),
            AppError::NotFound(m) => Self::not_found(m),
            AppError::UnknownParticipant => Self::unauthorized("unknown participant token"),
            AppError::Store(e) => e.into(),
            // Logged where it was made.
            AppError::Internal => Self::new(StatusCode::INTERNAL_SERVER_ERROR, "internal", "something went wrong on the server; please try again"),
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let body = crate::api::ErrorBody { error: crate::api::ErrorDetail { code: self.code.to_string(), message: self.message } };
        let mut r = (self.status, Json(body)).into_response();
        if let Some(s) = self.retry_after {
            r.headers_mut().insert(axum::http::header::RETRY_AFTER, s.into());
        }
        r
    }
}
