//! Participants and their sessions (tables `participants`, `sessions`, `platform_ids`,
//! `stage_events`): who a token is, the platform id someone came with, where a participant
//! is in the study (each move with its stage event), exclusion and deletion.

use super::meta::audit_participant;
use super::time::now;
use super::types::{json, to_json};
use super::{Store, StoreResult, WriteTx};
use crate::study::{Phase, Position, Stage};
use rusqlite::{Connection, OptionalExtension, Row};

/// The columns of a participant's row, in the order `ParticipantRow::read` takes them.
macro_rules! participant_columns {
    () => {
        "p.id, p.code, p.condition, p.latin_row, p.round_order, p.option_seed, p.stage, p.round, p.demographics, p.simulated, p.excluded, \
         p.exclusion_reason, p.completion_code, p.created_at, p.last_seen_at, p.completed_at, p.study_version, p.phase"
    };
}
pub(super) use participant_columns;

/// How many columns `participant_columns!` names: in a joined row, the next table's
/// columns start here.
pub(super) const WIDTH: usize = 18;

#[derive(Debug, Clone)]
pub struct ParticipantRow {
    pub id: i64,
    pub code: String,
    pub condition: String,
    pub latin_row: i64,
    /// Configuration names in the order played.
    pub round_order: Vec<String>,
    pub option_seed: i64,
    pub stage: Stage,
    pub round: i64,
    pub demographics: String,
    pub simulated: bool,
    pub excluded: bool,
    pub exclusion_reason: Option<String>,
    pub completion_code: Option<String>,
    pub created_at: String,
    pub last_seen_at: String,
    pub completed_at: Option<String>,
    /// The fingerprint of the study version the participant ran (`study::version`); `None`
    /// only for a participant of a database that has not been opened by `serve` since
    /// versions were recorded.
    pub study_version: Option<String>,
    pub phase: Phase,
}

impl ParticipantRow {
    pub fn rounds(&self) -> &[String] {
        &self.round_order
    }

    /// A row as `participant_columns!` selects it.
    pub(super) fn read(r: &Row) -> rusqlite::Result<ParticipantRow> {
        Ok(ParticipantRow {
            id: r.get(0)?,
            code: r.get(1)?,
            condition: r.get(2)?,
            latin_row: r.get(3)?,
            round_order: json(r, 4)?,
            option_seed: r.get(5)?,
            stage: r.get(6)?,
            round: r.get(7)?,
            demographics: r.get(8)?,
            simulated: r.get(9)?,
            excluded: r.get(10)?,
            exclusion_reason: r.get(11)?,
            completion_code: r.get(12)?,
            created_at: r.get(13)?,
            last_seen_at: r.get(14)?,
            completed_at: r.get(15)?,
            study_version: r.get(16)?,
            phase: r.get(17)?,
        })
    }
}

/// A new participant, as the study logic decided it.
#[derive(Debug, Clone)]
pub struct NewParticipant {
    pub code: String,
    pub token_hash: String,
    pub round_order: Vec<String>,
    pub option_seed: i64,
    pub demographics: String,
    pub simulated: bool,
    /// Normalised (trimmed, case-folded) by the study logic.
    pub prolific_pid: Option<String>,
    pub study_id: Option<String>,
    /// The SHA-256 (hex) of the platform's session id: what a return in a fresh browser must
    /// show again. The session id itself is not stored.
    pub session_hash: Option<String>,
    pub study_version: String,
    pub phase: Phase,
}

const BY_TOKEN_SQL: &str = concat!("SELECT ", participant_columns!(), " FROM sessions s JOIN participants p ON p.id = s.participant_id WHERE s.token_hash = ?");
const BY_ID_SQL: &str = concat!("SELECT ", participant_columns!(), " FROM participants p WHERE p.id = ?");
const BY_CODE_SQL: &str = concat!("SELECT ", participant_columns!(), " FROM participants p WHERE p.code = ?");
const BY_PLATFORM_ID_SQL: &str =
    concat!("SELECT ", participant_columns!(), ", x.session_hash FROM platform_ids x JOIN participants p ON p.id = x.participant_id WHERE x.prolific_pid = ?");
