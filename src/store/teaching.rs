//! What a participant was shown of a round's teaching (tables `demonstration_views`,
//! `demonstration_serves`, `demonstration_plays`): the demonstrations served (with when),
//! each play of one as its start and end events arrived, and the ones watched to their end
//! (or the score sheet read).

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

/// A play of a demonstration: the server's times of its start and end events, what the end
/// event said, and whether it counts as watching.
#[derive(Debug, Clone, PartialEq)]
pub struct PlayRow {
    pub id: i64,
    pub demonstration: i64,
    pub started_at: String,
    /// `None` while no end event arrived.
    pub ended_at: Option<String>,
    /// The end event said the play reached the last step; `None` without an end event.
    pub reached_end: Option<bool>,
    /// The player's own count of the time it ran, pauses not counted.
    pub watched_ms: Option<i64>,
    /// The fastest speed of the play, as the player reported it.
    pub speed: Option<f64>,
    /// Another play started before this one ended.
    pub replaced_at: Option<String>,
    pub complete: bool,
}

impl PlayRow {
    /// Started, and neither ended nor replaced: the play an end event belongs to.
    pub fn is_open(&self) -> bool {
        self.ended_at.is_none() && self.replaced_at.is_none()
    }

    fn read(r: &rusqlite::Row<'_>) -> rusqlite::Result<PlayRow> {
        Ok(PlayRow {
            id: r.get(0)?,
            demonstration: r.get(1)?,
            started_at: r.get(2)?,
            ended_at: r.get(3)?,
            reached_end: r.get(4)?,
            watched_ms: r.get(5)?,
            speed: r.get(6)?,
            replaced_at: r.get(7)?,
            complete: r.get(8)?,
        })
    }
}

/// What an end event records of its play.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlayEnd<'a> {
    pub ended_at: &'a str,
    pub reached_end: bool,
    pub watched_ms: Option<i64>,
    pub speed: Option<f64>,
    pub complete: bool,
}

const VIEWS_SQL: &str = "SELECT demonstration FROM demonstration_views WHERE participant_id = ? AND round = ? ORDER BY demonstration";
const PLAY_COLUMNS: &str = "id, demonstration, started_at, ended_at, reached_end, watched_ms, speed, replaced_at, complete";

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
    /// The random control's draw of a round (table `random_draws`): its seed and the drawn
    /// contexts' counts, in the order shown. Kept once: a draw is never drawn again.
    pub async fn record_random_draw(&mut self, participant_id: i64, round: i64, seed: i64, contexts: &[Vec<u8>]) -> StoreResult<()> {
        let contexts = super::types::to_json(contexts);
        self.conn().prepare_cached("INSERT OR IGNORE INTO random_draws (participant_id, round, seed, contexts) VALUES (?, ?, ?, ?)")?.execute((
            participant_id,
            round,
            seed,
            contexts,
        ))?;
        Ok(())
    }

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

    /// A play of a demonstration starts at `at`; returns its id. Every play of the round
    /// still open is replaced: the player shows one demonstration at a time, so each
    /// demonstration's play runs on its own stretch of the clock.
    pub async fn start_play(&mut self, participant_id: i64, round: i64, demonstration: i64, speed: Option<f64>, at: &str) -> StoreResult<i64> {
        self.conn()
            .prepare_cached("UPDATE demonstration_plays SET replaced_at = ? WHERE participant_id = ? AND round = ? AND ended_at IS NULL AND replaced_at IS NULL")?
            .execute((at, participant_id, round))?;
        Ok(self
            .conn()
            .prepare_cached("INSERT INTO demonstration_plays (participant_id, round, demonstration, started_at, speed) VALUES (?, ?, ?, ?, ?) RETURNING id")?
            .query_row((participant_id, round, demonstration, at, speed), |r| r.get(0))?)
    }

    /// The plays of a demonstration, newest first.
    pub async fn plays(&mut self, participant_id: i64, round: i64, demonstration: i64) -> StoreResult<Vec<PlayRow>> {
        let sql = format!("SELECT {PLAY_COLUMNS} FROM demonstration_plays WHERE participant_id = ? AND round = ? AND demonstration = ? ORDER BY id DESC");
        Ok(self.conn().prepare_cached(&sql)?.query_map((participant_id, round, demonstration), PlayRow::read)?.collect::<Result<_, _>>()?)
    }

    /// Records the end event of an open play (`plays` found it open in this transaction).
    pub async fn end_play(&mut self, play: i64, end: PlayEnd<'_>) -> StoreResult<()> {
        self.conn()
            .prepare_cached(
                "UPDATE demonstration_plays SET ended_at = ?, reached_end = ?, watched_ms = ?, speed = COALESCE(?, speed), complete = ? WHERE id = ? AND ended_at IS NULL AND replaced_at IS NULL",
            )?
            .execute((end.ended_at, end.reached_end, end.watched_ms, end.speed, end.complete, play))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_start_replaces_the_open_play_of_the_round_and_an_end_closes_only_its_own() {
        let (dir, db) = crate::store::migrated_database().await;
        db.execute(
            "INSERT INTO participants (code, condition, latin_row, round_order, option_seed, stage, created_at, last_seen_at, phase)
             VALUES ('P1', 'easy', 0, '[]', 1, 'teaching', '2026-01-01T00:00:00.000Z', '2026-01-01T00:00:00.000Z', 'live')",
            [],
        )
        .unwrap();
        drop(db);
        let store = Store::open(&dir.path().join("t.db")).await.unwrap();
        let mut tx = store.begin().await.unwrap();
        let a = tx.start_play(1, 0, 0, Some(1.0), "2026-01-01T00:00:01.000Z").await.unwrap();
        let b = tx.start_play(1, 0, 1, Some(2.0), "2026-01-01T00:00:02.000Z").await.unwrap();
        let first = tx.plays(1, 0, 0).await.unwrap();
        assert_eq!(first.len(), 1);
        assert_eq!((first[0].id, first[0].replaced_at.as_deref(), first[0].is_open()), (a, Some("2026-01-01T00:00:02.000Z"), false));
        let end = PlayEnd { ended_at: "2026-01-01T00:00:09.000Z", reached_end: true, watched_ms: Some(6800), speed: Some(2.0), complete: true };
        // An end for a replaced play changes nothing.
        tx.end_play(a, end).await.unwrap();
        assert_eq!(tx.plays(1, 0, 0).await.unwrap(), first);
        tx.end_play(b, end).await.unwrap();
        let second = tx.plays(1, 0, 1).await.unwrap();
        assert_eq!(
            (second[0].ended_at.as_deref(), second[0].reached_end, second[0].watched_ms, second[0].complete, second[0].is_open()),
            (Some("2026-01-01T00:00:09.000Z"), Some(true), Some(6800), true, false)
        );
        tx.commit().await.unwrap();
        store.close().await;
    }
}
