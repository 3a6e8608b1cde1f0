//! The attacker's second review (issue 31), one test per attack: slowly sent bodies, a
//! platform id taken for its participant, a steered assignment, a filled connection cap, and
//! the lower ones (ids not normalised, a file-size limit, forwarded headers from anyone, HTTP
//! cookies behind HTTPS). docs/reliability.md has each test's figure and command.

use crate::common::*;
use crate::harden::{no_redirects_from, percentile, start_limited, timed_player};
use crate::restart::start_server_with;
use reqwest::StatusCode;
use serde_json::Value;
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

/// Prolific's completion URL: on Prolific a platform id is required in the live phase.
const PROLIFIC: &str = "https://app.prolific.com/submissions/complete?cc=C1ABCDEF";

fn on_prolific(study: String) -> String {
    study.replacen("completion_url = \"\"", &format!("completion_url = \"{PROLIFIC}\""), 1)
}

/// Health checks on fresh connections, twice a second until `until`: (status, ms) each.
async fn health_checks(base: &str, until: Instant) -> Vec<(u16, f64)> {
    let mut health = Vec::new();
    while Instant::now() + Duration::from_secs(1) < until {
        let t = Instant::now();
        let r = api::client::Client::new(reqwest::Client::new(), base).request(Call::Health).timeout(Duration::from_secs(3)).send().await;
        health.push((r.map(|r| r.status().as_u16()).unwrap_or(0), t.elapsed().as_secs_f64() * 1000.0));
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
    health
}

/// One attacker of issue 31's first attack: an enrolment declaring 60,000 bytes, `{`, then one
/// byte every 2 s; again on a new connection once the server answers or closes. Returns each
/// attempt's first answer line (empty when closed without one) and the seconds it took.
async fn slow_body(addr: std::net::SocketAddr, until: Instant) -> Vec<(String, f64)> {
    let mut out = Vec::new();
    while Instant::now() < until {
        let Ok(mut s) = tokio::net::TcpStream::connect(addr).await else {
            tokio::time::sleep(Duration::from_millis(100)).await;
            continue;
        };
        let head = "POST /api/v1/participants HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 60000\r\n\r\n{";
        if s.write_all(head.as_bytes()).await.is_err() {
            continue;
        }
        let t = Instant::now();
        let mut buf = [0u8; 2048];
        let answer = loop {
            match tokio::time::timeout(Duration::from_secs(2), s.read(&mut buf)).await {
                Ok(Ok(0) | Err(_)) => break String::new(),
                Ok(Ok(n)) => break String::from_utf8_lossy(&buf[..n]).lines().next().unwrap_or("").to_string(),
                Err(_) if t.elapsed() > Duration::from_secs(40) => break "never answered".into(),
                Err(_) => {
                    if s.write_all(b" ").await.is_err() {
                        break String::new();
                    }
                }
            }
        };
        out.push((answer, t.elapsed().as_secs_f64()));
    }
    out
}

#[tokio::test]
async fn slowly_sent_bodies_hold_no_place_and_get_408() {
    let dir = tempfile::tempdir().unwrap();
    // The default body timeout (5 s); the players enrol again after each practice game.
    let mut server = start_server_with(dir.path(), &[], &[("COTEACH_CREATE_PER_MINUTE", "100000")]);
    let addr: std::net::SocketAddr = server.base.trim_start_matches("http://").parse().unwrap();
    let base = server.base.clone();
    let until = Instant::now() + Duration::from_secs(14);
    let players: Vec<_> = (0..16).map(|_| tokio::spawn(timed_player(base.clone(), until))).collect();
    tokio::time::sleep(Duration::from_millis(300)).await;
    // 30 slow senders: more than the 24 places of state changes.
    let attackers: Vec<_> = (0..30).map(|_| tokio::spawn(slow_body(addr, until))).collect();
    tokio::time::sleep(Duration::from_secs(1)).await;
    let health = health_checks(&base, until).await;
    let mut times = Vec::new();
    let mut errors = 0;
    for p in players {
        let (t, e) = p.await.unwrap();
        times.extend(t);
        errors += e;
    }
    let mut answers = Vec::new();
    for a in attackers {
        answers.extend(a.await.unwrap());
    }
    let n = times.len();
    let (p50, p99) = (percentile(&mut times, 0.5), percentile(&mut times, 0.99));
    let slowest_health = health.iter().map(|(_, ms)| *ms).fold(0.0, f64::max);
    let mut waits: Vec<f64> = answers.iter().map(|(_, s)| *s).collect();
    eprintln!(
        "30 slow bodies: 16 players {n} turns p50 {p50:.1} ms p99 {p99:.1} ms, {errors} errors; {} slow bodies answered, {} with 408, after {:.2}-{:.2} s; health {}/{} 200, slowest {slowest_health:.0} ms",
        answers.len(),
        answers.iter().filter(|(a, _)| a.starts_with("HTTP/1.1 408")).count(),
        waits.iter().cloned().fold(f64::MAX, f64::min),
        waits.iter().cloned().fold(0.0, f64::max),
        health.iter().filter(|(s, _)| *s == 200).count(),
        health.len()
    );
    assert_eq!(errors, 0, "no turn refused (503) while the bodies trickle in");
    assert!(n > 500, "{n} turns");
    assert!(p99 < 50.0, "turn p99 {p99:.1} ms");
    // Every slow body that ran its course: 408 once the 5 s are up, then the connection closed.
    let finished: Vec<&(String, f64)> = answers.iter().filter(|(_, s)| *s > 4.0).collect();
    assert!(finished.len() >= 30, "{answers:?}");
    for (a, s) in &finished {
        assert!(a.starts_with("HTTP/1.1 408"), "{a:?} after {s:.2} s");
        assert!(*s < 7.5, "answered after {s:.2} s");
    }
    waits.sort_by(f64::total_cmp);
    assert!(health.iter().all(|(s, ms)| *s == 200 && *ms < 1000.0), "{health:?}");
    server.child.kill().unwrap();
    server.child.wait().unwrap();
}

#[tokio::test]
async fn a_slow_body_is_answered_408_with_the_json_error_and_changes_nothing() {
    let app = spawn_app_with(|c| c.body_timeout_s = 1).await;
    let before = snapshot(&app).await;
    let mut s = tokio::net::TcpStream::connect(app.base.trim_start_matches("http://")).await.unwrap();
    s.write_all(b"POST /api/v1/participants HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 40\r\n\r\n{\"consent\": ").await.unwrap();
    let t = Instant::now();
    let mut answer = Vec::new();
    tokio::time::timeout(Duration::from_secs(5), s.read_to_end(&mut answer)).await.expect("answered and closed").unwrap();
    let took = t.elapsed();
    let answer = String::from_utf8_lossy(&answer);
    assert!(answer.starts_with("HTTP/1.1 408"), "{answer}");
    assert!(answer.to_ascii_lowercase().contains("connection: close"), "{answer}");
    assert!(answer.contains("\"body_timeout\""), "{answer}");
    assert!(took >= Duration::from_millis(900) && took < Duration::from_secs(3), "{took:?}");
    assert_eq!(snapshot(&app).await, before);
    // A body sent at once is not held up.
    let (st, _) = app.client(None).call(Call::Enrol(&consenting())).await;
    assert_eq!(st, StatusCode::CREATED);
}

#[tokio::test]
async fn health_says_so_within_a_second_when_state_changes_all_wait() {
    let app = spawn_app_with(|c| {
        c.max_in_flight = 2;
        c.queue_wait_ms = 4000;
    })
    .await;
    let mut locker = hold_lock(&app.db_path(), 6);
    // Both places taken by enrolments waiting for the lock, more waiting behind them.
    let waiting: Vec<_> = (0..6)
        .map(|_| {
            let anon = app.client(None);
            tokio::spawn(async move { anon.api.request(Call::Enrol(&consenting())).send().await.unwrap().status() })
        })
        .collect();
    tokio::time::sleep(Duration::from_millis(300)).await;
    let t = Instant::now();
    let r = app.client(None).api.request(Call::Health).send().await.unwrap();
    let took = t.elapsed();
    assert_eq!(r.status(), StatusCode::SERVICE_UNAVAILABLE);
    assert!(r.headers().contains_key("retry-after"));
    let h: Value = r.json().await.unwrap();
    assert_eq!((h["reads"].as_str(), h["writes"].as_str()), (Some("ok"), Some("unavailable")), "{h}");
    assert!(took < Duration::from_secs(1), "health took {took:?}");
    eprintln!("every state change waiting: health answered 503 in {took:?}");
    for w in waiting {
        let st = w.await.unwrap();
        assert!(st == StatusCode::SERVICE_UNAVAILABLE || st == StatusCode::CREATED, "{st}");
    }
    locker.kill().unwrap();
    locker.wait().unwrap();
}

#[tokio::test]
async fn a_platform_id_alone_does_not_make_anyone_its_participant() {
    let (app, _dir) = app_with_study(on_prolific).await;
    let victim_pid = "5f1a2b3c4d5e6f7a8b9c0d1e";
    let victim_enrolment = api::Enrolment { study_id: Some("STUDY1".into()), session_id: Some("SESSIONV".into()), ..consenting_as(victim_pid) };
    let (st, v) = app.client(None).call(Call::Enrol(&victim_enrolment)).await;
    assert_eq!(st, StatusCode::CREATED, "{v}");
    let victim = app.client(v["token"].as_str());
    finish_practice(&victim, &app.study).await;
    let before = snapshot(&app).await;
    // The attack through the API: the id alone, with other study or session ids, in another case.
    let attacker = app.client(None);
    for e in [
        consenting_as(victim_pid),
        api::Enrolment { study_id: Some("STUDY1".into()), session_id: Some("GUESS".into()), ..consenting_as(victim_pid) },
        api::Enrolment { study_id: Some("OTHER".into()), session_id: Some("OTHER".into()), ..consenting_as(victim_pid) },
        api::Enrolment { session_id: Some("sessionv".into()), ..consenting_as(&victim_pid.to_uppercase()) },
    ] {
        refused(attacker.call(Call::Enrol(&e)).await, StatusCode::CONFLICT, "already_taken_part");
    }
    assert_eq!(snapshot(&app).await, before, "nothing of the victim changed: no session, no move");
    // Another participant's token is no proof either.
    let (st, o) = app.client(None).call(Call::Enrol(&consenting_as("0123456789abcdef01234567"))).await;
    assert_eq!(st, StatusCode::CREATED, "{o}");
    let other = app.client(o["token"].as_str());
    refused(other.call(Call::Enrol(&consenting_as(victim_pid))).await, StatusCode::CONFLICT, "already_taken_part");
    let before_other = snapshot(&app).await;
    // Through the pages: the entry link and the resume form in a fresh browser.
    let http = reqwest::Client::builder().redirect(reqwest::redirect::Policy::none()).build().unwrap();
    for link in [format!("/?PROLIFIC_PID={victim_pid}"), format!("/?PROLIFIC_PID={victim_pid}&STUDY_ID=STUDY1&SESSION_ID=GUESS")] {
        let r = http.get(format!("{}{link}", app.base)).send().await.unwrap();
        assert_eq!(r.status(), StatusCode::CONFLICT, "{link}");
        let body = r.text().await.unwrap();
        assert!(body.contains("already taken part") && !body.contains("resuming at") && !body.contains("name=\"agree\""), "{link}: {body}");
    }
    let r = http
        .post(format!("{}/resume", app.base))
        .header("origin", &app.base)
        .header("content-type", "application/x-www-form-urlencoded")
        .body(format!("prolific_pid={victim_pid}&session_id=GUESS"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::CONFLICT);
    assert!(r.headers().get("set-cookie").is_none());
    assert_eq!(snapshot(&app).await, before_other, "nothing of the victim changed through the pages either");
    // The victim goes on: with their platform session in a fresh browser, or their own token.
    let (st, back) = app.client(None).call(Call::Enrol(&victim_enrolment)).await;
    assert_eq!((st, &back["participant_id"]), (StatusCode::OK, &v["participant_id"]), "{back}");
    let (st, back) = victim.call(Call::Enrol(&consenting_as(victim_pid))).await;
    assert_eq!((st, &back["participant_id"]), (StatusCode::OK, &v["participant_id"]), "{back}");
    let r = http.get(format!("{}/?PROLIFIC_PID={victim_pid}&STUDY_ID=STUDY1&SESSION_ID=SESSIONV", app.base)).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    assert!(r.text().await.unwrap().contains("you are resuming at"));
}

#[tokio::test]
async fn the_live_phase_admits_only_valid_platform_ids_when_the_study_requires_them() {
    let (app, _dir) = app_with_study(on_prolific).await;
    assert!(app.study.require_platform_id);
    let anon = app.client(None);
    let before = snapshot(&app).await;
    refused(anon.call(Call::Enrol(&consenting())).await, StatusCode::UNPROCESSABLE_ENTITY, "platform_id_required");
    refused(anon.call(Call::Enrol(&api::Enrolment { simulated: false, ..consenting_as("   ") })).await, StatusCode::UNPROCESSABLE_ENTITY, "platform_id_required");
    for not_prolific in ["tester", "5f1a2b3c4d5e6f7a8b9c0d1e_x", "5f1a2b3c4d5e6f7a8b9c0d1"] {
        refused(anon.call(Call::Enrol(&consenting_as(not_prolific))).await, StatusCode::UNPROCESSABLE_ENTITY, "invalid_platform_id");
    }
    assert_eq!(snapshot(&app).await, before, "nobody enrolled");
    // The consent page explains, instead of the form.
    let http = reqwest::Client::new();
    for link in ["/", "/?PROLIFIC_PID=5f1a2b3c4d5e6f7a8b9c0d1e_x"] {
        let r = http.get(format!("{}{link}", app.base)).send().await.unwrap();
        assert_eq!(r.status(), StatusCode::FORBIDDEN, "{link}");
        let body = r.text().await.unwrap();
        assert!(body.contains("Prolific") && !body.contains("name=\"agree\""), "{link}: {body}");
    }
    let body = http.get(format!("{}/", app.base)).send().await.unwrap().text().await.unwrap();
    assert!(body.contains("must be entered from its page on Prolific"), "{body}");
    let r = http.get(format!("{}/?PROLIFIC_PID=5f1a2b3c4d5e6f7a8b9c0d1e&STUDY_ID=S&SESSION_ID=X", app.base)).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    assert!(r.text().await.unwrap().contains("name=\"agree\""));
    // A valid id, in any case, is one participant.
    let enrolment = api::Enrolment { session_id: Some("X".into()), ..consenting_as("5F1A2B3C4D5E6F7A8B9C0D1E") };
    let (st, first) = anon.call(Call::Enrol(&enrolment)).await;
    assert_eq!(st, StatusCode::CREATED, "{first}");
    let (st, again) = anon.call(Call::Enrol(&api::Enrolment { session_id: Some("X".into()), ..consenting_as(" 5f1a2b3c4d5e6f7a8b9c0d1e ") })).await;
    assert_eq!((st, &again["participant_id"]), (StatusCode::OK, &first["participant_id"]));
    let db = app.db().await;
    let ids: Vec<String> = sqlx::query_scalar("SELECT prolific_pid FROM platform_ids").fetch_all(&db).await.unwrap();
    assert_eq!(ids, ["5f1a2b3c4d5e6f7a8b9c0d1e"]);
    // Bots are not people: they enter without one.
    let (st, _) = anon.call(Call::Enrol(&api::Enrolment { simulated: true, ..consenting() })).await;
    assert_eq!(st, StatusCode::CREATED);
    // A pilot enters as it is.
    let r = reqwest::Client::builder()
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .unwrap()
        .post(format!("{}/admin/phase", app.base))
        .bearer_auth(ADMIN_TOKEN)
        .header("origin", &app.base)
        .header("content-type", "application/x-www-form-urlencoded")
        .body("phase=pilot")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    let (st, v) = anon.call(Call::Enrol(&consenting())).await;
    assert_eq!(st, StatusCode::CREATED, "{v}");
    // And the lab's file chooses anonymous entry in the live phase too.
    let (lab, _dir) = app_with_study(|s| on_prolific(s).replacen("lab_mode = false", "lab_mode = false\nrequire_platform_id = false", 1)).await;
    let (st, v) = lab.client(None).call(Call::Enrol(&consenting())).await;
    assert_eq!(st, StatusCode::CREATED, "{v}");
}

/// Reads one answer of a kept-alive connection (head, then `Content-Length` bytes); its
/// status, or `None` when the connection closed.
async fn read_answer(s: &mut tokio::net::TcpStream, buf: &mut Vec<u8>) -> Option<u16> {
    let mut chunk = [0u8; 4096];
    loop {
        if let Some(end) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            let head = String::from_utf8_lossy(&buf[..end]).to_string();
            let length: usize = head.lines().find_map(|l| l.to_ascii_lowercase().strip_prefix("content-length:").map(|v| v.trim().parse().unwrap_or(0))).unwrap_or(0);
            if buf.len() >= end + 4 + length {
                buf.drain(..end + 4 + length);
                return head.split_whitespace().nth(1).and_then(|s| s.parse().ok());
            }
        }
        match s.read(&mut chunk).await {
            Ok(0) | Err(_) => return None,
            Ok(n) => buf.extend_from_slice(&chunk[..n]),
        }
    }
}

#[tokio::test]
async fn at_the_connection_cap_a_fresh_visitor_gets_in_within_a_second() {
    let dir = tempfile::tempdir().unwrap();
    // 1,024 open files: 896 connections.
    let mut server = start_limited(dir.path());
    let addr: std::net::SocketAddr = server.base.trim_start_matches("http://").parse().unwrap();
    let until = Instant::now() + Duration::from_secs(16);
    // 950 attackers, each on a kept-alive connection sending GET /healthz every 8 s, and
    // connecting again (after 50 ms) when the server closes it.
    let opened = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let attackers: Vec<_> = (0..950)
        .map(|i| {
            let opened = opened.clone();
            tokio::spawn(async move {
                // Spread over the first second, as 950 clients starting would be.
                tokio::time::sleep(Duration::from_millis(i as u64)).await;
                while Instant::now() < until {
                    let Ok(mut s) = tokio::net::TcpStream::connect(addr).await else {
                        tokio::time::sleep(Duration::from_millis(50)).await;
                        continue;
                    };
                    opened.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let mut buf = Vec::new();
                    while Instant::now() < until {
                        if s.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n").await.is_err() || read_answer(&mut s, &mut buf).await.is_none() {
                            break;
                        }
                        // Closed meanwhile: connect again at once.
                        let mut probe = [0u8; 1];
                        match tokio::time::timeout(Duration::from_secs(8), s.peek(&mut probe)).await {
                            Ok(_) => break,
                            Err(_) => continue,
                        }
                    }
                    tokio::time::sleep(Duration::from_millis(50)).await;
                }
            })
        })
        .collect();
    tokio::time::sleep(Duration::from_secs(3)).await;
    // 15 fresh visitors, each on a new connection.
    let mut visits = Vec::new();
    for _ in 0..15 {
        let t = Instant::now();
        let r = reqwest::Client::new().get(format!("{}/healthz", server.base)).timeout(Duration::from_secs(12)).send().await;
        visits.push((r.map(|r| r.status().as_u16()).unwrap_or(0), t.elapsed().as_secs_f64() * 1000.0));
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
    for a in attackers {
        a.await.unwrap();
    }
    let opened = opened.load(std::sync::atomic::Ordering::Relaxed);
    let slowest = visits.iter().map(|(_, ms)| *ms).fold(0.0, f64::max);
    eprintln!(
        "950 kept-alive connections against a cap of 896: {} of {} fresh visitors answered 200, slowest {slowest:.0} ms; {opened} attacking connections opened",
        visits.iter().filter(|(s, _)| *s == 200).count(),
        visits.len()
    );
    assert!(visits.iter().all(|(s, ms)| *s == 200 && *ms < 1000.0), "{visits:?}");
    assert!(opened > 950, "connections that had sent requests were closed for room ({opened} opened)");
    server.child.kill().unwrap();
    server.child.wait().unwrap();
}

#[tokio::test]
async fn under_a_file_size_limit_writes_get_503_and_the_server_lives() {
    let dir = tempfile::tempdir().unwrap();
    // 1 MiB a file: room for the migrated database, not for the write-ahead log of many turns.
    let mut server = start_server_with(dir.path(), &["prlimit", "--fsize=1048576", "--"], &[("COTEACH_CREATE_PER_MINUTE", "100000")]);
    let anon = Client::new(server.base.clone(), None, reqwest::Client::new());
    let mut refusal = None;
    let mut acknowledged = 0;
    'players: for _ in 0..2000 {
        let (st, v) = anon.call(Call::Enrol(&consenting())).await;
        if st != StatusCode::CREATED {
            refusal = Some((st, v));
            break;
        }
        let c = anon.with_token(v["token"].as_str().map(str::to_string));
        let (st, v) = c.call(Call::StartGame(Game::Practice)).await;
        if st != StatusCode::OK {
            refusal = Some((st, v));
            break;
        }
        for turn in 0..3 {
            let (st, v) = c.call(Call::Turn(Game::Practice, &a_turn(turn, "none"))).await;
            if st != StatusCode::OK {
                refusal = Some((st, v));
                break 'players;
            }
            acknowledged += 1;
        }
    }
    let (st, e) = refusal.expect("the file-size limit was reached");
    eprintln!("file-size limit 1 MiB: {acknowledged} turns acknowledged, then {st} {e}");
    refused((st, e), StatusCode::SERVICE_UNAVAILABLE, "unavailable");
    // Alive: no SIGXFSZ. Reads still answer; health's small write probe may fit again (a
    // checkpoint can start the write-ahead log from its beginning), and health says which.
    std::thread::sleep(Duration::from_millis(300));
    assert!(server.child.try_wait().unwrap().is_none(), "the server died under the file-size limit");
    let (st, h) = anon.call(Call::Health).await;
    assert_eq!(h["reads"], "ok", "{h}");
    assert_eq!(st == StatusCode::OK, h["writes"] == "ok", "{st} {h}");
    // More writes past the limit: each refused or stored, and the server lives on.
    for _ in 0..20 {
        let (st, v) = anon.call(Call::Enrol(&consenting())).await;
        assert!(st == StatusCode::CREATED || st == StatusCode::SERVICE_UNAVAILABLE, "{st} {v}");
    }
    assert!(server.child.try_wait().unwrap().is_none(), "the server died under the file-size limit");
    server.child.kill().unwrap();
    server.child.wait().unwrap();
}

