//! `/healthz`: honest about writes. A study server that can read but not commit is not
//! healthy; the answer says which part fails. The write probe runs at most once a second,
//! so a health checker cannot load the writer, and it is a state change like the
//! participants': it waits for one of their places (`overload`) before it writes, so a server
//! whose state changes all wait (every place held) is unhealthy too, not only one whose
//! database refuses.

use super::AppState;
use crate::api::Health;
use crate::store::StoreError;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

pub fn router() -> Router<Arc<AppState>> {
    Router::new().route("/healthz", get(healthz))
}

/// The last write probe's time and verdict.
#[derive(Default)]
pub struct WriteProbe(Mutex<Option<(Instant, &'static str)>>);

const PROBE_EVERY: Duration = Duration::from_secs(1);

/// A probe that has not committed by then says `unavailable`: a health checker learns that
/// writes wait, in about this time, not after the whole busy timeout.
const PROBE_WAIT: Duration = Duration::from_millis(750);

impl WriteProbe {
    async fn verdict(&self, s: &AppState) -> &'static str {
        if let Some((at, v)) = *self.0.lock().expect("probe lock")
            && at.elapsed() < PROBE_EVERY
        {
            return v;
        }
        let probe = async {
            let _place = s.in_flight.change_place(PROBE_WAIT).await.ok_or_else(StoreError::timed_out)?;
            s.store.write_probe().await
        };
        let v = match tokio::time::timeout(PROBE_WAIT, probe).await.unwrap_or_else(|_| Err(StoreError::timed_out())) {
            Ok(true) => "ok",
            Ok(false) => "full",
            Err(StoreError::Unavailable(_)) => "unavailable",
            Err(StoreError::Full(_) | StoreError::BatchLost { full: true }) => "full",
            Err(StoreError::BatchLost { full: false }) => "unavailable",
            Err(e) => {
                tracing::error!(err = %e, "health write probe failed");
                "failing"
            }
        };
        *self.0.lock().expect("probe lock") = Some((Instant::now(), v));
        v
    }
}

async fn healthz(State(s): State<Arc<AppState>>) -> Response {
    let reads = if s.store.ping().await.is_ok() { "ok" } else { "failing" };
    let writes = s.health.verdict(&s).await;
    let healthy = reads == "ok" && writes == "ok";
    let body = Health { status: if healthy { "ok" } else { "unavailable" }.into(), study_hash: s.study.hash.clone(), reads: reads.into(), writes: writes.into() };
    let status = if healthy { StatusCode::OK } else { StatusCode::SERVICE_UNAVAILABLE };
    let mut r = (status, Json(body)).into_response();
    if !healthy {
        r.headers_mut().insert(axum::http::header::RETRY_AFTER, super::error::RETRY_AFTER_SECONDS.into());
    }
    r
}
