//! Balanced assignment's counts (tables `balance_completed` and `assigned_counts`, kept by
//! the triggers of migrations 0007, 0009 and 0011): per condition, the participants who
//! count for balance, and everyone ever assigned (the Latin-square row); a participant
//! screened out by the comprehension check counts in neither.

use super::{StoreResult, WriteTx};
use crate::study::Phase;
use std::sync::atomic::{AtomicBool, Ordering};

/// ?1: since, ?2: version, ?3: phase.
pub(super) const BALANCE_COUNTS_SQL: &str = "SELECT condition, SUM(n) FROM (
        SELECT condition, n FROM balance_completed WHERE study_version = ?2 AND phase = ?3
        UNION ALL
        SELECT a.condition, (SELECT COUNT(*) FROM participants p WHERE p.study_version = ?2 AND p.phase = ?3
            AND p.completed_at IS NULL AND p.condition = a.condition AND p.last_seen_at >= ?1 AND p.stage <> 'screened_out' AND p.balance_counted = 1)
        FROM assigned_counts a WHERE a.study_version = ?2 AND a.phase = ?3
    ) GROUP BY condition HAVING SUM(n) > 0";
/// The same counts as everyone assigned minus the stale: ?1: since, ?2: version, ?3: phase.
/// Both read the index once per condition (every condition with a participant has a kept
/// count), from the first entry they count to the last.
pub(super) const BALANCE_BY_STALE_SQL: &str = "WITH balance(condition, n) AS MATERIALIZED (
        SELECT a.condition, a.n - (SELECT COUNT(*) FROM participants p WHERE p.study_version = ?2 AND p.phase = ?3
            AND p.completed_at IS NULL AND p.condition = a.condition AND p.last_seen_at < ?1 AND p.stage <> 'screened_out' AND p.balance_counted = 1)
        FROM assigned_counts a WHERE a.study_version = ?2 AND a.phase = ?3
    ) SELECT condition, n FROM balance WHERE n > 0";
/// Everyone assigned and everyone completed in version ?1 and phase ?2 (both kept).
const KEPT_TOTALS_SQL: &str = "SELECT (SELECT COALESCE(SUM(n), 0) FROM assigned_counts WHERE study_version = ?1 AND phase = ?2),
        (SELECT COALESCE(SUM(n), 0) FROM balance_completed WHERE study_version = ?1 AND phase = ?2)";
/// The participants assigned to condition ?1 in version ?2 and phase ?3 (kept by triggers).
const ASSIGNED_SQL: &str = "SELECT COALESCE((SELECT n FROM assigned_counts WHERE condition = ?1 AND study_version = ?2 AND phase = ?3), 0)";

/// Which of the balance count's two ways the next enrolment takes: the cheaper one at the
/// count before (enrolments count one after the other, on the writer).
#[derive(Debug, Default)]
pub(super) struct Way {
    by_stale: AtomicBool,
}

impl Way {
    fn by_stale(&self) -> bool {
        self.by_stale.load(Ordering::Relaxed)
    }
}

impl WriteTx {
    /// Participants per condition that count for balance: of this study version and phase,
    /// completed (a count kept by triggers, migration 0007) or seen since `since`. Balance
    /// is kept within a (version, phase): bots never count towards people, nor pilots
    /// towards live participants.
    ///
    /// Two ways give the same numbers: the completed plus the active ones read from the
    /// index, or everyone assigned (kept too, migration 0009) minus the stale ones (not
    /// completed, not seen since) read from it. Each reads an index entry per participant
    /// it counts, so this reads whichever of the two sets was the smaller at the last count:
    /// at a launch nearly every participant is active, and reading all of them at each
    /// enrolment makes a burst of enrolments queue behind each other; in a long study the
    /// stale ones (dropouts) pile up instead.
    pub async fn balance_counts(&mut self, since: &str, version: &str, phase: Phase) -> StoreResult<Vec<(String, i64)>> {
        let sql = if self.balance.by_stale() { BALANCE_BY_STALE_SQL } else { BALANCE_COUNTS_SQL };
        let rows = self.conn().prepare_cached(sql)?.query_map((since, version, phase), |r| Ok((r.get(0)?, r.get(1)?)))?.collect::<rusqlite::Result<Vec<(String, i64)>>>()?;
        let (assigned, completed): (i64, i64) = self.conn().prepare_cached(KEPT_TOTALS_SQL)?.query_row((version, phase), |r| Ok((r.get(0)?, r.get(1)?)))?;
        let balanced: i64 = rows.iter().map(|(_, n)| n).sum();
        let (active, stale) = (balanced - completed, assigned - balanced);
        self.balance.by_stale.store(stale < active, Ordering::Relaxed);
        Ok(rows)
    }

