//! `GET /admin/export/{file}`: one CSV streamed as it is read, the data package, an analysis
//! script, or the zip of all analysis tables with the scripts, under the dashboard's filter.
//! Errors are SPEC's JSON: scripts and tools download these.

use crate::app::admin::FilterQuery;
use crate::export::{Exporter, Sink, Table, ZIP_NAME, datapackage, zip_files};
use crate::study::selection::Selection;
use crate::web::AppState;
use crate::web::auth::Admin;
use crate::web::error::{ApiError, ApiResult};
use axum::Json;
use axum::body::Body;
use axum::extract::{Path, Query, State};
use axum::http::header;
use axum::response::{IntoResponse, Response};
use std::sync::Arc;

fn exporter<'a>(s: &'a AppState, selection: Selection, older: &'a [(String, crate::study::Study)]) -> Exporter<'a> {
    Exporter { store: &s.store, study: &s.study, bundle: &s.bundle, robots: &s.robots, selection, older }
}

/// Streams one CSV (or the zip of all analysis tables) to the client.
pub(super) async fn export(State(s): State<Arc<AppState>>, _: Admin, Path(file): Path<String>, Query(q): Query<FilterQuery>) -> ApiResult<Response> {
    // The dashboard's participants: the same query parameters choose the same selection.
    let selection = q.selection(&s.version);
    let older = crate::export::kept_studies(&s.store, &s.version).await?;
    if file == ZIP_NAME {
        let dir = std::env::temp_dir().join(format!("coteach-export-{}", crate::web::auth::new_token()));
        let exporter = exporter(&s, selection, &older);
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
        let package = exporter(&s, selection, &older).data_package().await?;
        let disposition = format!("attachment; filename=\"{}\"", datapackage::FILE_NAME);
        return Ok(([(header::CONTENT_DISPOSITION, disposition)], Json(package)).into_response());
    }
    if let Some((name, text)) = crate::analysis::scripts::ANALYSIS_SCRIPTS.iter().find(|(n, _)| *n == file) {
        let disposition = format!("attachment; filename=\"{name}\"");
        return Ok(([(header::CONTENT_TYPE, "text/plain; charset=utf-8".to_string()), (header::CONTENT_DISPOSITION, disposition)], *text).into_response());
    }
    let table = Table::parse(&file).ok_or_else(|| ApiError::not_found("no such export"))?;
    let (tx, rx) = tokio::sync::mpsc::channel::<Result<Vec<u8>, std::io::Error>>(8);
    let state = s.clone();
    tokio::spawn(async move {
        let exporter = exporter(&state, selection, &older);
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
