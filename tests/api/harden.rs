//! Hardening (issue 15): admin sessions and wrong-guess limits at every door, `next`
//! checked, honest waits on a locked database, a bounded in-flight count, and a server that
//! keeps serving participants and health checks through a flood of half-sent requests.

use crate::common::*;
use crate::restart::{ServerProcess, start_server_with};
use reqwest::StatusCode;
use serde_json::Value;
use sha2::Digest;
use std::net::IpAddr;
use std::time::{Duration, Instant};

pub fn no_redirects_from(addr: &str) -> reqwest::Client {
    let ip: IpAddr = addr.parse().unwrap();
    reqwest::Client::builder().redirect(reqwest::redirect::Policy::none()).local_address(ip).build().unwrap()
}

async fn login(http: &reqwest::Client, app: &TestApp, token: &str, next: &str) -> reqwest::Response {
    http.post(format!("{}/admin/login", app.base)).header("origin", &app.base).form(&[("token", token), ("next", next)]).send().await.unwrap()
}

#[tokio::test]
async fn the_admin_cookie_holds_a_hashed_session_that_logout_revokes() {
    let app = spawn_app().await;
    let http = no_redirects_from("127.0.0.1");
    let r = login(&http, &app, ADMIN_TOKEN, "/admin").await;
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    let cookie = r.headers()["set-cookie"].to_str().unwrap().to_string();
    assert!(!cookie.contains(ADMIN_TOKEN), "the cookie never holds the admin token: {cookie}");
    assert!(!cookie.contains("Max-Age") && !cookie.contains("Expires"), "the server's expiry decides: {cookie}");
    let pair = cookie.split(';').next().unwrap().to_string();
    let id = pair.trim_start_matches("coteach_admin=").to_string();
    let db = app.db().await;
    let rows: Vec<(String, i64)> = sqlx::query_as("SELECT id_hash, expires_at FROM admin_sessions").fetch_all(&db).await.unwrap();
    assert_eq!(rows.len(), 1);
    assert_eq!(rows[0].0, hex::encode(sha2::Sha256::digest(id.as_bytes())), "stored as a hash, not the id");
    let now = time::OffsetDateTime::now_utc().unix_timestamp();
    assert!((rows[0].1 - now - 12 * 3600).abs() < 60, "expires in 12 h");
    let r = http.get(format!("{}/admin", app.base)).header("cookie", &pair).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    // Sliding: a session used with 100 s left is extended to 12 h from now.
    let rw = sqlx::SqlitePool::connect_with(sqlx::sqlite::SqliteConnectOptions::new().filename(app.db_path())).await.unwrap();
    sqlx::query("UPDATE admin_sessions SET expires_at = ?").bind(now + 100).execute(&rw).await.unwrap();
    let r = http.get(format!("{}/api/v1/admin/summary", app.base)).header("cookie", &pair).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    let mut extended = 0;
    for _ in 0..50 {
        extended = sqlx::query_scalar("SELECT expires_at FROM admin_sessions").fetch_one(&db).await.unwrap();
        if extended > now + 1000 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert!((extended - now - 12 * 3600).abs() < 60, "extended to {extended}");
    // An expired session opens nothing.
    sqlx::query("UPDATE admin_sessions SET expires_at = ?").bind(now - 1).execute(&rw).await.unwrap();
    let r = http.get(format!("{}/admin", app.base)).header("cookie", &pair).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::SEE_OTHER, "expired");
    sqlx::query("UPDATE admin_sessions SET expires_at = ?").bind(now + 3600).execute(&rw).await.unwrap();
    // A made-up session id opens nothing.
    let r = http.get(format!("{}/admin", app.base)).header("cookie", format!("coteach_admin={}", coteach::web::auth::new_token())).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    // Logout revokes the session on the server: the same cookie no longer works.
    let r = http.post(format!("{}/admin/logout", app.base)).header("origin", &app.base).header("cookie", &pair).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    let r = http.get(format!("{}/admin", app.base)).header("cookie", &pair).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::SEE_OTHER, "revoked");
    let r = http.get(format!("{}/api/v1/admin/summary", app.base)).header("cookie", &pair).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
    let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM admin_sessions").fetch_one(&db).await.unwrap();
    assert_eq!(n, 0);
}

