//! SQLite called in-line, on the request's own thread, for the point reads of the
//! participants' hot path (who a token is, a game, its turns, the demonstrations watched).
//!
//! Each sqlx statement is a round trip to the connection's own thread: on a server pinned to
//! one core that is two context switches, which cost more than the read itself (a keyed
//! lookup in the page cache takes microseconds). These reads are short and never wait for
//! a lock in WAL mode, so they run where the request runs. Anything that misses here (a
//! busy file, an I/O error) is read again through the sqlx pool, which waits on its own
//! thread and names the error as every other read does.

use super::{GameRow, Json, ParticipantRow, TurnRow};
use crate::study::Stage;
use rusqlite::{Connection, OpenFlags, Row};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The longest an in-line read blocks its thread on a busy file before it is handed to the
/// pool (only WAL recovery makes a reader wait at all).
const BUSY_MS: u64 = 20;
/// Connections kept for reuse: one per runtime thread reading at the same moment.
const KEPT: usize = 4;

#[derive(Debug)]
pub(super) struct InlineReads {
    path: PathBuf,
    idle: Mutex<Vec<Connection>>,
}

impl InlineReads {
    pub(super) fn new(path: &Path) -> InlineReads {
        InlineReads { path: path.to_path_buf(), idle: Mutex::new(Vec::new()) }
    }

    pub(super) fn open(&self) -> rusqlite::Result<Connection> {
        let conn = Connection::open_with_flags(&self.path, OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX)?;
        conn.busy_timeout(std::time::Duration::from_millis(BUSY_MS))?;
        conn.set_prepared_statement_cache_capacity(32);
        super::engine::configure_connection(&conn)?;
        Ok(conn)
    }

    /// `f` on a connection of its own; `None` when it failed (the caller reads through the
    /// pool instead).
    pub(super) fn read<T>(&self, what: &'static str, f: impl FnOnce(&Connection) -> rusqlite::Result<T>) -> Option<T> {
        let kept = self.idle.lock().expect("inline readers").pop();
        let conn = match kept.map(Ok).unwrap_or_else(|| self.open()) {
            Ok(c) => c,
            Err(e) => {
                tracing::debug!(what, err = %e, "an in-line read could not open; read through the pool");
                return None;
            }
        };
        match f(&conn) {
            Ok(v) => {
                let mut idle = self.idle.lock().expect("inline readers");
                if idle.len() < KEPT {
                    idle.push(conn);
                }
                Some(v)
            }
            // The connection is dropped: a new one starts clean.
            Err(e) => {
                tracing::debug!(what, err = %e, "an in-line read failed; read through the pool");
                None
            }
        }
    }

    /// Closes the kept connections (before the file is closed for good).
    pub(super) fn close(&self) {
        self.idle.lock().expect("inline readers").clear();
    }
}

fn json<T: serde::de::DeserializeOwned>(row: &Row, col: &str) -> rusqlite::Result<Json<T>> {
    let text: String = row.get(col)?;
    serde_json::from_str(&text).map(Json).map_err(|e| rusqlite::Error::FromSqlConversionFailure(0, rusqlite::types::Type::Text, Box::new(e)))
}

pub(super) fn participant(row: &Row) -> rusqlite::Result<ParticipantRow> {
    let stage: String = row.get("stage")?;
    Ok(ParticipantRow {
        id: row.get("id")?,
        code: row.get("code")?,
        condition: row.get("condition")?,
        latin_row: row.get("latin_row")?,
        round_order: json(row, "round_order")?,
        option_seed: row.get("option_seed")?,
        stage: Stage::parse(&stage).ok_or_else(|| rusqlite::Error::InvalidColumnType(0, format!("stage {stage:?}"), rusqlite::types::Type::Text))?,
        round: row.get("round")?,
        demographics: row.get("demographics")?,
        simulated: row.get("simulated")?,
        excluded: row.get("excluded")?,
        exclusion_reason: row.get("exclusion_reason")?,
        completion_code: row.get("completion_code")?,
        created_at: row.get("created_at")?,
        last_seen_at: row.get("last_seen_at")?,
        completed_at: row.get("completed_at")?,
        study_version: row.get("study_version")?,
        phase: row.get("phase")?,
    })
}

pub(super) fn game(row: &Row) -> rusqlite::Result<GameRow> {
    Ok(GameRow {
        id: row.get("id")?,
        participant_id: row.get("participant_id")?,
        round: row.get("round")?,
        configuration: row.get("configuration")?,
        counts: json(row, "counts")?,
        steps_left: row.get("steps_left")?,
        turn: row.get("turn")?,
        score: row.get("score")?,
        done: row.get("done")?,
        started_at: row.get("started_at")?,
        state_shown_at: row.get("state_shown_at")?,
        finished_at: row.get("finished_at")?,
        optimal_score: row.get("optimal_score")?,
        performance_ratio: row.get("performance_ratio")?,
        human_idle_share: row.get("human_idle_share")?,
        robot_idle_share: row.get("robot_idle_share")?,
        concurrent_share: row.get("concurrent_share")?,
        collisions: row.get("collisions")?,
        mean_decision_ms: row.get("mean_decision_ms")?,
    })
}

pub(super) fn turn(row: &Row) -> rusqlite::Result<TurnRow> {
    Ok(TurnRow {
        game_id: row.get("game_id")?,
        turn: row.get("turn")?,
        counts_before: json(row, "counts_before")?,
        steps_left_before: row.get("steps_left_before")?,
        human: row.get("human")?,
        robot: row.get("robot")?,
        collision: row.get("collision")?,
        reward: row.get("reward")?,
        score: row.get("score")?,
        shown_at: row.get("shown_at")?,
        received_at: row.get("received_at")?,
        decision_ms: row.get("decision_ms")?,
        answer: row.get("answer")?,
        counts_after: json(row, "counts_after")?,
        steps_left_after: row.get("steps_left_after")?,
        done_after: row.get("done_after")?,
    })
}