const UNFINISHED_SINCE_SQL: &str =
    concat!("SELECT ", participant_columns!(), " FROM participants p WHERE p.completed_at IS NULL AND p.last_seen_at >= ? ORDER BY p.last_seen_at DESC, p.id DESC LIMIT ?");
const OLDEST_ACTIVE_SQL: &str = "SELECT MIN(last_seen_at) FROM participants WHERE completed_at IS NULL AND last_seen_at >= ?";
const EVERYONE_SQL: &str = concat!("SELECT ", participant_columns!(), " FROM participants p ORDER BY p.id");
const PLATFORM_ID_OF_SQL: &str = "SELECT prolific_pid FROM platform_ids WHERE participant_id = ?";
/// A participant's last request.
const SEEN_SQL: &str = "UPDATE participants SET last_seen_at = ? WHERE id = ?";
const MOVE_ON_SQL: &str = "UPDATE participants SET stage = ?, round = ?, last_seen_at = ? WHERE id = ? AND stage = ? AND round = ?";
const STAGE_ENTERED_SQL: &str = "SELECT entered_at FROM stage_events WHERE participant_id = ? AND stage = ? ORDER BY id DESC LIMIT 1";
const INSERT_STAGE_EVENT_SQL: &str = "INSERT INTO stage_events (participant_id, stage, round, entered_at) VALUES (?, ?, ?, ?)";

pub(super) fn by_id(conn: &Connection, id: i64) -> rusqlite::Result<ParticipantRow> {
    conn.prepare_cached(BY_ID_SQL)?.query_row([id], ParticipantRow::read)
}

/// The participant who enrolled with a platform id, and the hash of the platform session
/// they enrolled with.
#[derive(Debug, Clone)]
pub struct PlatformHolder {
    pub participant: ParticipantRow,
    pub session_hash: Option<String>,
}

fn holder(conn: &Connection, prolific_pid: &str) -> rusqlite::Result<Option<PlatformHolder>> {
    conn.prepare_cached(BY_PLATFORM_ID_SQL)?.query_row([prolific_pid], |r| Ok(PlatformHolder { participant: ParticipantRow::read(r)?, session_hash: r.get(WIDTH)? })).optional()
}

fn one(conn: &Connection, sql: &'static str, key: &str) -> rusqlite::Result<Option<ParticipantRow>> {
    conn.prepare_cached(sql)?.query_row([key], ParticipantRow::read).optional()
}

fn every(conn: &Connection, sql: &'static str, params: impl rusqlite::Params) -> rusqlite::Result<Vec<ParticipantRow>> {
    conn.prepare_cached(sql)?.query_map(params, ParticipantRow::read)?.collect()
}

/// A participant's last request, at `at`.
pub(super) fn seen(conn: &Connection, participant_id: i64, at: &str) -> rusqlite::Result<()> {
    conn.prepare_cached(SEEN_SQL)?.execute((at, participant_id))?;
    Ok(())
}

/// The move of a participant still at `from` to `to`, with its stage event; `false` when
/// they were not at `from` (nothing written).
pub(super) fn move_on(conn: &Connection, participant_id: i64, from: Position, to: Position, at: &str) -> rusqlite::Result<bool> {
    let moved = conn.prepare_cached(MOVE_ON_SQL)?.execute((to.stage, to.round, at, participant_id, from.stage, from.round))? == 1;
    if moved {
        stage_event(conn, participant_id, to, at)?;
    }
    Ok(moved)
}

/// Records that the participant entered `to` at `at`.
fn stage_event(conn: &Connection, participant_id: i64, to: Position, at: &str) -> rusqlite::Result<()> {
    conn.prepare_cached(INSERT_STAGE_EVENT_SQL)?.execute((participant_id, to.stage, to.round, at))?;
    Ok(())
}

