//! Storage: the only module with SQL. SQLite in WAL mode; every state change goes through
//! one writer connection inside a transaction, committed before the client hears of it.
//!
//! Two drivers, one job each: rusqlite reads and writes the study's rows, in-line on the
//! request's thread for a participant (the writer, `writer/`, and the point reads,
//! `reads.rs`) and on a blocking thread for the experimenter's lists; sqlx runs the
//! migrations and the exports' and backups' long reads on its own threads, with row types
//! of their own (`export_rows.rs`), so no row type or query belongs to both.
//!
//! By table: `participants` (participants, sessions, platform ids, stage events), `games`
//! (games, turns), `teaching` (demonstrations served, played, watched), `pages` (a stage's page first shown), `answers` (strategy,
//! questionnaire), `balance` (assignment's counts), `bots` (simulated participants' parameters), `meta` (settings, versions, phases,
//! audit, experimenter sessions). Each row type is read by one function from one column
//! list; each question is one query under one name, asked on the writer inside a
//! transaction (`WriteTx`) or on a reader outside one (`Store`).

use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePool, SqlitePoolOptions, SqliteSynchronous};
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

mod answers;
mod balance;
mod bots;
mod cache;
mod copies;
mod engine;
mod error;
mod exclusions;
pub mod export_rows;
mod games;
mod meta;
mod pages;
mod participants;
mod reads;
mod tasks;
mod teaching;
mod time;
mod types;
mod writer;

pub use answers::{ComprehensionRow, StrategyRow, SurveyRow};
pub use bots::BotParameterRow;
pub use engine::configure_sqlite;
pub use error::{Failure, StoreError, StoreResult};
pub use exclusions::{ExclusionFacts, RuleExclusionRow};
pub use games::{GameEnd, GameMove, GameRow, TurnRow};
pub use meta::{PREREGISTRATION_SETTING, PhaseCount, VersionRow, VersionSources};
pub use participants::{NewParticipant, ParticipantRow, PlatformHolder};
pub use teaching::{PlayEnd, PlayRow, ServeRow};
pub use time::{millis_between, minutes_ago, now};
pub use writer::WriterStats;

/// The writer, storing the turns it queues.
type Writer = writer::GroupWriter<games::TurnWrite>;
type Job = writer::Job<games::TurnWrite>;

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
    let lock_path = lock_path(path);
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

/// The lock file beside a database file.
fn lock_path(path: &Path) -> std::path::PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(".lock");
    std::path::PathBuf::from(name)
}

/// Where the server holding a database file's lock said it listens (`Store::announce`), if
/// it did: a command that must not write beside a running server (`coteach delete`) asks it
/// instead. Meaningful only while the lock is held; a stopped server leaves its last address.
pub fn announced_address(path: &Path) -> Option<String> {
    std::fs::read_to_string(lock_path(path)).ok().map(|s| s.trim().to_string()).filter(|s| !s.is_empty())
}

/// The rest of migration 0012, which SQLite cannot do itself: the platform session ids
/// stored before it become their SHA-256 (as `app::tokens::hash_token` hashes), and the ids
/// themselves go. Nothing to do on every later start.
async fn hash_platform_sessions(db: &SqlitePool) -> StoreResult<()> {
    use sha2::Digest;
    let rows: Vec<(i64, String)> = sqlx::query_as("SELECT participant_id, session_id FROM platform_ids WHERE session_id IS NOT NULL").fetch_all(db).await?;
    if rows.is_empty() {
        return Ok(());
    }
    let mut tx = db.begin().await?;
    for (participant, session) in &rows {
        let hash = hex::encode(sha2::Sha256::digest(session.trim().as_bytes()));
        sqlx::query("UPDATE platform_ids SET session_hash = ?, session_id = NULL WHERE participant_id = ?").bind(hash).bind(participant).execute(&mut *tx).await?;
    }
    tx.commit().await?;
    tracing::info!(participants = rows.len(), "platform session ids stored before migration 0012 replaced by their hashes");
    Ok(())
}

