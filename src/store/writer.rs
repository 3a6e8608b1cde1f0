//! Group commit over the single writer connection.
//!
//! Every state change is a *job* inside the one transaction that is open at the time (a
//! *batch*): jobs take the connection one after the other, each inside its own savepoint
//! (or, for one statement, relying on SQLite's statement atomicity), and the job that
//! finds nobody queued behind it commits the batch. A job's caller is answered only after
//! the batch holding its writes has committed, so an acknowledged state change survives a
//! killed process exactly as before, and one commit (one WAL append, one fsync with
//! `COTEACH_SYNC=full`) carries as many participants' writes as arrived meanwhile.
//!
//! A batch that cannot commit (a full disk, an I/O error, a statement that made SQLite roll
//! the transaction back) is rolled back whole, and every job in it is answered
//! `StoreError::BatchLost`: nothing of it was stored, so callers keep nothing of it either.
//!
//! The connection is asked for within the busy timeout, counted from when the request
//! asked: a request queued behind other writers has only what is left of its budget to wait
//! for SQLite's lock, so no state change waits much longer than the busy timeout in total
//! before answering 503.

use super::{StoreError, StoreResult, TurnRow};
use sqlx::pool::PoolConnection;
use sqlx::sqlite::SqliteConnection;
use sqlx::{Executor, Sqlite, SqlitePool};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::{Duration, Instant};
use tokio::sync::{Mutex, OwnedMutexGuard, watch};

/// Below this, a request does not even try the lock.
const MIN_WAIT: Duration = Duration::from_millis(50);
/// A batch commits after this many jobs even with more queued, so that the first job's
/// wait for its answer stays bounded under any load.
const MAX_BATCH_JOBS: usize = 32;
/// ... and once it has been open this long.
const MAX_BATCH_AGE: Duration = Duration::from_micros(500);
/// A job waiting for its batch's outcome longer than this commits the batch itself (the
/// job that should have, queued behind it, gave up waiting for the connection).
const OUTCOME_PATIENCE: Duration = Duration::from_millis(25);

#[derive(Debug, Clone, Copy, PartialEq)]
enum Outcome {
    Open,
    Committed,
    Lost { full: bool },
}

/// A turn queued for the next flush, and where to say which batch holds it.
struct PendingTurn {
    id: u64,
    write: TurnWrite,
    stored: tokio::sync::oneshot::Sender<StoreResult<(u64, watch::Receiver<Outcome>)>>,
}

/// A turn to store: most end nothing; a game's last one also stores the game's measures
/// and moves the participant on (`super::last_turn_query`).
pub(super) enum TurnWrite {
    Next(TurnRow),
    Last(Box<LastTurn>),
}

pub(super) struct LastTurn {
    pub row: TurnRow,
    pub end: super::GameEnd,
    pub participant_id: i64,
    /// The step the participant leaves, only if still there, and the one they enter.
    pub from: (String, i64),
    pub to: (String, i64),
    pub at: String,
}

/// The most rows one statement carries (16 parameters each, far below SQLite's limit).
const MAX_ROWS_PER_INSERT: usize = 256;

struct Batch {
    id: u64,
    outcome: watch::Sender<Outcome>,
    jobs: usize,
    opened: Instant,
}

/// What the holder of the connection owns.
pub(super) struct Slot {
    conn: Option<PoolConnection<Sqlite>>,
    batch: Option<Batch>,
    /// The busy timeout the connection has now (ms).
    busy_ms: u64,
}

/// Counters of the group commit, for the benchmark and the shutdown log line.
#[derive(Debug, Default, Clone, Copy)]
pub struct WriterStats {
    pub batches_committed: u64,
    pub jobs_committed: u64,
    pub batches_lost: u64,
    /// Batches committed by a job that waited `OUTCOME_PATIENCE` for them (the job that
    /// should have committed gave up waiting): each is a delay of that much.
    pub late_commits: u64,
}

