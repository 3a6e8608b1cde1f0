//! Getting the single writer connection within the busy timeout, counted from when the
//! request asked for it: a request queued behind other writers has only what is left of
//! its budget to wait for SQLite's lock, so no state change waits much longer than the busy
//! timeout in total before answering 503 (waits do not add up behind the one writer).

use super::{Store, StoreError, StoreResult};
use sqlx::Sqlite;
use sqlx::pool::PoolConnection;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// Below this, a request does not even try the lock.
const MIN_WAIT: Duration = Duration::from_millis(50);

/// The whole budget of a state change, and the busy timeout the writer connection has now.
#[derive(Debug)]
pub(super) struct WriterBudget {
    pub(super) budget: Duration,
    pub(super) current_ms: AtomicU64,
}

impl WriterBudget {
    pub(super) fn new(budget: Duration) -> Arc<Self> {
        Arc::new(WriterBudget { budget, current_ms: AtomicU64::new(budget.as_millis() as u64) })
    }
}

impl Store {
    /// The writer connection with its busy timeout set to what is left of the budget.
    /// `Unavailable` when the budget is spent waiting for the connection.
    pub(super) async fn writer(&self) -> StoreResult<PoolConnection<Sqlite>> {
        let start = Instant::now();
        let mut conn = self.write.acquire().await?;
        let b = &self.writer_budget;
        let left = b.budget.saturating_sub(start.elapsed());
        if left < MIN_WAIT {
            return Err(StoreError::Unavailable(sqlx::Error::PoolTimedOut));
        }
        // Waits shorter than MIN_WAIT keep the whole budget: no pragma on the usual path.
        let want = if b.budget - left < MIN_WAIT { b.budget } else { left }.as_millis() as u64;
        if b.current_ms.load(Ordering::Relaxed) != want {
            sqlx::query(sqlx::AssertSqlSafe(format!("PRAGMA busy_timeout = {want}"))).execute(&mut *conn).await?;
            b.current_ms.store(want, Ordering::Relaxed);
        }
        Ok(conn)
    }
}
