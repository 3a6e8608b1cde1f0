//! What a participant was shown of a round's teaching (tables `demonstration_views`,
//! `demonstration_serves`, `demonstration_plays`): the demonstrations served (with when),
//! each play of one, and the ones watched to their end (or the score sheet read).

use super::time::now;
use super::{Store, StoreResult, WriteTx};
use rusqlite::OptionalExtension;

/// When a demonstration of a round was first sent to the participant.
#[derive(Debug, Clone)]
pub struct ServeRow {
    pub participant_id: i64,
    pub round: i64,
    pub demonstration: i64,
    pub steps: i64,
    pub served_at: String,
}

const VIEWS_SQL: &str = "SELECT demonstration FROM demonstration_views WHERE participant_id = ? AND round = ? ORDER BY demonstration";

impl Store {
    /// The demonstrations of a round watched to their end (and the score sheet's marker),
    /// in order.
    pub async fn views(&self, participant_id: i64, round: i64) -> StoreResult<Vec<i64>> {
        self.reads.point("views", move |c| c.prepare_cached(VIEWS_SQL)?.query_map((participant_id, round), |r| r.get(0))?.collect()).await
    }

    /// Records the first time each demonstration `(index, steps)` of a round was served;
    /// later serves keep the first time, all of them or none.
    pub async fn record_serves(&self, participant_id: i64, round: i64, demonstrations: &[(i64, i64)]) -> StoreResult<()> {
        if demonstrations.is_empty() {
            return Ok(());
        }
        let at = now();
        // Several statements: a savepoint job, so that a failure leaves none of them.
        let tx = self.begin().await?;
        {
            let mut q = tx.conn().prepare_cached("INSERT OR IGNORE INTO demonstration_serves (participant_id, round, demonstration, steps, served_at) VALUES (?, ?, ?, ?, ?)")?;
            for &(d, steps) in demonstrations {
                q.execute((participant_id, round, d, steps, &at))?;
            }
        }
        tx.commit().await
    }
}

impl WriteTx {
    pub async fn record_view(&mut self, participant_id: i64, round: i64, demonstration: i64) -> StoreResult<()> {
        self.conn().prepare_cached("INSERT OR IGNORE INTO demonstration_views (participant_id, round, demonstration, viewed_at) VALUES (?, ?, ?, ?)")?.execute((
            participant_id,
            round,
            demonstration,
            now(),
        ))?;
        Ok(())
    }

    /// When a demonstration was first served, if it was.
    pub async fn serve(&mut self, participant_id: i64, round: i64, demonstration: i64) -> StoreResult<Option<ServeRow>> {
        let found = self
            .conn()
            .prepare_cached("SELECT participant_id, round, demonstration, steps, served_at FROM demonstration_serves WHERE participant_id = ? AND round = ? AND demonstration = ?")?
            .query_row((participant_id, round, demonstration), |r| {
                Ok(ServeRow { participant_id: r.get(0)?, round: r.get(1)?, demonstration: r.get(2)?, steps: r.get(3)?, served_at: r.get(4)? })
            })
            .optional()?;
        Ok(found)
    }

    /// A play of a demonstration starts now; returns its id.
    pub async fn start_play(&mut self, participant_id: i64, round: i64, demonstration: i64, speed: Option<f64>) -> StoreResult<i64> {
        Ok(self
            .conn()
            .prepare_cached("INSERT INTO demonstration_plays (participant_id, round, demonstration, started_at, speed) VALUES (?, ?, ?, ?, ?) RETURNING id")?
            .query_row((participant_id, round, demonstration, now(), speed), |r| r.get(0))?)
    }

    /// Ends the participant's latest open play of a demonstration (starting one now when
    /// none is open); `complete` when it ran from the first step to the last at a normal speed.
    pub async fn end_play(&mut self, participant_id: i64, round: i64, demonstration: i64, watched_ms: Option<i64>, speed: Option<f64>, complete: bool) -> StoreResult<()> {
        let open: Option<i64> = self
            .conn()
            .prepare_cached("SELECT id FROM demonstration_plays WHERE participant_id = ? AND round = ? AND demonstration = ? AND ended_at IS NULL ORDER BY id DESC LIMIT 1")?
            .query_row((participant_id, round, demonstration), |r| r.get(0))
            .optional()?;
        let id = match open {
            Some(id) => id,
            None => self.start_play(participant_id, round, demonstration, speed).await?,
        };
        self.conn().prepare_cached("UPDATE demonstration_plays SET ended_at = ?, watched_ms = ?, speed = COALESCE(?, speed), complete = ? WHERE id = ?")?.execute((
            now(),
            watched_ms,
            speed,
            complete,
            id,
        ))?;
        Ok(())
    }
}
