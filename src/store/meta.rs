//! What the study keeps about itself (tables `settings`, `study_versions`, `phase_switches`,
//! `audit_log`, `admin_sessions`): settings, the study versions served, the phase for new
//! people, the experimenter's audit log and login sessions; and the file's own checks
//! (a ping, a write probe, the integrity check, a backup).

use super::time::now;
use super::{Store, StoreError, StoreResult, WriteTx};
use crate::study::Phase;
use rusqlite::{Connection, OptionalExtension};
use std::path::Path;

/// A registered study version.
#[derive(Debug, Clone)]
pub struct VersionRow {
    pub fingerprint: String,
    pub registered_at: String,
    pub summary: String,
    /// Participants who ran it.
    pub participants: i64,
    /// Of them, those still taking part (not completed, not screened out).
    pub unfinished: i64,
    /// Its study file and teaching bundle are kept, so its participants can be served under it.
    pub kept: bool,
}

/// A version's study file and teaching bundle as served (`study_versions`, migration 0018).
#[derive(Debug, Clone)]
pub struct VersionSources {
    pub fingerprint: String,
    pub study_file: String,
    pub bundle: String,
}

/// The setting that holds the recorded pre-registration (`coteach preregister`): its JSON
/// record, with the fingerprint of the version registered.
pub const PREREGISTRATION_SETTING: &str = "preregistration";

/// Participants per study version and phase (screened-out and withdrawn ones counted as
/// their rows stand).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PhaseCount {
    /// `None` for participants from before versions were recorded.
    pub study_version: Option<String>,
    pub phase: Phase,
    pub participants: i64,
}

const PHASE_COUNTS_SQL: &str = "SELECT study_version, phase, COUNT(*) FROM participants GROUP BY study_version, phase ORDER BY study_version, phase";

/// The study's phase for new people: the last switch, live when there was none.
const CURRENT_PHASE_SQL: &str = "SELECT COALESCE((SELECT phase FROM phase_switches ORDER BY id DESC LIMIT 1), 'live')";
const VERSIONS_SQL: &str = "SELECT v.fingerprint, v.registered_at, v.summary, (SELECT COUNT(*) FROM participants p WHERE p.study_version = v.fingerprint),
        (SELECT COUNT(*) FROM participants p WHERE p.study_version = v.fingerprint AND p.completed_at IS NULL AND p.stage <> 'screened_out'),
        v.study_file IS NOT NULL AND v.bundle IS NOT NULL
     FROM study_versions v ORDER BY v.registered_at, v.fingerprint";

fn set_setting(conn: &Connection, key: &str, value: &str) -> StoreResult<()> {
    conn.prepare_cached("INSERT INTO settings (key, value) VALUES (?, ?) ON CONFLICT(key) DO UPDATE SET value = excluded.value")?.execute((key, value))?;
    Ok(())
}

fn current_phase(conn: &Connection) -> rusqlite::Result<Phase> {
    conn.prepare_cached(CURRENT_PHASE_SQL)?.query_row([], |r| r.get(0))
}

/// The audit line of an action on a participant (`exclude`, `include`, `delete`), with the
/// participant's code and phase as their row has them now.
pub(super) fn audit_participant(conn: &Connection, action: &'static str, participant_id: i64, reason: Option<&str>) -> StoreResult<()> {
    conn.prepare_cached("INSERT INTO audit_log (at, action, participant, phase, reason) SELECT ?, ?, code, phase, ? FROM participants WHERE id = ?")?.execute((
        now(),
        action,
        reason,
        participant_id,
    ))?;
    Ok(())
}

fn unix_now() -> i64 {
    time::OffsetDateTime::now_utc().unix_timestamp()
}

impl Store {
    /// Whether the participants' reads work.
    pub async fn ping(&self) -> StoreResult<()> {
        self.reads.point("ping", |c| c.query_row("SELECT 1", [], |_| Ok(()))).await
    }

    pub async fn setting(&self, key: &str) -> StoreResult<Option<String>> {
        let key = key.to_string();
        self.reads.point("setting", move |c| c.prepare_cached("SELECT value FROM settings WHERE key = ?")?.query_row([&key], |r| r.get(0)).optional()).await
    }

