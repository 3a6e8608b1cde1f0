//! Who is asking: a participant (bearer token or session cookie) or the experimenter
//! (admin bearer token, or the cookie of a login session). Tokens are stored and compared as SHA-256 hashes.

use super::AppState;
use super::error::ApiError;
use crate::store::ParticipantRow;
use axum::extract::FromRequestParts;
use axum::http::{HeaderMap, header, request::Parts};
use std::sync::Arc;
use subtle::ConstantTimeEq;

pub const PARTICIPANT_COOKIE: &str = "coteach_session";
pub const ADMIN_COOKIE: &str = "coteach_admin";

pub use crate::app::tokens::{hash_token, new_token};

pub fn cookie(headers: &HeaderMap, name: &str) -> Option<String> {
    headers.get_all(header::COOKIE).iter().filter_map(|v| v.to_str().ok()).flat_map(|v| v.split(';')).find_map(|kv| {
        let (k, v) = kv.trim().split_once('=')?;
        (k == name).then(|| v.to_string())
    })
}

pub fn bearer(headers: &HeaderMap) -> Option<String> {
    let v = headers.get(header::AUTHORIZATION)?.to_str().ok()?;
    let t = v.strip_prefix("Bearer ").or_else(|| v.strip_prefix("bearer "))?;
    Some(t.trim().to_string())
}

pub fn set_cookie(name: &str, value: &str, secure: bool, max_age_days: u32) -> String {
    format!("{name}={value}; Path=/; HttpOnly; SameSite=Lax; Max-Age={}{}", max_age_days as u64 * 86400, if secure { "; Secure" } else { "" })
}

/// The participant token of a request, not yet looked up (for handlers that fetch the
/// participant together with what they need).
pub struct Token(pub String);

pub fn participant_token(parts: &Parts) -> Result<String, ApiError> {
    let token = bearer(&parts.headers)
        .or_else(|| cookie(&parts.headers, PARTICIPANT_COOKIE))
        .ok_or_else(|| ApiError::unauthorized("send the participant token as 'Authorization: Bearer <token>'"))?;
    if token.is_empty() || token.len() > 128 {
        return Err(ApiError::unauthorized("unknown participant token"));
    }
    Ok(token)
}

impl<S: Send + Sync> FromRequestParts<S> for Token {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, Self::Rejection> {
        participant_token(parts).map(Token)
    }
}

/// The participant making the request.
pub struct Participant(pub ParticipantRow);

impl FromRequestParts<Arc<AppState>> for Participant {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &Arc<AppState>) -> Result<Self, Self::Rejection> {
        let token = participant_token(parts)?;
        match crate::app::enrolment::participant_of_token(state, &hash_token(&token)).await? {
            Some(p) => Ok(Participant(p)),
            None => Err(ApiError::unauthorized("unknown participant token")),
        }
    }
}

/// Whether a token is the admin token (compared as hashes, in constant time).
pub fn is_admin_token(token: &str, state: &AppState) -> bool {
    hash_token(token).as_bytes().ct_eq(state.admin_token_hash.as_bytes()).into()
}

/// What a request proves about the experimenter.
pub enum AdminCheck {
    Admin,
    /// No bearer token and no live session cookie.
    Stranger,
    /// The address sent too many wrong tokens: the seconds left in its window.
    Limited(u32),
}

/// The admin token as bearer (each wrong one counted against the client's address; a
/// limited address is refused before the token is looked at), or a live session cookie.
pub async fn admin_check(parts: &Parts, state: &AppState) -> Result<AdminCheck, ApiError> {
    let ip = super::limits::client_ip(parts, &state.trust_proxy);
    if let Some(token) = bearer(&parts.headers) {
        if let Some(Err(wait)) = ip.map(|ip| state.limits.admin_bearer.check(ip)) {
            return Ok(AdminCheck::Limited(wait));
        }
        if is_admin_token(&token, state) {
            return Ok(AdminCheck::Admin);
        }
        tracing::warn!("wrong admin bearer token");
        if let Some(ip) = ip {
            state.limits.admin_bearer.wrong(ip);
        }
        return Ok(AdminCheck::Stranger);
    }
    if let Some(id) = cookie(&parts.headers, ADMIN_COOKIE)
        && crate::app::sessions::admin_session_valid(state, &id).await?
    {
        return Ok(AdminCheck::Admin);
    }
    Ok(AdminCheck::Stranger)
}

/// The experimenter: proven by the admin token as bearer, or by a login session cookie.
pub struct Admin;

impl FromRequestParts<Arc<AppState>> for Admin {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &Arc<AppState>) -> Result<Self, Self::Rejection> {
        match admin_check(parts, state).await? {
            AdminCheck::Admin => Ok(Admin),
            AdminCheck::Limited(wait) => Err(ApiError::too_many("too many wrong admin tokens from this address; wait for the end of the minute", wait)),
            AdminCheck::Stranger => Err(ApiError::unauthorized("admin token required")),
        }
    }
}
