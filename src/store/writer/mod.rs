//! Group commit over the single writer connection, with SQLite called in-line.
//!
//! Every state change is a *job* inside the one transaction that is open at the time (a
//! *batch*): jobs take the connection one after the other, each inside its own savepoint
//! (or, for one statement, relying on SQLite's statement atomicity). A job's caller is
//! answered only after the batch holding its writes has committed, so an acknowledged state
//! change survives a killed process exactly as before, and one commit (one WAL append, one
//! fsync with `COTEACH_SYNC=full`) carries as many participants' writes as arrived meanwhile.
//!
//! The connection is rusqlite's, used on the thread of the request that holds it: a
//! statement costs what SQLite takes, with no round trip to a connection thread. So a job
//! never waits behind another one that is running; the requests that arrived meanwhile are
//! ready to run, not queued. A batch therefore commits on a task of its own that runs after
//! them (`finish`), or at once when it holds `MAX_BATCH_JOBS` jobs or is `MAX_BATCH_AGE` old.
//!
//! A batch that cannot commit (a full disk, an I/O error, a statement that made SQLite roll
//! the transaction back) is rolled back whole, and every job in it is answered
//! `StoreError::BatchLost`: nothing of it was stored, so callers keep nothing of it either.
//!
//! The connection is asked for within the busy timeout, counted from when the request
//! asked; a file locked by another process is waited for asynchronously within what is left
//! of it (`open_batch`), so no state change waits much longer than the busy timeout in total
//! before answering 503, and no thread is blocked meanwhile.
//!
//! By job: `batch` opens, commits and rolls back the batches; `queue` holds the writes
//! queued for whoever holds the connection next (the turns); `checkpoint` copies the WAL
//! into the database; `stats` counts. What a queued write stores is its own (`Queued`):
//! the writer knows no table.

mod batch;
mod checkpoint;
mod queue;
mod stats;

use super::cache::{ParticipantCache, Touched};
use super::error::{StoreError, StoreResult};
use super::tasks::detached;
use batch::{Outcome, Slot, wait_outcome};
use rusqlite::Connection;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicU64;
use std::time::{Duration, Instant};
use tokio::sync::{Mutex, OwnedMutexGuard, watch};

pub use stats::WriterStats;

/// Below this, a request does not even try the lock.
const MIN_WAIT: Duration = Duration::from_millis(50);

/// A write queued for whoever holds the connection next, stored in the open batch with the
/// others queued meanwhile (a turn: the hot path's write, which needs no savepoint).
pub(in crate::store) trait Queued: Send + 'static {
    /// Stores it. `StaleTurn` or `Conflict`: refused alone, nothing of it written; any
    /// other error undoes the whole batch.
    fn store(&self, conn: &Connection) -> StoreResult<()>;
    /// The participant whose row it changes (read again before the batch commits).
    fn participant(&self) -> i64;
}

/// How the writer connection is opened.
#[derive(Debug, Clone)]
pub(super) struct WriterOptions {
    pub path: PathBuf,
    pub sync_full: bool,
    pub max_pages: Option<u64>,
}

pub(super) struct GroupWriter<W> {
    options: WriterOptions,
    cache: Arc<ParticipantCache>,
    slot: Arc<Mutex<Slot>>,
    budget: Duration,
    next_batch: AtomicU64,
    queue: queue::Queue<W>,
    checkpoints: checkpoint::Checkpoints,
    counters: stats::Counters,
}

impl<W> std::fmt::Debug for GroupWriter<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GroupWriter").field("budget", &self.budget).finish_non_exhaustive()
    }
}

/// A statement of the transaction's own (BEGIN, SAVEPOINT, COMMIT...), prepared once.
fn run(conn: &Connection, sql: &'static str) -> StoreResult<()> {
    conn.prepare_cached(sql).and_then(|mut q| q.execute([])).map(|_| ()).map_err(StoreError::from)
}

