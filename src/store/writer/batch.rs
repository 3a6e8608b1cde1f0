//! The batches: the one transaction open on the writer connection, which every job joins,
//! opened when the first job comes, committed once it is old or full (or when nobody else
//! is ready to join), and rolled back whole when any of it cannot be stored.

use super::{GroupWriter, Queued, run};
use crate::store::cache::Touched;
use crate::store::error::{StoreError, StoreResult};
use crate::store::tasks::{blocking, detached};
use rusqlite::Connection;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::{OwnedMutexGuard, watch};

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

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Outcome {
    Open,
    Committed,
    Lost { full: bool },
}

pub(super) struct Batch {
    pub(super) id: u64,
    pub(super) outcome: watch::Sender<Outcome>,
    pub(super) jobs: usize,
    opened: Instant,
    /// A task that commits this batch is scheduled.
    committer: bool,
    /// The participants whose rows it changed: read again before it commits, and replaced
    /// in the cache when it has.
    pub(super) touched: Touched,
    /// The connection's count of rows changed when the batch began: a batch that changed
    /// none (reads that ended, a refused turn) does not advance the change counter.
    changes_before: u64,
}

/// What the holder of the writer owns: the connection (opened by the first holder that
/// needs it, dropped after an I/O error so that the next one starts on a new one) and the
/// batch open on it. A batch never exists without its connection.
pub(super) enum Slot {
    Closed,
    Idle(Connection),
    Open(Connection, Batch),
}

impl Slot {
    pub(super) fn conn(&self) -> Option<&Connection> {
        match self {
            Slot::Closed => None,
            Slot::Idle(c) | Slot::Open(c, _) => Some(c),
        }
    }

    pub(super) fn batch(&self) -> Option<&Batch> {
        match self {
            Slot::Open(_, b) => Some(b),
            _ => None,
        }
    }

    pub(super) fn batch_mut(&mut self) -> Option<&mut Batch> {
        match self {
            Slot::Open(_, b) => Some(b),
            _ => None,
        }
    }

    /// The open batch with its connection.
    pub(super) fn open_mut(&mut self) -> Option<(&Connection, &mut Batch)> {
        match self {
            Slot::Open(c, b) => Some((c, b)),
            _ => None,
        }
    }

    /// Opens the connection when there is none.
    pub(super) fn connect(&mut self, open: impl FnOnce() -> StoreResult<Connection>) -> StoreResult<()> {
        if matches!(self, Slot::Closed) {
            *self = Slot::Idle(open()?);
        }
        Ok(())
    }

    /// Takes the open batch off its connection.
    fn take_batch(&mut self) -> Option<(&Connection, Batch)> {
        match std::mem::replace(self, Slot::Closed) {
            Slot::Open(c, b) => {
                *self = Slot::Idle(c);
                self.conn().map(|c| (c, b))
            }
            other => {
                *self = other;
                None
            }
        }
    }

    /// After an I/O error the connection is not used again: the next holder opens a new
    /// one. Only called with no batch open.
    pub(super) fn drop_broken(&mut self, e: &StoreError) {
        if e.is_io() {
            self.disconnect();
        }
    }

    pub(super) fn disconnect(&mut self) {
        *self = Slot::Closed;
    }
}

