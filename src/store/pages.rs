//! When the page of a participant's stage was first shown (table `stage_pages`): the stage's
//! time on the page starts there rather than when the step before it was answered.

use super::time::now;
use super::{Store, StoreResult};
use crate::study::Stage;
use rusqlite::OptionalExtension;

const SHOWN_SQL: &str = "SELECT shown_at FROM stage_pages WHERE participant_id = ? AND stage = ? AND round = ?";

impl Store {
    /// Records that the page of `stage` (of `round`; 0 outside the rounds) was shown now, the
    /// first time only: a reload or a second tab keeps the first time, and writes nothing.
    pub async fn page_shown(&self, participant_id: i64, stage: Stage, round: i64) -> StoreResult<()> {
        let round = if stage.has_round() { round } else { 0 };
        let seen: Option<String> = self.reads.point("page shown", move |c| c.prepare_cached(SHOWN_SQL)?.query_row((participant_id, stage, round), |r| r.get(0)).optional()).await?;
        if seen.is_some() {
            return Ok(());
        }
        let tx = self.begin().await?;
        tx.conn().prepare_cached("INSERT OR IGNORE INTO stage_pages (participant_id, stage, round, shown_at) VALUES (?, ?, ?, ?)")?.execute((
            participant_id,
            stage,
            round,
            now(),
        ))?;
        tx.commit().await
    }

    /// Records that the page of `stage` was first painted in the browser now (the first
    /// report only). A page that was not sent through the server's HTML (an API client) has
    /// no shown time: it gets this one as both.
    pub async fn page_painted(&self, participant_id: i64, stage: Stage, round: i64) -> StoreResult<()> {
        let round = if stage.has_round() { round } else { 0 };
        let tx = self.begin().await?;
        let at = now();
        tx.conn().prepare_cached("INSERT OR IGNORE INTO stage_pages (participant_id, stage, round, shown_at) VALUES (?, ?, ?, ?)")?.execute((participant_id, stage, round, &at))?;
        tx.conn().prepare_cached("UPDATE stage_pages SET painted_at = ? WHERE participant_id = ? AND stage = ? AND round = ? AND painted_at IS NULL")?.execute((
            &at,
            participant_id,
            stage,
            round,
        ))?;
        tx.commit().await
    }
}
