//! What a participant was shown and when: demonstrations served and played, the stages
//! entered, and the questionnaire's item order (migration 0004).

use super::{Store, StoreError, StoreResult, WriteTx, now};
use rusqlite::OptionalExtension;
use serde::Serialize;
use sqlx::FromRow;

/// When a demonstration of a round was first sent to the participant.
#[derive(Debug, Clone, FromRow, Serialize)]
pub struct ServeRow {
    pub participant_id: i64,
    pub round: i64,
    pub demonstration: i64,
    pub steps: i64,
    pub served_at: String,
}

/// One play of a demonstration; `ended_at` is `None` for a play left before its last step.
#[derive(Debug, Clone, FromRow, Serialize)]
pub struct PlayRow {
    pub id: i64,
    pub participant_id: i64,
    pub round: i64,
    pub demonstration: i64,
    pub started_at: String,
    pub ended_at: Option<String>,
    pub watched_ms: Option<i64>,
    pub speed: Option<f64>,
    pub complete: bool,
}

/// A stage the participant entered (round 0 outside the rounds' stages).
#[derive(Debug, Clone, FromRow, Serialize)]
pub struct StageEventRow {
    pub id: i64,
    pub participant_id: i64,
    pub stage: String,
    pub round: i64,
    pub entered_at: String,
}

/// A questionnaire item at its position in the order one participant saw.
#[derive(Debug, Clone, FromRow, Serialize)]
pub struct ItemOrderRow {
    pub participant_id: i64,
    pub position: i64,
    pub item_id: String,
}

const ITEM_ORDER_SQL: &str = "SELECT item_id FROM survey_item_orders WHERE participant_id = ? ORDER BY position";

impl Store {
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

    /// The demonstrations of a round served to a participant, in demonstration order.
    pub async fn serves_of(&self, participant_id: i64, round: i64) -> StoreResult<Vec<ServeRow>> {
        sqlx::query_as::<_, ServeRow>("SELECT * FROM demonstration_serves WHERE participant_id = ? AND round = ? ORDER BY demonstration")
            .bind(participant_id)
            .bind(round)
            .fetch_all(&self.read)
            .await
            .map_err(StoreError::from)
    }

    /// Every demonstration served, for the exports: by participant, round, demonstration.
    pub async fn demonstration_serves(&self) -> StoreResult<Vec<ServeRow>> {
        sqlx::query_as::<_, ServeRow>("SELECT * FROM demonstration_serves ORDER BY participant_id, round, demonstration").fetch_all(&self.read).await.map_err(StoreError::from)
    }

    /// The plays of one participant, in the order they started.
    pub async fn plays_of(&self, participant_id: i64) -> StoreResult<Vec<PlayRow>> {
        sqlx::query_as::<_, PlayRow>("SELECT * FROM demonstration_plays WHERE participant_id = ? ORDER BY id")
            .bind(participant_id)
            .fetch_all(&self.read)
            .await
            .map_err(StoreError::from)
    }

    /// Every play, for the exports, in the order they started (id).
    pub async fn demonstration_plays(&self) -> StoreResult<Vec<PlayRow>> {
        sqlx::query_as::<_, PlayRow>("SELECT * FROM demonstration_plays ORDER BY id").fetch_all(&self.read).await.map_err(StoreError::from)
    }

    /// The stages one participant entered, in order.
    pub async fn stage_events_of(&self, participant_id: i64) -> StoreResult<Vec<StageEventRow>> {
        sqlx::query_as::<_, StageEventRow>("SELECT * FROM stage_events WHERE participant_id = ? ORDER BY id")
            .bind(participant_id)
            .fetch_all(&self.read)
            .await
            .map_err(StoreError::from)
    }

    /// Every stage event, for the exports, in the order they happened (id).
    pub async fn stage_events(&self) -> StoreResult<Vec<StageEventRow>> {
        sqlx::query_as::<_, StageEventRow>("SELECT * FROM stage_events ORDER BY id").fetch_all(&self.read).await.map_err(StoreError::from)
    }

    /// The item ids in the order this participant was shown them; empty before the
    /// questionnaire was first served.
    pub async fn item_order(&self, participant_id: i64) -> StoreResult<Vec<String>> {
        if let Some(order) = self.inline.read("item_order", |c| c.prepare_cached(ITEM_ORDER_SQL)?.query_map([participant_id], |r| r.get(0))?.collect()) {
            return Ok(order);
        }
        sqlx::query_scalar(ITEM_ORDER_SQL).bind(participant_id).fetch_all(&self.read).await.map_err(StoreError::from)
    }

    /// Every participant's item order, for the exports: by participant, then position.
    pub async fn item_orders(&self) -> StoreResult<Vec<ItemOrderRow>> {
        sqlx::query_as::<_, ItemOrderRow>("SELECT * FROM survey_item_orders ORDER BY participant_id, position").fetch_all(&self.read).await.map_err(StoreError::from)
    }

    /// The participant holding a platform id, outside any transaction.
    pub async fn participant_by_platform_id(&self, prolific_pid: &str) -> StoreResult<Option<super::ParticipantRow>> {
        sqlx::query_as::<_, super::ParticipantRow>("SELECT p.* FROM platform_ids x JOIN participants p ON p.id = x.participant_id WHERE x.prolific_pid = ?")
            .bind(prolific_pid)
            .fetch_optional(&self.read)
            .await
            .map_err(StoreError::from)
    }

    /// The platform id a participant enrolled with, if any.
    pub async fn platform_id_of(&self, participant_id: i64) -> StoreResult<Option<String>> {
        let v: Option<Option<String>> =
            sqlx::query_scalar("SELECT prolific_pid FROM platform_ids WHERE participant_id = ?").bind(participant_id).fetch_optional(&self.read).await?;
        Ok(v.flatten())
    }
}

impl WriteTx {
    /// Records that the participant entered `stage` (of `round`) now.
    pub async fn insert_stage_event(&mut self, participant_id: i64, stage: &str, round: i64) -> StoreResult<()> {
        self.conn().prepare_cached(super::INSERT_STAGE_EVENT_SQL)?.execute((participant_id, stage, round, now()))?;
        Ok(())
    }

    pub async fn serve(&mut self, participant_id: i64, round: i64, demonstration: i64) -> StoreResult<Option<super::shown::ServeRow>> {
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

    /// Fixes a participant's item order the first time; later calls keep the stored one.
    /// Returns the order as stored.
    pub async fn fix_item_order(&mut self, participant_id: i64, order: &[String]) -> StoreResult<Vec<String>> {
        let stored = self.conn().prepare_cached(ITEM_ORDER_SQL)?.query_map([participant_id], |r| r.get(0))?.collect::<rusqlite::Result<Vec<String>>>()?;
        if !stored.is_empty() {
            return Ok(stored);
        }
        let mut q = self.conn().prepare_cached("INSERT INTO survey_item_orders (participant_id, position, item_id) VALUES (?, ?, ?)")?;
        for (i, item) in order.iter().enumerate() {
            q.execute((participant_id, i as i64, item))?;
        }
        Ok(order.to_vec())
    }
}
