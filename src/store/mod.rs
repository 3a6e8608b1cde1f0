//! Storage: the only module with SQL. SQLite in WAL mode; every state change goes through
//! one writer connection inside a transaction, committed before the client hears of it.

use rusqlite::OptionalExtension;
use serde::Serialize;
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePool, SqlitePoolOptions, SqliteSynchronous};
use sqlx::{FromRow, Sqlite};
use std::path::Path;
use std::time::Duration;

mod admin_sessions;
mod cache;
mod engine;
mod error;
pub mod export_rows;
mod inline;
mod shown;
mod types;
mod writer;

use crate::study::Stage;
pub use engine::configure_sqlite;
pub use error::{StoreError, StoreResult};
pub use shown::{ItemOrderRow, PlayRow, ServeRow, StageEventRow};
/// Typed JSON columns (round orders, counts) decode into and encode from this.
pub use sqlx::types::Json;
pub use writer::WriterStats;

/// Knobs of the database connection.
#[derive(Debug, Clone)]
pub struct StoreOptions {
    /// How long a statement waits for a lock held by another process before failing.
    pub busy_timeout: Duration,
    /// Caps the database at this many pages (4 KiB each): a full database answers 503.
    pub max_pages: Option<u64>,
    /// Every commit waits for the disk (fsync): survives a power cut, not only a killed
    /// process (`COTEACH_SYNC=full`).
    pub sync_full: bool,
    /// Refuse a second exclusive opener of the same file (a lock on `FILE.lock`): the
    /// server keeps live games in memory, so it must be the file's only writer.
    pub exclusive: bool,
}

impl Default for StoreOptions {
    fn default() -> Self {
        StoreOptions { busy_timeout: Duration::from_secs(5), max_pages: None, sync_full: false, exclusive: false }
    }
}

/// Takes the lock beside the database file, or says who holds it.
fn lock_beside(path: &Path) -> StoreResult<std::fs::File> {
    let mut name = path.as_os_str().to_owned();
    name.push(".lock");
    let lock_path = std::path::PathBuf::from(name);
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .read(true)
        .write(true)
        .open(&lock_path)
        .map_err(|e| StoreError::InUse(format!("cannot open {}: {e}", lock_path.display())))?;
    match file.try_lock() {
        Ok(()) => Ok(file),
        Err(std::fs::TryLockError::WouldBlock) => Err(StoreError::InUse(format!(
            "another coteach process is serving {} (it holds {}); stop it first, or give this one another database",
            path.display(),
            lock_path.display()
        ))),
        Err(std::fs::TryLockError::Error(e)) => Err(StoreError::InUse(format!("cannot lock {}: {e}", lock_path.display()))),
    }
}

/// One file: a single writer (so writes never contend and assignment is serialised), the
/// participants' point reads in-line beside it, and sqlx pools for the long reads (WAL lets
/// them all read while the writer writes).
#[derive(Clone, Debug)]
pub struct Store {
    read: SqlitePool,
    /// The experimenter's reads (dashboard, analysis, lists) on their own connection, so
    /// that they never queue participants' reads.
    admin_read: SqlitePool,
    writer: std::sync::Arc<writer::GroupWriter>,
    /// The participants' point reads, in-line on the request's thread.
    inline: std::sync::Arc<inline::InlineReads>,
    /// The participants of the tokens seen, as committed.
    cache: std::sync::Arc<cache::ParticipantCache>,
    /// Held while the store is open when it was opened exclusive (`serve`): the live games
    /// in memory are the authority between commits, so no second server may write the file.
    _lock: Option<std::sync::Arc<std::fs::File>>,
}

#[derive(Debug, Clone, FromRow, Serialize)]
pub struct ParticipantRow {
    pub id: i64,
    pub code: String,
    pub condition: String,
    pub latin_row: i64,
    /// Configuration names in the order played.
    pub round_order: Json<Vec<String>>,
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
    /// `pilot`, `live` or `simulated`.
    pub phase: String,
}

impl ParticipantRow {
    /// The study version, as exports print it (`NA` when unknown).
    pub fn study_version(&self) -> &str {
        self.study_version.as_deref().unwrap_or("NA")
    }
    pub fn rounds(&self) -> Vec<String> {
        self.round_order.0.clone()
    }
}

#[derive(Debug, Clone, FromRow, Serialize)]
pub struct GameRow {
    pub id: i64,
    pub participant_id: i64,
    pub round: i64,
    pub configuration: String,
    /// Objects left per kind, in the study's kind order.
    pub counts: Json<Vec<u8>>,
    pub steps_left: i64,
    pub turn: i64,
    pub score: f64,
    pub done: bool,
    pub started_at: String,
    pub state_shown_at: String,
    pub finished_at: Option<String>,
    pub optimal_score: f64,
    pub performance_ratio: Option<f64>,
    pub human_idle_share: Option<f64>,
    pub robot_idle_share: Option<f64>,
    pub concurrent_share: Option<f64>,
    pub collisions: Option<i64>,
    pub mean_decision_ms: Option<f64>,
}

impl GameRow {
    pub fn counts(&self) -> Vec<u8> {
        self.counts.0.clone()
    }
}

#[derive(Debug, Clone, FromRow, Serialize)]
pub struct TurnRow {
    pub game_id: i64,
    pub turn: i64,
    pub counts_before: Json<Vec<u8>>,
    pub steps_left_before: i64,
    pub human: String,
    pub robot: String,
    pub collision: bool,
    pub reward: f64,
    pub score: f64,
    pub shown_at: String,
    pub received_at: String,
    pub decision_ms: Option<f64>,
    pub answer: String,
    pub counts_after: Json<Vec<u8>>,
    pub steps_left_after: i64,
    pub done_after: bool,
}

#[derive(Debug, Clone, FromRow, Serialize)]
pub struct StrategyRow {
    pub participant_id: i64,
    pub round: i64,
    pub configuration: String,
    pub choice: String,
    pub correct: bool,
    pub option_order: String,
    pub answered_at: String,
}

#[derive(Debug, Clone, FromRow, Serialize)]
pub struct SurveyRow {
    pub participant_id: i64,
    pub item_id: String,
    pub value: i64,
    pub answered_at: String,
}

#[derive(Debug, FromRow)]
struct TurnContextRow {
    #[sqlx(flatten)]
    participant: ParticipantRow,
    g_id: Option<i64>,
    g_configuration: Option<String>,
    g_counts: Option<Json<Vec<u8>>>,
    g_steps_left: Option<i64>,
    g_turn: Option<i64>,
    g_score: Option<f64>,
    g_done: Option<bool>,
    g_started_at: Option<String>,
    g_state_shown_at: Option<String>,
    g_optimal_score: Option<f64>,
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
    pub prolific_pid: Option<String>,
    pub study_id: Option<String>,
    pub session_id: Option<String>,
    pub study_version: String,
    /// `pilot`, `live` or `simulated`.
    pub phase: String,
}

