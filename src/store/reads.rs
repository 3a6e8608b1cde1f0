//! The reads of the study's rows, on read-only rusqlite connections of their own (WAL lets
//! them read while the writer writes).
//!
//! - A participant's point reads (who a token is, a game, its turns, the demonstrations
//!   watched, the questionnaire's order) run in-line, on the request's own thread. A hand-off
//!   to a connection thread and back is two context switches on a server pinned to one core,
//!   dearer than a keyed lookup in the page cache; these reads are short and never wait for a
//!   lock in WAL mode, so they run where the request runs. One that fails in-line (a busy
//!   file during WAL recovery, an I/O error) runs again on a blocking thread, where it may
//!   wait out the busy timeout without holding up the runtime.
//! - The experimenter's reads (whole tables for the dashboard, the lists and the monitor)
//!   run on a blocking thread, one at a time on a connection of their own, so that they
//!   never hold up a request's thread and never take more than one connection's worth of
//!   the machine from the participants.

use super::tasks::blocking;
use super::{StoreError, StoreResult};
use rusqlite::{Connection, OpenFlags};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// The longest an in-line read blocks its thread on a busy file before it is handed to a
/// blocking thread (only WAL recovery makes a reader wait at all).
const IN_LINE_BUSY: Duration = Duration::from_millis(20);
/// Connections kept for reuse: one per runtime thread reading at the same moment.
const KEPT: usize = 4;

#[derive(Debug)]
pub(super) struct Reads {
    path: PathBuf,
    /// How long a read off the request's thread waits for a busy file (the store's busy
    /// timeout).
    patience: Duration,
    /// The in-line connections not in use.
    idle: Mutex<Vec<Connection>>,
    /// The experimenter's connection, opened at their first read.
    experimenter: Arc<tokio::sync::Mutex<Option<Connection>>>,
}

fn open(path: &Path, busy: Duration) -> rusqlite::Result<Connection> {
    let conn = Connection::open_with_flags(path, OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX)?;
    conn.busy_timeout(busy)?;
    conn.set_prepared_statement_cache_capacity(32);
    super::engine::configure_connection(&conn)?;
    Ok(conn)
}

impl Reads {
    pub(super) fn new(path: &Path, patience: Duration) -> Reads {
        Reads { path: path.to_path_buf(), patience, idle: Mutex::new(Vec::new()), experimenter: Default::default() }
    }

    /// An in-line reader's connection.
    pub(super) fn open_in_line(&self) -> rusqlite::Result<Connection> {
        open(&self.path, IN_LINE_BUSY)
    }

    /// A participant's point read: `read` in-line on a kept connection, or on a blocking
    /// thread when that fails.
    pub(super) async fn point<T, F>(&self, what: &'static str, read: F) -> StoreResult<T>
    where
        T: Send + 'static,
        F: Fn(&Connection) -> rusqlite::Result<T> + Send + 'static,
    {
        if let Some(v) = self.in_line(what, &read) {
            return Ok(v);
        }
        let (path, patience) = (self.path.clone(), self.patience);
        blocking(move || read(&open(&path, patience)?)).await.map_err(StoreError::from)
    }

    /// `read` on a connection of its own; `None` when it failed (the caller reads on a
    /// blocking thread instead, which names the error).
    fn in_line<T>(&self, what: &'static str, read: &impl Fn(&Connection) -> rusqlite::Result<T>) -> Option<T> {
        let kept = self.idle.lock().expect("in-line readers").pop();
        let conn = match kept.map(Ok).unwrap_or_else(|| self.open_in_line()) {
            Ok(c) => c,
            Err(e) => {
                tracing::debug!(what, err = %e, "an in-line read could not open; read on a blocking thread");
                return None;
            }
        };
        match read(&conn) {
            Ok(v) => {
                let mut idle = self.idle.lock().expect("in-line readers");
                if idle.len() < KEPT {
                    idle.push(conn);
                }
                Some(v)
            }
            // The connection is dropped: a new one starts clean.
            Err(e) => {
                tracing::debug!(what, err = %e, "an in-line read failed; read on a blocking thread");
                None
            }
        }
    }

    /// An experimenter's read, on their connection on a blocking thread; reads asked for
    /// meanwhile wait their turn without holding a thread.
    pub(super) async fn experimenter<T, F>(&self, read: F) -> StoreResult<T>
    where
        T: Send + 'static,
        F: FnOnce(&Connection) -> rusqlite::Result<T> + Send + 'static,
    {
        let mut held = self.experimenter.clone().lock_owned().await;
        let (path, patience) = (self.path.clone(), self.patience);
        blocking(move || {
            let conn = match held.take() {
                Some(c) => c,
                None => open(&path, patience)?,
            };
            let r = read(&conn);
            // After a failure a new connection starts clean.
            if r.is_ok() {
                *held = Some(conn);
            }
            r
        })
        .await
        .map_err(StoreError::from)
    }

    /// Closes the kept connections (before the file is closed for good).
    pub(super) async fn close(&self) {
        self.idle.lock().expect("in-line readers").clear();
        *self.experimenter.lock().await = None;
    }
}
