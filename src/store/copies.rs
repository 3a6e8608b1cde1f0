//! Copies of stored participants, every row of theirs included, under new keys: how `bench
//! admin` makes a study of 10,000 finished participants in seconds out of a few hundred
//! played over HTTP. A copy's rows are its original's, column for column, but for the keys
//! (ids, the participant code, the session token's hash, a platform id), so the exports and
//! figures read the same shapes as of played participants.

use super::{Store, StoreResult};
use rusqlite::Connection;

/// The tables that hold a participant's rows, besides `participants` itself, with the key
/// column of their own that a copy must move (`id`), if any. Every other column is copied as
/// it is, but for those `column` names below.
const PARTICIPANT_TABLES: &[(&str, bool)] = &[
    ("platform_ids", false),
    ("sessions", false),
    ("demonstration_views", false),
    ("demonstration_serves", false),
    ("demonstration_plays", true),
    ("games", true),
    ("strategy_answers", false),
    ("survey_answers", false),
    ("survey_item_orders", false),
    ("comprehension_answers", false),
    ("rule_exclusions", false),
    ("random_draws", false),
    ("stage_events", true),
    ("stage_pages", false),
];

fn columns(conn: &Connection, table: &str) -> rusqlite::Result<Vec<String>> {
    let mut q = conn.prepare(&format!("SELECT name FROM pragma_table_info('{table}') ORDER BY cid"))?;
    q.query_map([], |r| r.get(0))?.collect()
}

fn max_id(conn: &Connection, table: &str, column: &str) -> rusqlite::Result<i64> {
    conn.query_row(&format!("SELECT COALESCE(MAX({column}), 0) FROM {table}"), [], |r| r.get(0))
}

/// The value a copy stores for a column: its original's, or the original's key moved by the
/// copy's offset (`?1` the participants', `?2` the table's own ids', `?3` the games'), or a
/// new unique value (`?4` numbers the copy).
fn copied(table: &str, column: &str, own_id: bool) -> String {
    match column {
        "participant_id" => "participant_id + ?1".into(),
        "id" if table == "participants" => "id + ?1".into(),
        "id" if own_id => "id + ?2".into(),
        "game_id" => "game_id + ?3".into(),
        // Moved past the copies' ids, so never a code of someone else; the caller gives each
        // copy a code of the enrolment's form afterwards.
        "code" if table == "participants" => "code || '-' || ?4".into(),
        "token_hash" => "lower(hex(randomblob(32)))".into(),
        "prolific_pid" => "CASE WHEN prolific_pid IS NULL THEN NULL ELSE prolific_pid || '-' || ?4 END".into(),
        c => c.into(),
    }
}

/// One copy (number `copy`, from 1) of participants `1..=last` and their rows.
fn copy_once(conn: &Connection, copy: i64, last: (i64, i64, i64, i64), tables: &[(String, bool, Vec<String>)]) -> rusqlite::Result<()> {
    let (participants, games, plays, events) = last;
    for (table, own_id, cols) in tables {
        let own_offset = match table.as_str() {
            "games" => games,
            "demonstration_plays" => plays,
            "stage_events" => events,
            _ => 0,
        };
        let select: Vec<String> = cols.iter().map(|c| copied(table, c, *own_id)).collect();
        let (from_key, bound) = match table.as_str() {
            "participants" => ("id", participants),
            "turns" => ("game_id", games),
            _ => ("participant_id", participants),
        };
        let sql = format!("INSERT INTO {table} ({}) SELECT {} FROM {table} WHERE {from_key} <= ?5", cols.join(", "), select.join(", "));
        conn.prepare_cached(&sql)?.execute(rusqlite::params![participants * copy, own_offset * copy, games * copy, copy, bound])?;
    }
    Ok(())
}

impl Store {
    /// Makes `copies` copies of every participant stored (who must be the only ones, keyed
    /// from 1) with all their rows, each copy with the code `code()` gives, in one
    /// transaction; returns how many participants there are then. For benchmarks: the
    /// transaction holds the writer for seconds.
    pub async fn copy_participants(&self, copies: i64, mut code: impl FnMut() -> String) -> StoreResult<i64> {
        let tx = self.begin().await?;
        let conn = tx.conn();
        let last = (max_id(conn, "participants", "id")?, max_id(conn, "games", "id")?, max_id(conn, "demonstration_plays", "id")?, max_id(conn, "stage_events", "id")?);
        let n: i64 = conn.query_row("SELECT COUNT(*) FROM participants", [], |r| r.get(0))?;
        if n != last.0 {
            return Err(super::StoreError::Other(super::Failure::new(None, "the participants to copy are not keyed 1 to N")));
        }
        // Parents before children: participants, then the games before their turns.
        let mut tables = vec![("participants".to_string(), true, columns(conn, "participants")?)];
        for (t, own_id) in PARTICIPANT_TABLES {
            tables.push((t.to_string(), *own_id, columns(conn, t)?));
            if *t == "games" {
                tables.push(("turns".into(), false, columns(conn, "turns")?));
            }
        }
        for copy in 1..=copies {
            copy_once(conn, copy, last, &tables)?;
        }
        let mut rename = conn.prepare_cached("UPDATE participants SET code = ? WHERE id = ?")?;
        for id in last.0 + 1..=last.0 * (copies + 1) {
            rename.execute(rusqlite::params![code(), id])?;
        }
        drop(rename);
        tx.commit().await?;
        Ok(last.0 * (copies + 1))
    }
}