/// The measures stored when a game ends.
#[derive(Debug, Clone, Copy)]
pub struct GameEnd {
    pub performance_ratio: f64,
    pub human_idle_share: f64,
    pub robot_idle_share: f64,
    pub concurrent_share: f64,
    pub collisions: i64,
    pub mean_decision_ms: Option<f64>,
}

/// The one time format of the database: UTC, milliseconds, `Z`, always 24 characters, so
/// that text order is time order (`2026-12-15T04:20:00.123Z`; the CHECKs of migration 0002
/// refuse anything else). It is also valid RFC 3339.
const TIME_FORMAT: &[time::format_description::BorrowedFormatItem<'static>] =
    time::macros::format_description!("[year]-[month]-[day]T[hour]:[minute]:[second].[subsecond digits:3]Z");

pub fn format_time(t: time::OffsetDateTime) -> String {
    t.to_offset(time::UtcOffset::UTC).format(TIME_FORMAT).expect("formats")
}

pub fn now() -> String {
    format_time(time::OffsetDateTime::now_utc())
}

pub fn minutes_ago(m: u32) -> String {
    format_time(time::OffsetDateTime::now_utc() - time::Duration::minutes(m as i64))
}

/// A registered study version.
#[derive(Debug, Clone, FromRow)]
pub struct VersionRow {
    pub fingerprint: String,
    pub registered_at: String,
    pub summary: String,
    /// Participants who ran it.
    pub participants: i64,
}

/// One line of the audit log.
#[derive(Debug, Clone, FromRow)]
pub struct AuditRow {
    pub id: i64,
    pub at: String,
    pub action: String,
    pub participant: Option<String>,
    pub phase: Option<String>,
    pub reason: Option<String>,
}

impl Store {
    /// Opens (creating when missing) the database file and applies the migrations.
    pub async fn open(path: &Path) -> StoreResult<Store> {
        Self::open_with(path, &StoreOptions::default()).await
    }

    pub async fn open_with(path: &Path, o: &StoreOptions) -> StoreResult<Store> {
        // Before anything touches the file: a second server must not even migrate it.
        let lock = if o.exclusive { Some(std::sync::Arc::new(lock_beside(path)?)) } else { None };
        let mut opts = SqliteConnectOptions::new()
            .filename(path)
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            // NORMAL in WAL mode: a commit survives a process crash (kill -9); an OS crash or
            // power cut may lose the last commits. See docs/reliability.md.
            .synchronous(SqliteSynchronous::Normal)
            .foreign_keys(true)
            .busy_timeout(o.busy_timeout);
        // Migrations run before the page cap applies: the cap guards the data, and a schema
        // rebuild (migration 0002 holds the old and new tables at once) never fails half-way
        // on it. A cap below the migrated file's size is raised to that size by SQLite.
        {
            let migrator = SqlitePoolOptions::new().max_connections(1).connect_with(opts.clone()).await?;
            sqlx::migrate!("./migrations").run(&migrator).await?;
            migrator.close().await;
        }
        if let Some(pages) = o.max_pages {
            opts = opts.pragma("max_page_count", pages.to_string());
        }
        let write = writer::WriterOptions { path: path.to_path_buf(), sync_full: o.sync_full, max_pages: o.max_pages };
        let read_only = opts.read_only(true);
        let read = SqlitePoolOptions::new().max_connections(4).connect_with(read_only.clone()).await?;
        let admin_read = SqlitePoolOptions::new().max_connections(1).connect_with(read_only).await?;
        let cache = std::sync::Arc::new(cache::ParticipantCache::default());
        Ok(Store {
            writer: writer::GroupWriter::new(write, cache.clone(), o.busy_timeout),
            inline: std::sync::Arc::new(inline::InlineReads::new(path)),
            cache,
            read,
            admin_read,
            _lock: lock,
        })
    }

    /// How the group commit has gone so far.
    pub fn writer_stats(&self) -> WriterStats {
        self.writer.stats()
    }

    pub async fn close(&self) {
        self.writer.close().await;
        let st = self.writer.stats();
        tracing::info!(
            batches = st.batches_committed,
            writes = st.jobs_committed,
            lost = st.batches_lost,
            late = st.late_commits,
            checkpoints = st.checkpoints,
            checkpoint_ms = format!("{:.1}", st.checkpoint_time.as_secs_f64() * 1e3),
            longest_checkpoint_ms = format!("{:.1}", st.longest_checkpoint.as_secs_f64() * 1e3),
            copy_beside_ms = format!("{:.1}", st.copy_time.as_secs_f64() * 1e3),
            writes_per_commit = format!("{:.1}", st.jobs_committed as f64 / st.batches_committed.max(1) as f64),
            "group commit"
        );
        self.inline.close();
        self.read.close().await;
        self.admin_read.close().await;
    }

    /// The same store with its reads on the experimenter's own connection.
    pub fn admin_reads(&self) -> Store {
        Store { read: self.admin_read.clone(), ..self.clone() }
    }

    pub async fn ping(&self) -> StoreResult<()> {
        sqlx::query("SELECT 1").execute(&self.read).await.map(|_| ()).map_err(StoreError::from)
    }

    /// A write transaction: a job of the open batch, inside its own savepoint.
    pub async fn begin(&self) -> StoreResult<WriteTx> {
        Ok(WriteTx(self.writer.job(true, std::time::Instant::now()).await?))
    }

    /// How long a state change may wait in all (for the lock of another process, and in
    /// the queue for the writer) before it is refused as unavailable.
    pub fn busy_timeout(&self) -> Duration {
        self.writer.budget()
    }

    /// A job for one statement (atomic on its own, so no savepoint): pass its result to
    /// `Job::settle`.
    pub(super) async fn single(&self) -> StoreResult<writer::Job> {
        self.writer.job(false, std::time::Instant::now()).await
    }

    pub async fn setting(&self, key: &str) -> StoreResult<Option<String>> {
        sqlx::query_scalar("SELECT value FROM settings WHERE key = ?").bind(key).fetch_optional(&self.read).await.map_err(StoreError::from)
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

    pub async fn set_setting(&self, key: &str, value: &str) -> StoreResult<()> {
        let job = self.single().await?;
        let r = set_setting(job.conn(), key, value);
        job.settle(r).await
    }

    pub async fn participant_by_token(&self, token_hash: &str) -> StoreResult<Option<ParticipantRow>> {
        const SQL: &str = "SELECT p.* FROM sessions s JOIN participants p ON p.id = s.participant_id WHERE s.token_hash = ?";
        let epoch = match self.cache.get(token_hash) {
            Ok(p) => return Ok(Some(p)),
            Err(epoch) => epoch,
        };
        let found = match self.inline.read("participant_by_token", |c| c.prepare_cached(SQL)?.query_row([token_hash], inline::participant).optional()) {
            Some(found) => found,
            None => sqlx::query_as::<_, ParticipantRow>(SQL).bind(token_hash).fetch_optional(&self.read).await?,
        };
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

    /// The participant of a token and their game of one round, in one query: the turn
    /// endpoint's hot path.
    pub async fn turn_context(&self, token_hash: &str, round: i64) -> StoreResult<Option<(ParticipantRow, Option<GameRow>)>> {
        let row = sqlx::query_as::<_, TurnContextRow>(
            "SELECT p.*, g.id AS g_id, g.configuration AS g_configuration, g.counts AS g_counts, g.steps_left AS g_steps_left,
                    g.turn AS g_turn, g.score AS g_score, g.done AS g_done, g.started_at AS g_started_at,
                    g.state_shown_at AS g_state_shown_at, g.optimal_score AS g_optimal_score
             FROM sessions s JOIN participants p ON p.id = s.participant_id
             LEFT JOIN games g ON g.participant_id = p.id AND g.round = ?
             WHERE s.token_hash = ?",
        )
        .bind(round)
        .bind(token_hash)
        .fetch_optional(&self.read)
        .await?;
        Ok(row.map(|r| {
            let game = match (r.g_id, r.g_configuration, r.g_counts, r.g_steps_left, r.g_turn, r.g_score, r.g_done, r.g_started_at, r.g_state_shown_at, r.g_optimal_score) {
                (
                    Some(id),
                    Some(configuration),
                    Some(counts),
                    Some(steps_left),
                    Some(turn),
                    Some(score),
                    Some(done),
                    Some(started_at),
                    Some(state_shown_at),
                    Some(optimal_score),
                ) => Some(GameRow {
                    id,
                    participant_id: r.participant.id,
                    round,
                    configuration,
                    counts,
                    steps_left,
                    turn,
                    score,
                    done,
                    started_at,
                    state_shown_at,
                    finished_at: None,
                    optimal_score,
                    performance_ratio: None,
                    human_idle_share: None,
                    robot_idle_share: None,
                    concurrent_share: None,
                    collisions: None,
                    mean_decision_ms: None,
                }),
                _ => None,
            };
            (r.participant, game)
        }))
    }

    pub async fn participant_by_code(&self, code: &str) -> StoreResult<Option<ParticipantRow>> {
        sqlx::query_as::<_, ParticipantRow>("SELECT * FROM participants WHERE code = ?").bind(code).fetch_optional(&self.read).await.map_err(StoreError::from)
    }

    /// Unfinished participants whose last action was at `since` or later, newest first.
    pub async fn unfinished_since(&self, since: &str, limit: i64) -> StoreResult<Vec<ParticipantRow>> {
        sqlx::query_as::<_, ParticipantRow>("SELECT * FROM participants WHERE completed_at IS NULL AND last_seen_at >= ? ORDER BY last_seen_at DESC, id DESC LIMIT ?")
            .bind(since)
            .bind(limit)
            .fetch_all(&self.read)
            .await
            .map_err(StoreError::from)
    }

    pub async fn participants(&self) -> StoreResult<Vec<ParticipantRow>> {
        sqlx::query_as::<_, ParticipantRow>("SELECT * FROM participants ORDER BY id").fetch_all(&self.read).await.map_err(StoreError::from)
    }

    pub async fn game(&self, participant_id: i64, round: i64) -> StoreResult<Option<GameRow>> {
        if let Some(found) = self.inline.read("game", |c| c.prepare_cached(GAME_SQL)?.query_row((participant_id, round), inline::game).optional()) {
            return Ok(found);
        }
        game_query(participant_id, round).fetch_optional(&self.read).await.map_err(StoreError::from)
    }

    pub async fn games(&self) -> StoreResult<Vec<GameRow>> {
        sqlx::query_as::<_, GameRow>("SELECT * FROM games ORDER BY participant_id, round").fetch_all(&self.read).await.map_err(StoreError::from)
    }

    pub async fn games_of(&self, participant_id: i64) -> StoreResult<Vec<GameRow>> {
        sqlx::query_as::<_, GameRow>("SELECT * FROM games WHERE participant_id = ? ORDER BY round").bind(participant_id).fetch_all(&self.read).await.map_err(StoreError::from)
    }

    pub async fn turns(&self, game_id: i64) -> StoreResult<Vec<TurnRow>> {
        if let Some(found) = self.inline.read("turns", |c| c.prepare_cached(TURNS_SQL)?.query_map([game_id], inline::turn)?.collect()) {
            return Ok(found);
        }
        turns_query(game_id).fetch_all(&self.read).await.map_err(StoreError::from)
    }

    pub async fn all_turns(&self) -> StoreResult<Vec<TurnRow>> {
        sqlx::query_as::<_, TurnRow>("SELECT * FROM turns ORDER BY game_id, turn").fetch_all(&self.read).await.map_err(StoreError::from)
    }

    pub async fn views(&self, participant_id: i64, round: i64) -> StoreResult<Vec<i64>> {
        if let Some(found) = self.inline.read("views", |c| c.prepare_cached(VIEWS_SQL)?.query_map((participant_id, round), |r| r.get(0))?.collect()) {
            return Ok(found);
        }
        views_query(participant_id, round).fetch_all(&self.read).await.map_err(StoreError::from)
    }

    pub async fn strategy_answers(&self) -> StoreResult<Vec<StrategyRow>> {
        sqlx::query_as::<_, StrategyRow>("SELECT * FROM strategy_answers ORDER BY participant_id, round").fetch_all(&self.read).await.map_err(StoreError::from)
    }

    pub async fn strategy_answers_of(&self, participant_id: i64) -> StoreResult<Vec<StrategyRow>> {
        sqlx::query_as::<_, StrategyRow>("SELECT * FROM strategy_answers WHERE participant_id = ? ORDER BY round")
            .bind(participant_id)
            .fetch_all(&self.read)
            .await
            .map_err(StoreError::from)
    }

    pub async fn survey_answers(&self) -> StoreResult<Vec<SurveyRow>> {
        sqlx::query_as::<_, SurveyRow>("SELECT * FROM survey_answers ORDER BY participant_id, item_id").fetch_all(&self.read).await.map_err(StoreError::from)
    }

    pub async fn survey_answers_of(&self, participant_id: i64) -> StoreResult<Vec<SurveyRow>> {
        sqlx::query_as::<_, SurveyRow>("SELECT * FROM survey_answers WHERE participant_id = ? ORDER BY item_id")
            .bind(participant_id)
            .fetch_all(&self.read)
            .await
            .map_err(StoreError::from)
    }

    /// Excludes or includes a participant and writes the audit line, in one transaction.
    pub async fn set_excluded(&self, participant_id: i64, excluded: bool, reason: Option<&str>) -> StoreResult<bool> {
        let mut tx = self.begin().await?;
        tx.0.touched().participant(participant_id);
        let n = tx.conn().prepare_cached("UPDATE participants SET excluded = ?, exclusion_reason = ? WHERE id = ?")?.execute((excluded, reason, participant_id))?;
        if n != 1 {
            return Ok(false);
        }
        tx.conn().prepare_cached("INSERT INTO audit_log (at, action, participant, phase, reason) SELECT ?, ?, code, phase, ? FROM participants WHERE id = ?")?.execute((
            now(),
            if excluded { "exclude" } else { "include" },
            reason,
            participant_id,
        ))?;
        tx.commit().await?;
        Ok(true)
    }

    /// Deletes a participant and every row of theirs (each table referencing participants
    /// does so ON DELETE CASCADE), and writes the audit line, in one transaction. `None`
    /// when there is no such participant; else their code.
    pub async fn delete_participant(&self, participant_id: i64, reason: Option<&str>) -> StoreResult<Option<String>> {
        let mut tx = self.begin().await?;
        tx.0.touched().participant(participant_id);
        let found: Option<(String, String)> =
            tx.conn().prepare_cached("SELECT code, phase FROM participants WHERE id = ?")?.query_row([participant_id], |r| Ok((r.get(0)?, r.get(1)?))).optional()?;
        let Some((code, phase)) = found else {
            return Ok(None);
        };
        tx.conn().prepare_cached("DELETE FROM participants WHERE id = ?")?.execute([participant_id])?;
        tx.conn().prepare_cached("INSERT INTO audit_log (at, action, participant, phase, reason) VALUES (?, 'delete', ?, ?, ?)")?.execute((now(), &code, &phase, reason))?;
        tx.commit().await?;
        Ok(Some(code))
    }

    /// The participant of a recruiting-platform id, if any.
    pub async fn participant_by_prolific(&self, pid: &str) -> StoreResult<Option<ParticipantRow>> {
        sqlx::query_as::<_, ParticipantRow>("SELECT p.* FROM platform_ids x JOIN participants p ON p.id = x.participant_id WHERE x.prolific_pid = ?")
            .bind(pid)
            .fetch_optional(&self.read)
            .await
            .map_err(StoreError::from)
    }

    /// Registers a study version (nothing when it is known already).
    pub async fn register_version(&self, fingerprint: &str, summary: &str) -> StoreResult<()> {
        let job = self.single().await?;
        let r = job
            .conn()
            .prepare_cached("INSERT INTO study_versions (fingerprint, registered_at, summary) VALUES (?, ?, ?) ON CONFLICT(fingerprint) DO NOTHING")
            .and_then(|mut q| q.execute((fingerprint, now(), summary)))
            .map(|_| ())
            .map_err(StoreError::from);
        job.settle(r).await
    }

    /// Participants enrolled before versions were recorded join `fingerprint`; how many.
    pub async fn adopt_unversioned(&self, fingerprint: &str) -> StoreResult<u64> {
        let mut job = self.single().await?;
        job.touched().everyone();
        let r = job.conn().execute("UPDATE participants SET study_version = ? WHERE study_version IS NULL", [fingerprint]).map_err(StoreError::from);
        Ok(job.settle(r).await? as u64)
    }

    /// Participants without a recorded version.
    pub async fn unversioned(&self) -> StoreResult<i64> {
        sqlx::query_scalar("SELECT COUNT(*) FROM participants WHERE study_version IS NULL").fetch_one(&self.read).await.map_err(StoreError::from)
    }

    /// Every registered version, oldest first, with its number of participants.
    pub async fn versions(&self) -> StoreResult<Vec<VersionRow>> {
        sqlx::query_as::<_, VersionRow>(
            "SELECT v.fingerprint, v.registered_at, v.summary, (SELECT COUNT(*) FROM participants p WHERE p.study_version = v.fingerprint) AS participants
             FROM study_versions v ORDER BY v.registered_at, v.fingerprint",
        )
        .fetch_all(&self.read)
        .await
        .map_err(StoreError::from)
    }

    /// The study's phase for new people: the last switch, `live` when there was none.
    pub async fn phase(&self) -> StoreResult<String> {
        current_phase_query().fetch_one(&self.read).await.map_err(StoreError::from)
    }

    /// Switches the study between `pilot` and `live` and writes the audit line, in one
    /// transaction; `false` when it was in that phase already.
    pub async fn switch_phase(&self, phase: &str, reason: Option<&str>) -> StoreResult<bool> {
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

    /// Every table of the database with its number of rows (for the deletion test and checks).
    pub async fn row_counts(&self) -> StoreResult<Vec<(String, i64)>> {
        let names: Vec<String> = sqlx::query_scalar("SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%' ORDER BY name").fetch_all(&self.read).await?;
        let mut out = Vec::new();
        for n in names {
            let q = format!("SELECT COUNT(*) FROM \"{}\"", n.replace('"', "\"\""));
            let c: i64 = sqlx::query_scalar(sqlx::AssertSqlSafe(q)).fetch_one(&self.read).await?;
            out.push((n, c));
        }
        Ok(out)
    }

    /// Stores a turn that does not end its game, with the game's move (`store_turn`), in the
    /// open batch, answered once the batch has committed. `Ok(false)`: the turn was not the
    /// game's next (a concurrent copy of the same request got there first). `since`: when the
    /// request began waiting, so that its waits do not add up; `participant_id`: the player,
    /// whose `last_seen_at` the turn moves.
    pub async fn record_turn(&self, t: &TurnRow, participant_id: i64, since: std::time::Instant) -> StoreResult<bool> {
        match self.writer.turn(writer::TurnWrite::Next { row: t.clone(), participant_id }, since).await {
            Ok(_) => Ok(true),
            Err(StoreError::StaleTurn) => Ok(false),
            Err(e) => Err(e),
        }
    }

    /// Stores a game's last turn, the game's measures and the participant's move to
    /// `to` (from `from`, only if they are still there) with its stage event: queued with the
    /// other turns and stored in the open batch by whoever holds the writer. `Ok(false)`:
    /// the turn was played already (nothing stored). A participant no longer at `from`
    /// cannot happen while the game is live in memory; should it, the whole batch is undone
    /// and `BatchLost` told.
    pub async fn record_last_turn(&self, t: &TurnRow, end: &GameEnd, participant_id: i64, from: (&str, i64), to: (&str, i64), since: std::time::Instant) -> StoreResult<bool> {
        let last = writer::LastTurn { row: t.clone(), end: *end, participant_id, from: (from.0.to_string(), from.1), to: (to.0.to_string(), to.1), at: now() };
        match self.writer.turn(writer::TurnWrite::Last(Box::new(last)), since).await {
            Ok(()) => Ok(true),
            Err(StoreError::StaleTurn) => Ok(false),
            Err(e) => Err(e),
        }
    }

    pub async fn turn(&self, game_id: i64, turn: i64) -> StoreResult<Option<TurnRow>> {
        sqlx::query_as::<_, TurnRow>("SELECT * FROM turns WHERE game_id = ? AND turn = ?").bind(game_id).bind(turn).fetch_optional(&self.read).await.map_err(StoreError::from)
    }

    /// Copies a consistent snapshot of the database to `dest` (SQLite's VACUUM INTO), safe
    /// while the server writes.
    pub async fn backup_to(&self, dest: &Path) -> StoreResult<()> {
        // On a reader: the snapshot is of what has committed, and the copy (long on a big
        // file) runs on the pool's own thread, not in-line.
        sqlx::query("VACUUM INTO ?").bind(dest.to_string_lossy().to_string()).execute(&self.admin_read).await.map(|_| ()).map_err(StoreError::from)
    }

    pub async fn integrity_check(&self) -> StoreResult<String> {
        sqlx::query_scalar("PRAGMA integrity_check").fetch_one(&self.read).await.map_err(StoreError::from)
    }
}

// Queries that both the readers and a write transaction run.
type QueryAs<T> = sqlx::query::QueryAs<'static, Sqlite, T, sqlx::sqlite::SqliteArguments>;

fn participant_by_id(conn: &rusqlite::Connection, id: i64) -> rusqlite::Result<ParticipantRow> {
    conn.prepare_cached("SELECT * FROM participants WHERE id = ?")?.query_row([id], inline::participant)
}

fn set_setting(conn: &rusqlite::Connection, key: &str, value: &str) -> StoreResult<()> {
    conn.prepare_cached("INSERT INTO settings (key, value) VALUES (?, ?) ON CONFLICT(key) DO UPDATE SET value = excluded.value")?.execute((key, value))?;
    Ok(())
}

const GAME_SQL: &str = "SELECT * FROM games WHERE participant_id = ? AND round = ?";
/// ?1: since, ?2: version, ?3: phase.
pub(super) const BALANCE_COUNTS_SQL: &str = "SELECT condition, SUM(n) FROM (
        SELECT condition, n FROM balance_completed WHERE study_version = ?2 AND phase = ?3
        UNION ALL
        SELECT a.condition, (SELECT COUNT(*) FROM participants p WHERE p.study_version = ?2 AND p.phase = ?3
            AND p.completed_at IS NULL AND p.condition = a.condition AND p.last_seen_at >= ?1)
        FROM assigned_counts a WHERE a.study_version = ?2 AND a.phase = ?3
    ) GROUP BY condition HAVING SUM(n) > 0";
/// The same counts as everyone assigned minus the stale: ?1: since, ?2: version, ?3: phase.
/// Both read the index once per condition (every condition with a participant has a kept
/// count), from the first entry they count to the last.
pub(super) const BALANCE_BY_STALE_SQL: &str = "WITH balance(condition, n) AS MATERIALIZED (
        SELECT a.condition, a.n - (SELECT COUNT(*) FROM participants p WHERE p.study_version = ?2 AND p.phase = ?3
            AND p.completed_at IS NULL AND p.condition = a.condition AND p.last_seen_at < ?1)
        FROM assigned_counts a WHERE a.study_version = ?2 AND a.phase = ?3
    ) SELECT condition, n FROM balance WHERE n > 0";
/// Everyone assigned and everyone completed in version ?1 and phase ?2 (both kept).
const KEPT_TOTALS_SQL: &str = "SELECT (SELECT COALESCE(SUM(n), 0) FROM assigned_counts WHERE study_version = ?1 AND phase = ?2),
        (SELECT COALESCE(SUM(n), 0) FROM balance_completed WHERE study_version = ?1 AND phase = ?2)";
/// The participants assigned to condition ?1 in version ?2 and phase ?3 (kept by triggers).
const ASSIGNED_SQL: &str = "SELECT COALESCE((SELECT n FROM assigned_counts WHERE condition = ?1 AND study_version = ?2 AND phase = ?3), 0)";
pub(super) const TURNS_SQL: &str = "SELECT * FROM turns WHERE game_id = ? ORDER BY turn";
const VIEWS_SQL: &str = "SELECT demonstration FROM demonstration_views WHERE participant_id = ? AND round = ? ORDER BY demonstration";

fn game_query(participant_id: i64, round: i64) -> QueryAs<GameRow> {
    sqlx::query_as::<_, GameRow>(GAME_SQL).bind(participant_id).bind(round)
}

fn turns_query(game_id: i64) -> QueryAs<TurnRow> {
    sqlx::query_as::<_, TurnRow>(TURNS_SQL).bind(game_id)
}

const CURRENT_PHASE_SQL: &str = "SELECT COALESCE((SELECT phase FROM phase_switches ORDER BY id DESC LIMIT 1), 'live')";

fn current_phase_query() -> sqlx::query::QueryScalar<'static, Sqlite, String, sqlx::sqlite::SqliteArguments> {
    sqlx::query_scalar(CURRENT_PHASE_SQL)
}

fn views_query(participant_id: i64, round: i64) -> sqlx::query::QueryScalar<'static, Sqlite, i64, sqlx::sqlite::SqliteArguments> {
    sqlx::query_scalar(VIEWS_SQL).bind(participant_id).bind(round)
}

