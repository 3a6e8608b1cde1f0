//! Fixed-window rate limits per client address: participant creation, and wrong admin
//! tokens (at the login form and as `Authorization: Bearer` on the admin side). The client
//! address is the peer's, or the one a trusted reverse proxy forwards (`COTEACH_TRUST_PROXY`).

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

/// Wrong guesses per address in a fixed 60 s window: an address with `limit` wrong
/// guesses in its window is refused (even with the right token) until the window ends;
/// right guesses are not counted and other addresses are not affected.
pub struct Guesses {
    limit: u32,
    wrong: Mutex<HashMap<IpAddr, (Instant, u32)>>,
}

impl Guesses {
    pub fn new(limit: u32) -> Self {
        Guesses { limit, wrong: Mutex::new(HashMap::new()) }
    }

    /// `Err(seconds left in the window)` when the address is past its limit.
    pub fn check(&self, ip: IpAddr) -> Result<(), u32> {
        let now = Instant::now();
        let wrong = self.wrong.lock().expect("rate-limit lock");
        match wrong.get(&ip) {
            Some((start, n)) if *n >= self.limit && now.duration_since(*start) < Duration::from_secs(60) => {
                let left = Duration::from_secs(60).saturating_sub(now.duration_since(*start));
                Err((left.as_secs_f64().ceil() as u32).max(1))
            }
            _ => Ok(()),
        }
    }

    /// Counts a wrong guess.
    pub fn wrong(&self, ip: IpAddr) {
        let now = Instant::now();
        let mut wrong = self.wrong.lock().expect("rate-limit lock");
        if wrong.len() > 100_000 {
            wrong.retain(|_, (t, _)| now.duration_since(*t) < Duration::from_secs(60));
        }
        let e = wrong.entry(ip).or_insert((now, 0));
        if now.duration_since(e.0) >= Duration::from_secs(60) {
            *e = (now, 0);
        }
        e.1 += 1;
    }
}

pub struct RateLimits {
    pub participant_creation: Window,
    /// Wrong tokens at the login form: 10 a minute per address.
    pub admin_login: Guesses,
    /// Wrong bearer tokens on the admin API and pages: 30 a minute per address.
    pub admin_bearer: Guesses,
}

impl Default for RateLimits {
    fn default() -> Self {
        let creation = std::env::var("COTEACH_CREATE_PER_MINUTE").ok().and_then(|v| v.parse().ok()).unwrap_or(600);
        RateLimits { participant_creation: Window::new(creation), admin_login: Guesses::new(10), admin_bearer: Guesses::new(30) }
    }
}

/// The client's address when the server knows it (absent in `oneshot` tests): the peer,
/// or, when the server is told it stands behind a reverse proxy, the address that proxy
/// put last in `X-Forwarded-For` (or `Forwarded: for=`).
pub struct ClientIp(pub Option<IpAddr>);

pub fn client_ip(parts: &axum::http::request::Parts, trust_proxy: bool) -> Option<IpAddr> {
    let peer = parts.extensions.get::<axum::extract::ConnectInfo<std::net::SocketAddr>>().map(|c| c.0.ip());
    if trust_proxy && let Some(ip) = forwarded_ip(&parts.headers) {
        return Some(ip);
    }
    peer
}

/// The last hop's client address of `X-Forwarded-For`, else of `Forwarded`.
pub fn forwarded_ip(headers: &axum::http::HeaderMap) -> Option<IpAddr> {
    let last =
        |name: &str, sep: char| headers.get_all(name).iter().filter_map(|v| v.to_str().ok()).flat_map(|v| v.split(sep)).map(str::trim).rfind(|v| !v.is_empty()).map(str::to_string);
    if let Some(v) = last("x-forwarded-for", ',') {
        return parse_addr(&v);
    }
    let element = last("forwarded", ',')?;
    let value = element.split(';').find_map(|kv| {
        let (k, v) = kv.trim().split_once('=')?;
        k.trim().eq_ignore_ascii_case("for").then(|| v.trim().trim_matches('"').to_string())
    })?;
    parse_addr(&value)
}

fn parse_addr(v: &str) -> Option<IpAddr> {
    if let Ok(ip) = v.parse() {
        return Some(ip);
    }
    if let Ok(sa) = v.parse::<std::net::SocketAddr>() {
        return Some(sa.ip());
    }
    // "[v6]" without a port.
    v.strip_prefix('[').and_then(|r| r.strip_suffix(']')).and_then(|r| r.parse().ok())
}

impl axum::extract::FromRequestParts<std::sync::Arc<super::AppState>> for ClientIp {
    type Rejection = std::convert::Infallible;

    async fn from_request_parts(parts: &mut axum::http::request::Parts, state: &std::sync::Arc<super::AppState>) -> Result<Self, Self::Rejection> {
        Ok(ClientIp(client_ip(parts, state.trust_proxy)))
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

    #[test]
    fn only_wrong_guesses_count_and_only_for_their_address() {
        let g = Guesses::new(2);
        let a: IpAddr = "10.0.0.1".parse().unwrap();
        let b: IpAddr = "10.0.0.2".parse().unwrap();
        assert_eq!(g.check(a), Ok(()));
        g.wrong(a);
        assert_eq!(g.check(a), Ok(()));
        g.wrong(a);
        assert!(g.check(a).is_err());
        assert_eq!(g.check(b), Ok(()));
    }

    #[test]
    fn forwarded_headers_give_the_last_hop() {
        let mut h = axum::http::HeaderMap::new();
        h.insert("x-forwarded-for", "203.0.113.9, 198.51.100.7".parse().unwrap());
        assert_eq!(forwarded_ip(&h), Some("198.51.100.7".parse().unwrap()));
        let mut h = axum::http::HeaderMap::new();
        h.insert("forwarded", "for=192.0.2.1, for=\"[2001:db8::1]:4711\";proto=https".parse().unwrap());
        assert_eq!(forwarded_ip(&h), Some("2001:db8::1".parse().unwrap()));
        h.insert("forwarded", "for=unknown".parse().unwrap());
        assert_eq!(forwarded_ip(&h), None);
    }
}