    pub async fn set_setting(&self, key: &str, value: &str) -> StoreResult<()> {
        let job = self.single().await?;
        let r = set_setting(job.conn(), key, value);
        job.settle(r).await
    }

    /// The recorded pre-registration's JSON, when `coteach preregister` recorded one.
    pub async fn preregistration(&self) -> StoreResult<Option<String>> {
        self.setting(PREREGISTRATION_SETTING).await
    }

    /// Records a pre-registration (its JSON), in place of any recorded before.
    pub async fn record_preregistration(&self, record: &str) -> StoreResult<()> {
        self.set_setting(PREREGISTRATION_SETTING, record).await
    }

    /// How many participants each study version has in each phase: what data a
    /// pre-registration says were collected already.
    pub async fn phase_counts(&self) -> StoreResult<Vec<PhaseCount>> {
        self.reads
            .experimenter(|c| {
                c.prepare_cached(PHASE_COUNTS_SQL)?.query_map([], |r| Ok(PhaseCount { study_version: r.get(0)?, phase: r.get(1)?, participants: r.get(2)? }))?.collect()
            })
            .await
    }

    /// Whether a write can commit now: one small write through the writer, then whether the
    /// file has room left under its page cap (an in-place update can succeed on a full file).
    /// `Ok(false)`: the write went through but the file is full.
    pub async fn write_probe(&self) -> StoreResult<bool> {
        let at = time::OffsetDateTime::now_utc().unix_timestamp_nanos().to_string();
        let job = self.single().await?;
        let r = set_setting(job.conn(), "health_probe", &at).and_then(|()| {
            Ok(job.conn().query_row("SELECT (SELECT page_count FROM pragma_page_count()), (SELECT max_page_count FROM pragma_max_page_count())", [], |r| {
                Ok((r.get::<_, i64>(0)?, r.get::<_, i64>(1)?))
            })?)
        });
        let (count, max) = job.settle(r).await?;
        Ok(count < max)
    }

    /// Registers a study version with its study file and bundle; a version known already
    /// keeps its registration and gains the file and bundle if it was kept without them.
    pub async fn register_version(&self, fingerprint: &str, summary: &str, study_file: &str, bundle: &str) -> StoreResult<()> {
        let job = self.single().await?;
        let r = job
            .conn()
            .prepare_cached(
                "INSERT INTO study_versions (fingerprint, registered_at, summary, study_file, bundle) VALUES (?, ?, ?, ?, ?)
                 ON CONFLICT(fingerprint) DO UPDATE SET study_file = COALESCE(study_file, excluded.study_file), bundle = COALESCE(bundle, excluded.bundle)",
            )
            .and_then(|mut q| q.execute((fingerprint, now(), summary, study_file, bundle)))
            .map(|_| ())
            .map_err(StoreError::from);
        job.settle(r).await
    }

    /// The kept study files and bundles of every version but `except`, oldest first.
    pub async fn version_sources(&self, except: &str) -> StoreResult<Vec<VersionSources>> {
        let except = except.to_string();
        self.reads
            .experimenter(move |c| {
                c.prepare_cached(
                    "SELECT fingerprint, study_file, bundle FROM study_versions
                     WHERE fingerprint <> ? AND study_file IS NOT NULL AND bundle IS NOT NULL ORDER BY registered_at, fingerprint",
                )?
                .query_map([&except], |r| Ok(VersionSources { fingerprint: r.get(0)?, study_file: r.get(1)?, bundle: r.get(2)? }))?
                .collect()
            })
            .await
    }

    /// Every registered version, oldest first, with its number of participants.
    pub async fn versions(&self) -> StoreResult<Vec<VersionRow>> {
        self.reads
            .experimenter(|c| {
                c.prepare_cached(VERSIONS_SQL)?
                    .query_map([], |r| {
                        Ok(VersionRow { fingerprint: r.get(0)?, registered_at: r.get(1)?, summary: r.get(2)?, participants: r.get(3)?, unfinished: r.get(4)?, kept: r.get(5)? })
                    })?
                    .collect()
            })
            .await
    }