/// One file: a single writer (so writes never contend and assignment is serialised), the
/// reads beside it, and an sqlx pool for the exports and backups (WAL lets them all read
/// while the writer writes).
#[derive(Clone, Debug)]
pub struct Store {
    /// The exports' and backups' long reads (sqlx), on the pool's own threads.
    long: SqlitePool,
    writer: Arc<Writer>,
    /// The participants' point reads and the experimenter's lists.
    reads: Arc<reads::Reads>,
    /// The participants of the tokens seen, as committed.
    cache: Arc<cache::ParticipantCache>,
    /// The balance count's cheaper way, as the last enrolment found it.
    balance: Arc<balance::Way>,
    /// Held while the store is open when it was opened exclusive (`serve`): the live games
    /// in memory are the authority between commits, so no second server may write the file.
    lock: Option<Arc<std::fs::File>>,
}

impl Store {
    /// Opens (creating when missing) the database file and applies the migrations.
    pub async fn open(path: &Path) -> StoreResult<Store> {
        Self::open_with(path, &StoreOptions::default()).await
    }

    pub async fn open_with(path: &Path, o: &StoreOptions) -> StoreResult<Store> {
        // Before anything touches the file: a second server must not even migrate it.
        let lock = if o.exclusive { Some(Arc::new(lock_beside(path)?)) } else { None };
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
            hash_platform_sessions(&migrator).await?;
            migrator.close().await;
        }
        if let Some(pages) = o.max_pages {
            opts = opts.pragma("max_page_count", pages.to_string());
        }
        let write = writer::WriterOptions { path: path.to_path_buf(), sync_full: o.sync_full, max_pages: o.max_pages };
        let long = SqlitePoolOptions::new().max_connections(4).connect_with(opts.read_only(true)).await?;
        let cache = Arc::new(cache::ParticipantCache::default());
        Ok(Store {
            writer: writer::GroupWriter::new(write, cache.clone(), o.busy_timeout),
            reads: Arc::new(reads::Reads::new(path, o.busy_timeout)),
            cache,
            balance: Arc::default(),
            long,
            lock,
        })
    }

    /// Writes the address this server listens on into the lock it holds (opened exclusive
    /// only; else nothing), for `announced_address`.
    pub fn announce(&self, address: &str) -> std::io::Result<()> {
        use std::io::{Seek, Write};
        let Some(lock) = &self.lock else { return Ok(()) };
        let mut file: &std::fs::File = lock;
        file.set_len(0)?;
        file.seek(std::io::SeekFrom::Start(0))?;
        file.write_all(address.as_bytes())?;
        file.flush()
    }

    /// How the group commit has gone so far.
    pub fn writer_stats(&self) -> WriterStats {
        self.writer.stats()
    }

    /// The change counter: advanced by every committed batch of writes that changed a row
    /// (an enrolment, a turn, an answer, an exclusion, a deletion, a phase switch, a version;
    /// also an experimenter's session extended, which no figure shows), before the writers
    /// hear of the commit. Read it before reading the rows a figure is made of: a figure
    /// whose counter is still the store's holds every change. In memory: it counts what
    /// this process wrote, and the server is the database's only writer while it runs.
    pub fn changes(&self) -> u64 {
        self.writer.changes()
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
        self.reads.close().await;
        self.long.close().await;
    }

    /// A write transaction: a job of the open batch, inside its own savepoint.
    pub async fn begin(&self) -> StoreResult<WriteTx> {
        Ok(WriteTx { job: self.writer.job(true, std::time::Instant::now()).await?, balance: self.balance.clone() })
    }

    /// How long a state change may wait in all (for the lock of another process, and in
    /// the queue for the writer) before it is refused as unavailable.
    pub fn busy_timeout(&self) -> Duration {
        self.writer.budget()
    }

    /// A job for one statement (atomic on its own, so no savepoint): pass its result to
    /// `Job::settle`.
    async fn single(&self) -> StoreResult<Job> {
        self.writer.job(false, std::time::Instant::now()).await
    }
}

/// One write transaction: a job of the open batch inside its own savepoint. Dropping it
/// without `commit` rolls its writes back; `commit` answers once the batch has committed.
pub struct WriteTx {
    job: Job,
    balance: Arc<balance::Way>,
}

impl WriteTx {
    pub async fn commit(self) -> StoreResult<()> {
        self.job.commit().await
    }

    /// Ends a transaction that found nothing to write, once what it read is committed: it
    /// may have read other requests' writes of the open batch, and an answer drawn from
    /// them must not go out before they are stored.
    pub async fn end_read(self) -> StoreResult<()> {
        self.job.commit().await
    }

    fn conn(&self) -> &rusqlite::Connection {
        self.job.conn()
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
