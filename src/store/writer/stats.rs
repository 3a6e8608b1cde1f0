//! What the group commit has done so far, for the benchmark and the shutdown log line.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// Counters of the group commit.
#[derive(Debug, Default, Clone, Copy)]
pub struct WriterStats {
    pub batches_committed: u64,
    pub jobs_committed: u64,
    pub batches_lost: u64,
    /// Batches committed by a job that waited for them past its patience (their committer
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

/// The counters as they go, bumped without a lock by whoever did the work.
#[derive(Debug, Default)]
pub(super) struct Counters {
    batches_committed: AtomicU64,
    jobs_committed: AtomicU64,
    batches_lost: AtomicU64,
    late_commits: AtomicU64,
    checkpoints: AtomicU64,
    checkpoint_us: AtomicU64,
    longest_checkpoint_us: AtomicU64,
    copy_us: AtomicU64,
    /// Batches committed that changed a row: the change counter (`Store::changes`).
    changes: AtomicU64,
}

fn micros(d: Duration) -> u64 {
    d.as_micros() as u64
}

impl Counters {
    pub(super) fn committed(&self, jobs: usize) {
        self.batches_committed.fetch_add(1, Ordering::Relaxed);
        self.jobs_committed.fetch_add(jobs as u64, Ordering::Relaxed);
    }

    pub(super) fn changed(&self) {
        // Release: whoever reads the new count also sees what the commit wrote.
        self.changes.fetch_add(1, Ordering::Release);
    }

    pub(super) fn changes(&self) -> u64 {
        self.changes.load(Ordering::Acquire)
    }

    pub(super) fn lost(&self) {
        self.batches_lost.fetch_add(1, Ordering::Relaxed);
    }

    pub(super) fn late_commit(&self) {
        self.late_commits.fetch_add(1, Ordering::Relaxed);
    }

    pub(super) fn checkpointed(&self, took: Duration) {
        self.checkpoints.fetch_add(1, Ordering::Relaxed);
        self.checkpoint_us.fetch_add(micros(took), Ordering::Relaxed);
        self.longest_checkpoint_us.fetch_max(micros(took), Ordering::Relaxed);
    }

    pub(super) fn copied(&self, took: Duration) {
        self.copy_us.fetch_add(micros(took), Ordering::Relaxed);
    }

    pub(super) fn stats(&self) -> WriterStats {
        let us = |a: &AtomicU64| Duration::from_micros(a.load(Ordering::Relaxed));
        WriterStats {
            batches_committed: self.batches_committed.load(Ordering::Relaxed),
            jobs_committed: self.jobs_committed.load(Ordering::Relaxed),
            batches_lost: self.batches_lost.load(Ordering::Relaxed),
            late_commits: self.late_commits.load(Ordering::Relaxed),
            checkpoints: self.checkpoints.load(Ordering::Relaxed),
            checkpoint_time: us(&self.checkpoint_us),
            longest_checkpoint: us(&self.longest_checkpoint_us),
            copy_time: us(&self.copy_us),
        }
    }
}
