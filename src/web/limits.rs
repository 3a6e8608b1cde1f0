//! Fixed-window rate limits per client address: participant creation, and wrong admin
//! tokens (at the login form and as `Authorization: Bearer` on the admin side). The client
//! address is the peer's, or, when the peer is a reverse proxy the server was told to trust
//! (`COTEACH_TRUST_PROXY`: its address or network), the one that proxy forwards; the same
//! proxy's `X-Forwarded-Proto` says whether the request came over HTTPS. Forwarded headers
//! from any other peer are ignored, so a client that reaches the port directly can neither
//! rotate its address past the limits nor have another address locked out.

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

/// New participants a minute per address by default (`COTEACH_CREATE_PER_MINUTE`): what one
/// lab with one shared address needs, every seat of a lab of up to 60 starting in the same
/// minute; a person enrols once, so more from one address are scripts (or a platform's
/// participants behind one carrier address, each of whom waits at most a minute).
pub const DEFAULT_ENROLMENTS_PER_MINUTE: u32 = 60;

pub struct RateLimits {
    pub participant_creation: Window,
    /// Wrong tokens at the login form: 10 a minute per address.
    pub admin_login: Guesses,
    /// Wrong bearer tokens on the admin API and pages: 30 a minute per address.
    pub admin_bearer: Guesses,
}

impl Default for RateLimits {
    fn default() -> Self {
        let creation = std::env::var("COTEACH_CREATE_PER_MINUTE").ok().and_then(|v| v.parse().ok()).unwrap_or(DEFAULT_ENROLMENTS_PER_MINUTE);
        RateLimits { participant_creation: Window::new(creation), admin_login: Guesses::new(10), admin_bearer: Guesses::new(30) }
    }
}

/// The reverse proxies whose forwarded headers are believed: addresses and networks
/// (`127.0.0.1`, `10.0.0.0/8`, `::1`, comma-separated); none by default.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TrustedProxies(Vec<(IpAddr, u8)>);

impl TrustedProxies {
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// Whether `ip` is one of the proxies (an IPv4 peer seen as IPv6-mapped included).
    pub fn contains(&self, ip: IpAddr) -> bool {
        let ip = ip.to_canonical();
        self.0.iter().any(|&(net, bits)| match (net, ip) {
            (IpAddr::V4(n), IpAddr::V4(a)) => bits == 0 || (u32::from(n) ^ u32::from(a)) >> (32 - bits as u32) == 0,
            (IpAddr::V6(n), IpAddr::V6(a)) => bits == 0 || (u128::from(n) ^ u128::from(a)) >> (128 - bits as u32) == 0,
            _ => false,
        })
    }
}

impl std::str::FromStr for TrustedProxies {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let s = s.trim();
        if s.is_empty() || s.eq_ignore_ascii_case("false") || s.eq_ignore_ascii_case("none") {
            return Ok(TrustedProxies::default());
        }
        if s.eq_ignore_ascii_case("true") {
            return Err(
                "COTEACH_TRUST_PROXY takes the reverse proxy's address or network (e.g. 127.0.0.1 or 10.0.0.0/8), so that forwarded headers from anyone else are ignored".into()
            );
        }
        let mut nets = Vec::new();
        for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (addr, bits) = match part.split_once('/') {
                Some((a, b)) => (a, Some(b)),
                None => (part, None),
            };
            let ip: IpAddr = addr.parse().map_err(|_| format!("{part:?} is not an address or a network (e.g. 127.0.0.1, 10.0.0.0/8, ::1)"))?;
            let ip = ip.to_canonical();
            let max = if ip.is_ipv4() { 32 } else { 128 };
            let bits = match bits {
                None => max,
                Some(b) => b.parse::<u8>().ok().filter(|b| *b <= max).ok_or_else(|| format!("{part:?}: the prefix length must be 0 to {max}"))?,
            };
            nets.push((ip, bits));
        }
        Ok(TrustedProxies(nets))
    }
}

impl std::fmt::Display for TrustedProxies {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let parts: Vec<String> = self.0.iter().map(|(ip, bits)| format!("{ip}/{bits}")).collect();
        f.write_str(&parts.join(","))
    }
}

/// The client's address when the server knows it (absent in `oneshot` tests): the peer,
/// or, when the peer is a trusted reverse proxy, the address that proxy put last in
/// `X-Forwarded-For` (or `Forwarded: for=`).
pub struct ClientIp(pub Option<IpAddr>);