const INSERT_TURN_SQL: &str = "INSERT INTO turns (game_id, turn, counts_before, steps_left_before, human, robot, collision, reward, score, shown_at, received_at, decision_ms, answer, counts_after, steps_left_after, done_after)
     VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)";

/// A participant's last request.
const SEEN_SQL: &str = "UPDATE participants SET last_seen_at = ? WHERE id = ?";

/// The game's move to the state after its turn, only if the turn is the game's next.
const ADVANCE_GAME_SQL: &str = "UPDATE games SET counts = ?1, steps_left = ?2, turn = ?3 + 1, score = ?4, done = ?5, state_shown_at = ?6
     WHERE id = ?7 AND turn = ?3 AND done = 0";

/// Stores one turn and moves its game to the state after it, as one-row statements without
/// triggers (migration 0010: a statement firing triggers inside the batch has SQLite journal
/// every page it touches). `StaleTurn`: it was not the game's next, and nothing is written.
/// Once the turn's row is in, any other error undoes the whole batch: a turn and its game's
/// state are never stored apart. `participant_id`: the game's player.
fn store_turn(conn: &rusqlite::Connection, t: &TurnRow, participant_id: i64) -> StoreResult<()> {
    let (before, after) = (serde_json::to_string(&t.counts_before.0).expect("counts serialise"), serde_json::to_string(&t.counts_after.0).expect("counts serialise"));
    // The row first: a turn number played already (the primary key) or a refused value is
    // refused alone, before anything is written.
    conn.prepare_cached(INSERT_TURN_SQL)?
        .execute(rusqlite::params![
            t.game_id,
            t.turn,
            before,
            t.steps_left_before,
            t.human,
            t.robot,
            t.collision,
            t.reward,
            t.score,
            t.shown_at,
            t.received_at,
            t.decision_ms,
            t.answer,
            after,
            t.steps_left_after,
            t.done_after
        ])
        .map_err(|e| StoreError::from(e).of_turn())?;
    let moved = conn
        .prepare_cached(ADVANCE_GAME_SQL)
        .and_then(|mut q| q.execute(rusqlite::params![after, t.steps_left_after, t.turn, t.score, t.done_after, t.received_at, t.game_id]))
        .map_err(undoes_the_batch)?;
    if moved == 0 {
        // Ahead of the game's turn, or the game is over: the row goes again.
        conn.prepare_cached("DELETE FROM turns WHERE game_id = ? AND turn = ?").and_then(|mut q| q.execute((t.game_id, t.turn))).map_err(undoes_the_batch)?;
        return Err(StoreError::StaleTurn);
    }
    conn.prepare_cached(SEEN_SQL).and_then(|mut q| q.execute((&t.received_at, participant_id))).map_err(undoes_the_batch)?;
    Ok(())
}