pub(super) struct GroupWriter {
    pool: SqlitePool,
    slot: Arc<Mutex<Slot>>,
    /// Jobs queued for the connection: while there are any, a finishing job leaves the
    /// batch open for them.
    queued: AtomicUsize,
    budget: Duration,
    next_batch: AtomicU64,
    /// Turns waiting to be stored: whoever holds the connection next stores all of them in
    /// one statement (one round trip to SQLite for many participants' turns).
    pending: std::sync::Mutex<Vec<PendingTurn>>,
    next_pending: AtomicU64,
    batches_committed: AtomicU64,
    jobs_committed: AtomicU64,
    batches_lost: AtomicU64,
    late_commits: AtomicU64,
}

impl std::fmt::Debug for GroupWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GroupWriter").field("budget", &self.budget).finish_non_exhaustive()
    }
}

async fn run(conn: &mut SqliteConnection, sql: &'static str) -> StoreResult<()> {
    conn.execute(sql).await.map(|_| ()).map_err(StoreError::from)
}

impl GroupWriter {
    pub(super) fn new(pool: SqlitePool, budget: Duration) -> Arc<Self> {
        Arc::new(GroupWriter {
            pool,
            slot: Arc::new(Mutex::new(Slot { conn: None, batch: None, busy_ms: budget.as_millis() as u64 })),
            queued: AtomicUsize::new(0),
            budget,
            next_batch: AtomicU64::new(1),
            pending: std::sync::Mutex::new(Vec::new()),
            next_pending: AtomicU64::new(1),
            batches_committed: AtomicU64::new(0),
            jobs_committed: AtomicU64::new(0),
            batches_lost: AtomicU64::new(0),
            late_commits: AtomicU64::new(0),
        })
    }

    pub(super) fn budget(&self) -> Duration {
        self.budget
    }

    pub(super) fn pool(&self) -> &SqlitePool {
        &self.pool
    }

    pub(super) fn stats(&self) -> WriterStats {
        WriterStats {
            batches_committed: self.batches_committed.load(Ordering::Relaxed),
            jobs_committed: self.jobs_committed.load(Ordering::Relaxed),
            batches_lost: self.batches_lost.load(Ordering::Relaxed),
            late_commits: self.late_commits.load(Ordering::Relaxed),
        }
    }

    /// The connection, within the budget, with its busy timeout set to what is left of it.
    async fn connection(self: &Arc<Self>, start: Instant) -> StoreResult<OwnedMutexGuard<Slot>> {
        self.queued.fetch_add(1, Ordering::SeqCst);
        let got = tokio::time::timeout(self.budget.saturating_sub(start.elapsed()), self.slot.clone().lock_owned()).await;
        self.queued.fetch_sub(1, Ordering::SeqCst);
        let mut slot = got.map_err(|_| StoreError::Unavailable(sqlx::Error::PoolTimedOut))?;
        let outcome = self.prepare(&mut slot, start).await;
        if let Err(e) = outcome {
            // Whoever holds the connection decides about the open batch before leaving.
            self.finish(&mut slot).await;
            self.release(slot);
            return Err(e);
        }
        Ok(slot)
    }

    async fn prepare(&self, slot: &mut Slot, start: Instant) -> StoreResult<()> {
        let left = self.budget.saturating_sub(start.elapsed());
        if left < MIN_WAIT {
            return Err(StoreError::Unavailable(sqlx::Error::PoolTimedOut));
        }
        if slot.conn.is_none() {
            let conn = tokio::time::timeout(left, self.pool.acquire()).await.map_err(|_| StoreError::Unavailable(sqlx::Error::PoolTimedOut))??;
            slot.conn = Some(conn);
            slot.busy_ms = self.budget.as_millis() as u64;
        }
        // Waits shorter than MIN_WAIT keep the whole budget: no pragma on the usual path.
        let want = if self.budget - left < MIN_WAIT { self.budget } else { left }.as_millis() as u64;
        if slot.busy_ms != want {
            let conn = slot.conn.as_mut().expect("connected above");
            sqlx::query(sqlx::AssertSqlSafe(format!("PRAGMA busy_timeout = {want}"))).execute(&mut **conn).await?;
            slot.busy_ms = want;
        }
        Ok(())
    }