async fn login_from(http: &reqwest::Client, app: &TestApp, forwarded_for: &str, token: &str) -> StatusCode {
    http.post(format!("{}/admin/login", app.base)).header("origin", &app.base).header("x-forwarded-for", forwarded_for).form(&[("token", token)]).send().await.unwrap().status()
}

#[tokio::test]
async fn forwarded_headers_count_only_from_the_trusted_proxy() {
    let app = spawn_app_with(|c| c.trust_proxy = "127.0.0.1".parse().unwrap()).await;
    let proxy = no_redirects_from("127.0.0.1");
    let direct = no_redirects_from("127.0.0.2");
    // Straight to the port, rotating X-Forwarded-For: still one address, limited after 10.
    for i in 0..10 {
        assert_eq!(login_from(&direct, &app, &format!("198.51.100.{i}"), "guess").await, StatusCode::UNAUTHORIZED);
    }
    assert_eq!(login_from(&direct, &app, "198.51.100.77", ADMIN_TOKEN).await, StatusCode::TOO_MANY_REQUESTS);
    // Nor can it lock out an address of its choosing: the experimenter behind the proxy gets in.
    for _ in 0..10 {
        assert_eq!(login_from(&direct, &app, "203.0.113.9", "guess").await, StatusCode::TOO_MANY_REQUESTS);
    }
    assert_eq!(login_from(&proxy, &app, "203.0.113.9", ADMIN_TOKEN).await, StatusCode::SEE_OTHER);
    // The enrolment limit likewise: the 61st from the direct address is refused whatever it forwards.
    let mut statuses = Vec::new();
    for i in 0..61 {
        let r = direct.post(format!("{}/api/v1/participants", app.base)).header("x-forwarded-for", format!("192.0.2.{i}")).json(&consenting()).send().await.unwrap();
        statuses.push(r.status());
    }
    assert!(statuses[..60].iter().all(|s| *s == StatusCode::CREATED), "{statuses:?}");
    assert_eq!(statuses[60], StatusCode::TOO_MANY_REQUESTS);
    // Through the proxy each forwarded address has its own minute.
    let r = proxy.post(format!("{}/api/v1/participants", app.base)).header("x-forwarded-for", "192.0.2.200").json(&consenting()).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::CREATED);
}