fn peer(extensions: &axum::http::Extensions) -> Option<IpAddr> {
    extensions.get::<axum::extract::ConnectInfo<std::net::SocketAddr>>().map(|c| c.0.ip())
}

pub fn client_ip(parts: &axum::http::request::Parts, proxies: &TrustedProxies) -> Option<IpAddr> {
    let peer = peer(&parts.extensions);
    if let Some(p) = peer
        && proxies.contains(p)
        && let Some(ip) = forwarded_ip(&parts.headers)
    {
        return Some(ip);
    }
    peer
}

/// Whether the request came over HTTPS: the server is told so (`COTEACH_SECURE_COOKIES`), or
/// a trusted proxy says so (`X-Forwarded-Proto: https`, else `Forwarded: proto=https`).
pub fn came_over_https(req: &axum::extract::Request, s: &super::AppState) -> bool {
    if s.secure_cookies {
        return true;
    }
    if s.trust_proxy.is_empty() || !peer(req.extensions()).is_some_and(|p| s.trust_proxy.contains(p)) {
        return false;
    }
    forwarded_proto(req.headers()).is_some_and(|p| p.eq_ignore_ascii_case("https"))
}

/// The last hop's protocol of `X-Forwarded-Proto`, else of `Forwarded`.
fn forwarded_proto(headers: &axum::http::HeaderMap) -> Option<String> {
    if let Some(v) = last(headers, "x-forwarded-proto", ',') {
        return Some(v);
    }
    let element = last(headers, "forwarded", ',')?;
    element.split(';').find_map(|kv| {
        let (k, v) = kv.trim().split_once('=')?;
        k.trim().eq_ignore_ascii_case("proto").then(|| v.trim().trim_matches('"').to_string())
    })
}

/// The last non-empty element of a list header's values.
fn last(headers: &axum::http::HeaderMap, name: &str, sep: char) -> Option<String> {
    headers.get_all(name).iter().filter_map(|v| v.to_str().ok()).flat_map(|v| v.split(sep)).map(str::trim).rfind(|v| !v.is_empty()).map(str::to_string)
}

/// The last hop's client address of `X-Forwarded-For`, else of `Forwarded`.
pub fn forwarded_ip(headers: &axum::http::HeaderMap) -> Option<IpAddr> {
    if let Some(v) = last(headers, "x-forwarded-for", ',') {
        return parse_addr(&v);
    }
    let element = last(headers, "forwarded", ',')?;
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
        Ok(ClientIp(client_ip(parts, &state.trust_proxy)))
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
    fn trusted_proxies_are_addresses_or_networks() {
        let p: TrustedProxies = "127.0.0.1, 10.0.0.0/8,2001:db8::/32".parse().unwrap();
        for ip in ["127.0.0.1", "10.200.3.4", "::ffff:127.0.0.1", "2001:db8::7"] {
            assert!(p.contains(ip.parse().unwrap()), "{ip}");
        }
        for ip in ["127.0.0.2", "11.0.0.1", "2001:db9::1", "::1"] {
            assert!(!p.contains(ip.parse().unwrap()), "{ip}");
        }
        assert!("".parse::<TrustedProxies>().unwrap().is_empty());
        assert!("false".parse::<TrustedProxies>().unwrap().is_empty());
        assert!("true".parse::<TrustedProxies>().unwrap_err().contains("address or network"));
        assert!("10.0.0.0/33".parse::<TrustedProxies>().is_err());
        assert!("proxy.local".parse::<TrustedProxies>().is_err());
        assert!("0.0.0.0/0".parse::<TrustedProxies>().unwrap().contains("192.0.2.1".parse().unwrap()));
    }

    #[test]
    fn forwarded_headers_give_the_last_hop() {
        let mut h = axum::http::HeaderMap::new();
        h.insert("x-forwarded-for", "203.0.113.9, 198.51.100.7".parse().unwrap());
        assert_eq!(forwarded_ip(&h), Some("198.51.100.7".parse().unwrap()));
        let mut h = axum::http::HeaderMap::new();
        h.insert("forwarded", "for=192.0.2.1, for=\"[2001:db8::1]:4711\";proto=https".parse().unwrap());
        assert_eq!(forwarded_ip(&h), Some("2001:db8::1".parse().unwrap()));
        assert_eq!(forwarded_proto(&h).as_deref(), Some("https"));
        h.insert("forwarded", "for=unknown".parse().unwrap());
        assert_eq!(forwarded_ip(&h), None);
        h.insert("x-forwarded-proto", "http, https".parse().unwrap());
        assert_eq!(forwarded_proto(&h).as_deref(), Some("https"));
    }
}