    /// A job in the open batch (opening one when none is), inside a savepoint when
    /// `savepoint`: a savepoint job can be abandoned (dropped) without touching the others.
    /// `start`: when the request began waiting (its budget counts from then).
    pub(super) async fn job(self: &Arc<Self>, savepoint: bool, start: Instant) -> StoreResult<Job> {
        let writer = self.clone();
        let (slot, batch, outcome) = detached(async move {
            let mut slot = writer.connection(start).await?;
            if slot.batch.is_none() {
                // IMMEDIATE: a lock held by another process shows here, within the busy
                // timeout, and never half-way through a batch.
                if let Err(e) = writer.open_batch(&mut slot).await {
                    writer.release(slot);
                    return Err(e);
                }
            }
            if savepoint {
                if let Err(e) = run(slot.conn.as_mut().expect("connected"), "SAVEPOINT job").await {
                    writer.lose_batch(&mut slot).await;
                    writer.release(slot);
                    return Err(e);
                }
            }
            let batch = slot.batch.as_mut().expect("opened above");
            batch.jobs += 1;
            let (id, outcome) = (batch.id, batch.outcome.subscribe());
            Ok((slot, id, outcome))
        })
        .await?;
        Ok(Job { slot: Some(slot), writer: self.clone(), savepoint, batch, outcome })
    }

    /// The connection outside any transaction (for `VACUUM INTO`), after committing the
    /// open batch.
    pub(super) async fn alone(self: &Arc<Self>) -> StoreResult<Alone> {
        let mut slot = self.connection(Instant::now()).await?;
        self.flush(&mut slot).await;
        if slot.batch.is_some() {
            self.commit_batch(&mut slot).await;
        }
        Ok(Alone { slot: Some(slot), writer: self.clone() })
    }

    /// IMMEDIATE: a lock held by another process shows here, within the busy timeout, and
    /// never half-way through a batch.
    async fn open_batch(&self, slot: &mut Slot) -> StoreResult<()> {
        if let Err(e) = run(slot.conn.as_mut().expect("connected"), "BEGIN IMMEDIATE").await {
            drop_broken(slot, &e);
            return Err(e);
        }
        let id = self.next_batch.fetch_add(1, Ordering::Relaxed);
        slot.batch = Some(Batch { id, outcome: watch::channel(Outcome::Open).0, jobs: 0, opened: Instant::now() });
        Ok(())
    }

    /// Stores a turn in the open batch, with the turns of others queued meanwhile, and
    /// waits until that batch has committed. `StoreError::StaleTurn`: the turn was not its
    /// game's next. `since`: when the request began waiting.
    pub(super) async fn turn(self: &Arc<Self>, write: TurnWrite, since: Instant) -> StoreResult<()> {
        let (stored, told) = tokio::sync::oneshot::channel();
        let id = self.next_pending.fetch_add(1, Ordering::Relaxed);
        self.pending.lock().expect("pending lock").push(PendingTurn { id, write, stored });
        // Nobody holds the connection: this request stores what is queued. Otherwise the
        // holder does on its way out (`release`).
        if let Ok(slot) = self.slot.clone().try_lock_owned() {
            let writer = self.clone();
            detached(async move {
                let mut slot = slot;
                writer.finish(&mut slot).await;
                writer.release(slot);
            })
            .await;
        }
        let left = self.budget.saturating_sub(since.elapsed());
        let (batch, outcome) = match tokio::time::timeout(left, told).await {
            Ok(Ok(r)) => r?,
            Ok(Err(_)) => return Err(StoreError::BatchLost { full: false }),
            Err(_) => {
                // Not stored in time: taken back if it is still queued (else it is being
                // stored now, and is answered 503 all the same: never acknowledged).
                self.pending.lock().expect("pending lock").retain(|p| p.id != id);
                return Err(StoreError::timed_out());
            }
        };
        wait_outcome(self, batch, outcome).await
    }

