//! `GET` and `POST /admin/participants/{code}/delete`: a participant's data deleted (on a
//! participant's request), after the experimenter typed their code again.

use super::AdminPage;
use crate::app::admin::{delete_participant, participant_detail};
use crate::web::AppState;
use crate::web::auth::Admin;
use crate::web::error::ApiError;
use askama::Template;
use askama_web::WebTemplate;
use axum::extract::{Form, Path, State};
use axum::http::{HeaderMap, StatusCode};
use axum::response::{IntoResponse, Redirect, Response};
use serde::Deserialize;
use std::sync::Arc;

#[derive(Template, WebTemplate)]
#[template(path = "admin/delete.html")]
struct DeletePage {
    title: String,
    code: String,
    condition: String,
    stage: String,
    wrong: bool,
}

/// The confirmation step before a participant's data is deleted.
pub(super) async fn delete_page(State(s): State<Arc<AppState>>, _: AdminPage, Path(code): Path<String>) -> Result<Response, ApiError> {
    let d = participant_detail(&s, &code).await?;
    Ok(DeletePage { title: s.study.title.clone(), code: d.participant_id, condition: d.condition, stage: d.stage, wrong: false }.into_response())
}

#[derive(Deserialize)]
pub(super) struct DeleteForm {
    /// The participant code typed again: the confirmation.
    confirm: Option<String>,
    reason: Option<String>,
}

pub(super) async fn delete(State(s): State<Arc<AppState>>, _: Admin, headers: HeaderMap, Path(code): Path<String>, Form(f): Form<DeleteForm>) -> Result<Response, ApiError> {
    crate::web::same_origin(&headers)?;
    if f.confirm.as_deref().map(str::trim) != Some(code.as_str()) {
        let d = participant_detail(&s, &code).await?;
        let page = DeletePage { title: s.study.title.clone(), code: d.participant_id, condition: d.condition, stage: d.stage, wrong: true };
        return Ok((StatusCode::UNPROCESSABLE_ENTITY, page).into_response());
    }
    delete_participant(&s, &code, f.reason.as_deref()).await?;
    Ok(Redirect::to("/admin/participants").into_response())
}
