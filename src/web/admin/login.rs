//! `GET` and `POST /admin/login`, `POST /admin/logout`: the experimenter's login session.

use crate::web::AppState;
use crate::web::auth::{ADMIN_COOKIE, cookie, is_admin_token};
use crate::web::error::ApiError;
use crate::web::limits::ClientIp;
use askama::Template;
use askama_web::WebTemplate;
use axum::extract::{Form, Query, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Redirect, Response};
use serde::Deserialize;
use std::sync::Arc;

#[derive(Template, WebTemplate)]
#[template(path = "admin/login.html")]
struct LoginPage {
    title: String,
    next: String,
    error: Option<String>,
}

#[derive(Deserialize)]
pub(super) struct NextQuery {
    next: Option<String>,
}

/// Only same-site paths are followed after login (no open redirect, no header injection):
/// one leading `/` (not `//`), no scheme, no backslash, visible ASCII only; anything else
/// goes to the dashboard.
fn safe_next(next: Option<&str>) -> String {
    match next {
        Some(n) if n.starts_with('/') && !n.starts_with("//") && !n.contains("://") && !n.contains('\\') && n.len() <= 2048 && n.bytes().all(|b| (0x21..0x7f).contains(&b)) => {
            n.to_string()
        }
        _ => "/admin".into(),
    }
}

pub(super) async fn login_page(State(s): State<Arc<AppState>>, Query(q): Query<NextQuery>) -> Response {
    LoginPage { title: s.study.title.clone(), next: safe_next(q.next.as_deref()), error: None }.into_response()
}

#[derive(Deserialize)]
pub(super) struct LoginForm {
    token: String,
    next: Option<String>,
}

pub(super) async fn login(State(s): State<Arc<AppState>>, ClientIp(ip): ClientIp, headers: HeaderMap, Form(f): Form<LoginForm>) -> Result<Response, ApiError> {
    crate::web::same_origin(&headers)?;
    let page =
        |error: &str, status: StatusCode| (status, LoginPage { title: s.study.title.clone(), next: safe_next(f.next.as_deref()), error: Some(error.into()) }).into_response();
    if let Some(Err(wait)) = ip.map(|ip| s.limits.admin_login.check(ip)) {
        return Ok(crate::web::pages::with_retry_after(page("Too many wrong tokens from this address. Wait a minute and try again.", StatusCode::TOO_MANY_REQUESTS), wait));
    }
    if !is_admin_token(f.token.trim(), &s) {
        tracing::warn!("failed admin login");
        if let Some(ip) = ip {
            s.limits.admin_login.wrong(ip);
        }
        return Ok(page("That is not the admin token.", StatusCode::UNAUTHORIZED));
    }
    // The cookie holds a session id, never the token: logout revokes it.
    let id = crate::app::sessions::start_admin_session(&s).await?;
    // A browser-session cookie: the server's sliding 12 h expiry decides how long it works.
    let cookie = format!("{ADMIN_COOKIE}={id}; Path=/; HttpOnly; SameSite=Strict{}", if s.secure_cookies { "; Secure" } else { "" });
    Ok(([(header::SET_COOKIE, cookie)], Redirect::to(&safe_next(f.next.as_deref()))).into_response())
}

pub(super) async fn logout(State(s): State<Arc<AppState>>, headers: HeaderMap) -> Result<Response, ApiError> {
    crate::web::same_origin(&headers)?;
    if let Some(id) = cookie(&headers, ADMIN_COOKIE) {
        crate::app::sessions::end_admin_session(&s, &id).await?;
    }
    Ok(([(header::SET_COOKIE, format!("{ADMIN_COOKIE}=; Path=/; HttpOnly; SameSite=Strict; Max-Age=0"))], Redirect::to("/admin/login")).into_response())
}
