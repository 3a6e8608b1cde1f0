//! Checkpoints: the WAL copied into the database once it holds `CHECKPOINT_PAGES`, in two
//! steps, so that writes wait for as little of it as can be.
//!
//! First the copier copies the WAL beside the writer, on a connection of its own: writes go
//! on, their frames land after the ones it copies. Then what they wrote meanwhile (a few
//! batches) is copied on the writer's own connection, held throughout, with no batch open
//! (SQLite refuses a checkpoint inside a transaction): no write lands during that one, so
//! the WAL is copied whole and the next batch starts it again from the beginning. A copy
//! beside the writer alone never catches up with the writes; a copy holding the writer
//! alone keeps every write waiting for the whole copy and its two fsyncs.

use super::batch::Slot;
use super::{GroupWriter, Queued, open_base};
use crate::store::error::StoreResult;
use rusqlite::Connection;
use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicI32, AtomicU8, Ordering};
use std::time::{Duration, Instant};
use tokio::sync::OwnedMutexGuard;

/// The WAL is copied into the database once it holds this many pages (SQLite's own
/// automatic checkpoint's default, about 4 MB).
const CHECKPOINT_PAGES: i32 = 1000;

/// Where the checkpoint of a full WAL stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
enum Step {
    /// No checkpoint under way.
    Idle = 0,
    /// The copier copies the WAL beside the writer.
    Copying = 1,
    /// The copy is done: the next holder that lets the connection go with no batch open
    /// copies what was written meanwhile, holding the writer.
    Copied = 2,
}

impl Step {
    fn of(v: u8) -> Step {
        match v {
            0 => Step::Idle,
            1 => Step::Copying,
            _ => Step::Copied,
        }
    }
}

/// What a holder letting the connection go starts.
enum Due {
    CopyBeside,
    CopyTheRest,
}

pub(super) struct Checkpoints {
    /// Pages in the WAL after the last commit, as SQLite's WAL hook tells, and 0 once a
    /// checkpoint has copied them.
    wal_pages: Arc<AtomicI32>,
    /// A `Step`. Moved on by the holder of the writer connection (from `Idle` and from
    /// `Copied`) and by the copier (from `Copying`), so no two ever move it at once.
    step: AtomicU8,
    /// The copier's connection (opened at the first copy, used on a blocking thread only).
    copier: Mutex<Option<Connection>>,
}

impl Default for Checkpoints {
    fn default() -> Self {
        Checkpoints { wal_pages: Arc::default(), step: AtomicU8::new(Step::Idle as u8), copier: Mutex::new(None) }
    }
}

impl Checkpoints {
    /// The writer connection tells its WAL's size after each commit, in place of SQLite's
    /// automatic checkpoint (itself a WAL hook).
    pub(super) fn watch(&self, conn: &mut Connection) -> rusqlite::Result<()> {
        let pages = self.wal_pages.clone();
        conn.wal_hook(Some(move |_: &mut rusqlite::hooks::Wal, n: std::ffi::c_int| {
            pages.store(n, Ordering::Relaxed);
            Ok(())
        }))
    }

    fn step(&self) -> Step {
        Step::of(self.step.load(Ordering::Relaxed))
    }

    fn set(&self, s: Step) {
        self.step.store(s as u8, Ordering::Relaxed);
    }

    /// The step a holder letting the connection go starts, if one is due; `batch_open`:
    /// whether it leaves a batch open.
    fn due(&self, batch_open: bool) -> Option<Due> {
        match self.step() {
            Step::Idle if self.wal_pages.load(Ordering::Relaxed) >= CHECKPOINT_PAGES => {
                self.set(Step::Copying);
                Some(Due::CopyBeside)
            }
            Step::Copied if !batch_open => {
                self.set(Step::Idle);
                // The next commit tells the WAL's size again (all of it, if a reader's
                // snapshot kept part of it from being copied).
                self.wal_pages.store(0, Ordering::Relaxed);
                Some(Due::CopyTheRest)
            }
            _ => None,
        }
    }

    fn copier(&self) -> std::sync::MutexGuard<'_, Option<Connection>> {
        self.copier.lock().expect("copier lock")
    }

    /// Closes the copier's connection, once a copy under way is done (it holds the lock):
    /// SQLite removes the WAL when the file's last connection closes.
    pub(super) fn close(&self) {
        *self.copier() = None;
    }
}

/// Copies the WAL into the database (PASSIVE: a reader's snapshot is never waited for;
/// what it still needs is copied by a later checkpoint), and how long that took.
fn checkpoint_on(conn: &Connection) -> StoreResult<Duration> {
    let started = Instant::now();
    conn.query_row("PRAGMA wal_checkpoint(PASSIVE)", [], |_| Ok(()))?;
    Ok(started.elapsed())
}

impl<W: Queued> GroupWriter<W> {
    /// `release`'s part: starts the checkpoint step that is due, if any. `None`: the
    /// connection went to the second step, which lets it go when done.
    pub(super) fn checkpoint_on_release(self: &Arc<Self>, mut slot: OwnedMutexGuard<Slot>) -> Option<OwnedMutexGuard<Slot>> {
        let Ok(rt) = tokio::runtime::Handle::try_current() else { return Some(slot) };
        match self.checkpoints.due(slot.batch().is_some()) {
            None => Some(slot),
            Some(Due::CopyBeside) => {
                let writer = self.clone();
                rt.spawn_blocking(move || {
                    writer.copy_beside();
                    writer.checkpoints.set(Step::Copied);
                });
                Some(slot)
            }
            Some(Due::CopyTheRest) => {
                let writer = self.clone();
                rt.spawn_blocking(move || {
                    writer.copy_the_rest(&mut slot);
                    writer.release(slot);
                });
                None
            }
        }
    }

    /// The second step, holding the writer's connection.
    fn copy_the_rest(&self, slot: &mut Slot) {
        let Some(conn) = slot.conn() else { return };
        match checkpoint_on(conn) {
            Ok(took) => self.counters.checkpointed(took),
            Err(e) => {
                tracing::warn!(err = %e, "a checkpoint failed; the WAL is copied at the next one");
                slot.drop_broken(&e);
            }
        }
    }

    /// The first step, on the copier's connection. A failure is no harm: the second step,
    /// on the writer's connection, copies everything.
    fn copy_beside(&self) {
        let mut copier = self.checkpoints.copier();
        if copier.is_none() {
            match open_base(&self.options) {
                Ok(c) => *copier = Some(c),
                Err(e) => {
                    tracing::warn!(err = %e, "the WAL copier could not open the database; the writer copies it alone");
                    return;
                }
            }
        }
        let Some(conn) = copier.as_ref() else { return };
        match checkpoint_on(conn) {
            Ok(took) => self.counters.copied(took),
            Err(e) => {
                tracing::warn!(err = %e, "copying the WAL beside the writer failed; the writer copies it alone");
                if e.is_io() {
                    *copier = None;
                }
            }
        }
    }
}
