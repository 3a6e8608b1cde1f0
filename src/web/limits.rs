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

    /// `Ok` when the address may go on, else the whole seconds until its window ends (what
    /// `Retry-After` says); counts the attempt.
    pub fn allow(&self, ip: IpAddr) -> Result<(), u32> {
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
        if e.1 <= self.per_minute {
            Ok(())
        } else {
            let left = Duration::from_secs(60).saturating_sub(now.duration_since(e.0));
            Err((left.as_secs_f64().ceil() as u32).max(1))
        }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn past_the_limit_an_address_waits_for_the_end_of_its_window_and_others_do_not() {
        let w = Window::new(3);
        let a: IpAddr = "10.0.0.1".parse().unwrap();
        let b: IpAddr = "10.0.0.2".parse().unwrap();
        for _ in 0..3 {
            assert_eq!(w.allow(a), Ok(()));
        }
        let wait = w.allow(a).unwrap_err();
        assert!((59..=60).contains(&wait), "{wait}");
        assert_eq!(w.allow(b), Ok(()));
    }
}