/// The writer connection. SQLite is called in-line, on the thread of the request that holds
/// the connection: a statement then costs what SQLite takes (microseconds for these keyed
/// writes), not a round trip to a connection thread and back (two context switches on a
/// server pinned to one core, which cost more than the write). It never waits for a lock in
/// SQLite (`busy_timeout` 0): a file locked by another process is waited for by the batch,
/// asynchronously (`open_batch`).
///
/// It makes no checkpoint of its own: SQLite's automatic one would run inside the COMMIT
/// that crosses its threshold, on the runtime's thread, and its two fsyncs (the WAL's, then
/// the database's) would hold up every request of the process, not only the writes. A WAL
/// hook tells `Checkpoints` instead, which checkpoints on blocking threads (`release`).
fn open_connection(o: &WriterOptions, checkpoints: &checkpoint::Checkpoints) -> StoreResult<Connection> {
    let mut conn = open_base(o)?;
    // Replaces SQLite's automatic checkpoint (itself a WAL hook).
    checkpoints.watch(&mut conn)?;
    conn.set_prepared_statement_cache_capacity(64);
    conn.pragma_update(None, "foreign_keys", "ON")?;
    if let Some(pages) = o.max_pages {
        conn.query_row(&format!("PRAGMA max_page_count = {pages}"), [], |_| Ok(()))?;
    }
    Ok(conn)
}

/// The copier's connection, and what the writer's has of it: in-line, never waiting in
/// SQLite for a lock, with the writer's sync setting (NORMAL in WAL mode: a commit survives a
/// killed process; FULL: a power cut too; a checkpoint syncs the WAL before it copies and the
/// database after).
fn open_base(o: &WriterOptions) -> StoreResult<Connection> {
    let conn = Connection::open_with_flags(&o.path, rusqlite::OpenFlags::SQLITE_OPEN_READ_WRITE | rusqlite::OpenFlags::SQLITE_OPEN_NO_MUTEX)?;
    conn.busy_timeout(Duration::ZERO)?;
    super::engine::configure_connection(&conn)?;
    conn.pragma_update(None, "synchronous", if o.sync_full { "FULL" } else { "NORMAL" })?;
    Ok(conn)
}

impl<W: Queued> GroupWriter<W> {
    pub(super) fn new(options: WriterOptions, cache: Arc<ParticipantCache>, budget: Duration) -> Arc<Self> {
        Arc::new(GroupWriter {
            options,
            cache,
            slot: Arc::new(Mutex::new(Slot::Closed)),
            budget,
            next_batch: AtomicU64::new(1),
            queue: queue::Queue::default(),
            checkpoints: checkpoint::Checkpoints::default(),
            counters: stats::Counters::default(),
        })
    }

    pub(super) fn budget(&self) -> Duration {
        self.budget
    }

    pub(super) fn stats(&self) -> WriterStats {
        self.counters.stats()
    }

    pub(super) fn changes(&self) -> u64 {
        self.counters.changes()
    }

    /// The connection, within the budget.
    async fn connection(self: &Arc<Self>, start: Instant) -> StoreResult<OwnedMutexGuard<Slot>> {
        let got = tokio::time::timeout(self.budget.saturating_sub(start.elapsed()), self.slot.clone().lock_owned()).await;
        let mut slot = got.map_err(|_| StoreError::timed_out())?;
        let outcome = self.prepare(&mut slot, start);
        if let Err(e) = outcome {
            // Whoever holds the connection decides about the open batch before leaving.
            self.finish(&mut slot);
            self.release(slot);
            return Err(e);
        }
        Ok(slot)
    }

    /// The connection opened, if the budget left is worth trying with.
    fn prepare(&self, slot: &mut Slot, start: Instant) -> StoreResult<()> {
        if self.budget.saturating_sub(start.elapsed()) < MIN_WAIT {
            return Err(StoreError::timed_out());
        }
        slot.connect(|| open_connection(&self.options, &self.checkpoints))
    }