    /// The study's phase for new people: the last switch, live when there was none.
    pub async fn phase(&self) -> StoreResult<Phase> {
        self.reads.point("phase", current_phase).await
    }

    /// Switches the study between pilot and live and writes the audit line, in one
    /// transaction; `false` when it was in that phase already.
    pub async fn switch_phase(&self, phase: Phase, reason: Option<&str>) -> StoreResult<bool> {
        let mut tx = self.begin().await?;
        if tx.phase().await? == phase {
            return Ok(false);
        }
        let at = now();
        tx.conn().prepare_cached("INSERT INTO phase_switches (phase, switched_at) VALUES (?, ?)")?.execute((phase, &at))?;
        tx.conn().prepare_cached("INSERT INTO audit_log (at, action, participant, phase, reason) VALUES (?, 'phase', NULL, ?, ?)")?.execute((&at, phase, reason))?;
        tx.commit().await?;
        Ok(true)
    }

    /// Stores a new experimenter session (by the hash of its id) valid for `ttl_seconds`;
    /// expired sessions are removed on the way.
    pub async fn create_admin_session(&self, id_hash: &str, ttl_seconds: i64) -> StoreResult<()> {
        let t = unix_now();
        let tx = self.begin().await?;
        tx.conn().prepare_cached("DELETE FROM admin_sessions WHERE expires_at <= ?")?.execute([t])?;
        tx.conn().prepare_cached("INSERT INTO admin_sessions (id_hash, created_at, expires_at) VALUES (?, ?, ?)")?.execute((id_hash, now(), t + ttl_seconds))?;
        tx.commit().await
    }

    /// The seconds left of a session that has not expired, `None` when it is unknown,
    /// revoked or expired.
    pub async fn admin_session_left(&self, id_hash: &str) -> StoreResult<Option<i64>> {
        let t = unix_now();
        let id_hash = id_hash.to_string();
        let expires: Option<i64> = self
            .reads
            .point("admin_session_left", move |c| c.prepare_cached("SELECT expires_at FROM admin_sessions WHERE id_hash = ?")?.query_row([&id_hash], |r| r.get(0)).optional())
            .await?;
        Ok(expires.filter(|e| *e > t).map(|e| e - t))
    }

    /// Moves a live session's expiry to `ttl_seconds` from now.
    pub async fn extend_admin_session(&self, id_hash: &str, ttl_seconds: i64) -> StoreResult<()> {
        let t = unix_now();
        let job = self.single().await?;
        let r = job
            .conn()
            .execute("UPDATE admin_sessions SET expires_at = ? WHERE id_hash = ? AND expires_at > ?", (t + ttl_seconds, id_hash, t))
            .map(|_| ())
            .map_err(StoreError::from);
        job.settle(r).await
    }

    pub async fn revoke_admin_session(&self, id_hash: &str) -> StoreResult<()> {
        let job = self.single().await?;
        let r = job.conn().execute("DELETE FROM admin_sessions WHERE id_hash = ?", [id_hash]).map(|_| ()).map_err(StoreError::from);
        job.settle(r).await
    }

    /// Copies a consistent snapshot of the database to `dest` (SQLite's VACUUM INTO), safe
    /// while the server writes.
    pub async fn backup_to(&self, dest: &Path) -> StoreResult<()> {
        // On a reader: the snapshot is of what has committed, and the copy (long on a big
        // file) runs on the pool's own thread, not in-line.
        sqlx::query("VACUUM INTO ?").bind(dest.to_string_lossy().to_string()).execute(&self.long).await.map(|_| ()).map_err(StoreError::from)
    }

    pub async fn integrity_check(&self) -> StoreResult<String> {
        sqlx::query_scalar("PRAGMA integrity_check").fetch_one(&self.long).await.map_err(StoreError::from)
    }
}

impl WriteTx {
    /// The study's phase for new people, as this transaction sees it.
    pub async fn phase(&mut self) -> StoreResult<Phase> {
        Ok(current_phase(self.conn())?)
    }
}