/// An error half-way through a write of several statements: never a refusal told to one
/// request alone (the writer answers those and goes on with the batch), so the batch,
/// holding the first half, is rolled back.
fn undoes_the_batch(e: rusqlite::Error) -> StoreError {
    match StoreError::from(e) {
        StoreError::Conflict(e) => StoreError::Other(sqlx::Error::Protocol(format!("a write refused half-way: {e}"))),
        e => e,
    }
}

/// A game's last turn, the game's measures and the participant's move on with its stage
/// event. A participant no longer at the game's step cannot happen while the game is live
/// in memory; should it, this is an error that undoes the whole batch (the turn and the
/// game's measures are already written in it).
fn store_last_turn(conn: &rusqlite::Connection, l: &writer::LastTurn) -> StoreResult<()> {
    store_turn(conn, &l.row, l.participant_id)?;
    finish_game(conn, l.row.game_id, &l.end, &l.at)?;
    if !move_on(conn, l.participant_id, (&l.from.0, l.from.1), (&l.to.0, l.to.1), &l.at)? {
        tracing::error!(participant = l.participant_id, "a game's last turn found its participant elsewhere than at the game");
        return Err(StoreError::Other(sqlx::Error::Protocol("the participant was not at the game's step".into())));
    }
    Ok(())
}

