//! Why a storage call failed, told apart by SQLite's result codes (never by the wording of
//! a message, which SQLite does not promise to keep). Both drivers' errors become a
//! `Failure` here, so nothing outside the store sees either driver.

/// What SQLite (or the wait before it) said: its extended result code, when there is one,
/// and its message.
#[derive(Debug, Clone)]
pub struct Failure {
    code: Option<i32>,
    message: String,
}

impl Failure {
    pub(super) fn new(code: Option<i32>, message: impl Into<String>) -> Self {
        Failure { code, message: message.into() }
    }

    /// The primary result code (the low byte of the extended one).
    fn primary(&self) -> Option<i32> {
        self.code.map(|c| c & 0xff)
    }
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.code {
            Some(code) => write!(f, "{} (code {code})", self.message),
            None => f.write_str(&self.message),
        }
    }
}

impl std::error::Error for Failure {}

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// Busy or locked beyond the busy timeout, read-only, an I/O error, no connection: the
    /// same request may succeed a moment later.
    #[error("the database is unavailable: {0}")]
    Unavailable(#[source] Failure),
    /// The page cap or the disk is reached: nothing was written.
    #[error("the database is full: {0}")]
    Full(#[source] Failure),
    /// A constraint refused the write: another request stored the same thing first.
    #[error("a constraint refused the write: {0}")]
    Conflict(#[source] Failure),
    /// A row the caller relies on is not there.
    #[error("no such row")]
    NotFound,
    /// The turn is not its game's next one (a copy of the same request got there first).
    #[error("the turn is not the game's next turn")]
    StaleTurn,
    /// The batch of writes this one was part of did not commit (a full disk, an I/O error):
    /// nothing of it was stored.
    #[error("the batch of writes did not commit (full: {full})")]
    BatchLost { full: bool },
    /// Another process serves the same database file.
    #[error("{0}")]
    InUse(String),
    #[error("the database schema could not be brought up to date: {0}")]
    Migration(String),
    /// A write of several statements found the database other than its first statements
    /// left it: never a refusal told to one request alone, so it undoes the whole batch.
    #[error("a write was refused half-way: {0}")]
    HalfWritten(String),
    #[error(transparent)]
    Other(Failure),
}

pub type StoreResult<T> = Result<T, StoreError>;

// SQLite's primary result codes (https://www.sqlite.org/rescode.html); extended codes keep
// the primary one in their low byte.
const SQLITE_BUSY: i32 = 5;
const SQLITE_LOCKED: i32 = 6;
const SQLITE_READONLY: i32 = 8;
const SQLITE_IOERR: i32 = 10;
const SQLITE_FULL: i32 = 13;
const SQLITE_CANTOPEN: i32 = 14;
const SQLITE_CONSTRAINT: i32 = 19;
const SQLITE_CONSTRAINT_PRIMARYKEY: i32 = 1555;

impl StoreError {
    /// A failure that SQLite reported with its result code.
    fn of_sqlite(f: Failure) -> Self {
        match f.primary() {
            Some(SQLITE_BUSY | SQLITE_LOCKED | SQLITE_READONLY | SQLITE_IOERR | SQLITE_CANTOPEN) => StoreError::Unavailable(f),
            Some(SQLITE_FULL) => StoreError::Full(f),
            Some(SQLITE_CONSTRAINT) => StoreError::Conflict(f),
            _ => StoreError::Other(f),
        }
    }

    /// A refused turn insert: the turn's primary key (game, turn) means that the turn was
    /// played already; other constraints stay what they are.
    pub(super) fn of_turn(self) -> Self {
        match self {
            StoreError::Conflict(f) if f.code == Some(SQLITE_CONSTRAINT_PRIMARYKEY) => StoreError::StaleTurn,
            e => e,
        }
    }

    /// An error half-way through a write of several statements: the writer answers a
    /// refusal (a constraint) to its request alone and goes on with the batch, but the batch
    /// holds this write's first statements, so it must be rolled back instead.
    pub(super) fn half_way(self) -> Self {
        match self {
            StoreError::Conflict(f) => StoreError::HalfWritten(f.to_string()),
            e => e,
        }
    }

    /// Another connection holds the lock SQLite needed (busy or locked): the writer waits
    /// and tries again.
    pub(super) fn is_busy(&self) -> bool {
        matches!(self, StoreError::Unavailable(f) if matches!(f.primary(), Some(SQLITE_BUSY | SQLITE_LOCKED)))
    }

    /// An I/O error: the connection is not to be used again.
    pub(super) fn is_io(&self) -> bool {
        matches!(self, StoreError::Unavailable(f) if f.primary() == Some(SQLITE_IOERR))
    }

    /// A wait for the writer (or for what comes before it) that ran out of its budget.
    pub fn timed_out() -> Self {
        StoreError::Unavailable(Failure::new(None, "timed out waiting for the database"))
    }

    /// Whether the same request may succeed when sent again later.
    pub fn is_temporary(&self) -> bool {
        matches!(self, StoreError::Unavailable(_) | StoreError::Full(_) | StoreError::BatchLost { .. })
    }
}

impl From<rusqlite::Error> for StoreError {
    fn from(e: rusqlite::Error) -> Self {
        match e {
            rusqlite::Error::QueryReturnedNoRows => StoreError::NotFound,
            rusqlite::Error::SqliteFailure(f, message) => {
                let message = message.unwrap_or_else(|| f.to_string());
                StoreError::of_sqlite(Failure::new(Some(f.extended_code), message))
            }
            other => StoreError::Other(Failure::new(None, other.to_string())),
        }
    }
}

impl From<sqlx::Error> for StoreError {
    fn from(e: sqlx::Error) -> Self {
        match e {
            sqlx::Error::RowNotFound => StoreError::NotFound,
            sqlx::Error::PoolTimedOut | sqlx::Error::PoolClosed | sqlx::Error::Io(_) => StoreError::Unavailable(Failure::new(None, e.to_string())),
            sqlx::Error::Database(d) => {
                let code = d.code().and_then(|c| c.parse().ok());
                StoreError::of_sqlite(Failure::new(code, d.message()))
            }
            other => StoreError::Other(Failure::new(None, other.to_string())),
        }
    }
}

impl From<sqlx::migrate::MigrateError> for StoreError {
    fn from(e: sqlx::migrate::MigrateError) -> Self {
        StoreError::Migration(e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::StoreError;
    use sqlx::sqlite::SqlitePoolOptions;

    #[tokio::test]
    async fn sqlite_result_codes_name_the_refusal() {
        let db = SqlitePoolOptions::new().max_connections(1).connect("sqlite::memory:").await.unwrap();
        for q in ["CREATE TABLE t (id INTEGER PRIMARY KEY, v INTEGER CHECK (v >= 0), b BLOB)", "INSERT INTO t (id, v) VALUES (1, 0)"] {
            sqlx::query(q).execute(&db).await.unwrap();
        }
        let refusal = |q: &'static str| {
            let db = db.clone();
            async move { StoreError::from(sqlx::query(q).execute(&db).await.unwrap_err()) }
        };
        let twice = refusal("INSERT INTO t (id, v) VALUES (1, 0)").await;
        assert!(matches!(twice, StoreError::Conflict(_)), "{twice:?}");
        assert!(matches!(twice.of_turn(), StoreError::StaleTurn));
        let check = refusal("INSERT INTO t (id, v) VALUES (2, -1)").await;
        assert!(matches!(check.of_turn(), StoreError::Conflict(_)), "a CHECK is no played turn");
        let missing = StoreError::from(sqlx::query("SELECT id FROM t WHERE id = 99").fetch_one(&db).await.unwrap_err());
        assert!(matches!(missing, StoreError::NotFound));
        // A few pages: enough for the table, not for the blob.
        sqlx::query("PRAGMA max_page_count = 8").execute(&db).await.unwrap();
        let full = refusal("INSERT INTO t (id, v, b) VALUES (3, 0, zeroblob(100000))").await;
        assert!(matches!(full, StoreError::Full(_)), "{full:?}");
        assert!(full.is_temporary());
    }

    /// The writer's in-line SQLite (rusqlite) names the same refusals the same way.
    #[test]
    fn inline_result_codes_name_the_same_refusals() {
        let db = rusqlite::Connection::open_in_memory().unwrap();
        db.execute_batch(
            "CREATE TABLE t (id INTEGER PRIMARY KEY, v INTEGER CHECK (v >= 0), b BLOB);
             INSERT INTO t (id, v) VALUES (1, 0);",
        )
        .unwrap();
        let refusal = |q: &str| StoreError::from(db.execute(q, []).unwrap_err());
        let twice = refusal("INSERT INTO t (id, v) VALUES (1, 0)");
        assert!(matches!(twice, StoreError::Conflict(_)), "{twice:?}");
        assert!(matches!(twice.of_turn(), StoreError::StaleTurn));
        assert!(matches!(refusal("INSERT INTO t (id, v) VALUES (2, -1)").of_turn(), StoreError::Conflict(_)));
        // Half-way through a write of several statements, a refusal undoes the batch.
        assert!(matches!(refusal("INSERT INTO t (id, v) VALUES (1, 0)").half_way(), StoreError::HalfWritten(_)));
        let missing = StoreError::from(db.query_row("SELECT id FROM t WHERE id = 99", [], |r| r.get::<_, i64>(0)).unwrap_err());
        assert!(matches!(missing, StoreError::NotFound));
        db.query_row("PRAGMA max_page_count = 8", [], |_| Ok(())).unwrap();
        let full = refusal("INSERT INTO t (id, v, b) VALUES (3, 0, zeroblob(100000))");
        assert!(matches!(full, StoreError::Full(_)), "{full:?}");
    }
}