impl Store {
    pub async fn participant_by_token(&self, token_hash: &str) -> StoreResult<Option<ParticipantRow>> {
        let epoch = match self.cache.get(token_hash) {
            Ok(p) => return Ok(Some(p)),
            Err(epoch) => epoch,
        };
        let token = token_hash.to_string();
        let found = self.reads.point("participant_by_token", move |c| one(c, BY_TOKEN_SQL, &token)).await?;
        if let Some(p) = &found {
            self.cache.fill(epoch, token_hash, p);
        }
        Ok(found)
    }

    /// The participant id of a token (from memory, once the token was seen).
    pub async fn participant_id_by_token(&self, token_hash: &str) -> StoreResult<Option<i64>> {
        match self.cache.id_of(token_hash) {
            Some(id) => Ok(Some(id)),
            None => Ok(self.participant_by_token(token_hash).await?.map(|p| p.id)),
        }
    }

    pub async fn participant_by_code(&self, code: &str) -> StoreResult<Option<ParticipantRow>> {
        let code = code.to_string();
        self.reads.point("participant_by_code", move |c| one(c, BY_CODE_SQL, &code)).await
    }

    /// The participant who enrolled with a (normalised) recruiting-platform id, if any.
    pub async fn platform_holder(&self, prolific_pid: &str) -> StoreResult<Option<PlatformHolder>> {
        let pid = prolific_pid.to_string();
        self.reads.point("platform_holder", move |c| holder(c, &pid)).await
    }

    /// The platform id a participant enrolled with, if any.
    pub async fn platform_id_of(&self, participant_id: i64) -> StoreResult<Option<String>> {
        let found =
            self.reads.point("platform_id_of", move |c| c.prepare_cached(PLATFORM_ID_OF_SQL)?.query_row([participant_id], |r| r.get::<_, Option<String>>(0)).optional()).await?;
        Ok(found.flatten())
    }

    /// Unfinished participants whose last action was at `since` or later, newest first.
    pub async fn unfinished_since(&self, since: &str, limit: i64) -> StoreResult<Vec<ParticipantRow>> {
        let since = since.to_string();
        self.reads.experimenter(move |c| every(c, UNFINISHED_SINCE_SQL, (since, limit))).await
    }

    /// The earliest last action of the unfinished participants who acted at `since` or
    /// later (the active ones): until it is older than the active window, nobody's status
    /// changes without a write.
    pub async fn oldest_active_since(&self, since: &str) -> StoreResult<Option<String>> {
        let since = since.to_string();
        self.reads.experimenter(move |c| c.prepare_cached(OLDEST_ACTIVE_SQL)?.query_row([since], |r| r.get::<_, Option<String>>(0))).await
    }

    /// Every participant, in the order they enrolled.
    pub async fn participants(&self) -> StoreResult<Vec<ParticipantRow>> {
        self.reads.experimenter(|c| every(c, EVERYONE_SQL, ())).await
    }

    /// Excludes or includes a participant and writes the audit line, in one transaction.
    pub async fn set_excluded(&self, participant_id: i64, excluded: bool, reason: Option<&str>) -> StoreResult<bool> {
        let mut tx = self.begin().await?;
        tx.job.touched().participant(participant_id);
        let n = tx.conn().prepare_cached("UPDATE participants SET excluded = ?, exclusion_reason = ? WHERE id = ?")?.execute((excluded, reason, participant_id))?;
        if n != 1 {
            return Ok(false);
        }
        audit_participant(tx.conn(), if excluded { "exclude" } else { "include" }, participant_id, reason)?;
        tx.commit().await?;
        Ok(true)
    }