    /// A job in the open batch (opening one when none is), inside a savepoint when
    /// `savepoint`: a savepoint job can be abandoned (dropped) without touching the others.
    /// `start`: when the request began waiting (its budget counts from then).
    pub(super) async fn job(self: &Arc<Self>, savepoint: bool, start: Instant) -> StoreResult<Job<W>> {
        let writer = self.clone();
        let (slot, batch, outcome) = detached(async move {
            let mut slot = writer.connection(start).await?;
            if slot.batch().is_none()
                && let Err(e) = writer.open_batch(&mut slot, start).await
            {
                writer.release(slot);
                return Err(e);
            }
            let Some((conn, batch)) = slot.open_mut() else { unreachable!("a batch was opened above") };
            if savepoint && let Err(e) = run(conn, "SAVEPOINT job") {
                writer.lose_batch(&mut slot);
                writer.release(slot);
                return Err(e);
            }
            batch.jobs += 1;
            let (id, outcome) = (batch.id, batch.outcome.subscribe());
            Ok((slot, id, outcome))
        })
        .await?;
        Ok(Job { held: Some(slot), writer: self.clone(), savepoint, batch, outcome })
    }

    /// Lets the connection go; writes queued meanwhile are stored by whoever next finds the
    /// connection free (this request, if nobody else holds it). A WAL grown past its
    /// threshold is copied into the database on the way (`checkpoint`).
    fn release(self: &Arc<Self>, slot: OwnedMutexGuard<Slot>) {
        let Some(slot) = self.checkpoint_on_release(slot) else { return };
        drop(slot);
        // A write queued while this holder was finishing found the connection taken and
        // relies on the holder: whoever takes it next looks again after letting go.
        while !self.queue.is_empty() {
            let Ok(mut slot) = self.slot.clone().try_lock_owned() else { return };
            if !self.finish(&mut slot) {
                // The file is locked by another process: the writes wait for a job that
                // waits for the lock, or for their own budget.
                return;
            }
            // A checkpoint that this commit made due waits for the next holder's release.
            drop(slot);
        }
    }

    /// Commits what is open and closes the connection.
    pub(super) async fn close(&self) {
        let mut slot = self.slot.clone().lock_owned().await;
        self.flush(&mut slot);
        self.commit_batch(&mut slot);
        slot.disconnect();
        self.checkpoints.close();
    }
}

/// One job of the open batch, holding the connection until it commits or is dropped.
/// Dropping it uncommitted undoes its writes (its savepoint) and leaves the batch to the
/// others.
pub(in crate::store) struct Job<W: Queued> {
    /// The connection, with the job's batch open on it; taken when the job ends.
    held: Option<OwnedMutexGuard<Slot>>,
    writer: Arc<GroupWriter<W>>,
    savepoint: bool,
    batch: u64,
    outcome: watch::Receiver<Outcome>,
}

impl<W: Queued> Job<W> {
    fn end(&mut self) -> OwnedMutexGuard<Slot> {
        self.held.take().expect("a job ends once")
    }

    /// The connection, inside the batch (and the job's savepoint). Statements run in-line:
    /// hold no statement across an await.
    pub(in crate::store) fn conn(&self) -> &Connection {
        self.held.as_ref().and_then(|s| s.conn()).expect("a job holds the connection until it ends")
    }

    /// What the job changes in the participants' rows (read again at commit for the cache).
    pub(in crate::store) fn touched(&mut self) -> &mut Touched {
        &mut self.held.as_mut().and_then(|s| s.batch_mut()).expect("a job's batch is open until it ends").touched
    }

    /// Ends the job, lets the next one in, and waits until the batch holding its writes
    /// has committed.
    pub(in crate::store) async fn commit(mut self) -> StoreResult<()> {
        // A savepoint job's savepoint is not released: the batch's COMMIT ends every open
        // savepoint, and a later job's `ROLLBACK TO job` goes back to its own (the latest of
        // that name).
        let mut slot = self.end();
        self.writer.finish(&mut slot);
        self.writer.release(slot);
        wait_outcome(&self.writer, self.batch, self.outcome.clone()).await
    }

