//! Experimenter sessions (hashed ids with a sliding expiry) and the reads the guards of
//! the HTTP layer need before any write.

use super::{Store, StoreError, StoreResult, now};

fn unix_now() -> i64 {
    time::OffsetDateTime::now_utc().unix_timestamp()
}

impl Store {
    /// Stores a new session (by the hash of its id) valid for `ttl_seconds`; expired
    /// sessions are removed on the way.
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
        let expires: Option<i64> = sqlx::query_scalar("SELECT expires_at FROM admin_sessions WHERE id_hash = ?").bind(id_hash).fetch_optional(&self.read).await?;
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

    /// Whether a Prolific id has enrolled before (a read, outside any write transaction).
    pub async fn prolific_known(&self, pid: &str) -> StoreResult<bool> {
        let n: Option<i64> = sqlx::query_scalar("SELECT 1 FROM platform_ids WHERE prolific_pid = ? LIMIT 1").bind(pid).fetch_optional(&self.read).await?;
        Ok(n.is_some())
    }
}