    /// Stores every queued turn in the open batch (opening one), in as few statements as
    /// possible; each queued request hears which batch holds its turn, or why not.
    async fn flush(&self, slot: &mut Slot) {
        let queued = std::mem::take(&mut *self.pending.lock().expect("pending lock"));
        if queued.is_empty() {
            return;
        }
        if slot.batch.is_none() {
            let opened = match self.prepare(slot, Instant::now()).await {
                Ok(()) => self.open_batch(slot).await,
                Err(e) => Err(e),
            };
            if let Err(e) = opened {
                let full = matches!(e, StoreError::Full(_));
                for p in queued {
                    let _ = p.stored.send(Err(if e.is_temporary() { StoreError::timed_out() } else { StoreError::BatchLost { full } }));
                }
                return;
            }
        }
        // Units of one statement each: the ordinary turns in chunks, each last turn alone.
        let (lasts, nexts): (Vec<PendingTurn>, Vec<PendingTurn>) = queued.into_iter().partition(|p| matches!(p.write, TurnWrite::Last(_)));
        let mut units: std::collections::VecDeque<Vec<PendingTurn>> = std::collections::VecDeque::new();
        let mut nexts = nexts;
        while !nexts.is_empty() {
            units.push_back(nexts.drain(..nexts.len().min(MAX_ROWS_PER_INSERT)).collect());
        }
        units.extend(lasts.into_iter().map(|p| vec![p]));
        while let Some(unit) = units.pop_front() {
            let conn = slot.conn.as_mut().expect("a batch has its connection");
            let (mut query, expected) = match &unit[0].write {
                TurnWrite::Last(last) => (super::last_turn_query(last), 4),
                TurnWrite::Next(_) => {
                    let rows: Vec<&TurnRow> = unit.iter().filter_map(|p| if let TurnWrite::Next(r) = &p.write { Some(r) } else { None }).collect();
                    (super::insert_turns_query(&rows), rows.len() as u64)
                }
            };
            let result = query.build().execute(&mut **conn).await.map_err(|e| StoreError::from(e).of_turn());
            let fatal = match result {
                Ok(done) if done.rows_affected() == expected => {
                    self.joined(slot, unit);
                    continue;
                }
                // A last turn whose participant was not at the game's step: cannot happen
                // while the game is live in memory; its statements cannot be undone alone.
                Ok(done) => {
                    tracing::error!(rows = done.rows_affected(), expected, "a turn's statements changed other rows than they should");
                    None
                }
                Err(StoreError::StaleTurn | StoreError::Conflict(_)) if unit.len() > 1 => {
                    // One of them was refused and the statement undone alone: one by one,
                    // so that only that one hears it.
                    for p in unit.into_iter().rev() {
                        units.push_front(vec![p]);
                    }
                    continue;
                }
                Err(e @ (StoreError::StaleTurn | StoreError::Conflict(_))) => {
                    if let Some(p) = unit.into_iter().next() {
                        let _ = p.stored.send(Err(e));
                    }
                    continue;
                }
                Err(e) => Some(e),
            };
            // A full disk or worse: the transaction may be gone, so all of it is.
            let full = matches!(fatal, Some(StoreError::Full(_)));
            self.lose_batch(slot).await;
            for p in unit.into_iter().chain(units.into_iter().flatten()) {
                let _ = p.stored.send(Err(StoreError::BatchLost { full }));
            }
            return;
        }
    }

    /// Turns stored in the open batch: each request learns the batch to wait for.
    fn joined(&self, slot: &mut Slot, stored: Vec<PendingTurn>) {
        let b = slot.batch.as_mut().expect("stored in the open batch");
        b.jobs += stored.len();
        for p in stored {
            let _ = p.stored.send(Ok((b.id, b.outcome.subscribe())));
        }
    }

