//! The experimenter's login sessions: a random id in the cookie, its hash in the database,
//! 12 hours from the last use (extended at most once a minute), gone at logout. And whether
//! an enrolment is a platform id returning with its proof (not counted against the enrolment
//! limit).

use super::enrolment::{Proof, Return, returning};
use super::tokens::{hash_token, new_token};
use super::{AppResult, Context};

/// How long an admin session lives after its last use.
pub const ADMIN_SESSION_SECONDS: i64 = 12 * 3600;

/// A new session; the returned id goes into the cookie and is never stored.
pub async fn start_admin_session(ctx: &Context) -> AppResult<String> {
    let id = new_token();
    ctx.store.create_admin_session(&hash_token(&id), ADMIN_SESSION_SECONDS).await?;
    Ok(id)
}

/// Whether the id names a live session; a live one is extended (in the background, so a
/// locked database never holds up a read-only page).
pub async fn admin_session_valid(ctx: &Context, id: &str) -> AppResult<bool> {
    if id.is_empty() || id.len() > 128 {
        return Ok(false);
    }
    let h = hash_token(id);
    match ctx.store.admin_session_left(&h).await? {
        None => Ok(false),
        Some(left) => {
            if left < ADMIN_SESSION_SECONDS - 60 {
                let store = ctx.store.clone();
                tokio::spawn(async move {
                    if let Err(e) = store.extend_admin_session(&h, ADMIN_SESSION_SECONDS).await {
                        tracing::warn!(err = %e, "admin session not extended");
                    }
                });
            }
            Ok(true)
        }
    }
}

pub async fn end_admin_session(ctx: &Context, id: &str) -> AppResult<()> {
    if !id.is_empty() && id.len() <= 128 {
        ctx.store.revoke_admin_session(&hash_token(id)).await?;
    }
    Ok(())
}

/// Whether an enrolment is the return of a platform id by its own participant (a new browser,
/// not a new person): not counted against the enrolment limit. A platform id sent by anyone
/// else is counted like a new enrolment (and refused as one that took part already).
pub async fn is_returning(ctx: &Context, prolific_pid: Option<&str>, proof: Proof<'_>) -> bool {
    match prolific_pid {
        Some(pid) => matches!(returning(ctx, pid, proof).await, Ok(Return::Proven(_))),
        None => false,
    }
}
