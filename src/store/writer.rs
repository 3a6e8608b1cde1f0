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

use super::cache::{ParticipantCache, Touched};
use super::{StoreError, StoreResult, TurnRow};
use rusqlite::Connection;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};
use tokio::sync::{Mutex, OwnedMutexGuard, watch};

/// Below this, a request does not even try the lock.
const MIN_WAIT: Duration = Duration::from_millis(50);
/// A batch commits after this many jobs even with more ready to join, so that the first
/// job's wait for its answer stays bounded under any load.
const MAX_BATCH_JOBS: usize = 32;
/// ... and once it has been open this long.
const MAX_BATCH_AGE: Duration = Duration::from_millis(1);
/// A job waiting for its batch's outcome longer than this commits the batch itself (a
/// safety net: the batch's committer task should have).
const OUTCOME_PATIENCE: Duration = Duration::from_millis(25);
/// How often a batch that found the file locked by another process tries again.
const LOCK_RETRY: Duration = Duration::from_millis(5);
/// The WAL is copied into the database once it holds this many pages (SQLite's own
/// automatic checkpoint's default, about 4 MB).
const CHECKPOINT_PAGES: i32 = 1000;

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
/// and moves the participant on (`super::store_last_turn`).
#[allow(clippy::large_enum_variant, reason = "most turns are `Next`: boxing it would allocate on every turn; the rare last turn is boxed")]
pub(super) enum TurnWrite {
    Next { row: TurnRow, participant_id: i64 },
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

struct Batch {
    id: u64,
    outcome: watch::Sender<Outcome>,
    jobs: usize,
    opened: Instant,
    /// A task that commits this batch is scheduled.
    committer: bool,
    /// The participants whose rows it changed: read again before it commits, and replaced
    /// in the cache when it has.
    touched: Touched,
}

/// What the holder of the connection owns.
pub(super) struct Slot {
    conn: Option<Connection>,
    batch: Option<Batch>,
}

/// Counters of the group commit, for the benchmark and the shutdown log line.
#[derive(Debug, Default, Clone, Copy)]
pub struct WriterStats {
    pub batches_committed: u64,
    pub jobs_committed: u64,
    pub batches_lost: u64,
    /// Batches committed by a job that waited `OUTCOME_PATIENCE` for them (their committer
    /// task had not run yet): each is a delay of that much.
    pub late_commits: u64,
    /// Checkpoints run (each copies the WAL into the database).
    pub checkpoints: u64,
    /// Time the writes waited for checkpoints (the connection is held throughout one), in
    /// all and the longest.
    pub checkpoint_time: Duration,
    pub longest_checkpoint: Duration,
    /// Time the copier spent copying the WAL beside the writer (no write waited for it).
    pub copy_time: Duration,
}

/// How the writer connection is opened.
#[derive(Debug, Clone)]
pub(super) struct WriterOptions {
    pub path: PathBuf,
    pub sync_full: bool,
    pub max_pages: Option<u64>,
}

pub(super) struct GroupWriter {
    options: WriterOptions,
    cache: Arc<ParticipantCache>,
    slot: Arc<Mutex<Slot>>,
    budget: Duration,
    next_batch: AtomicU64,
    /// Turns waiting to be stored: whoever holds the connection next stores all of them.
    pending: std::sync::Mutex<Vec<PendingTurn>>,
    next_pending: AtomicU64,
    batches_committed: AtomicU64,
    jobs_committed: AtomicU64,
    batches_lost: AtomicU64,
    late_commits: AtomicU64,
    /// Pages in the WAL after the last commit, as SQLite's WAL hook tells, and 0 once a
    /// checkpoint has copied them: past `CHECKPOINT_PAGES`, the next holder that lets the
    /// connection go starts a checkpoint (`release`).
    wal_pages: Arc<std::sync::atomic::AtomicI32>,
    checkpoints: AtomicU64,
    checkpoint_us: AtomicU64,
    longest_checkpoint_us: AtomicU64,
    /// A hint for the balance count that enrolments read on this connection: the cheaper
    /// of its two ways at the last count.
    balance_by_stale: std::sync::atomic::AtomicBool,
    /// Where the checkpoint of a full WAL stands (`COPY_*`).
    copy: std::sync::atomic::AtomicU8,
    copy_us: AtomicU64,
    /// A connection of its own that copies the WAL into the database beside the writer
    /// (opened at the first copy, used on a blocking thread only).
    copier: std::sync::Mutex<Option<Connection>>,
}

/// No checkpoint under way.
const COPY_IDLE: u8 = 0;
/// The copier copies the WAL beside the writer.
const COPY_RUNNING: u8 = 1;
/// The copy is done: the next holder that lets the connection go with no batch open
/// copies what was written meanwhile, holding the writer.
const COPY_DONE: u8 = 2;

impl std::fmt::Debug for GroupWriter {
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
/// It makes no checkpoint of its own: SQLite's automatic one runs inside the COMMIT that
/// crosses its threshold, on the runtime's thread, and its two fsyncs (the WAL's, then the
/// database's; a few milliseconds each here) then held up every request of the process,
/// not only the writes. A WAL hook tells `wal_pages` instead, and `release` checkpoints on
/// blocking threads.
fn open_connection(o: &WriterOptions, wal_pages: &Arc<std::sync::atomic::AtomicI32>) -> StoreResult<Connection> {
    let mut conn = open_copier(o)?;
    let pages = wal_pages.clone();
    // Replaces SQLite's automatic checkpoint (itself a WAL hook).
    conn.wal_hook(Some(move |_: &mut rusqlite::hooks::Wal, n: std::ffi::c_int| {
        pages.store(n, Ordering::Relaxed);
        Ok(())
    }))?;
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
fn open_copier(o: &WriterOptions) -> StoreResult<Connection> {
    let conn = Connection::open_with_flags(&o.path, rusqlite::OpenFlags::SQLITE_OPEN_READ_WRITE | rusqlite::OpenFlags::SQLITE_OPEN_NO_MUTEX)?;
    conn.busy_timeout(Duration::ZERO)?;
    super::engine::configure_connection(&conn)?;
    conn.pragma_update(None, "synchronous", if o.sync_full { "FULL" } else { "NORMAL" })?;
    Ok(conn)
}

impl GroupWriter {
    pub(super) fn new(options: WriterOptions, cache: Arc<ParticipantCache>, budget: Duration) -> Arc<Self> {
        Arc::new(GroupWriter {
            options,
            cache,
            slot: Arc::new(Mutex::new(Slot { conn: None, batch: None })),
            budget,
            next_batch: AtomicU64::new(1),
            pending: std::sync::Mutex::new(Vec::new()),
            next_pending: AtomicU64::new(1),
            batches_committed: AtomicU64::new(0),
            jobs_committed: AtomicU64::new(0),
            batches_lost: AtomicU64::new(0),
            late_commits: AtomicU64::new(0),
            wal_pages: Arc::new(std::sync::atomic::AtomicI32::new(0)),
            checkpoints: AtomicU64::new(0),
            checkpoint_us: AtomicU64::new(0),
            longest_checkpoint_us: AtomicU64::new(0),
            balance_by_stale: std::sync::atomic::AtomicBool::new(false),
            copy: std::sync::atomic::AtomicU8::new(COPY_IDLE),
            copy_us: AtomicU64::new(0),
            copier: std::sync::Mutex::new(None),
        })
    }

    pub(super) fn budget(&self) -> Duration {
        self.budget
    }

    pub(super) fn stats(&self) -> WriterStats {
        WriterStats {
            batches_committed: self.batches_committed.load(Ordering::Relaxed),
            jobs_committed: self.jobs_committed.load(Ordering::Relaxed),
            batches_lost: self.batches_lost.load(Ordering::Relaxed),
            late_commits: self.late_commits.load(Ordering::Relaxed),
            checkpoints: self.checkpoints.load(Ordering::Relaxed),
            checkpoint_time: Duration::from_micros(self.checkpoint_us.load(Ordering::Relaxed)),
            longest_checkpoint: Duration::from_micros(self.longest_checkpoint_us.load(Ordering::Relaxed)),
            copy_time: Duration::from_micros(self.copy_us.load(Ordering::Relaxed)),
        }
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

    fn prepare(&self, slot: &mut Slot, start: Instant) -> StoreResult<()> {
        if self.budget.saturating_sub(start.elapsed()) < MIN_WAIT {
            return Err(StoreError::timed_out());
        }
        if slot.conn.is_none() {
            slot.conn = Some(open_connection(&self.options, &self.wal_pages)?);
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
            if slot.batch.is_none()
                && let Err(e) = writer.open_batch(&mut slot, start).await
            {
                writer.release(slot);
                return Err(e);
            }
            if savepoint && let Err(e) = run(slot.conn.as_ref().expect("connected"), "SAVEPOINT job") {
                writer.lose_batch(&mut slot);
                writer.release(slot);
                return Err(e);
            }
            let batch = slot.batch.as_mut().expect("opened above");
            batch.jobs += 1;
            let (id, outcome) = (batch.id, batch.outcome.subscribe());
            Ok((slot, id, outcome))
        })
        .await?;
        Ok(Job { slot: Some(slot), writer: self.clone(), savepoint, batch, outcome })
    }

    /// IMMEDIATE: a lock held by another process shows here, never half-way through a
    /// batch. It is waited for here, without blocking the thread, until the budget of the
    /// request that began waiting at `start` runs out.
    async fn open_batch(&self, slot: &mut Slot, start: Instant) -> StoreResult<()> {
        loop {
            match self.begin_batch(slot) {
                Ok(()) => return Ok(()),
                Err(e) if e.is_busy() && self.budget.saturating_sub(start.elapsed()) > LOCK_RETRY => {
                    tokio::time::sleep(LOCK_RETRY).await;
                }
                Err(e) => return Err(if e.is_busy() { StoreError::timed_out() } else { e }),
            }
        }
    }

    /// `BEGIN IMMEDIATE` once, without waiting, and the batch it opens.
    fn begin_batch(&self, slot: &mut Slot) -> StoreResult<()> {
        if let Err(e) = run(slot.conn.as_ref().expect("connected"), "BEGIN IMMEDIATE") {
            drop_broken(slot, &e);
            return Err(e);
        }
        let id = self.next_batch.fetch_add(1, Ordering::Relaxed);
        slot.batch = Some(Batch { id, outcome: watch::channel(Outcome::Open).0, jobs: 0, opened: Instant::now(), committer: false, touched: Touched::default() });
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
        if let Ok(mut slot) = self.slot.clone().try_lock_owned() {
            if slot.batch.is_some() {
                self.finish(&mut slot);
                self.release(slot);
            } else {
                // Opening a batch may wait for another process's lock: on a task of its
                // own, so that a request dropped meanwhile leaves nothing half-done.
                let writer = self.clone();
                detached(async move {
                    let opened = match writer.prepare(&mut slot, since) {
                        Ok(()) => writer.open_batch(&mut slot, since).await,
                        Err(e) => Err(e),
                    };
                    if let Err(e) = opened {
                        tracing::debug!(err = %e, "no batch could be opened for the queued turns");
                    }
                    writer.finish(&mut slot);
                    writer.release(slot);
                })
                .await;
            }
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

    /// Stores every queued turn in the open batch; each queued request hears which batch
    /// holds its turn, or why not. A batch is opened only when the file is not locked by
    /// another process (else the turns wait for the next job, which waits for the lock).
    fn flush(&self, slot: &mut Slot) -> bool {
        let queued = std::mem::take(&mut *self.pending.lock().expect("pending lock"));
        if queued.is_empty() {
            return true;
        }
        if slot.batch.is_none() {
            let opened = self.prepare(slot, Instant::now()).and_then(|()| self.begin_batch(slot));
            if let Err(e) = opened {
                if e.is_busy() {
                    // Locked by another process: back in the queue, for the next job (which
                    // waits for the lock) or their own budget, whichever comes first.
                    let mut pending = self.pending.lock().expect("pending lock");
                    let later = std::mem::take(&mut *pending);
                    *pending = queued;
                    pending.extend(later);
                    return false;
                }
                let full = matches!(e, StoreError::Full(_));
                for p in queued {
                    let _ = p.stored.send(Err(if e.is_temporary() { StoreError::timed_out() } else { StoreError::BatchLost { full } }));
                }
                return true;
            }
        }
        let mut queued = queued.into_iter();
        while let Some(p) = queued.next() {
            let conn = slot.conn.as_ref().expect("a batch has its connection");
            let (result, participant) = match &p.write {
                TurnWrite::Next { row, participant_id } => (super::store_turn(conn, row, *participant_id), *participant_id),
                TurnWrite::Last(last) => (super::store_last_turn(conn, last), last.participant_id),
            };
            match result {
                Ok(()) => {
                    let b = slot.batch.as_mut().expect("stored in the open batch");
                    b.jobs += 1;
                    // A turn moves `last_seen_at`; a last turn, the stage too.
                    b.touched.participant(participant);
                    let _ = p.stored.send(Ok((b.id, b.outcome.subscribe())));
                }
                // Refused alone (SQLite undid that statement only): only that one hears it.
                Err(e @ (StoreError::StaleTurn | StoreError::Conflict(_))) => {
                    let _ = p.stored.send(Err(e));
                }
                Err(e) => {
                    // A full disk or worse: the transaction may be gone, so all of it is.
                    let full = matches!(e, StoreError::Full(_));
                    tracing::error!(err = %e, "a turn could not be stored; its batch is rolled back");
                    self.lose_batch(slot);
                    for p in std::iter::once(p).chain(queued) {
                        let _ = p.stored.send(Err(StoreError::BatchLost { full }));
                    }
                    return true;
                }
            }
        }
        true
    }

    /// Lets the connection go; turns queued meanwhile are stored by whoever next finds the
    /// connection free (this request, if nobody else holds it).
    ///
    /// A WAL past `CHECKPOINT_PAGES` is copied into the database in two steps. First by the
    /// copier, beside the writer: writes go on, their frames land after the ones it copies.
    /// Then what they wrote meanwhile (a few batches) by the writer's own connection, held
    /// throughout, with no batch open (SQLite refuses a checkpoint inside a transaction):
    /// no write lands during that one, so the WAL is copied whole and the next batch starts
    /// it again from the beginning (a copy beside the writer alone never caught up with it).
    /// Held for the whole copy and its two fsyncs, the writer kept every write waiting for
    /// about 6 ms a checkpoint, 15 % of a run at 500 participants (docs/benchmarks.md).
    fn release(self: &Arc<Self>, mut slot: OwnedMutexGuard<Slot>) {
        if let Ok(rt) = tokio::runtime::Handle::try_current() {
            if self.copy.load(Ordering::Relaxed) == COPY_IDLE && self.wal_pages.load(Ordering::Relaxed) >= CHECKPOINT_PAGES {
                self.copy.store(COPY_RUNNING, Ordering::Relaxed);
                let writer = self.clone();
                rt.spawn_blocking(move || {
                    writer.copy_beside();
                    writer.copy.store(COPY_DONE, Ordering::Relaxed);
                });
            } else if slot.batch.is_none() && self.copy.load(Ordering::Relaxed) == COPY_DONE {
                self.copy.store(COPY_IDLE, Ordering::Relaxed);
                // The next commit tells the WAL's size again (all of it, if a reader's
                // snapshot kept part of it from being copied).
                self.wal_pages.store(0, Ordering::Relaxed);
                let writer = self.clone();
                rt.spawn_blocking(move || {
                    writer.checkpoint(&mut slot);
                    writer.release(slot);
                });
                return;
            }
        }
        drop(slot);
        // A turn queued while this holder was finishing found the connection taken and
        // relies on the holder: whoever takes it next looks again after letting go.
        while !self.pending.lock().expect("pending lock").is_empty() {
            let Ok(mut slot) = self.slot.clone().try_lock_owned() else { return };
            if !self.finish(&mut slot) {
                // The file is locked by another process: the turns wait for a job that
                // waits for the lock, or for their own budget.
                return;
            }
            // A checkpoint that this commit made due waits for the next holder's release.
            drop(slot);
        }
    }

    /// Called by every holder of the connection before it lets go: stores the queued turns,
    /// then leaves the open batch to its committer task while it is young and small, or
    /// commits it. `false`: queued turns are left for later (the file is locked by another
    /// process).
    fn finish(self: &Arc<Self>, slot: &mut Slot) -> bool {
        let flushed = self.flush(slot);
        let Some(b) = slot.batch.as_mut() else { return flushed };
        // With an fsync at every commit (`COTEACH_SYNC=full`), every batch commits on its
        // committer task, which waits for the fsync on a blocking thread: in-line, the
        // runtime's thread (the only one on a pinned server) waited for it, and no request
        // could even be read meanwhile, so the next batch only began to gather afterwards.
        if (b.jobs < MAX_BATCH_JOBS && b.opened.elapsed() < MAX_BATCH_AGE) || self.options.sync_full {
            if b.committer {
                return flushed;
            }
            // SQLite runs in-line, so a job never waits for another: the requests that
            // arrived meanwhile are not queued yet, only ready to run. The batch commits on a
            // task that runs after them (after the runtime has looked for new requests), so
            // that they join it.
            if let Ok(rt) = tokio::runtime::Handle::try_current() {
                b.committer = true;
                let (writer, batch) = (self.clone(), b.id);
                rt.spawn(async move {
                    tokio::task::yield_now().await;
                    let mut slot = writer.slot.clone().lock_owned().await;
                    if slot.batch.as_ref().is_some_and(|b| b.id == batch) {
                        writer.flush(&mut slot);
                        if writer.options.sync_full {
                            slot = writer.commit_on_blocking_thread(slot).await;
                        } else {
                            writer.commit_batch(&mut slot);
                        }
                    }
                    writer.release(slot);
                });
                return flushed;
            }
        }
        self.commit_batch(slot);
        flushed
    }

    fn commit_batch(&self, slot: &mut Slot) {
        let Some(mut b) = slot.batch.take() else { return };
        let conn = slot.conn.as_ref().expect("a batch has its connection");
        // The touched participants' rows as they are about to be committed (a row that
        // cannot be read is dropped from the cache instead).
        let rows: Vec<super::ParticipantRow> = self.cache.kept_of(&mut b.touched).into_iter().filter_map(|id| super::participant_by_id(conn, id).ok()).collect();
        match run(conn, "COMMIT") {
            Ok(()) => {
                // Before anyone hears of the commit: their next request must not find the
                // rows as they were.
                self.cache.committed(&b.touched, rows);
                self.batches_committed.fetch_add(1, Ordering::Relaxed);
                self.jobs_committed.fetch_add(b.jobs as u64, Ordering::Relaxed);
                b.outcome.send_replace(Outcome::Committed);
            }
            Err(e) => {
                tracing::error!(err = %e, jobs = b.jobs, "a batch of writes failed to commit; all of it is rolled back");
                let full = matches!(e, StoreError::Full(_));
                let _ = run(conn, "ROLLBACK");
                drop_broken(slot, &e);
                self.batches_lost.fetch_add(1, Ordering::Relaxed);
                b.outcome.send_replace(Outcome::Lost { full });
            }
        }
    }

    /// `commit_batch` on a blocking thread, the connection held throughout: requests go on
    /// meanwhile, their turns queue for the next batch.
    async fn commit_on_blocking_thread(self: &Arc<Self>, mut slot: OwnedMutexGuard<Slot>) -> OwnedMutexGuard<Slot> {
        let writer = self.clone();
        joined(tokio::task::spawn_blocking(move || {
            writer.commit_batch(&mut slot);
            slot
        }))
        .await
    }

    /// Rolls the open batch back: every job in it is answered `BatchLost`.
    fn lose_batch(&self, slot: &mut Slot) {
        let Some(b) = slot.batch.take() else { return };
        tracing::error!(jobs = b.jobs, "a write failed in a way that undoes its transaction; the whole batch is rolled back");
        if let Some(conn) = slot.conn.as_ref() {
            // SQLite may have rolled back already (a full disk does); that is the same end.
            let _ = run(conn, "ROLLBACK");
        }
        self.batches_lost.fetch_add(1, Ordering::Relaxed);
        b.outcome.send_replace(Outcome::Lost { full: false });
    }

    /// Copies the WAL into the database, holding the writer's connection (the second step,
    /// `release`).
    fn checkpoint(&self, slot: &mut Slot) {
        let Some(conn) = slot.conn.as_ref() else { return };
        match checkpoint_on(conn) {
            Ok(took) => {
                let us = took.as_micros() as u64;
                self.checkpoints.fetch_add(1, Ordering::Relaxed);
                self.checkpoint_us.fetch_add(us, Ordering::Relaxed);
                self.longest_checkpoint_us.fetch_max(us, Ordering::Relaxed);
            }
            Err(e) => {
                tracing::warn!(err = %e, "a checkpoint failed; the WAL is copied at the next one");
                drop_broken(slot, &e);
            }
        }
    }

    /// The first step of a checkpoint, on the copier's connection. A failure is no harm: the
    /// second step, on the writer's connection, copies everything.
    fn copy_beside(&self) {
        let mut copier = self.copier.lock().expect("copier lock");
        if copier.is_none() {
            match open_copier(&self.options) {
                Ok(c) => *copier = Some(c),
                Err(e) => {
                    tracing::warn!(err = %e, "the WAL copier could not open the database; the writer copies it alone");
                    return;
                }
            }
        }
        match checkpoint_on(copier.as_ref().expect("opened above")) {
            Ok(took) => {
                self.copy_us.fetch_add(took.as_micros() as u64, Ordering::Relaxed);
            }
            Err(e) => {
                tracing::warn!(err = %e, "copying the WAL beside the writer failed; the writer copies it alone");
                if e.is_io() {
                    *copier = None;
                }
            }
        }
    }

    /// Commits what is open and closes the connection.
    pub(super) async fn close(&self) {
        let mut slot = self.slot.clone().lock_owned().await;
        self.flush(&mut slot);
        self.commit_batch(&mut slot);
        slot.conn = None;
        // After a copy under way, if any (a few milliseconds): SQLite removes the WAL when
        // the file's last connection closes.
        *self.copier.lock().expect("copier lock") = None;
    }
}

/// Copies the WAL into the database (PASSIVE: a reader's snapshot is never waited for;
/// what it still needs is copied by a later checkpoint), and how long that took.
fn checkpoint_on(conn: &Connection) -> StoreResult<Duration> {
    let started = Instant::now();
    conn.query_row("PRAGMA wal_checkpoint(PASSIVE)", [], |_| Ok(()))?;
    Ok(started.elapsed())
}

/// An I/O error: the next job starts on a new connection.
fn drop_broken(slot: &mut Slot, e: &StoreError) {
    if e.is_io() {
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

impl Job {
    /// The connection, inside the batch (and the job's savepoint). Statements run in-line:
    /// hold no statement across an await.
    pub(super) fn conn(&self) -> &Connection {
        self.slot.as_ref().and_then(|s| s.conn.as_ref()).expect("a job holds the connection")
    }

    /// Whether the balance count read the stale participants rather than the active ones
    /// the last time (`super::WriteTx::balance_counts`).
    pub(super) fn balance_by_stale(&self) -> &std::sync::atomic::AtomicBool {
        &self.writer.balance_by_stale
    }

    /// What the job changes in the participants' rows (read again at commit for the cache).
    pub(super) fn touched(&mut self) -> &mut Touched {
        &mut self.slot.as_mut().and_then(|s| s.batch.as_mut()).expect("a job is in a batch").touched
    }

    /// Ends the job, lets the next one in, and waits until the batch holding its writes
    /// has committed.
    pub async fn commit(mut self) -> StoreResult<()> {
        // A savepoint job's savepoint is not released: the batch's COMMIT ends every open
        // savepoint, and a later job's `ROLLBACK TO job` goes back to its own (the latest of
        // that name).
        let mut slot = self.slot.take().expect("a job holds the connection");
        self.writer.finish(&mut slot);
        self.writer.release(slot);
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
                        writer.commit_batch(&mut slot);
                    }
                    writer.release(slot);
                })
                .await;
            }
        }
    }
}

/// Runs the taking of the connection on a task of its own: a request dropped half-way (its
/// client went away) while it waits for the lock must neither leave a batch open that
/// nobody commits nor leave queued turns unstored.
async fn detached<T: Send + 'static>(work: impl Future<Output = T> + Send + 'static) -> T {
    joined(tokio::spawn(work)).await
}

/// What a task or blocking work returns; its panic goes on here. Cancelled or never started:
/// the runtime is shutting down and drops this request too.
async fn joined<T>(task: tokio::task::JoinHandle<T>) -> T {
    match task.await {
        Ok(v) => v,
        Err(e) if e.is_panic() => std::panic::resume_unwind(e.into_panic()),
        Err(_) => std::future::pending().await,
    }
}

impl Drop for Job {
    fn drop(&mut self) {
        let Some(mut slot) = self.slot.take() else { return };
        if self.savepoint {
            let conn = slot.conn.as_ref().expect("connected");
            if run(conn, "ROLLBACK TO job").is_err() {
                // No savepoint left: SQLite rolled the transaction back itself.
                self.writer.lose_batch(&mut slot);
            }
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
        let writer = super::open_connection(&super::WriterOptions { path: path.clone(), sync_full: false, max_pages: None }, &Default::default()).unwrap();
        let reader = crate::store::inline::InlineReads::new(&path).open().unwrap();
        // An equality beside an ORDER BY: SQLite guessed its plan from the bound value, and
        // rusqlite's cache clears the bindings at every hand-out.
        for conn in [&writer, &reader] {
            for game in 1..=3 {
                let mut q = conn.prepare_cached(crate::store::TURNS_SQL).unwrap();
                assert_eq!(q.query_map([game], |_| Ok(())).unwrap().count(), 0);
            }
            let q = conn.prepare_cached(crate::store::TURNS_SQL).unwrap();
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