    /// Lets the connection go; turns queued meanwhile are stored by a task of their own
    /// when nobody else holds it.
    fn release(self: &Arc<Self>, slot: OwnedMutexGuard<Slot>) {
        drop(slot);
        if self.pending.lock().expect("pending lock").is_empty() {
            return;
        }
        if let Ok(slot) = self.slot.clone().try_lock_owned() {
            let writer = self.clone();
            tokio::spawn(async move {
                let mut slot = slot;
                writer.finish(&mut slot).await;
                writer.release(slot);
            });
        }
    }

    /// Called by every holder of the connection before it lets go: stores the queued turns,
    /// then commits the open batch unless more jobs are queued to join it (and it is still
    /// young and small).
    async fn finish(&self, slot: &mut Slot) {
        self.flush(slot).await;
        let Some(b) = &slot.batch else { return };
        if self.queued.load(Ordering::SeqCst) > 0 && b.jobs < MAX_BATCH_JOBS && b.opened.elapsed() < MAX_BATCH_AGE {
            return;
        }
        self.commit_batch(slot).await;
    }

    async fn commit_batch(&self, slot: &mut Slot) {
        let Some(b) = slot.batch.take() else { return };
        let conn = slot.conn.as_mut().expect("a batch has its connection");
        match run(conn, "COMMIT").await {
            Ok(()) => {
                self.batches_committed.fetch_add(1, Ordering::Relaxed);
                self.jobs_committed.fetch_add(b.jobs as u64, Ordering::Relaxed);
                b.outcome.send_replace(Outcome::Committed);
            }
            Err(e) => {
                tracing::error!(err = %e, jobs = b.jobs, "a batch of writes failed to commit; all of it is rolled back");
                let full = matches!(e, StoreError::Full(_));
                let _ = run(conn, "ROLLBACK").await;
                drop_broken(slot, &e);
                self.batches_lost.fetch_add(1, Ordering::Relaxed);
                b.outcome.send_replace(Outcome::Lost { full });
            }
        }
    }

    /// Rolls the open batch back: every job in it is answered `BatchLost`.
    async fn lose_batch(&self, slot: &mut Slot) {
        let Some(b) = slot.batch.take() else { return };
        tracing::error!(jobs = b.jobs, "a write failed in a way that undoes its transaction; the whole batch is rolled back");
        if let Some(conn) = slot.conn.as_mut() {
            // SQLite may have rolled back already (a full disk does); that is the same end.
            let _ = run(conn, "ROLLBACK").await;
        }
        self.batches_lost.fetch_add(1, Ordering::Relaxed);
        b.outcome.send_replace(Outcome::Lost { full: false });
    }

    /// Commits what is open and lets the connection go back to its pool (before closing).
    pub(super) async fn close(&self) {
        let mut slot = self.slot.clone().lock_owned().await;
        self.flush(&mut slot).await;
        self.commit_batch(&mut slot).await;
        slot.conn = None;
    }
}

/// An I/O error or a lost connection: the next job starts on a new connection.
fn drop_broken(slot: &mut Slot, e: &StoreError) {
    if matches!(e, StoreError::Unavailable(sqlx::Error::Io(_) | sqlx::Error::WorkerCrashed)) {
        slot.conn = None;
    }
}

/// One job of the open batch, holding the connection until it commits or is dropped.
/// Dropping it uncommitted undoes its writes (its savepoint) and leaves the batch to the
/// others.
pub struct Job {
    slot: Option<OwnedMutexGuard<Slot>>,
    writer: Arc<GroupWriter>,
    savepoint: bool,
    batch: u64,
    outcome: watch::Receiver<Outcome>,
}

impl std::ops::Deref for Job {
    type Target = SqliteConnection;
    fn deref(&self) -> &SqliteConnection {
        self.slot.as_ref().and_then(|s| s.conn.as_deref()).expect("a job holds the connection")
    }
}

impl std::ops::DerefMut for Job {
    fn deref_mut(&mut self) -> &mut SqliteConnection {
        self.slot.as_mut().and_then(|s| s.conn.as_deref_mut()).expect("a job holds the connection")
    }
}