fn finish_game(conn: &rusqlite::Connection, game_id: i64, end: &GameEnd, at: &str) -> rusqlite::Result<usize> {
    conn.prepare_cached("UPDATE games SET finished_at = ?, performance_ratio = ?, human_idle_share = ?, robot_idle_share = ?, concurrent_share = ?, collisions = ?, mean_decision_ms = ? WHERE id = ?")?
        .execute(rusqlite::params![at, end.performance_ratio, end.human_idle_share, end.robot_idle_share, end.concurrent_share, end.collisions, end.mean_decision_ms, game_id])
}

/// The move of a participant still at `from` to `to`, with its stage event; `false` when
/// they were not at `from` (nothing written).
fn move_on(conn: &rusqlite::Connection, participant_id: i64, from: (&str, i64), to: (&str, i64), at: &str) -> rusqlite::Result<bool> {
    let moved = conn.prepare_cached("UPDATE participants SET stage = ?, round = ?, last_seen_at = ? WHERE id = ? AND stage = ? AND round = ?")?.execute((
        to.0,
        to.1,
        at,
        participant_id,
        from.0,
        from.1,
    ))? == 1;
    if moved {
        conn.prepare_cached(INSERT_STAGE_EVENT_SQL)?.execute((participant_id, to.0, to.1, at))?;
    }
    Ok(moved)
}

