//! Why a storage call failed, told apart by SQLite's result codes (never by the wording of
//! a message, which SQLite does not promise to keep).

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// Busy or locked beyond the busy timeout, read-only, an I/O error, no connection: the
    /// same request may succeed a moment later.
    #[error("the database is unavailable: {0}")]
    Unavailable(#[source] sqlx::Error),
    /// The page cap or the disk is reached: nothing was written.
    #[error("the database is full: {0}")]
    Full(#[source] sqlx::Error),
    /// A constraint refused the write: another request stored the same thing first.
    #[error("a constraint refused the write: {0}")]
    Conflict(#[source] sqlx::Error),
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
    Migration(#[from] sqlx::migrate::MigrateError),
    #[error(transparent)]
    Other(sqlx::Error),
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

fn extended_code(e: &sqlx::Error) -> Option<i32> {
    match e {
        sqlx::Error::Database(d) => d.code().and_then(|c| c.parse().ok()),
        _ => None,
    }
}

impl From<sqlx::Error> for StoreError {
    fn from(e: sqlx::Error) -> Self {
        match &e {
            sqlx::Error::RowNotFound => StoreError::NotFound,
            sqlx::Error::PoolTimedOut | sqlx::Error::PoolClosed | sqlx::Error::Io(_) => StoreError::Unavailable(e),
            sqlx::Error::Database(_) => match extended_code(&e).map(|c| c & 0xff) {
                Some(SQLITE_BUSY | SQLITE_LOCKED | SQLITE_READONLY | SQLITE_IOERR | SQLITE_CANTOPEN) => StoreError::Unavailable(e),
                Some(SQLITE_FULL) => StoreError::Full(e),
                Some(SQLITE_CONSTRAINT) => StoreError::Conflict(e),
                _ => StoreError::Other(e),
            },
            _ => StoreError::Other(e),
        }
    }
}

/// An error of SQLite called in-line (rusqlite), carried as sqlx's database error so that
/// both paths are told apart by the same result codes.
#[derive(Debug)]
struct InlineError {
    extended_code: i32,
    message: String,
}

impl std::fmt::Display for InlineError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} (code {})", self.message, self.extended_code)
    }
}

impl std::error::Error for InlineError {}

impl sqlx::error::DatabaseError for InlineError {
    fn message(&self) -> &str {
        &self.message
    }
    fn code(&self) -> Option<std::borrow::Cow<'_, str>> {
        Some(self.extended_code.to_string().into())
    }
    fn as_error(&self) -> &(dyn std::error::Error + Send + Sync + 'static) {
        self
    }
    fn as_error_mut(&mut self) -> &mut (dyn std::error::Error + Send + Sync + 'static) {
        self
    }
    fn into_error(self: Box<Self>) -> Box<dyn std::error::Error + Send + Sync + 'static> {
        self
    }
    /// The store tells errors apart by their result codes (`From<sqlx::Error>`), never by
    /// this kind.
    fn kind(&self) -> sqlx::error::ErrorKind {
        sqlx::error::ErrorKind::Other
    }
}

impl From<rusqlite::Error> for StoreError {
    fn from(e: rusqlite::Error) -> Self {
        match e {
            rusqlite::Error::QueryReturnedNoRows => StoreError::NotFound,
            rusqlite::Error::SqliteFailure(f, message) => {
                let message = message.unwrap_or_else(|| f.to_string());
                StoreError::from(sqlx::Error::Database(Box::new(InlineError { extended_code: f.extended_code, message })))
            }
            other => StoreError::Other(sqlx::Error::Protocol(other.to_string())),
        }
    }
}

impl StoreError {
    /// A refused turn insert: the turn's primary key (game, turn) means that the turn was
    /// played already; other constraints stay what they are.
    pub(super) fn of_turn(self) -> Self {
        match self {
            StoreError::Conflict(e) if extended_code(&e) == Some(SQLITE_CONSTRAINT_PRIMARYKEY) => StoreError::StaleTurn,
            e => e,
        }
    }

    /// Another connection holds the lock SQLite needed (busy or locked): the writer waits
    /// and tries again.
    pub(super) fn is_busy(&self) -> bool {
        matches!(self, StoreError::Unavailable(e) if extended_code(e).is_some_and(|c| matches!(c & 0xff, SQLITE_BUSY | SQLITE_LOCKED)))
    }

    /// An I/O error: the connection is not to be used again.
    pub(super) fn is_io(&self) -> bool {
        matches!(self, StoreError::Unavailable(e) if extended_code(e).is_some_and(|c| c & 0xff == SQLITE_IOERR))
    }

    /// A wait for the writer (or for what comes before it) that ran out of its budget.
    pub fn timed_out() -> Self {
        StoreError::Unavailable(sqlx::Error::PoolTimedOut)
    }

    /// Whether the same request may succeed when sent again later.
    pub fn is_temporary(&self) -> bool {
        matches!(self, StoreError::Unavailable(_) | StoreError::Full(_) | StoreError::BatchLost { .. })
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
        let missing = StoreError::from(db.query_row("SELECT id FROM t WHERE id = 99", [], |r| r.get::<_, i64>(0)).unwrap_err());
        assert!(matches!(missing, StoreError::NotFound));
        db.query_row("PRAGMA max_page_count = 8", [], |_| Ok(())).unwrap();
        let full = refusal("INSERT INTO t (id, v, b) VALUES (3, 0, zeroblob(100000))");
        assert!(matches!(full, StoreError::Full(_)), "{full:?}");
    }
}