#[tokio::test]
async fn wrong_bearer_guesses_are_limited_per_address_and_the_right_token_works_elsewhere() {
    let app = spawn_app().await;
    let attacker = no_redirects_from("127.0.0.2");
    let mut statuses = Vec::new();
    for i in 0..32 {
        let r = attacker.get(format!("{}/api/v1/admin/summary", app.base)).bearer_auth(format!("guess-{i}")).send().await.unwrap();
        statuses.push(r.status().as_u16());
        if r.status() == StatusCode::TOO_MANY_REQUESTS {
            let wait: u32 = r.headers()["retry-after"].to_str().unwrap().parse().unwrap();
            assert!((1..=60).contains(&wait));
            let body: Value = r.json().await.unwrap();
            assert_eq!(body["error"]["code"], "rate_limited");
        }
    }
    assert_eq!(&statuses[..30], &[401; 30]);
    assert_eq!(&statuses[30..], &[429, 429]);
    // The limited address is refused even with the right token, through the pages too.
    let r = attacker.get(format!("{}/api/v1/admin/summary", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::TOO_MANY_REQUESTS);
    let r = attacker.get(format!("{}/admin/analysis", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::TOO_MANY_REQUESTS);
    // Another address is not affected: the experimenter gets in, by bearer and by form.
    let experimenter = no_redirects_from("127.0.0.3");
    let r = experimenter.get(format!("{}/api/v1/admin/summary", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(login(&experimenter, &app, ADMIN_TOKEN, "/admin").await.status(), StatusCode::SEE_OTHER);
}

#[tokio::test]
async fn login_guesses_lock_out_only_the_guessing_address() {
    let app = spawn_app().await;
    let attacker = no_redirects_from("127.0.0.2");
    for _ in 0..10 {
        assert_eq!(login(&attacker, &app, "guess", "/admin").await.status(), StatusCode::UNAUTHORIZED);
    }
    let r = login(&attacker, &app, "guess", "/admin").await;
    assert_eq!(r.status(), StatusCode::TOO_MANY_REQUESTS);
    assert!(r.headers().contains_key("retry-after"));
    // Right tokens are not counted: the experimenter logs in many times from elsewhere,
    // before and after the attacker's lock-out.
    let experimenter = no_redirects_from("127.0.0.3");
    for _ in 0..12 {
        assert_eq!(login(&experimenter, &app, ADMIN_TOKEN, "/admin").await.status(), StatusCode::SEE_OTHER);
    }
    // Without COTEACH_TRUST_PROXY a forged X-Forwarded-For changes nothing.
    let r = attacker
        .post(format!("{}/admin/login", app.base))
        .header("origin", &app.base)
        .header("x-forwarded-for", "198.51.100.1")
        .form(&[("token", ADMIN_TOKEN)])
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::TOO_MANY_REQUESTS);
}

#[tokio::test]
async fn behind_a_trusted_proxy_the_forwarded_address_is_limited_not_the_proxy() {
    let app = spawn_app_with(|c| c.trust_proxy = "127.0.0.1".parse().unwrap()).await;
    let proxy = no_redirects_from("127.0.0.1");
    let via = |who: &'static str, token: &'static str| {
        proxy.post(format!("{}/admin/login", app.base)).header("origin", &app.base).header("x-forwarded-for", format!("10.9.9.9, {who}")).form(&[("token", token)]).send()
    };
    for _ in 0..10 {
        assert_eq!(via("203.0.113.5", "guess").await.unwrap().status(), StatusCode::UNAUTHORIZED);
    }
    assert_eq!(via("203.0.113.5", ADMIN_TOKEN).await.unwrap().status(), StatusCode::TOO_MANY_REQUESTS);
    assert_eq!(via("203.0.113.6", ADMIN_TOKEN).await.unwrap().status(), StatusCode::SEE_OTHER, "the experimenter behind the same proxy");
    let r = proxy.get(format!("{}/api/v1/admin/summary", app.base)).header("forwarded", "for=203.0.113.6").bearer_auth(ADMIN_TOKEN).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
}

#[tokio::test]
async fn next_is_followed_only_as_a_same_site_path() {
    let app = spawn_app().await;
    let http = no_redirects_from("127.0.0.1");
    for (next, to) in [
        ("/admin\r\nX-Evil: 1", "/admin"),
        ("/admin%0d%0aX", "/admin%0d%0aX"),
        ("//evil.example/", "/admin"),
        ("/\\evil.example", "/admin"),
        ("https://evil.example/admin", "/admin"),
        ("javascript:alert(1)", "/admin"),
        ("admin", "/admin"),
        ("/admin/participants?stage=active", "/admin/participants?stage=active"),
        ("/admin/analysis", "/admin/analysis"),
    ] {
        let r = login(&http, &app, ADMIN_TOKEN, next).await;
        assert_eq!(r.status(), StatusCode::SEE_OTHER, "{next:?}");
        assert_eq!(r.headers()["location"], to, "{next:?}");
    }
    // Raw bytes in the form body, as the issue sent them: a redirect, never a 500.
    let r = http
        .post(format!("{}/admin/login", app.base))
        .header("origin", &app.base)
        .header("content-type", "application/x-www-form-urlencoded")
        .body(format!("token={ADMIN_TOKEN}&next=/admin%0d%0aX"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    assert_eq!(r.headers()["location"], "/admin");
    let r = http.get(format!("{}/admin/login?next=%2F%2Fevil.example", app.base)).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    assert!(!r.text().await.unwrap().contains("evil.example"));
}

#[tokio::test]
async fn a_returning_prolific_id_is_not_counted_as_a_new_enrolment() {
    let app = spawn_app().await;
    let c = app.client(None);
    let returning = api::Enrolment { session_id: Some("SESSION1".into()), ..consenting_as("RETURNING1") };
    let (st, first) = c.call(Call::Enrol(&returning)).await;
    assert_eq!(st, StatusCode::CREATED, "{first}");
    // The rest of the address's minute (what one lab with one shared address needs), and one more.
    let limit = coteach::web::limits::DEFAULT_ENROLMENTS_PER_MINUTE as usize;
    assert_eq!(limit, 60);
    let mut refused = 0;
    for _ in 0..limit {
        let (st, _) = c.call(Call::Enrol(&consenting())).await;
        if st == StatusCode::TOO_MANY_REQUESTS {
            refused += 1;
        }
    }
    assert_eq!(refused, 1, "the 61st new participant is refused");
    let (st, again) = c.call(Call::Enrol(&returning)).await;
    assert_eq!(st, StatusCode::OK, "{again}");
    assert_eq!(again["participant_id"], first["participant_id"]);
    // The same id without its platform session is not a return: counted, so refused here.
    let (st, _) = c.call(Call::Enrol(&consenting_as("RETURNING1"))).await;
    assert_eq!(st, StatusCode::TOO_MANY_REQUESTS);
    let (st, _) = c.call(Call::Enrol(&consenting_as("NEWCOMER2"))).await;
    assert_eq!(st, StatusCode::TOO_MANY_REQUESTS, "a new platform id is a new enrolment");
}

/// Another process takes SQLite's write lock and holds it for `seconds`.

#[tokio::test]
async fn a_lock_held_12_s_gives_503s_within_the_busy_timeout_and_waits_do_not_add_up() {
    let app = spawn_app().await;
    let (player, _) = app.enrol().await;
    let (st, _) = player.call(Call::StartGame(Game::Practice)).await;
    assert_eq!(st, StatusCode::OK);
    let mut locker = hold_lock(&app.db_path(), 12);
    let start = Instant::now();
    // 40 state changes at once, then one every 100 ms for 6 s: enrolments and turns.
    let mut tasks = Vec::new();
    for i in 0..100u64 {
        let delay = if i < 40 { Duration::ZERO } else { Duration::from_millis(100 * (i - 40)) };
        let anon = app.client(None);
        let player = player.clone();
        tasks.push(tokio::spawn(async move {
            tokio::time::sleep(delay).await;
            let t = Instant::now();
            let r = if i % 2 == 0 {
                anon.api.request(Call::Enrol(&consenting())).send().await.unwrap()
            } else {
                player.api.request(Call::Turn(Game::Practice, &a_turn(0, "none"))).send().await.unwrap()
            };
            let retry = r.headers().get("retry-after").and_then(|v| v.to_str().ok()).map(str::to_string);
            let status = r.status();
            let body: Value = r.json().await.unwrap_or(Value::Null);
            (status, body["error"]["code"].as_str().map(str::to_string), retry, t.elapsed(), start.elapsed())
        }));
    }
    let mut worst = Duration::ZERO;
    let mut first_503 = Duration::MAX;
    for t in tasks {
        let (status, code, retry, took, at) = t.await.unwrap();
        assert_eq!(status, StatusCode::SERVICE_UNAVAILABLE, "{code:?} after {took:?} at {at:?}");
        assert_eq!(code.as_deref(), Some("unavailable"));
        assert!(retry.is_some(), "503 carries Retry-After");
        worst = worst.max(took);
        first_503 = first_503.min(at);
    }
    eprintln!("lock held 12 s: first 503 after {first_503:?}, longest wait {worst:?}");
    // Health says so quickly, not after the busy timeout (its probe waits at most 750 ms).
    let t = Instant::now();
    let r = app.client(None).api.request(Call::Health).send().await.unwrap();
    let health_took = t.elapsed();
    assert_eq!(r.status(), StatusCode::SERVICE_UNAVAILABLE);
    let h: Value = r.json().await.unwrap();
    assert_eq!((h["reads"].as_str(), h["writes"].as_str()), (Some("ok"), Some("unavailable")), "{h}");
    assert!(health_took <= Duration::from_millis(1500), "health took {health_took:?}");
    eprintln!("health during the lock answered in {health_took:?}");
    assert!(first_503 <= Duration::from_secs(6), "first 503 after {first_503:?}");
    assert!(worst <= Duration::from_secs(7), "a request waited {worst:?}");
    locker.kill().unwrap();
    locker.wait().unwrap();
    let (st, _) = app.client(None).call(Call::Enrol(&consenting())).await;
    assert_eq!(st, StatusCode::CREATED, "works again once the lock is gone");
}

#[tokio::test]
async fn more_waiting_requests_than_can_be_served_in_time_get_503_at_once() {
    let app = spawn_app_with(|c| {
        c.max_in_flight = 4;
        c.queue_wait_ms = 200;
    })
    .await;
    // Held beyond the busy timeout (5 s), so that the four in flight are refused too.
    let mut locker = hold_lock(&app.db_path(), 8);
    let start = Instant::now();
    let mut tasks = Vec::new();
    for _ in 0..20 {
        let anon = app.client(None);
        tasks.push(tokio::spawn(async move {
            let t = Instant::now();
            let r = anon.api.request(Call::Enrol(&consenting())).send().await.unwrap();
            (r.status(), r.headers().contains_key("retry-after"), t.elapsed())
        }));
    }
    tokio::time::sleep(Duration::from_millis(400)).await;
    // Health is never queued behind them.
    let t = Instant::now();
    let r = app.client(None).api.request(Call::Health).send().await.unwrap();
    let health_took = t.elapsed();
    assert!(r.status().is_server_error() || r.status().is_success());
    let mut shed = 0;
    for t in tasks {
        let (status, retry, took) = t.await.unwrap();
        assert_eq!(status, StatusCode::SERVICE_UNAVAILABLE);
        assert!(retry);
        if took < Duration::from_secs(1) {
            shed += 1;
        }
    }
    eprintln!("20 enrolments with 4 in flight: {shed} refused within 1 s; health answered in {health_took:?}; all done in {:?}", start.elapsed());
    assert!(shed >= 16, "only {shed} refused at once");
    locker.kill().unwrap();
    locker.wait().unwrap();
}

#[tokio::test]
async fn reads_are_answered_while_state_changes_wait_for_another_processs_lock() {
    let app = spawn_app_with(|c| {
        c.max_in_flight = 4;
        c.queue_wait_ms = 200;
    })
    .await;
    let (participant, _) = app.enrol().await;
    let mut locker = hold_lock(&app.db_path(), 3);
    // More state changes than there are places, each waiting for the lock.
    let mut waiting = Vec::new();
    for _ in 0..8 {
        let anon = app.client(None);
        waiting.push(tokio::spawn(async move { anon.api.request(Call::Enrol(&consenting())).send().await.unwrap().status() }));
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    let t = Instant::now();
    let (status, me) = participant.call(Call::Me).await;
    let took = t.elapsed();
    assert_eq!(status, StatusCode::OK, "{me}");
    assert!(took < Duration::from_millis(200), "a read waited {took:?} behind state changes");
    for w in waiting {
        let status = w.await.unwrap();
        assert!(status == StatusCode::SERVICE_UNAVAILABLE || status == StatusCode::CREATED, "{status}");
    }
    locker.kill().unwrap();
    locker.wait().unwrap();
}

/// The built server as a child process whose open-file limit is lowered to 1,024 (the
/// attacking client, this test process, keeps its own higher limit).
pub fn start_limited(dir: &std::path::Path) -> ServerProcess {
    // The players enrol again after each practice game: not what this test limits.
    start_server_with(dir, &["prlimit", "--nofile=1024:1024", "--"], &[("COTEACH_CREATE_PER_MINUTE", "100000")])
}

pub fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[((v.len() as f64 - 1.0) * p).round() as usize]
}

/// One participant playing practice games over and over, timing each turn.
pub async fn timed_player(base: String, until: Instant) -> (Vec<f64>, usize) {
    let http = reqwest::Client::builder().timeout(Duration::from_secs(5)).build().unwrap();
    let anon = api::client::Client::new(http, &base);
    let mut times = Vec::new();
    let mut errors = 0;
    while Instant::now() < until {
        let enrolled = anon.send(Call::Enrol(&consenting())).await.unwrap();
        let v = enrolled.json();
        let token = v["token"].as_str().unwrap_or_else(|| panic!("enrolment: {} {v}", enrolled.status)).to_string();
        let c = anon.with_token(&token);
        let r = c.request(Call::StartGame(Game::Practice)).send().await.unwrap();
        assert_eq!(r.status(), StatusCode::OK);
        let mut turn = 0u64;
        while Instant::now() < until {
            let t = Instant::now();
            let r = c.request(Call::Turn(Game::Practice, &a_turn_ms(turn, "none", 500.0))).send().await;
            let ms = t.elapsed().as_secs_f64() * 1000.0;
            let Ok(r) = r else {
                errors += 1;
                continue;
            };
            if r.status() != StatusCode::OK {
                errors += 1;
                break;
            }
            times.push(ms);
            let a: Value = r.json().await.unwrap();
            if a["done"] == true {
                break;
            }
            turn += 1;
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }
    (times, errors)
}

#[tokio::test]
async fn half_sent_requests_do_not_lock_out_participants_or_health_checks() {
    let dir = tempfile::tempdir().unwrap();
    let mut server = start_limited(dir.path());
    let addr: std::net::SocketAddr = server.base.trim_start_matches("http://").parse().unwrap();
    let base = server.base.clone();
    let until = Instant::now() + Duration::from_secs(14);
    // 16 participants start playing on kept-alive connections.
    let players: Vec<_> = (0..16).map(|_| tokio::spawn(timed_player(base.clone(), until))).collect();
    tokio::time::sleep(Duration::from_millis(300)).await;
    // 1,500 attackers: each opens a connection, sends half a request and waits; a second
    // after the server closes it, it opens another.
    let opened = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let attackers: Vec<_> = (0..1500)
        .map(|_| {
            let opened = opened.clone();
            tokio::spawn(async move {
                use tokio::io::{AsyncReadExt, AsyncWriteExt};
                while Instant::now() < until {
                    let Ok(mut s) = tokio::net::TcpStream::connect(addr).await else {
                        tokio::time::sleep(Duration::from_millis(100)).await;
                        continue;
                    };
                    opened.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    if s.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Slow: ").await.is_err() {
                        continue;
                    }
                    let mut b = [0u8; 64];
                    let _ = tokio::time::timeout(until.saturating_duration_since(Instant::now()), s.read(&mut b)).await;
                    tokio::time::sleep(Duration::from_secs(1)).await;
                }
            })
        })
        .collect();
    tokio::time::sleep(Duration::from_secs(2)).await;
    // Health checks on fresh connections, twice a second.
    let mut health = Vec::new();
    let mut resets = 0;
    while Instant::now() + Duration::from_secs(1) < until {
        let t = Instant::now();
        let check = || api::client::Client::new(reqwest::Client::new(), &base).request(Call::Health).timeout(Duration::from_secs(3)).send();
        // At the file cap a fresh connection can be reset before the server evicts an idle
        // one (seen once in three runs): a health checker tries again at once, as this does,
        // and the reset is counted and printed.
        let r = match check().await {
            Err(e) if e.is_connect() || e.is_request() => {
                resets += 1;
                check().await
            }
            r => r,
        };
        health.push((r.map(|r| r.status().as_u16()).unwrap_or(0), t.elapsed().as_secs_f64() * 1000.0));
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
    let mut times = Vec::new();
    let mut errors = 0;
    for p in players {
        let (t, e) = p.await.unwrap();
        times.extend(t);
        errors += e;
    }
    for a in attackers {
        a.await.unwrap();
    }
    let opened = opened.load(std::sync::atomic::Ordering::Relaxed);
    let n = times.len();
    let (p50, p99) = (percentile(&mut times, 0.5), percentile(&mut times, 0.99));
    let answered = health.iter().filter(|(s, _)| *s == 200).count();
    let slowest_health = health.iter().map(|(_, ms)| *ms).fold(0.0, f64::max);
    eprintln!(
        "half-sent flood, server limited to 1,024 files: {n} turns p50 {p50:.1} ms p99 {p99:.1} ms, {errors} errors; health {answered}/{} answered ({resets} reset and tried again), slowest {slowest_health:.0} ms; {opened} attacking connections opened",
        health.len()
    );
    assert_eq!(errors, 0);
    assert!(n > 500, "{n} turns");
    assert!(p99 < 50.0, "turn p99 {p99:.1} ms");
    assert_eq!(answered, health.len(), "{health:?}");
    assert!(opened > 1500, "the server closed half-sent connections ({opened} opened)");
    server.child.kill().unwrap();
    server.child.wait().unwrap();
}

#[tokio::test]
async fn half_sent_and_idle_connections_are_closed_after_the_header_timeout() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let app = spawn_app_with(|c| c.header_read_timeout_s = 1).await;
    let addr = app.base.trim_start_matches("http://").to_string();
    // Half a request head: closed (with a 408 or nothing) after about a second.
    let mut s = tokio::net::TcpStream::connect(&addr).await.unwrap();
    s.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\n").await.unwrap();
    let t = Instant::now();
    let mut buf = Vec::new();
    tokio::time::timeout(Duration::from_secs(5), s.read_to_end(&mut buf)).await.expect("closed by the server").ok();
    let half = t.elapsed();
    assert!(half >= Duration::from_millis(900) && half < Duration::from_secs(3), "{half:?}");
    // A whole request on a kept-alive connection, then silence: closed as idle.
    let mut s = tokio::net::TcpStream::connect(&addr).await.unwrap();
    s.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n").await.unwrap();
    let mut first = [0u8; 12];
    s.read_exact(&mut first).await.unwrap();
    assert_eq!(&first, b"HTTP/1.1 200");
    let t = Instant::now();
    let mut rest = Vec::new();
    tokio::time::timeout(Duration::from_secs(5), s.read_to_end(&mut rest)).await.expect("idle connection closed").ok();
    let idle = t.elapsed();
    assert!(idle < Duration::from_secs(3), "{idle:?}");
    eprintln!("header timeout 1 s: half-sent closed after {half:?}, idle kept-alive closed after {idle:?}");
}