const INSERT_STAGE_EVENT_SQL: &str = "INSERT INTO stage_events (participant_id, stage, round, entered_at) VALUES (?, ?, ?, ?)";

/// One write transaction: a job of the open batch inside its own savepoint. Dropping it
/// without `commit` rolls its writes back; `commit` answers once the batch has committed.
pub struct WriteTx(writer::Job);

impl WriteTx {
    pub async fn commit(self) -> StoreResult<()> {
        self.0.commit().await
    }

    /// Ends a transaction that found nothing to write, once what it read is committed: it
    /// may have read other requests' writes of the open batch, and an answer drawn from
    /// them must not go out before they are stored.
    pub async fn end_read(self) -> StoreResult<()> {
        self.0.commit().await
    }

    fn conn(&self) -> &rusqlite::Connection {
        self.0.conn()
    }

    pub async fn participant_by_prolific(&mut self, pid: &str) -> StoreResult<Option<ParticipantRow>> {
        Ok(self
            .conn()
            .prepare_cached("SELECT p.* FROM platform_ids x JOIN participants p ON p.id = x.participant_id WHERE x.prolific_pid = ?")?
            .query_row([pid], inline::participant)
            .optional()?)
    }

    pub async fn participant(&mut self, id: i64) -> StoreResult<ParticipantRow> {
        Ok(participant_by_id(self.conn(), id)?)
    }

    /// The study's phase for new people, as this transaction sees it.
    pub async fn phase(&mut self) -> StoreResult<String> {
        Ok(self.conn().prepare_cached(CURRENT_PHASE_SQL)?.query_row([], |r| r.get(0))?)
    }

    /// Participants per condition that count for balance: of this study version and phase,
    /// completed (a count kept by triggers, migration 0007) or seen since `since`. Balance
    /// is kept within a (version, phase): bots never count towards people, nor pilots
    /// towards live participants.
    ///
    /// Two ways give the same numbers: the completed plus the active ones read from the
    /// index, or everyone assigned (kept too, migration 0009) minus the stale ones (not
    /// completed, not seen since) read from it. Each reads an index entry per participant
    /// it counts, so this reads whichever of the two sets was the smaller at the last count:
    /// at a launch every participant is active (500 entries read at each enrolment, a third
    /// of its cost, made the first enrolments of a burst queue), in a long study the stale
    /// ones (dropouts) pile up instead.
    pub async fn balance_counts(&mut self, since: &str, version: &str, phase: &str) -> StoreResult<Vec<(String, i64)>> {
        use std::sync::atomic::Ordering::Relaxed;
        let sql = if self.0.balance_by_stale().load(Relaxed) { BALANCE_BY_STALE_SQL } else { BALANCE_COUNTS_SQL };
        let rows = self.conn().prepare_cached(sql)?.query_map((since, version, phase), |r| Ok((r.get(0)?, r.get(1)?)))?.collect::<rusqlite::Result<Vec<(String, i64)>>>()?;
        let (assigned, completed): (i64, i64) = self.conn().prepare_cached(KEPT_TOTALS_SQL)?.query_row((version, phase), |r| Ok((r.get(0)?, r.get(1)?)))?;
        let balanced: i64 = rows.iter().map(|(_, n)| n).sum();
        let (active, stale) = (balanced - completed, assigned - balanced);
        self.0.balance_by_stale().store(stale < active, Relaxed);
        Ok(rows)
    }