impl Job {
    /// Ends the job, lets the next one in, and waits until the batch holding its writes
    /// has committed.
    pub async fn commit(mut self) -> StoreResult<()> {
        // A savepoint job's savepoint is not released: the batch's COMMIT ends every open
        // savepoint, and a later job's `ROLLBACK TO job` goes back to its own (the latest of
        // that name), so releasing would only cost a round trip to SQLite per job.
        let mut slot = self.slot.take().expect("a job holds the connection");
        let writer = self.writer.clone();
        detached(async move {
            writer.finish(&mut slot).await;
            writer.release(slot);
        })
        .await;
        wait_outcome(&self.writer, self.batch, self.outcome.clone()).await
    }

    /// The outcome of a one-statement job (no savepoint): a constraint's refusal left the
    /// batch as it was (SQLite undid that statement alone); any other failure may have
    /// undone the transaction, so the batch is rolled back whole.
    pub async fn settle<T>(mut self, result: StoreResult<T>) -> StoreResult<T> {
        match result {
            Ok(v) => self.commit().await.map(|()| v),
            Err(e) => {
                let mut slot = self.slot.take().expect("a job holds the connection");
                let writer = self.writer.clone();
                let harmless = matches!(e, StoreError::Conflict(_) | StoreError::StaleTurn | StoreError::NotFound);
                detached(async move {
                    if !harmless {
                        writer.lose_batch(&mut slot).await;
                    }
                    writer.finish(&mut slot).await;
                    writer.release(slot);
                })
                .await;
                Err(e)
            }
        }
    }

}

/// Waits until batch `batch` has committed (or was lost).
async fn wait_outcome(writer: &Arc<GroupWriter>, batch: u64, mut outcome: watch::Receiver<Outcome>) -> StoreResult<()> {
    loop {
        // The Ref the watch lends is not Send: copy the outcome out before any await.
        let seen = match tokio::time::timeout(OUTCOME_PATIENCE, outcome.wait_for(|o| *o != Outcome::Open)).await {
            Ok(Ok(o)) => Some(*o),
            Ok(Err(_)) => Some(Outcome::Lost { full: false }),
            Err(_) => None,
        };
        match seen {
            Some(Outcome::Committed) => return Ok(()),
            Some(Outcome::Lost { full }) => return Err(StoreError::BatchLost { full }),
            Some(Outcome::Open) => unreachable!("waited for a decided outcome"),
            None => {
                // Nobody committed the batch: the job queued behind gave up. Commit it.
                let writer = writer.clone();
                detached(async move {
                    let mut slot = writer.slot.clone().lock_owned().await;
                    if slot.batch.as_ref().is_some_and(|b| b.id == batch) {
                        tracing::debug!(batch, "a batch left open was committed by a job waiting for it");
                        writer.late_commits.fetch_add(1, Ordering::Relaxed);
                        writer.commit_batch(&mut slot).await;
                    }
                    writer.release(slot);
                })
                .await;
            }
        }
    }
}

/// Runs a change of the connection's transaction state on a task of its own: a request
/// dropped half-way (its client went away) must not leave SQLite in a transaction the
/// writer does not know of, nor a batch that nobody commits.
async fn detached<T: Send + 'static>(work: impl Future<Output = T> + Send + 'static) -> T {
    match tokio::spawn(work).await {
        Ok(v) => v,
        Err(e) if e.is_panic() => std::panic::resume_unwind(e.into_panic()),
        // Cancelled: the runtime is shutting down and drops this request too.
        Err(_) => std::future::pending().await,
    }
}

impl Drop for Job {
    fn drop(&mut self) {
        let Some(mut slot) = self.slot.take() else { return };
        let writer = self.writer.clone();
        let savepoint = self.savepoint;
        // Undoing the savepoint is a statement, so it runs on a task; the connection stays
        // held until it has.
        let undo = async move {
            if savepoint {
                let conn = slot.conn.as_mut().expect("connected");
                if run(conn, "ROLLBACK TO job").await.is_err() {
                    // No savepoint left: SQLite rolled the transaction back itself.
                    writer.lose_batch(&mut slot).await;
                }
            }
            writer.finish(&mut slot).await;
            writer.release(slot);
        };
        match tokio::runtime::Handle::try_current() {
            Ok(h) => {
                h.spawn(undo);
            }
            Err(_) => tracing::error!("a write job was dropped outside the runtime; its batch stays open"),
        }
    }
}