    /// Everyone ever assigned to a condition in this version and phase: drives the
    /// Latin-square row.
    pub async fn assigned_to(&mut self, condition: &str, version: &str, phase: Phase) -> StoreResult<i64> {
        Ok(self.conn().prepare_cached(ASSIGNED_SQL)?.query_row((condition, version, phase), |r| r.get(0))?)
    }
}

#[cfg(test)]
mod tests {
    use super::{ASSIGNED_SQL, BALANCE_BY_STALE_SQL, BALANCE_COUNTS_SQL};
    use crate::store::Store;
    use crate::study::Phase;

    /// The count as migration 0006 read it, from every participant.
    const BY_EVERY_ROW: &str = "SELECT condition, COUNT(*) FROM participants
        WHERE (completed_at IS NOT NULL OR last_seen_at >= ?1) AND study_version IS ?2 AND phase = ?3 AND stage <> 'screened_out' AND balance_counted = 1 GROUP BY condition";

    /// The Latin-square count as it was read before migration 0009, from every participant.
    const ASSIGNED_BY_EVERY_ROW: &str =
        "SELECT COUNT(*) FROM participants WHERE condition = ?1 AND study_version IS ?2 AND phase = ?3 AND stage <> 'screened_out' AND balance_counted = 1";

    fn counts(db: &rusqlite::Connection, sql: &str, since: &str, version: &str, phase: &str) -> Vec<(String, i64)> {
        let mut v: Vec<(String, i64)> = db.prepare(sql).unwrap().query_map((since, version, phase), |r| Ok((r.get(0)?, r.get(1)?))).unwrap().collect::<Result<_, _>>().unwrap();
        v.sort();
        v
    }

    #[tokio::test]
    async fn the_kept_counts_give_the_balance_and_the_latin_square_rows_of_every_row() {
        let (_dir, db) = crate::store::migrated_database().await;
        let (v1, v2) = ("1".repeat(64), "2".repeat(64));
        for v in [&v1, &v2] {
            db.execute("INSERT INTO study_versions (fingerprint, registered_at, summary) VALUES (?, '2026-12-01T00:00:00.000Z', '{}')", [v]).unwrap();
        }
        // Participants of two versions (and none), two phases, three conditions, seen at
        // different times; every fourth completed; every ninth a repeat of an earlier
        // platform id (migration 0016), who counts for nothing.
        for i in 0..120 {
            let version = [Some(&v1), Some(&v2), None][i % 3];
            let phase = ["live", "pilot"][i / 3 % 2];
            let condition = ["easy", "hard", "mixed"][i / 6 % 3];
            let seen = format!("2026-12-15T{:02}:00:00.000Z", i % 24);
            let done = (i % 4 == 0).then(|| seen.clone());
            let counted = i % 9 != 4;
            db.execute(
                "INSERT INTO participants (code, condition, latin_row, round_order, option_seed, stage, created_at, last_seen_at, completed_at, completion_code, study_version, phase, balance_counted)
                 VALUES (?, ?, 0, '[]', 1, 'practice', ?, ?, ?, ?, ?, ?, ?)",
                rusqlite::params![format!("P{i}"), condition, seen, seen, done, done.as_ref().map(|_| "C"), version, phase, counted],
            )
            .unwrap();
        }
        let same = |step: &str| {
            for since in ["2026-12-15T00:00:00.000Z", "2026-12-15T12:00:00.000Z", "2026-12-16T00:00:00.000Z"] {
                for version in [&v1, &v2] {
                    for phase in ["live", "pilot"] {
                        let kept = counts(&db, BALANCE_COUNTS_SQL, since, version, phase);
                        assert_eq!(kept, counts(&db, BY_EVERY_ROW, since, version, phase), "{step}: since {since}, {phase}");
                        assert_eq!(kept, counts(&db, BALANCE_BY_STALE_SQL, since, version, phase), "{step}, by the stale ones: since {since}, {phase}");
                        for condition in ["easy", "hard", "mixed"] {
                            let assigned = |sql: &str| db.query_row(sql, (condition, version, phase), |r| r.get::<_, i64>(0)).unwrap();
                            assert_eq!(assigned(ASSIGNED_SQL), assigned(ASSIGNED_BY_EVERY_ROW), "{step}: assigned to {condition} in {phase}");
                        }
                    }
                }
            }
        };
        same("enrolled");
        db.execute("UPDATE participants SET completed_at = last_seen_at, completion_code = 'C' WHERE id % 5 = 1 AND completed_at IS NULL", []).unwrap();
        same("more completed");
        db.execute("DELETE FROM participants WHERE id % 7 = 0", []).unwrap();
        same("some deleted");
        // Counts that fell to 0 leave no row: a deleted participant leaves no trace.
        for table in ["balance_completed", "assigned_counts"] {
            let empty: i64 = db.query_row(&format!("SELECT COUNT(*) FROM {table} WHERE n <= 0"), [], |r| r.get(0)).unwrap();
            assert_eq!(empty, 0, "{table}");
        }
        db.execute("DELETE FROM participants WHERE completed_at IS NOT NULL AND condition = 'easy'", []).unwrap();
        assert_eq!(db.query_row("SELECT COUNT(*) FROM balance_completed WHERE condition = 'easy'", [], |r| r.get::<_, i64>(0)).unwrap(), 0);
        same("every completed easy one deleted");
        db.execute("UPDATE participants SET study_version = ? WHERE study_version IS NULL", [&v2]).unwrap();
        same("the unversioned adopted");
        db.execute("UPDATE participants SET condition = 'mixed' WHERE id % 11 = 0 AND condition <> 'mixed'", []).unwrap();
        same("some moved to another condition");
        db.execute("UPDATE participants SET last_seen_at = '2026-12-15T23:00:00.000Z' WHERE id % 3 = 0", []).unwrap();
        same("seen again");
        db.execute("UPDATE participants SET stage = 'screened_out' WHERE id % 13 = 2 AND completed_at IS NULL", []).unwrap();
        same("some screened out");
        db.execute("UPDATE participants SET condition = 'easy' WHERE stage = 'screened_out' AND id % 2 = 0", []).unwrap();
        db.execute("DELETE FROM participants WHERE stage = 'screened_out' AND id % 3 = 0", []).unwrap();
        same("screened-out ones moved and deleted");
        db.execute("UPDATE participants SET stage = 'practice' WHERE stage = 'screened_out' AND id % 2 = 1", []).unwrap();
        same("some let back in");
        // The kept count reads the counts and the participants not completed, not every row,
        // already grouped by condition (no sort of them at every enrolment).
        // So does the other way, from the stale ones.
        for (sql, range, sorts) in [(BALANCE_COUNTS_SQL, "last_seen_at>?", 1), (BALANCE_BY_STALE_SQL, "last_seen_at<?", 0)] {
            let plan: Vec<String> = db.prepare(&format!("EXPLAIN QUERY PLAN {sql}")).unwrap().query_map(("x", "y", "z"), |r| r.get(3)).unwrap().collect::<Result<_, _>>().unwrap();
            assert!(plan.iter().any(|d| d.contains("COVERING INDEX participants_active") && d.contains("condition=?") && d.contains(range)), "{plan:?}");
            assert_eq!(plan.iter().filter(|d| d.contains("TEMP B-TREE")).count(), sorts, "only the few rows of the union are sorted: {plan:?}");
            assert_eq!(plan.iter().filter(|d| d.contains("CORRELATED SCALAR SUBQUERY")).count(), 1, "one count per condition: {plan:?}");
        }
    }

