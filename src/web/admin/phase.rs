//! `POST /admin/phase`: the dashboard's switch between pilot and live.

use crate::app::admin::switch_phase;
use crate::web::AppState;
use crate::web::auth::Admin;
use crate::web::error::ApiError;
use axum::extract::{Form, State};
use axum::http::HeaderMap;
use axum::response::{IntoResponse, Redirect, Response};
use serde::Deserialize;
use std::sync::Arc;

#[derive(Deserialize)]
pub(super) struct PhaseForm {
    phase: String,
}

/// Switches the study between pilot and live (the dashboard's form).
pub(super) async fn phase(State(s): State<Arc<AppState>>, _: Admin, headers: HeaderMap, Form(f): Form<PhaseForm>) -> Result<Response, ApiError> {
    crate::web::same_origin(&headers)?;
    switch_phase(&s, &f.phase).await?;
    Ok(Redirect::to("/admin").into_response())
}
