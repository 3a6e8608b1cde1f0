//! A bounded in-flight count: at most `max` reads and `max` state changes are handled at
//! once; a request that cannot start within `wait` is answered 503 `unavailable` with
//! `Retry-After` instead of joining a queue that only grows. A request takes its place only
//! once its body has arrived (`envelope`). `/healthz` is never held back, so health answers;
//! its write probe takes a state change's place like any other state change, so that a
//! server whose state changes all wait says so.

use super::AppState;
use super::error::ApiError;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use std::time::Duration;
use tokio::sync::Semaphore;

/// Reads, and state changes, handled at once by default (each; 48 in all). More in flight
/// adds no throughput on a core (the handlers are short and the writes share one
/// connection), only a longer run queue: every request that waits once (a write for its
/// commit) waits again behind all the others, so the slowest requests' time grows with the
/// number in flight rather than with the work. Beyond this, requests wait their turn in
/// arrival order. docs/benchmarks.md has the figures and their command.
pub const DEFAULT_MAX_IN_FLIGHT: usize = 24;

pub struct InFlight {
    /// Reads (GET, HEAD) and state changes have places of their own: state changes waiting
    /// for another process's lock (up to the busy timeout each) never take the places reads
    /// need, so pages and games still load meanwhile.
    reads: Semaphore,
    changes: Semaphore,
    /// Places of each kind.
    pub max: usize,
    pub wait: Duration,
}

impl InFlight {
    pub fn new(max: usize, wait: Duration) -> Self {
        InFlight { reads: Semaphore::new(max.max(1)), changes: Semaphore::new(max.max(1)), max: max.max(1), wait }
    }
}

impl InFlight {
    /// A state change's place, when one frees up within `wait` (in arrival order with the
    /// requests waiting for one).
    pub async fn change_place(&self, wait: Duration) -> Option<tokio::sync::SemaphorePermit<'_>> {
        match self.changes.try_acquire() {
            Ok(p) => Some(p),
            Err(_) => tokio::time::timeout(wait, self.changes.acquire()).await.ok()?.ok(),
        }
    }
}

impl Default for InFlight {
    fn default() -> Self {
        InFlight::new(DEFAULT_MAX_IN_FLIGHT, Duration::from_millis(1000))
    }
}

/// Runs the request once it has a place, in arrival order, or answers 503 when none frees up
/// within the wait.
pub async fn in_turn(s: &AppState, req: axum::extract::Request, next: axum::middleware::Next) -> Response {
    if req.uri().path() == "/healthz" {
        return next.run(req).await;
    }
    let places = if matches!(*req.method(), axum::http::Method::GET | axum::http::Method::HEAD) { &s.in_flight.reads } else { &s.in_flight.changes };
    let permit = match places.try_acquire() {
        Ok(p) => p,
        Err(_) => match tokio::time::timeout(s.in_flight.wait, places.acquire()).await {
            Ok(Ok(p)) => p,
            _ => {
                tracing::warn!(max = s.in_flight.max, "overloaded: request refused");
                let mut e = ApiError::new(StatusCode::SERVICE_UNAVAILABLE, "unavailable", "the server is busy; please retry in a moment");
                e.retry_after = Some(super::error::RETRY_AFTER_SECONDS);
                return e.into_response();
            }
        },
    };
    let r = next.run(req).await;
    drop(permit);
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_place_is_had_only_when_one_frees_up_in_time() {
        let places = InFlight::new(1, Duration::from_millis(10));
        let held = places.change_place(Duration::ZERO).await.expect("a free place");
        let t = std::time::Instant::now();
        assert!(places.change_place(Duration::from_millis(100)).await.is_none(), "every place held");
        assert!(t.elapsed() >= Duration::from_millis(100));
        drop(held);
        assert!(places.change_place(Duration::ZERO).await.is_some());
        // Reads have places of their own.
        let _read = places.reads.try_acquire().unwrap();
        assert!(places.change_place(Duration::ZERO).await.is_some());
    }
}