    /// The outcome of a one-statement job (no savepoint): a constraint's refusal left the
    /// batch as it was (SQLite undid that statement alone); any other failure may have
    /// undone the transaction, so the batch is rolled back whole.
    pub(in crate::store) async fn settle<T>(mut self, result: StoreResult<T>) -> StoreResult<T> {
        match result {
            Ok(v) => self.commit().await.map(|()| v),
            Err(e) => {
                let mut slot = self.end();
                if !matches!(e, StoreError::Conflict(_) | StoreError::StaleTurn | StoreError::NotFound) {
                    self.writer.lose_batch(&mut slot);
                }
                self.writer.finish(&mut slot);
                self.writer.release(slot);
                Err(e)
            }
        }
    }
}

impl<W: Queued> Drop for Job<W> {
    fn drop(&mut self) {
        let Some(mut slot) = self.held.take() else { return };
        if self.savepoint
            && let Some(conn) = slot.conn()
            && run(conn, "ROLLBACK TO job").is_err()
        {
            // No savepoint left: SQLite rolled the transaction back itself.
            self.writer.lose_batch(&mut slot);
        }
        self.writer.finish(&mut slot);
        self.writer.release(slot);
    }
}

#[cfg(test)]
mod tests {
    use crate::store::{Store, StoreOptions};

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn concurrent_writes_share_commits_and_each_acknowledged_write_is_stored() {
        concurrent_writes(StoreOptions::default()).await;
    }