    /// Deletes a participant and every row of theirs (each table referencing participants
    /// does so ON DELETE CASCADE), and writes the audit line, in one transaction. `None`
    /// when there is no such participant; else their code.
    pub async fn delete_participant(&self, participant_id: i64, reason: Option<&str>) -> StoreResult<Option<String>> {
        let mut tx = self.begin().await?;
        tx.job.touched().participant(participant_id);
        let Some(code) = tx.conn().prepare_cached("SELECT code FROM participants WHERE id = ?")?.query_row([participant_id], |r| r.get::<_, String>(0)).optional()? else {
            return Ok(None);
        };
        // The audit line first: it keeps the code and the phase the row is about to lose.
        audit_participant(tx.conn(), "delete", participant_id, reason)?;
        // A finisher is still owed their pay: the payment line stays (in this transaction, so
        // no deletion loses it) until the experimenter has paid.
        let keep = format!(
            "INSERT INTO withdrawn_payments (prolific_pid, stage, excluded, exclusion_reason, rule, rule_value, rule_bound, completion_code, mean_ratio, withdrawn_at)
             SELECT {}, ? {} AND p.id = ?",
            super::export_rows::payment_columns(),
            super::export_rows::PAYMENT_FROM
        );
        tx.conn().prepare_cached(&keep)?.execute(rusqlite::params![now(), participant_id])?;
        tx.conn().prepare_cached("DELETE FROM participants WHERE id = ?")?.execute([participant_id])?;
        tx.commit().await?;
        Ok(Some(code))
    }

    /// Removes the payment lines kept for withdrawn finishers of a platform id once they are
    /// paid; how many went. Nothing of them is in a server's memory, so this may run beside
    /// one.
    pub async fn forget_withdrawn_payment(&self, prolific_pid: &str) -> StoreResult<u64> {
        let job = self.single().await?;
        let r = job.conn().prepare_cached("DELETE FROM withdrawn_payments WHERE prolific_pid = ?").and_then(|mut st| st.execute([prolific_pid])).map_err(Into::into);
        Ok(job.settle(r).await? as u64)
    }

    /// Participants enrolled before versions were recorded join `fingerprint`; how many.
    pub async fn adopt_unversioned(&self, fingerprint: &str) -> StoreResult<u64> {
        let mut job = self.single().await?;
        job.touched().everyone();
        let r = job.conn().execute("UPDATE participants SET study_version = ? WHERE study_version IS NULL", [fingerprint]).map_err(Into::into);
        Ok(job.settle(r).await? as u64)
    }
}

impl WriteTx {
    /// The participant who enrolled with a platform id, as this transaction sees it.
    pub async fn platform_holder(&mut self, prolific_pid: &str) -> StoreResult<Option<PlatformHolder>> {
        Ok(holder(self.conn(), prolific_pid)?)
    }

    pub async fn participant(&mut self, id: i64) -> StoreResult<ParticipantRow> {
        Ok(by_id(self.conn(), id)?)
    }

    pub async fn insert_participant(&mut self, p: &NewParticipant, condition: &str, latin_row: i64) -> StoreResult<i64> {
        let now = now();
        // Everyone starts at the instructions (their own stage, timed apart from the practice).
        let start = Position { stage: Stage::Instructions, round: 0 };
        let id: i64 = self
            .conn()
            .prepare_cached(
                "INSERT INTO participants (code, condition, latin_row, round_order, option_seed, stage, round, demographics, simulated, created_at, last_seen_at, study_version, phase)
                 VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?) RETURNING id",
            )?
            .query_row(
                rusqlite::params![p.code, condition, latin_row, to_json(&p.round_order), p.option_seed, start.stage, start.round, p.demographics, p.simulated, now, now, p.study_version, p.phase],
                |r| r.get(0),
            )?;
        if p.prolific_pid.is_some() || p.study_id.is_some() || p.session_hash.is_some() {
            self.conn().prepare_cached("INSERT INTO platform_ids (participant_id, prolific_pid, study_id, session_hash) VALUES (?, ?, ?, ?)")?.execute(rusqlite::params![
                id,
                p.prolific_pid,
                p.study_id,
                p.session_hash
            ])?;
        }
        self.insert_session(id, &p.token_hash).await?;
        stage_event(self.conn(), id, start, &now)?;
        Ok(id)
    }

    pub async fn insert_session(&mut self, participant_id: i64, token_hash: &str) -> StoreResult<()> {
        self.conn().prepare_cached("INSERT INTO sessions (token_hash, participant_id, created_at) VALUES (?, ?, ?)")?.execute((token_hash, participant_id, now()))?;
        Ok(())
    }

    /// Moves the participant on from `from` to `to`, only if they are still at `from`:
    /// `false` when a simultaneous request moved them first, so that each step is answered
    /// once whatever arrives twice.
    pub async fn move_on(&mut self, participant_id: i64, from: Position, to: Position) -> StoreResult<bool> {
        self.job.touched().participant(participant_id);
        Ok(move_on(self.conn(), participant_id, from, to, &now())?)
    }

    /// When the participant last entered a stage (`None` for a stage never entered).
    pub async fn stage_entered_at(&mut self, participant_id: i64, stage: Stage) -> StoreResult<Option<String>> {
        use rusqlite::OptionalExtension;
        Ok(self.conn().prepare_cached(STAGE_ENTERED_SQL)?.query_row((participant_id, stage), |r| r.get(0)).optional()?)
    }

    pub async fn touch(&mut self, participant_id: i64) -> StoreResult<()> {
        self.job.touched().participant(participant_id);
        seen(self.conn(), participant_id, &now())?;
        Ok(())
    }

    /// Issues the completion code; `false` when the participant was no longer at the
    /// completion step (a simultaneous request completed them first).
    pub async fn complete(&mut self, participant_id: i64, code: &str) -> StoreResult<bool> {
        self.job.touched().participant(participant_id);
        let now = now();
        let (from, to) = (Position { stage: Stage::Completion, round: 0 }, Position { stage: Stage::Done, round: 0 });
        let n = self
            .conn()
            .prepare_cached("UPDATE participants SET stage = ?, round = ?, completion_code = ?, completed_at = ?, last_seen_at = ? WHERE id = ? AND stage = ?")?
            .execute(rusqlite::params![to.stage, to.round, code, now, now, participant_id, from.stage])?;
        if n == 1 {
            stage_event(self.conn(), participant_id, to, &now)?;
        }
        Ok(n == 1)
    }
}

