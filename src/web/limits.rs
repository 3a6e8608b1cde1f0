//! Fixed-window rate limits per client address, for participant creation and admin login.

use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::Mutex;
use std::time::{Duration, Instant};

pub struct Window {
    per_minute: u32,
    hits: Mutex<HashMap<IpAddr, (Instant, u32)>>,
}

impl Window {
    pub fn new(per_minute: u32) -> Self {
        Window { per_minute, hits: Mutex::new(HashMap::new()) }
    }

    /// True when the address may go on; counts the attempt.
    pub fn allow(&self, ip: IpAddr) -> bool {
        let now = Instant::now();
        let mut hits = self.hits.lock().expect("rate-limit lock");
        if hits.len() > 100_000 {
            hits.retain(|_, (t, _)| now.duration_since(*t) < Duration::from_secs(60));
        }
        let e = hits.entry(ip).or_insert((now, 0));
        if now.duration_since(e.0) >= Duration::from_secs(60) {
            *e = (now, 0);
        }
        e.1 += 1;
        e.1 <= self.per_minute
    }
}

pub struct RateLimits {
    pub participant_creation: Window,
    pub admin_login: Window,
}

impl Default for RateLimits {
    fn default() -> Self {
        let creation = std::env::var("COTEACH_CREATE_PER_MINUTE").ok().and_then(|v| v.parse().ok()).unwrap_or(600);
        RateLimits { participant_creation: Window::new(creation), admin_login: Window::new(10) }
    }
}

/// The client's address when the server knows it (absent in `oneshot` tests).
pub struct ClientIp(pub Option<IpAddr>);

impl<S: Send + Sync> axum::extract::FromRequestParts<S> for ClientIp {
    type Rejection = std::convert::Infallible;

    async fn from_request_parts(parts: &mut axum::http::request::Parts, _: &S) -> Result<Self, Self::Rejection> {
        Ok(ClientIp(parts.extensions.get::<axum::extract::ConnectInfo<std::net::SocketAddr>>().map(|c| c.0.ip())))
    }
}
