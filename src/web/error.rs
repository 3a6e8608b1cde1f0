//! The one error type of the web layer: a status, a machine-readable code and a sentence.
//! Internal errors are logged with their cause and answered without it.

use axum::Json;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde_json::json;

#[derive(Debug)]
pub struct ApiError {
    pub status: StatusCode,
    pub code: &'static str,
    pub message: String,
}

pub type ApiResult<T> = Result<T, ApiError>;

impl ApiError {
    pub fn new(status: StatusCode, code: &'static str, message: impl Into<String>) -> Self {
        ApiError { status, code, message: message.into() }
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
    pub fn too_many(message: impl Into<String>) -> Self {
        Self::new(StatusCode::TOO_MANY_REQUESTS, "rate_limited", message)
    }
    pub fn internal(context: &str, err: impl std::fmt::Display) -> Self {
        tracing::error!(%err, "internal error: {context}");
        Self::new(StatusCode::INTERNAL_SERVER_ERROR, "internal", "something went wrong on the server; please try again")
    }
}

impl From<sqlx::Error> for ApiError {
    fn from(e: sqlx::Error) -> Self {
        // A locked, full or read-only database is a temporary refusal, not a bug.
        let unavailable = match &e {
            sqlx::Error::Database(d) => {
                let m = d.message().to_ascii_lowercase();
                m.contains("locked") || m.contains("busy") || m.contains("full") || m.contains("readonly") || m.contains("read-only") || m.contains("disk i/o")
            }
            sqlx::Error::PoolTimedOut | sqlx::Error::PoolClosed | sqlx::Error::Io(_) => true,
            _ => false,
        };
        if unavailable {
            tracing::error!(err = %e, "database unavailable");
            return Self::new(StatusCode::SERVICE_UNAVAILABLE, "unavailable", "the study database is temporarily unavailable; please retry in a moment");
        }
        Self::internal("database", e)
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (self.status, Json(json!({"error": {"code": self.code, "message": self.message}}))).into_response()
    }
}