#[tokio::test]
async fn behind_https_cookies_are_secure_and_hsts_is_sent() {
    let app = spawn_app_with(|c| c.trust_proxy = "127.0.0.1".parse().unwrap()).await;
    let enrol = |http: reqwest::Client, proto: Option<&'static str>| {
        let base = app.base.clone();
        async move {
            let mut rb = http.post(format!("{base}/api/v1/participants")).json(&consenting());
            if let Some(p) = proto {
                rb = rb.header("x-forwarded-proto", p);
            }
            let r = rb.send().await.unwrap();
            assert_eq!(r.status(), StatusCode::CREATED);
            let cookie = r.headers()["set-cookie"].to_str().unwrap().to_string();
            (cookie.contains("; Secure"), r.headers().get("strict-transport-security").map(|v| v.to_str().unwrap().to_string()))
        }
    };
    assert_eq!(enrol(no_redirects_from("127.0.0.1"), Some("https")).await, (true, Some(coteach::web::envelope::HSTS.to_string())), "HTTPS at the trusted proxy");
    assert_eq!(enrol(no_redirects_from("127.0.0.1"), Some("http")).await, (false, None), "plain HTTP at the proxy");
    assert_eq!(enrol(no_redirects_from("127.0.0.1"), None).await, (false, None));
    assert_eq!(enrol(no_redirects_from("127.0.0.2"), Some("https")).await, (false, None), "not from the proxy: the header is ignored");
    // The admin cookie too, and on pages: every Set-Cookie of an HTTPS answer.
    let r = no_redirects_from("127.0.0.1")
        .post(format!("{}/admin/login", app.base))
        .header("origin", &app.base)
        .header("x-forwarded-proto", "https")
        .form(&[("token", ADMIN_TOKEN)])
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::SEE_OTHER);
    assert!(r.headers()["set-cookie"].to_str().unwrap().ends_with("; Secure"), "{:?}", r.headers()["set-cookie"]);
    assert!(r.headers().contains_key("strict-transport-security"));
    // COTEACH_SECURE_COOKIES takes every request as HTTPS.
    let secure = spawn_app_with(|c| c.secure_cookies = true).await;
    let r = secure.http.get(format!("{}/healthz", secure.base)).send().await.unwrap();
    assert_eq!(r.headers()["strict-transport-security"], coteach::web::envelope::HSTS);
}