    /// Everyone ever assigned to a condition in this version and phase: drives the
    /// Latin-square row.
    pub async fn assigned_to(&mut self, condition: &str, version: &str, phase: &str) -> StoreResult<i64> {
        Ok(self.conn().prepare_cached(ASSIGNED_SQL)?.query_row((condition, version, phase), |r| r.get(0))?)
    }

    pub async fn insert_participant(&mut self, p: &NewParticipant, condition: &str, latin_row: i64) -> StoreResult<i64> {
        let now = now();
        let round_order = serde_json::to_string(&p.round_order).expect("names serialise");
        let id: i64 = self
            .conn()
            .prepare_cached(
                "INSERT INTO participants (code, condition, latin_row, round_order, option_seed, stage, round, demographics, simulated, created_at, last_seen_at, study_version, phase)
                 VALUES (?, ?, ?, ?, ?, 'practice', 0, ?, ?, ?, ?, ?, ?) RETURNING id",
            )?
            .query_row(rusqlite::params![p.code, condition, latin_row, round_order, p.option_seed, p.demographics, p.simulated, now, now, p.study_version, p.phase], |r| r.get(0))?;
        if p.prolific_pid.is_some() || p.study_id.is_some() || p.session_id.is_some() {
            self.conn().prepare_cached("INSERT INTO platform_ids (participant_id, prolific_pid, study_id, session_id) VALUES (?, ?, ?, ?)")?.execute(rusqlite::params![
                id,
                p.prolific_pid,
                p.study_id,
                p.session_id
            ])?;
        }
        self.insert_session(id, &p.token_hash).await?;
        self.insert_stage_event(id, "practice", 0).await?;
        Ok(id)
    }

    pub async fn insert_session(&mut self, participant_id: i64, token_hash: &str) -> StoreResult<()> {
        self.conn().prepare_cached("INSERT INTO sessions (token_hash, participant_id, created_at) VALUES (?, ?, ?)")?.execute((token_hash, participant_id, now()))?;
        Ok(())
    }

    /// Moves the participant on from the step `from` (stage, round) to `to`, only if they
    /// are still at `from`: `false` when a simultaneous request moved them first, so that
    /// each step is answered once whatever arrives twice.
    pub async fn move_on(&mut self, participant_id: i64, from: (&str, i64), to: (&str, i64)) -> StoreResult<bool> {
        self.0.touched().participant(participant_id);
        Ok(move_on(self.conn(), participant_id, from, to, &now())?)
    }

    pub async fn touch(&mut self, participant_id: i64) -> StoreResult<()> {
        self.0.touched().participant(participant_id);
        self.conn().prepare_cached(SEEN_SQL)?.execute((now(), participant_id))?;
        Ok(())
    }

    /// Issues the completion code; `false` when the participant was no longer at the
    /// completion step (a simultaneous request completed them first).
    pub async fn complete(&mut self, participant_id: i64, code: &str) -> StoreResult<bool> {
        self.0.touched().participant(participant_id);
        let now = now();
        let n = self
            .conn()
            .prepare_cached("UPDATE participants SET stage = 'done', round = 0, completion_code = ?, completed_at = ?, last_seen_at = ? WHERE id = ? AND stage = 'completion'")?
            .execute((code, &now, &now, participant_id))?;
        if n == 1 {
            self.insert_stage_event(participant_id, "done", 0).await?;
        }
        Ok(n == 1)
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

    pub async fn game(&mut self, participant_id: i64, round: i64) -> StoreResult<Option<GameRow>> {
        Ok(self.conn().prepare_cached(GAME_SQL)?.query_row((participant_id, round), inline::game).optional()?)
    }

    pub async fn insert_game(&mut self, participant_id: i64, round: i64, configuration: &str, counts: &str, steps_left: i64, optimal: f64) -> StoreResult<()> {
        let now = now();
        self.conn()
            .prepare_cached(
                "INSERT INTO games (participant_id, round, configuration, counts, steps_left, started_at, state_shown_at, optimal_score) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
            )?
            .execute(rusqlite::params![participant_id, round, configuration, counts, steps_left, now, now, optimal])?;
        Ok(())
    }

    pub async fn turns(&mut self, game_id: i64) -> StoreResult<Vec<TurnRow>> {
        Ok(self.conn().prepare_cached(TURNS_SQL)?.query_map([game_id], inline::turn)?.collect::<rusqlite::Result<Vec<_>>>()?)
    }

    pub async fn finish_game(&mut self, game_id: i64, end: &GameEnd) -> StoreResult<()> {
        finish_game(self.conn(), game_id, end, &now())?;
        Ok(())
    }

    pub async fn insert_strategy(&mut self, r: &StrategyRow) -> StoreResult<()> {
        self.conn()
            .prepare_cached("INSERT INTO strategy_answers (participant_id, round, configuration, choice, correct, option_order, answered_at) VALUES (?, ?, ?, ?, ?, ?, ?)")?
            .execute(rusqlite::params![r.participant_id, r.round, r.configuration, r.choice, r.correct, r.option_order, r.answered_at])?;
        Ok(())
    }

    /// The questionnaire's answers.
    pub async fn insert_survey_answers(&mut self, participant_id: i64, answers: &std::collections::BTreeMap<String, i64>) -> StoreResult<()> {
        let at = now();
        let mut q = self.conn().prepare_cached("INSERT INTO survey_answers (participant_id, item_id, value, answered_at) VALUES (?, ?, ?, ?)")?;
        for (item, value) in answers {
            q.execute((participant_id, item, value, &at))?;
        }
        Ok(())
    }
}

/// A database file brought up to date by the migrations, opened in-line (for tests of the
/// schema and of the statements); the directory goes when the first value is dropped.
#[cfg(test)]
async fn migrated_database() -> (tempfile::TempDir, rusqlite::Connection) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.db");
    Store::open(&path).await.unwrap().close().await;
    let db = rusqlite::Connection::open(&path).unwrap();
    (dir, db)
}

#[cfg(test)]
mod balance_tests {
    use super::{ASSIGNED_SQL, BALANCE_BY_STALE_SQL, BALANCE_COUNTS_SQL, Store};