    /// With an fsync at each commit, batches commit on a blocking thread: the same holds.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn concurrent_writes_with_an_fsync_at_each_commit_share_commits_and_each_acknowledged_write_is_stored() {
        concurrent_writes(StoreOptions { sync_full: true, ..StoreOptions::default() }).await;
    }

    async fn concurrent_writes(options: StoreOptions) {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open_with(&dir.path().join("t.db"), &options).await.unwrap();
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

    /// The change counter moves with each committed batch that changed a row, before the
    /// writer hears of the commit, and not for a transaction that wrote nothing.
    #[tokio::test]
    async fn the_change_counter_moves_with_each_committed_change_and_only_then() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(&dir.path().join("t.db")).await.unwrap();
        let before = store.changes();
        store.set_setting("k", "v").await.unwrap();
        let after_write = store.changes();
        assert_eq!(after_write, before + 1);
        store.begin().await.unwrap().end_read().await.unwrap();
        assert_eq!(store.setting("k").await.unwrap().as_deref(), Some("v"));
        assert_eq!(store.changes(), after_write, "a transaction that changed nothing");
        // Another write moves it again.
        store.set_setting("k", "w").await.unwrap();
        assert!(store.changes() > after_write);
        store.close().await;
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn the_writer_checkpoints_by_itself_and_the_wal_starts_again_from_the_beginning() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.db");
        let store = Store::open(&path).await.unwrap();
        // About a page a row: 9,000 rows are 9,000 WAL pages and more, nine times the
        // checkpoint's threshold.
        let value = "x".repeat(3000);
        let chunks = 180;
        for chunk in 0..chunks {
            let tasks: Vec<_> = (0..50)
                .map(|i| {
                    let (s, v) = (store.clone(), value.clone());
                    tokio::spawn(async move { s.set_setting(&format!("k{chunk}-{i}"), &v).await })
                })
                .collect();
            for t in tasks {
                t.await.unwrap().unwrap();
            }
            // A study's participants leave the copier time between their writes; without a
            // pause a loaded machine can let this loop outrun it and measure the machine.
            tokio::time::sleep(std::time::Duration::from_millis(2)).await;
        }
        // A checkpoint still copying when the writes end finishes on its own thread.
        let waited = std::time::Instant::now();
        while store.writer_stats().checkpoints < 2 && waited.elapsed() < std::time::Duration::from_secs(20) {
            tokio::time::sleep(std::time::Duration::from_millis(20)).await;
        }
        let stats = store.writer_stats();
        assert!(stats.checkpoints >= 2, "{stats:?}");
        // Most of each WAL was copied beside the writer, while writes went on.
        assert!(stats.copy_time > std::time::Duration::ZERO, "{stats:?}");
        // A WAL that never started again would hold every page written (36 MB and more);
        // one that does reaches the threshold and what was written during a copy beside.
        let wal = std::fs::metadata(dir.path().join("t.db-wal")).unwrap().len();
        println!("{stats:?}, WAL file {wal} bytes");
        assert!(wal < chunks * 50 * 4200 / 3, "the WAL grew to {wal} bytes");
        for (chunk, i) in [(0, 0), (90, 17), (179, 49)] {
            assert_eq!(store.setting(&format!("k{chunk}-{i}")).await.unwrap().as_deref(), Some(value.as_str()));
        }
        store.close().await;
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_batch_that_cannot_commit_is_refused_to_every_job_in_it() {
        batch_that_cannot_commit(false).await;
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_batch_that_cannot_commit_on_the_blocking_thread_is_refused_to_every_job_in_it() {
        batch_that_cannot_commit(true).await;
    }

    async fn batch_that_cannot_commit(sync_full: bool) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.db");
        Store::open(&path).await.unwrap().close().await;
        let pages = std::fs::metadata(&path).unwrap().len() / 4096;
        // Room for a few of the rows below (about a page each), not for all of them.
        let store = Store::open_with(&path, &StoreOptions { max_pages: Some(pages + 6), sync_full, ..StoreOptions::default() }).await.unwrap();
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

    /// Another process's lock is waited for without blocking the thread: on a runtime of one
    /// thread (`tokio::test`'s), a timer keeps ticking while a write waits, and the write goes through once
    /// the lock is gone.
    #[tokio::test]
    async fn a_lock_of_another_connection_is_waited_for_without_blocking_the_thread() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.db");
        let store = Store::open(&path).await.unwrap();
        store.set_setting("warm", "v").await.unwrap();
        let other = rusqlite::Connection::open(&path).unwrap();
        other.execute_batch("BEGIN IMMEDIATE; INSERT INTO settings (key, value) VALUES ('other', 'x');").unwrap();
        let ticks = std::sync::Arc::new(std::sync::atomic::AtomicU32::new(0));
        let ticker = {
            let ticks = ticks.clone();
            tokio::spawn(async move {
                loop {
                    tokio::time::sleep(std::time::Duration::from_millis(10)).await;
                    ticks.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                }
            })
        };
        let write = tokio::spawn({
            let store = store.clone();
            async move { store.set_setting("k", "v").await }
        });
        tokio::time::sleep(std::time::Duration::from_millis(300)).await;
        assert!(!write.is_finished(), "the write waits for the lock");
        let during = ticks.load(std::sync::atomic::Ordering::Relaxed);
        assert!(during >= 20, "the thread kept running while the write waited ({during} ticks of 10 ms in 300 ms)");
        other.execute_batch("COMMIT").unwrap();
        write.await.unwrap().unwrap();
        assert_eq!(store.setting("k").await.unwrap().as_deref(), Some("v"));
        assert_eq!(store.setting("other").await.unwrap().as_deref(), Some("x"));
        ticker.abort();
        store.close().await;
    }

    #[tokio::test]
    async fn a_statement_handed_out_again_by_the_cache_is_not_prepared_again() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.db");
        Store::open(&path).await.unwrap().close().await;
        let options = super::WriterOptions { path: path.clone(), sync_full: false, max_pages: None };
        let writer = super::open_connection(&options, &super::checkpoint::Checkpoints::default()).unwrap();
        let reader = crate::store::reads::Reads::new(&path, std::time::Duration::from_secs(5)).open_in_line().unwrap();
        // An equality beside an ORDER BY: SQLite guessed its plan from the bound value, and
        // rusqlite's cache clears the bindings at every hand-out.
        for conn in [&writer, &reader] {
            for game in 1..=3 {
                let mut q = conn.prepare_cached(crate::store::games::TURNS_SQL).unwrap();
                assert_eq!(q.query_map([game], |_| Ok(())).unwrap().count(), 0);
            }
            let q = conn.prepare_cached(crate::store::games::TURNS_SQL).unwrap();
            assert_eq!(q.get_status(rusqlite::StatementStatus::RePrepare), 0);
            assert_eq!(q.get_status(rusqlite::StatementStatus::Run), 3);
        }
    }

    #[tokio::test]
    async fn a_second_exclusive_opener_of_the_same_file_is_refused() {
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
    }
}
