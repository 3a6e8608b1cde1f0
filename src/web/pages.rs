//! The participant's pages (HTML, server-rendered with askama) and the static files.

use super::AppState;
use axum::Router;
use std::sync::Arc;

pub fn router() -> Router<Arc<AppState>> {
    Router::new().nest_service("/static", tower_http::services::ServeDir::new(static_dir()))
}

/// `static/` beside the crate; `COTEACH_STATIC` overrides it for an installed binary.
pub fn static_dir() -> std::path::PathBuf {
    std::env::var_os("COTEACH_STATIC").map(Into::into).unwrap_or_else(|| std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("static"))
}
