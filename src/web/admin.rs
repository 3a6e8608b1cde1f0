//! The experimenter's JSON side and the streamed CSV exports. The HTML dashboard is in
//! `admin_pages`; both call the use cases of `app::admin`.

use super::AppState;
use super::auth::Admin;
use super::error::{ApiError, ApiResult};
use crate::analysis::results::{Results, SimulatedFilter};
use crate::api::{Exclusion, LiveMonitor, ParticipantDetail, ParticipantList, Summary};
use crate::app::admin::{FilterQuery, participant_detail, participant_list, set_exclusion, study_results, summary};
use crate::app::monitor::live_monitor;
use crate::export::{Exporter, Sink, Table, ZIP_NAME, datapackage, zip_files};
use axum::body::{Body, Bytes};
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use std::sync::Arc;

pub fn router() -> Router<Arc<AppState>> {
    Router::new()
        .route("/api/v1/admin/summary", get(summary_api))
        .route("/api/v1/admin/results", get(results_api))
        .route("/api/v1/admin/live", get(live_api))
        .route("/api/v1/admin/participants", get(participants_api))
        .route("/api/v1/admin/participants/{code}", get(participant_api))
        .route("/api/v1/admin/participants/{code}/exclusion", post(exclusion_api))
        .route("/admin/export/{file}", get(export))
}

async fn summary_api(State(s): State<Arc<AppState>>, _: Admin, Query(q): Query<FilterQuery>) -> ApiResult<Json<Summary>> {
    Ok(Json(summary(&s, &q).await?))
}

async fn results_api(State(s): State<Arc<AppState>>, _: Admin, Query(q): Query<FilterQuery>) -> ApiResult<Json<Results>> {
    Ok(Json(study_results(&s, &q).await?))
}

async fn participants_api(State(s): State<Arc<AppState>>, _: Admin, Query(q): Query<FilterQuery>) -> ApiResult<Json<ParticipantList>> {
    Ok(Json(participant_list(&s, &q).await?))
}

async fn live_api(State(s): State<Arc<AppState>>, _: Admin) -> ApiResult<Json<LiveMonitor>> {
    Ok(Json(live_monitor(&s).await?))
}

async fn participant_api(State(s): State<Arc<AppState>>, _: Admin, Path(code): Path<String>) -> ApiResult<Json<ParticipantDetail>> {
    Ok(Json(participant_detail(&s, &code).await?))
}

async fn exclusion_api(State(s): State<Arc<AppState>>, _: Admin, Path(code): Path<String>, headers: HeaderMap, body: Bytes) -> ApiResult<StatusCode> {
    let e: Exclusion = super::json_body(&headers, &body)?;
    set_exclusion(&s, &code, &e).await?;
    Ok(StatusCode::NO_CONTENT)
}

fn exporter(s: &AppState, simulated: SimulatedFilter, version: Option<String>) -> Exporter<'_> {
    Exporter { store: &s.store, study: &s.study, bundle: &s.bundle, robots: &s.robots, simulated, version }
}

/// Streams one CSV (or the zip of all analysis tables) to the client.
async fn export(State(s): State<Arc<AppState>>, _: Admin, Path(file): Path<String>, Query(q): Query<FilterQuery>) -> ApiResult<Response> {
    let filter = q.simulated();
    let version = q.version(&s.version);
    if file == ZIP_NAME {
        let dir = std::env::temp_dir().join(format!("coteach-export-{}", super::auth::new_token()));
        let exporter = exporter(&s, filter, version.clone());
        let files = exporter.write_dir(&dir, false).await.map_err(|e| ApiError::internal("export", e))?;
        let zip_path = dir.join(ZIP_NAME);
        zip_files(&files.analysis, &zip_path).map_err(|e| ApiError::internal("zip", e))?;
        let f = tokio::fs::File::open(&zip_path).await.map_err(|e| ApiError::internal("zip", e))?;
        // The open file stays readable after its directory entry is gone.
        let _ = std::fs::remove_dir_all(&dir);
        let body = Body::from_stream(tokio_util_io(f));
        return Ok(([(header::CONTENT_TYPE, "application/zip".to_string()), (header::CONTENT_DISPOSITION, format!("attachment; filename=\"{ZIP_NAME}\""))], body).into_response());
    }
    if file == datapackage::FILE_NAME {
        let exporter = exporter(&s, filter, version.clone());
        let disposition = format!("attachment; filename=\"{}\"", datapackage::FILE_NAME);
        return Ok(([(header::CONTENT_DISPOSITION, disposition)], Json(exporter.data_package())).into_response());
    }
    if let Some((name, text)) = crate::analysis::scripts::ANALYSIS_SCRIPTS.iter().find(|(n, _)| *n == file) {
        let disposition = format!("attachment; filename=\"{name}\"");
        return Ok(([(header::CONTENT_TYPE, "text/plain; charset=utf-8".to_string()), (header::CONTENT_DISPOSITION, disposition)], *text).into_response());
    }
    let table = Table::parse(&file).ok_or_else(|| ApiError::not_found("no such export"))?;
    let (tx, rx) = tokio::sync::mpsc::channel::<Result<Vec<u8>, std::io::Error>>(8);
    let state = s.clone();
    tokio::spawn(async move {
        let exporter = exporter(&state, filter, version);
        let mut sink = Sink::Channel(tx.clone());
        if let Err(e) = exporter.write(table, &mut sink).await {
            tracing::error!(error = %e, "export stopped");
            let _ = tx.send(Err(std::io::Error::other("export failed"))).await;
        }
    });
    let body = Body::from_stream(tokio_stream::wrappers::ReceiverStream::new(rx));
    Ok(([(header::CONTENT_TYPE, "text/csv; charset=utf-8".to_string()), (header::CONTENT_DISPOSITION, format!("attachment; filename=\"{}\"", table.file_name()))], body)
        .into_response())
}

/// A file as a stream of byte chunks.
fn tokio_util_io(f: tokio::fs::File) -> impl futures::Stream<Item = Result<Vec<u8>, std::io::Error>> {
    use tokio::io::AsyncReadExt;
    futures::stream::unfold(f, |mut f| async move {
        let mut buf = vec![0u8; 64 * 1024];
        match f.read(&mut buf).await {
            Ok(0) => None,
            Ok(n) => {
                buf.truncate(n);
                Some((Ok(buf), f))
            }
            Err(e) => Some((Err(e), f)),
        }
    })
}
