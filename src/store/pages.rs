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
}