#[cfg(test)]
mod tests {
    use super::{ParticipantRow, WIDTH, by_id};
    use crate::study::{Phase, Stage};

    /// Each column lands in its own field: every value below differs from the others.
    #[tokio::test]
    async fn a_participants_row_reads_every_column_into_its_field() {
        let (_dir, db) = crate::store::migrated_database().await;
        db.execute("INSERT INTO study_versions (fingerprint, registered_at, summary) VALUES (?, '2026-12-01T00:00:00.000Z', '{}')", ["f".repeat(64)]).unwrap();
        db.execute(
            "INSERT INTO participants (id, code, condition, latin_row, round_order, option_seed, stage, round, demographics, simulated, excluded, exclusion_reason,
                 completion_code, created_at, last_seen_at, completed_at, study_version, phase)
             VALUES (7, 'PCODE', 'hard', 3, '[\"b\",\"a\"]', 99, 'strategy', 2, '{\"age\":30}', 1, 1, 'why', 'DONE1', '2026-12-15T01:00:00.000Z',
                 '2026-12-15T02:00:00.000Z', '2026-12-15T03:00:00.000Z', ?, 'pilot')",
            ["f".repeat(64)],
        )
        .unwrap();
        assert_eq!(db.prepare(super::BY_ID_SQL).unwrap().column_count(), WIDTH);
        let p: ParticipantRow = by_id(&db, 7).unwrap();
        assert_eq!((p.id, p.code.as_str(), p.condition.as_str(), p.latin_row, p.rounds(), p.option_seed), (7, "PCODE", "hard", 3, &["b".to_string(), "a".to_string()][..], 99));
        assert_eq!(
            (p.stage, p.round, p.demographics.as_str(), p.simulated, p.excluded, p.exclusion_reason.as_deref()),
            (Stage::Strategy, 2, "{\"age\":30}", true, true, Some("why"))
        );
        assert_eq!(
            (p.completion_code.as_deref(), p.created_at.as_str(), p.last_seen_at.as_str(), p.completed_at.as_deref()),
            (Some("DONE1"), "2026-12-15T01:00:00.000Z", "2026-12-15T02:00:00.000Z", Some("2026-12-15T03:00:00.000Z"))
        );
        assert_eq!((p.study_version, p.phase), (Some("f".repeat(64)), Phase::Pilot));
    }
}