    /// The count as migration 0006 read it, from every participant.
    const BY_EVERY_ROW: &str = "SELECT condition, COUNT(*) FROM participants
        WHERE (completed_at IS NOT NULL OR last_seen_at >= ?1) AND study_version IS ?2 AND phase = ?3 GROUP BY condition";

    /// The Latin-square count as it was read before migration 0009, from every participant.
    const ASSIGNED_BY_EVERY_ROW: &str = "SELECT COUNT(*) FROM participants WHERE condition = ?1 AND study_version IS ?2 AND phase = ?3";

    fn counts(db: &rusqlite::Connection, sql: &str, since: &str, version: &str, phase: &str) -> Vec<(String, i64)> {
        let mut v: Vec<(String, i64)> = db.prepare(sql).unwrap().query_map((since, version, phase), |r| Ok((r.get(0)?, r.get(1)?))).unwrap().collect::<Result<_, _>>().unwrap();
        v.sort();
        v
    }

    #[tokio::test]
    async fn the_kept_counts_give_the_balance_and_the_latin_square_rows_of_every_row() {
        let (_dir, db) = super::migrated_database().await;
        let (v1, v2) = ("1".repeat(64), "2".repeat(64));
        for v in [&v1, &v2] {
            db.execute("INSERT INTO study_versions (fingerprint, registered_at, summary) VALUES (?, '2026-12-01T00:00:00.000Z', '{}')", [v]).unwrap();
        }
        // Participants of two versions (and none), two phases, three conditions, seen at
        // different times; every fourth completed.
        for i in 0..120 {
            let version = [Some(&v1), Some(&v2), None][i % 3];
            let phase = ["live", "pilot"][i / 3 % 2];
            let condition = ["easy", "hard", "mixed"][i / 6 % 3];
            let seen = format!("2026-12-15T{:02}:00:00.000Z", i % 24);
            let done = (i % 4 == 0).then(|| seen.clone());
            db.execute(
                "INSERT INTO participants (code, condition, latin_row, round_order, option_seed, stage, created_at, last_seen_at, completed_at, completion_code, study_version, phase)
                 VALUES (?, ?, 0, '[]', 1, 'practice', ?, ?, ?, ?, ?, ?)",
                rusqlite::params![format!("P{i}"), condition, seen, seen, done, done.as_ref().map(|_| "C"), version, phase],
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
                let mut c = tx.balance_counts(since, &v, "live").await.unwrap();
                let by_stale = tx.0.balance_by_stale().load(std::sync::atomic::Ordering::Relaxed);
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
}

#[cfg(test)]
mod turn_tests {
    use super::{StoreError, TurnRow, store_turn};
    use sqlx::types::Json;

    fn turn(game_id: i64, turn: i64, done_after: bool, at: &str) -> TurnRow {
        TurnRow {
            game_id,
            turn,
            counts_before: Json(vec![2, 1]),
            steps_left_before: 5 - turn,
            human: "duck".into(),
            robot: "none".into(),
            collision: false,
            reward: 1.0,
            score: turn as f64 + 1.0,
            shown_at: at.into(),
            received_at: at.into(),
            decision_ms: Some(500.0),
            answer: "{}".into(),
            counts_after: Json(vec![1, 1]),
            steps_left_after: 4 - turn,
            done_after,
        }
    }

    /// What a turn leaves behind: the game's turn counter, done flag and score, the
    /// participant's last request and the number of turn rows.
    fn state(db: &rusqlite::Connection) -> (i64, i64, f64, String, i64) {
        db.query_row("SELECT g.turn, g.done, g.score, p.last_seen_at, (SELECT COUNT(*) FROM turns) FROM games g JOIN participants p ON p.id = g.participant_id", [], |r| {
            Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?))
        })
        .unwrap()
    }

    #[tokio::test]
    async fn the_database_takes_only_a_games_next_turn_and_moves_the_game_with_it() {
        let (_dir, db) = super::migrated_database().await;
        // No trigger on the turns: inside the writer's batch, a statement that fires one has
        // SQLite journal every page it touches (migration 0010).
        let triggers: i64 = db.query_row("SELECT COUNT(*) FROM sqlite_master WHERE type = 'trigger' AND tbl_name = 'turns'", [], |r| r.get(0)).unwrap();
        assert_eq!(triggers, 0);
        let t0 = "2026-12-15T10:00:00.000Z";
        db.execute(
            "INSERT INTO participants (code, condition, latin_row, round_order, option_seed, stage, created_at, last_seen_at, phase) VALUES ('P1', 'easy', 0, '[]', 1, 'practice', ?1, ?1, 'live')",
            [t0],
        )
        .unwrap();
        db.execute(
            "INSERT INTO games (participant_id, round, configuration, counts, steps_left, started_at, state_shown_at, optimal_score) VALUES (1, 0, 'c', '[2,1]', 5, ?1, ?1, 3.0)",
            [t0],
        )
        .unwrap();
        let game: i64 = db.query_row("SELECT id FROM games", [], |r| r.get(0)).unwrap();
        // As in the writer's batch: every statement inside one open transaction.
        db.execute_batch("BEGIN IMMEDIATE").unwrap();
        let t1 = "2026-12-15T10:00:01.000Z";
        store_turn(&db, &turn(game, 0, false, t1), 1).unwrap();
        assert_eq!(state(&db), (1, 0, 1.0, t1.to_string(), 1));
        // Played already (the row's key), or ahead of the game: refused, nothing written.
        let t2 = "2026-12-15T10:00:02.000Z";
        for stale in [turn(game, 0, false, t2), turn(game, 2, false, t2)] {
            assert!(matches!(store_turn(&db, &stale, 1), Err(StoreError::StaleTurn)), "turn {}", stale.turn);
            assert_eq!(state(&db), (1, 0, 1.0, t1.to_string(), 1), "turn {}", stale.turn);
        }
        // The last turn ends the game: no turn after it is taken.
        store_turn(&db, &turn(game, 1, true, t2), 1).unwrap();
        assert_eq!(state(&db), (2, 1, 2.0, t2.to_string(), 2));
        assert!(matches!(store_turn(&db, &turn(game, 2, false, "2026-12-15T10:00:03.000Z"), 1), Err(StoreError::StaleTurn)));
        assert_eq!(state(&db), (2, 1, 2.0, t2.to_string(), 2));
        // A value the table refuses is refused alone, before anything is written.
        let mut bad = turn(game, 2, false, "yesterday");
        bad.received_at = "yesterday".into();
        assert!(matches!(store_turn(&db, &bad, 1), Err(StoreError::Conflict(_))));
        db.execute_batch("COMMIT").unwrap();
        assert_eq!(state(&db), (2, 1, 2.0, t2.to_string(), 2));
    }
}
