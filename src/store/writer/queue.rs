//! The writes queued for whoever holds the connection next (the turns). A turn never waits
//! for the connection itself: it joins the queue, and the holder of the moment stores
//! every queued write in its batch before it lets go; a turn that finds the connection free
//! stores the queue itself.

use super::batch::{Outcome, Slot, wait_outcome};
use super::{GroupWriter, Queued};
use crate::store::error::{StoreError, StoreResult};
use crate::store::tasks::detached;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Instant;
use tokio::sync::{oneshot, watch};

/// Which batch holds a queued write (its id and outcome), or why none does.
type Holder = StoreResult<(u64, watch::Receiver<Outcome>)>;
/// Where a queued write hears it.
type Stored = oneshot::Sender<Holder>;

/// A write queued for the next flush.
struct Pending<W> {
    id: u64,
    write: W,
    stored: Stored,
}

pub(super) struct Queue<W> {
    pending: Mutex<Vec<Pending<W>>>,
    next: AtomicU64,
}

impl<W> Default for Queue<W> {
    fn default() -> Self {
        Queue { pending: Mutex::new(Vec::new()), next: AtomicU64::new(1) }
    }
}

impl<W> Queue<W> {
    fn pending(&self) -> MutexGuard<'_, Vec<Pending<W>>> {
        self.pending.lock().expect("queue lock")
    }

    fn push(&self, write: W) -> (u64, oneshot::Receiver<Holder>) {
        let (stored, told) = oneshot::channel();
        let id = self.next.fetch_add(1, Ordering::Relaxed);
        self.pending().push(Pending { id, write, stored });
        (id, told)
    }

    /// Takes a write back that is still queued.
    fn withdraw(&self, id: u64) {
        self.pending().retain(|p| p.id != id);
    }

    fn take_all(&self) -> Vec<Pending<W>> {
        std::mem::take(&mut *self.pending())
    }

    /// Writes taken but not stored go back to the head of the queue, before the ones
    /// queued since.
    fn put_back(&self, taken: Vec<Pending<W>>) {
        let mut pending = self.pending();
        let later = std::mem::replace(&mut *pending, taken);
        pending.extend(later);
    }

    pub(super) fn is_empty(&self) -> bool {
        self.pending().is_empty()
    }
}

impl<W: Queued> GroupWriter<W> {
    /// Stores a write in the open batch, with the writes of others queued meanwhile, and
    /// waits until that batch has committed. `StoreError::StaleTurn` (or `Conflict`): the
    /// write was refused alone. `since`: when the request began waiting.
    pub(in crate::store) async fn write_queued(self: &Arc<Self>, write: W, since: Instant) -> StoreResult<()> {
        let (id, told) = self.queue.push(write);
        // Nobody holds the connection: this request stores what is queued. Otherwise the
        // holder does on its way out (`release`).
        if let Ok(mut slot) = self.slot.clone().try_lock_owned() {
            if slot.batch().is_some() {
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
                        tracing::debug!(err = %e, "no batch could be opened for the queued writes");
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
                self.queue.withdraw(id);
                return Err(StoreError::timed_out());
            }
        };
        wait_outcome(self, batch, outcome).await
    }

    /// Stores every queued write in the open batch; each queued request hears which batch
    /// holds its write, or why not. A batch is opened only when the file is not locked by
    /// another process (else the writes wait for the next job, which waits for the lock).
    pub(super) fn flush(&self, slot: &mut Slot) -> bool {
        let queued = self.queue.take_all();
        if queued.is_empty() {
            return true;
        }
        if slot.batch().is_none() {
            let opened = self.prepare(slot, Instant::now()).and_then(|()| self.begin_batch(slot));
            if let Err(e) = opened {
                if e.is_busy() {
                    // Locked by another process: back in the queue, for the next job (which
                    // waits for the lock) or their own budget, whichever comes first.
                    self.queue.put_back(queued);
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
        let failed = {
            let Some((conn, batch)) = slot.open_mut() else { unreachable!("a batch is open for the queued writes") };
            loop {
                let Some(p) = queued.next() else { break None };
                match p.write.store(conn) {
                    Ok(()) => {
                        batch.jobs += 1;
                        batch.touched.participant(p.write.participant());
                        let _ = p.stored.send(Ok((batch.id, batch.outcome.subscribe())));
                    }
                    // Refused alone (SQLite undid that statement only): only that one hears it.
                    Err(e @ (StoreError::StaleTurn | StoreError::Conflict(_))) => {
                        let _ = p.stored.send(Err(e));
                    }
                    Err(e) => break Some((e, p)),
                }
            }
        };
        if let Some((e, p)) = failed {
            // A full disk or worse: the transaction may be gone, so all of it is.
            let full = matches!(e, StoreError::Full(_));
            tracing::error!(err = %e, "a queued write could not be stored; its batch is rolled back");
            self.lose_batch(slot);
            for p in std::iter::once(p).chain(queued) {
                let _ = p.stored.send(Err(StoreError::BatchLost { full }));
            }
        }
        true
    }
}