impl<W: Queued> GroupWriter<W> {
    /// IMMEDIATE: a lock held by another process shows here, never half-way through a
    /// batch. It is waited for here, without blocking the thread, until the budget of the
    /// request that began waiting at `start` runs out.
    pub(super) async fn open_batch(&self, slot: &mut Slot, start: Instant) -> StoreResult<()> {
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

    /// `BEGIN IMMEDIATE` once, without waiting, and the batch it opens (on a connection
    /// with none open).
    pub(super) fn begin_batch(&self, slot: &mut Slot) -> StoreResult<()> {
        let Slot::Idle(conn) = std::mem::replace(slot, Slot::Closed) else { unreachable!("a batch is begun on a connection without one") };
        if let Err(e) = run(&conn, "BEGIN IMMEDIATE") {
            // After an I/O error the next holder starts on a new connection.
            if !e.is_io() {
                *slot = Slot::Idle(conn);
            }
            return Err(e);
        }
        let id = self.next_batch.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let changes_before = conn.total_changes();
        *slot = Slot::Open(
            conn,
            Batch { id, outcome: watch::channel(Outcome::Open).0, jobs: 0, opened: Instant::now(), committer: false, touched: Touched::default(), changes_before },
        );
        Ok(())
    }

    /// Called by every holder of the connection before it lets go: stores the queued
    /// writes, then leaves the open batch to its committer task while it is young and
    /// small, or commits it. `false`: queued writes are left for later (the file is locked
    /// by another process).
    pub(super) fn finish(self: &Arc<Self>, slot: &mut Slot) -> bool {
        let flushed = self.flush(slot);
        let Some(b) = slot.batch_mut() else { return flushed };
        // With an fsync at every commit (`COTEACH_SYNC=full`), every batch commits on its
        // committer task, which waits for the fsync on a blocking thread: in-line, the
        // runtime's thread (the only one on a pinned server) would wait for it, and no
        // request could even be read meanwhile, so the next batch would only begin to
        // gather afterwards.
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
                    if slot.batch().is_some_and(|b| b.id == batch) {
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

    pub(super) fn commit_batch(&self, slot: &mut Slot) {
        let Some((conn, mut b)) = slot.take_batch() else { return };
        // The touched participants' rows as they are about to be committed.
        let rows = self.cache.read_again(conn, &mut b.touched);
        // Rows changed in savepoints rolled back count too: the counter may move for nothing,
        // never stay for a change.
        let changed = conn.total_changes() != b.changes_before;
        match run(conn, "COMMIT") {
            Ok(()) => {
                // Before anyone hears of the commit: their next request must not find the
                // rows as they were, nor an experimenter's figure cached before it.
                self.cache.committed(&b.touched, rows);
                if changed {
                    self.counters.changed();
                }
                self.counters.committed(b.jobs);
                b.outcome.send_replace(Outcome::Committed);
            }
            Err(e) => {
                tracing::error!(err = %e, jobs = b.jobs, "a batch of writes failed to commit; all of it is rolled back");
                let full = matches!(e, StoreError::Full(_));
                let _ = run(conn, "ROLLBACK");
                slot.drop_broken(&e);
                self.counters.lost();
                b.outcome.send_replace(Outcome::Lost { full });
            }
        }
    }

    /// `commit_batch` on a blocking thread, the connection held throughout: requests go on
    /// meanwhile, their writes queue for the next batch.
    async fn commit_on_blocking_thread(self: &Arc<Self>, mut slot: OwnedMutexGuard<Slot>) -> OwnedMutexGuard<Slot> {
        let writer = self.clone();
        blocking(move || {
            writer.commit_batch(&mut slot);
            slot
        })
        .await
    }

    /// Rolls the open batch back: every job in it is answered `BatchLost`.
    pub(super) fn lose_batch(&self, slot: &mut Slot) {
        let Some((conn, b)) = slot.take_batch() else { return };
        tracing::error!(jobs = b.jobs, "a write failed in a way that undoes its transaction; the whole batch is rolled back");
        // SQLite may have rolled back already (a full disk does); that is the same end.
        let _ = run(conn, "ROLLBACK");
        self.counters.lost();
        b.outcome.send_replace(Outcome::Lost { full: false });
    }
}

/// Waits until batch `batch` has committed (or was lost).
pub(super) async fn wait_outcome<W: Queued>(writer: &Arc<GroupWriter<W>>, batch: u64, mut outcome: watch::Receiver<Outcome>) -> StoreResult<()> {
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
                    if slot.batch().is_some_and(|b| b.id == batch) {
                        tracing::debug!(batch, "a batch left open was committed by a job waiting for it");
                        writer.counters.late_commit();
                        writer.commit_batch(&mut slot);
                    }
                    writer.release(slot);
                })
                .await;
            }
        }
    }
}
