//! `POST /admin/participants/{code}/exclusion`: the participant page's form that excludes
//! a participant from the analysis (with a reason) or includes them again.

use super::url_escape;
use crate::api::Exclusion;
use crate::app::admin::set_exclusion;
use crate::web::AppState;
use crate::web::auth::Admin;
use crate::web::error::ApiError;
use axum::extract::{Form, Path, State};
use axum::http::HeaderMap;
use axum::response::{IntoResponse, Redirect, Response};
use serde::Deserialize;
use std::sync::Arc;

#[derive(Deserialize)]
pub(super) struct ExclusionForm {
    excluded: Option<String>,
    reason: Option<String>,
}

pub(super) async fn exclusion(State(s): State<Arc<AppState>>, _: Admin, headers: HeaderMap, Path(code): Path<String>, Form(f): Form<ExclusionForm>) -> Result<Response, ApiError> {
    crate::web::same_origin(&headers)?;
    let e = Exclusion { excluded: f.excluded.as_deref() == Some("1"), reason: f.reason };
    set_exclusion(&s, &code, &e).await?;
    Ok(Redirect::to(&format!("/admin/participants/{}", url_escape(&code))).into_response())
}

/// `POST /admin/exclusions/apply`: the dashboard's button that applies the study's exclusion
/// rules again to everyone who finished (after a version changed them).
pub(super) async fn apply_rules(State(s): State<Arc<AppState>>, _: Admin, headers: HeaderMap) -> Result<Response, ApiError> {
    crate::web::same_origin(&headers)?;
    crate::app::exclusions::reapply(&s).await?;
    Ok(Redirect::to("/admin#flow").into_response())
}