/// The connection outside any transaction.
pub struct Alone {
    slot: Option<OwnedMutexGuard<Slot>>,
    writer: Arc<GroupWriter>,
}

impl std::ops::Deref for Alone {
    type Target = SqliteConnection;
    fn deref(&self) -> &SqliteConnection {
        self.slot.as_ref().and_then(|s| s.conn.as_deref()).expect("connected")
    }
}

impl std::ops::DerefMut for Alone {
    fn deref_mut(&mut self) -> &mut SqliteConnection {
        self.slot.as_mut().and_then(|s| s.conn.as_deref_mut()).expect("connected")
    }
}

impl Drop for Alone {
    fn drop(&mut self) {
        if let Some(slot) = self.slot.take() {
            self.writer.release(slot);
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::store::{Store, StoreOptions};

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn concurrent_writes_share_commits_and_each_acknowledged_write_is_stored() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(&dir.path().join("t.db")).await.unwrap();
        let before = store.writer_stats();
        let tasks: Vec<_> = (0..200)
            .map(|i| {
                let s = store.clone();
                tokio::spawn(async move { s.set_setting(&format!("k{i}"), "v").await })
            })
            .collect();
        for t in tasks {
            t.await.unwrap().unwrap();
        }
        let after = store.writer_stats();
        let (jobs, batches) = (after.jobs_committed - before.jobs_committed, after.batches_committed - before.batches_committed);
        assert_eq!(jobs, 200);
        assert!(batches < jobs, "200 writes queued together share commits ({batches} batches)");
        for i in 0..200 {
            assert_eq!(store.setting(&format!("k{i}")).await.unwrap().as_deref(), Some("v"));
        }
        store.close().await;
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_batch_that_cannot_commit_is_refused_to_every_job_in_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.db");
        Store::open(&path).await.unwrap().close().await;
        let pages = std::fs::metadata(&path).unwrap().len() / 4096;
        // Room for a few of the rows below (about a page each), not for all of them.
        let store = Store::open_with(&path, &StoreOptions { max_pages: Some(pages + 6), ..StoreOptions::default() }).await.unwrap();
        let value = "x".repeat(3000);
        let tasks: Vec<_> = (0..60)
            .map(|i| {
                let (s, v) = (store.clone(), value.clone());
                tokio::spawn(async move { (i, s.set_setting(&format!("k{i}"), &v).await) })
            })
            .collect();
        let mut ok = 0;
        let mut refused = 0;
        for t in tasks {
            let (i, r) = t.await.unwrap();
            let stored = store.setting(&format!("k{i}")).await.unwrap();
            match r {
                Ok(()) => {
                    ok += 1;
                    assert_eq!(stored.as_deref(), Some(value.as_str()), "acknowledged write {i} is stored");
                }
                Err(e) => {
                    refused += 1;
                    assert!(e.is_temporary(), "{e}");
                    assert_eq!(stored, None, "refused write {i} left nothing behind");
                }
            }
        }
        assert!(ok > 0 && refused > 0, "{ok} stored, {refused} refused");
        assert!(store.writer_stats().batches_lost > 0);
        store.close().await;
    }

    #[test]
    fn a_second_exclusive_opener_of_the_same_file_is_refused() {
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
        rt.block_on(async {
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("t.db");
            let exclusive = StoreOptions { exclusive: true, ..StoreOptions::default() };
            let first = Store::open_with(&path, &exclusive).await.unwrap();
            let second = Store::open_with(&path, &exclusive).await.unwrap_err();
            assert!(second.to_string().contains("another coteach process is serving"), "{second}");
            // Readers (exports) are not exclusive.
            Store::open(&path).await.unwrap().close().await;
            first.close().await;
            drop(first);
            Store::open_with(&path, &exclusive).await.unwrap().close().await;
        });
    }
}