    /// An enrolment's count reads whichever of the active and the stale participants were
    /// fewer at the count before; both ways give the same numbers.
    #[tokio::test]
    async fn the_balance_count_reads_the_fewer_of_the_active_and_the_stale() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.db");
        let store = Store::open(&path).await.unwrap();
        {
            let db = rusqlite::Connection::open(&path).unwrap();
            let v = "1".repeat(64);
            db.execute("INSERT INTO study_versions (fingerprint, registered_at, summary) VALUES (?, '2026-12-01T00:00:00.000Z', '{}')", [&v]).unwrap();
            // 30 seen at 10:00, 10 at 12:00 (2 completed), all in one version and phase.
            for i in 0..40 {
                let seen = if i < 30 { "2026-12-15T10:00:00.000Z" } else { "2026-12-15T12:00:00.000Z" };
                let done = (i >= 38).then_some(seen);
                db.execute(
                    "INSERT INTO participants (code, condition, latin_row, round_order, option_seed, stage, created_at, last_seen_at, completed_at, completion_code, study_version, phase)
                     VALUES (?, ?, 0, '[]', 1, 'practice', ?, ?, ?, ?, ?, 'live')",
                    rusqlite::params![format!("P{i}"), ["easy", "hard"][i % 2], seen, seen, done, done.map(|_| "C"), v],
                )
                .unwrap();
            }
        }
        let v = "1".repeat(64);
        let count = |since: &'static str| {
            let (store, v) = (store.clone(), v.clone());
            async move {
                let mut tx = store.begin().await.unwrap();
                let mut c = tx.balance_counts(since, &v, Phase::Live).await.unwrap();
                let by_stale = tx.balance.by_stale();
                tx.commit().await.unwrap();
                c.sort();
                (c, by_stale)
            }
        };
        // Since 11:00: 8 active, 30 stale: the next count reads the active ones.
        let late = vec![("easy".to_string(), 5), ("hard".to_string(), 5)];
        assert_eq!(count("2026-12-15T11:00:00.000Z").await, (late.clone(), false));
        assert_eq!(count("2026-12-15T11:00:00.000Z").await, (late, false));
        // Since 09:00: 38 active, none stale: the next count reads the stale ones, and gives
        // the same numbers.
        let all = vec![("easy".to_string(), 20), ("hard".to_string(), 20)];
        assert_eq!(count("2026-12-15T09:00:00.000Z").await, (all.clone(), true));
        assert_eq!(count("2026-12-15T09:00:00.000Z").await, (all, true));
        store.close().await;
    }

    /// Ids stored before migration 0012 that differ only in case are one person: the
    /// first participant keeps counting, the repeats count for balance in neither count.
    #[tokio::test]
    async fn repeats_of_a_platform_id_from_before_its_normalisation_do_not_count_for_balance() {
        use sqlx::sqlite::{SqliteConnectOptions, SqlitePoolOptions};
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.db");
        let pool = SqlitePoolOptions::new().max_connections(1).connect_with(SqliteConnectOptions::new().filename(&path).create_if_missing(true)).await.unwrap();
        sqlx::migrate!("./migrations").run_to(11, &pool).await.unwrap();
        pool.close().await;
        let v = "1".repeat(64);
        {
            let db = rusqlite::Connection::open(&path).unwrap();
            db.execute("INSERT INTO study_versions (fingerprint, registered_at, summary) VALUES (?, '2026-12-01T00:00:00.000Z', '{}')", [&v]).unwrap();
            // One person three times (P0, P1, P2, in two spellings and a padded one), P3
            // once, P4 without an id; P0 and P1 completed.
            let ids = [Some("5F1A2B3C4D5E6F7A8B9C0D1E"), Some("5f1a2b3c4d5e6f7a8b9c0d1e"), Some(" 5F1A2B3C4D5E6F7A8B9C0D1E"), Some("aaaaaaaaaaaaaaaaaaaaaaaa"), None];
            for (i, id) in ids.iter().enumerate() {
                let done = (i < 2).then_some("2026-12-15T10:00:00.000Z");
                db.execute(
                    "INSERT INTO participants (code, condition, latin_row, round_order, option_seed, stage, created_at, last_seen_at, completed_at, completion_code, study_version, phase)
                     VALUES (?, 'easy', 0, '[]', 1, 'practice', '2026-12-15T10:00:00.000Z', '2026-12-15T10:00:00.000Z', ?, ?, ?, 'live')",
                    rusqlite::params![format!("P{i}"), done, done.map(|_| "C"), v],
                )
                .unwrap();
                if let Some(id) = id {
                    db.execute("INSERT INTO platform_ids (participant_id, prolific_pid) VALUES (?, ?)", rusqlite::params![i as i64 + 1, id]).unwrap();
                }
            }
        }
        let store = Store::open(&path).await.unwrap();
        {
            let db = rusqlite::Connection::open(&path).unwrap();
            let counted: Vec<(String, bool)> = db
                .prepare("SELECT code, balance_counted FROM participants ORDER BY id")
                .unwrap()
                .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
                .unwrap()
                .collect::<Result<_, _>>()
                .unwrap();
            let expected = [("P0", true), ("P1", false), ("P2", false), ("P3", true), ("P4", true)];
            assert_eq!(counted, expected.map(|(c, b)| (c.to_string(), b)));
            let kept = |table: &str| db.query_row(&format!("SELECT COALESCE(SUM(n), 0) FROM {table}"), [], |r| r.get::<_, i64>(0)).unwrap();
            assert_eq!((kept("assigned_counts"), kept("balance_completed")), (3, 1));
            // A counted one deleted and a repeat deleted: the kept counts follow only the first.
            db.execute("DELETE FROM participants WHERE code IN ('P2', 'P4')", []).unwrap();
            assert_eq!((kept("assigned_counts"), kept("balance_completed")), (2, 1));
            db.execute("UPDATE participants SET completed_at = last_seen_at, completion_code = 'C' WHERE code = 'P3'", []).unwrap();
            db.execute("UPDATE participants SET condition = 'hard' WHERE code = 'P1'", []).unwrap();
            assert_eq!((kept("assigned_counts"), kept("balance_completed")), (2, 2));
        }
        let mut tx = store.begin().await.unwrap();
        let counts = tx.balance_counts("2026-12-15T00:00:00.000Z", &v, Phase::Live).await.unwrap();
        tx.commit().await.unwrap();
        assert_eq!(counts, vec![("easy".to_string(), 2)], "P0 and P3; P1's repeat in hard counts nowhere");
        store.close().await;
    }
}
