//! Hostile and broken input: every request here is refused with a 4xx JSON error and leaves
//! every row as it was. Plus the headers, cookies, limits and logs that protect participants.

use crate::common::*;
use proptest::prelude::*;
use reqwest::StatusCode;
use serde_json::{Value, json};

/// Sends `body` raw with a content type and checks the refusal and the untouched database.
async fn refused_raw(app: &TestApp, c: &Client, path: &str, ct: &str, body: Vec<u8>, status: StatusCode) {
    let before = snapshot(app).await;
    let (st, v) = c.post_raw(path, ct, body).await;
    assert_eq!(st, status, "{path}: {v}");
    assert!(v["error"]["code"].is_string(), "{path}: JSON error body expected, got {v}");
    assert_eq!(snapshot(app).await, before, "{path} changed a row");
}

async fn refused_json(app: &TestApp, c: &Client, path: &str, body: Value, status: StatusCode) {
    refused_raw(app, c, path, "application/json", serde_json::to_vec(&body).unwrap(), status).await
}

#[tokio::test]
async fn malformed_and_hostile_bodies_change_nothing() {
    let app = spawn_app().await;
    let (c, _) = app.enrol().await;
    c.call(Call::StartGame(Game::Practice)).await;
    let invalid = StatusCode::UNPROCESSABLE_ENTITY;
    let turns = "/api/v1/practice/game/turns";
    for body in ["", "{", "[]", "null", "\"turn\"", "{\"turn\":0,\"action\":\"duck\"", "{\"turn\":0,,}", "\u{feff}{\"turn\":0}"] {
        refused_raw(&app, &c, turns, "application/json", body.as_bytes().to_vec(), invalid).await;
        refused_raw(&app, &c, "/api/v1/participants", "application/json", body.as_bytes().to_vec(), invalid).await;
    }
    for ct in ["text/plain", "application/x-www-form-urlencoded", "multipart/form-data", "application/jsonx", ""] {
        refused_raw(&app, &c, turns, ct, br#"{"turn":0,"action":"duck"}"#.to_vec(), StatusCode::UNSUPPORTED_MEDIA_TYPE).await;
    }
    // Oversized: well past the 64 KiB limit.
    let big = format!("{{\"turn\":0,\"action\":\"duck\",\"pad\":\"{}\"}}", "x".repeat(200_000));
    refused_raw(&app, &c, turns, "application/json", big.into_bytes(), StatusCode::PAYLOAD_TOO_LARGE).await;
    let big = format!("{{\"consent\":true,\"prolific_pid\":\"{}\"}}", "a".repeat(100_000));
    refused_raw(&app, &c, "/api/v1/participants", "application/json", big.into_bytes(), StatusCode::PAYLOAD_TOO_LARGE).await;
    // Unknown fields, wrong types, out-of-range numbers.
    for body in [
        json!({"turn": 0, "action": "duck", "robot": "none"}),
        json!({"turn": 0.5, "action": "duck"}),
        json!({"turn": 1e20, "action": "duck"}),
        json!({"turn": 4294967296u64, "action": "duck"}),
        json!({"turn": 0, "action": ["duck"]}),
        json!({"turn": 0, "action": null}),
        json!({"turn": 0, "action": "duck", "decision_ms": 1e308}),
        json!({"turn": 0, "action": "duck", "decision_ms": "fast"}),
        json!({"turn": 0, "action": "duck", "decision_ms": 3600001}),
    ] {
        refused_json(&app, &c, turns, body, invalid).await;
    }
    // Unicode edge cases and SQL-like strings in the action word.
    for action in ["dück", "duck\u{0}", "ｄｕｃｋ", "duck\u{202e}", "DUCK", " duck", "duck'; DROP TABLE turns; --", "' OR '1'='1", "../none", "\u{1F986}"] {
        refused_json(&app, &c, turns, json!({"turn": 0, "action": action}), invalid).await;
    }
    for pid in ["\u{1F600}", "x' OR 1=1 --", "a b", "../../etc/passwd", "\u{202e}abc", "<script>"] {
        refused_json(&app, &app.client(None), "/api/v1/participants", json!({"consent": true, "prolific_pid": pid}), invalid).await;
    }
    refused_json(&app, &app.client(None), "/api/v1/participants", json!({"consent": true, "demographics": {"gender": "'; DROP TABLE participants; --"}}), invalid).await;
    refused_json(&app, &app.client(None), "/api/v1/participants", json!({"consent": true, "demographics": {"age": -1}}), invalid).await;
    refused_json(&app, &app.client(None), "/api/v1/participants", json!({"consent": true, "demographics": {"shoe_size": 42}}), invalid).await;
    // Nothing of it reached the tables.
    let db = app.db().await;
    let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM turns").fetch_one(&db).await.unwrap();
    assert_eq!(n, 0);
    let tables: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM sqlite_master WHERE type = 'table' AND name IN ('turns', 'participants')").fetch_one(&db).await.unwrap();
    assert_eq!(tables, 2);
}

/// A body sent in chunks declares no length: it is cut off where it passes the limit.
#[tokio::test]
async fn a_chunked_body_past_the_limit_is_refused_with_the_json_error() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let app = spawn_app().await;
    let (c, _) = app.enrol().await;
    c.call(Call::StartGame(Game::Practice)).await;
    let before = snapshot(&app).await;
    let addr = app.base.trim_start_matches("http://");
    let mut s = tokio::net::TcpStream::connect(addr).await.unwrap();
    let head = format!(
        "POST /api/v1/practice/game/turns HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {}\r\nContent-Type: application/json\r\nTransfer-Encoding: chunked\r\nConnection: close\r\n\r\n",
        c.token.as_deref().unwrap()
    );
    s.write_all(head.as_bytes()).await.unwrap();
    let chunk = format!("{:x}\r\n{}\r\n", 8192, "x".repeat(8192));
    // The server may answer and close before the last chunk: a failed write is no failure.
    for _ in 0..(coteach::web::BODY_LIMIT / 8192 + 4) {
        if s.write_all(chunk.as_bytes()).await.is_err() {
            break;
        }
    }
    let _ = s.write_all(b"0\r\n\r\n").await;
    let mut answer = Vec::new();
    let _ = s.read_to_end(&mut answer).await;
    let answer = String::from_utf8_lossy(&answer);
    assert!(answer.starts_with("HTTP/1.1 413"), "{answer}");
    assert!(answer.contains("\"payload_too_large\""), "{answer}");
    assert_eq!(snapshot(&app).await, before);
}

#[tokio::test]
async fn tokens_missing_forged_or_someone_elses() {
    let app = spawn_app().await;
    let (a, va) = app.enrol().await;
    let (b, _) = app.enrol().await;
    a.call(Call::StartGame(Game::Practice)).await;
    let before = snapshot(&app).await;
    for token in [None, Some(""), Some("x"), Some("Bearer"), Some(&"A".repeat(500)[..]), Some("' OR 1=1 --")] {
        let c = app.client(token);
        for (path, body) in [("/api/v1/practice/game/turns", Some(json!({"turn": 0, "action": "duck"}))), ("/api/v1/me", None), ("/api/v1/complete", Some(json!({})))] {
            let (st, v) = match &body {
                Some(b) => c.post(path, b.clone()).await,
                None => c.get(path).await,
            };
            assert_eq!(st, StatusCode::UNAUTHORIZED, "{path} {token:?}: {v}");
            assert_eq!(v["error"]["code"], "unauthorized");
        }
    }
    // B's token only ever reaches B: B has no practice game, A's is untouched.
    let (st, e) = b.call(Call::Turn(Game::Practice, &a_turn(0, "duck"))).await;
    assert_eq!((st, e["error"]["code"].as_str()), (StatusCode::CONFLICT, Some("wrong_stage")));
    assert_eq!(snapshot(&app).await, before);
    // A participant id is no credential.
    let c = app.client(va["participant_id"].as_str());
    let (st, _) = c.call(Call::Me).await;
    assert_eq!(st, StatusCode::UNAUTHORIZED);
    let _ = a;
}

#[tokio::test]
async fn path_traversal_on_static_files_finds_nothing() {
    let app = spawn_app().await;
    let http = reqwest::Client::new();
    for path in [
        "/static/../Cargo.toml",
        "/static/%2e%2e/Cargo.toml",
        "/static/..%2fCargo.toml",
        "/static/css/../../Cargo.toml",
        "/static/%2e%2e%2f%2e%2e%2fetc%2fpasswd",
        "/static/..\\Cargo.toml",
        "/static//etc/passwd",
        "/static/%00",
    ] {
        let r = http.get(format!("{}{path}", app.base)).send().await.unwrap();
        let st = r.status();
        let text = r.text().await.unwrap();
        assert!(st.is_client_error(), "{path}: {st}");
        assert!(!text.contains("[package]") && !text.contains("root:"), "{path} leaked a file");
    }
    let r = http.get(format!("{}/static/css/site.css", app.base)).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK, "real static files are served");
    let r = http.get(format!("{}/api/v1/nothing-here", app.base)).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::NOT_FOUND);
    let v: Value = r.json().await.unwrap();
    assert_eq!(v["error"]["code"], "not_found");
    let r = http.delete(format!("{}/api/v1/me", app.base)).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::METHOD_NOT_ALLOWED);
    let v: Value = r.json().await.unwrap();
    assert_eq!(v["error"]["code"], "method_not_allowed");
}

#[tokio::test]
async fn answers_carry_security_headers_and_safe_cookies() {
    let app = spawn_app().await;
    let http = reqwest::Client::new();
    for path in ["/", "/api/v1/me", "/healthz", "/static/css/site.css", "/admin/login"] {
        let r = http.get(format!("{}{path}", app.base)).send().await.unwrap();
        let h = r.headers();
        let csp = h["content-security-policy"].to_str().unwrap();
        assert!(csp.contains("script-src 'self'") && !csp.contains("unsafe-inline") && csp.contains("frame-ancestors 'none'"), "{path}: {csp}");
        assert_eq!(h["x-content-type-options"], "nosniff", "{path}");
        assert_eq!(h["referrer-policy"], "no-referrer", "{path}");
    }
    // No inline scripts in any page: the CSP would block them anyway.
    let html = http.get(format!("{}/", app.base)).send().await.unwrap().text().await.unwrap();
    for chunk in html.split("<script").skip(1) {
        let tag = chunk.split('>').next().unwrap();
        assert!(tag.contains("src=") || tag.contains("application/json"), "inline script: <script{tag}>");
    }
    assert!(!html.contains(" style=\"") && !html.contains(" onclick="));
    let r = app.client(None).api.request(Call::Enrol(&consenting())).send().await.unwrap();
    let cookie = r.headers()["set-cookie"].to_str().unwrap().to_string();
    assert!(cookie.contains("HttpOnly") && cookie.contains("SameSite=Lax") && !cookie.contains("Secure"), "{cookie}");
    // Behind HTTPS the cookies are Secure.
    let secure = spawn_app_with(|a| a.secure_cookies = true).await;
    let r = secure.client(None).api.request(Call::Enrol(&consenting())).send().await.unwrap();
    assert!(r.headers()["set-cookie"].to_str().unwrap().contains("; Secure"));
}

#[tokio::test]
async fn admin_login_is_rate_limited() {
    let app = spawn_app().await;
    let http = reqwest::Client::builder().redirect(reqwest::redirect::Policy::none()).build().unwrap();
    let mut statuses = Vec::new();
    for _ in 0..12 {
        let r = http.post(format!("{}/admin/login", app.base)).header("origin", &app.base).form(&[("token", "guess")]).send().await.unwrap();
        statuses.push(r.status().as_u16());
        if r.status() == StatusCode::TOO_MANY_REQUESTS {
            // The refusal says when the window ends.
            let wait: u32 = r.headers()["retry-after"].to_str().unwrap().parse().unwrap();
            assert!((1..=60).contains(&wait), "Retry-After {wait}");
        }
    }
    assert_eq!(&statuses[..10], &[401; 10]);
    assert_eq!(&statuses[10..], &[429, 429], "{statuses:?}");
    // Even the right token waits out the window.
    let r = http.post(format!("{}/admin/login", app.base)).header("origin", &app.base).form(&[("token", ADMIN_TOKEN)]).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::TOO_MANY_REQUESTS);
}

#[test]
fn logs_hold_no_tokens_or_platform_ids() {
    use std::io::{BufRead, BufReader, Read};
    let dir = tempfile::tempdir().unwrap();
    let mut child =
        crate::restart::serve_command(dir.path(), &[]).env("COTEACH_LOG", "debug").stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::piped()).spawn().unwrap();
    // Drain the log from the start: a full pipe would stall the server.
    let mut stderr = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut err = String::new();
        stderr.read_to_string(&mut err).unwrap();
        err
    });
    let mut line = String::new();
    BufReader::new(child.stdout.as_mut().unwrap()).read_line(&mut line).unwrap();
    let base = line.trim().strip_prefix("listening on ").unwrap().to_string();
    let rt = tokio::runtime::Runtime::new().unwrap();
    let token = rt.block_on(async {
        let http = reqwest::Client::new();
        http.get(format!("{base}/?PROLIFIC_PID=pidsecret42&STUDY_ID=s1&SESSION_ID=x1")).send().await.unwrap();
        let participant = api::client::Client::new(http.clone(), &base);
        let t = participant.enrol(&consenting_as("pidsecret42")).await.unwrap().token;
        participant.with_token(&t).send(Call::Me).await.unwrap();
        http.get(format!("{base}/api/v1/admin/summary")).bearer_auth(ADMIN_TOKEN).send().await.unwrap();
        t
    });
    child.kill().unwrap();
    child.wait().unwrap();
    let err = reader.join().unwrap();
    assert!(err.contains("participant enrolled"), "debug logs were written: {err}");
    for secret in ["pidsecret42", token.as_str(), ADMIN_TOKEN] {
        assert!(!err.contains(secret), "the log holds {secret}");
    }
}

/// A tiny study-file mutation: replace a slice with some text.
fn mutate(text: &str, at: usize, len: usize, with: &str) -> String {
    let mut cut = at.min(text.len());
    while !text.is_char_boundary(cut) {
        cut -= 1;
    }
    let mut end = (cut + len).min(text.len());
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}{}{}", &text[..cut], with, &text[end..])
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    /// Whatever the file says, loading it never panics, and a refusal names a field.
    #[test]
    fn study_loader_never_panics(at in 0usize..6000, len in 0usize..40, with in "[ -~\n]{0,30}|\\PC{0,8}") {
        let text = std::fs::read_to_string(repo_file("study.toml")).unwrap();
        match coteach::study::Study::parse(&mutate(&text, at, len, &with)) {
            Ok(s) => prop_assert!(!s.configurations.is_empty()),
            Err(e) => {
                prop_assert!(!e.field.is_empty());
                prop_assert!(!e.message.is_empty());
            }
        }
    }
}

fn json_value() -> impl Strategy<Value = Value> {
    let leaf = prop_oneof![
        Just(Value::Null),
        any::<bool>().prop_map(Value::from),
        any::<i64>().prop_map(Value::from),
        (-1e12f64..1e12).prop_map(Value::from),
        prop_oneof![Just("duck".to_string()), Just("lego".to_string()), Just("none".to_string()), "\\PC{0,6}"].prop_map(Value::from),
    ];
    leaf.prop_recursive(2, 8, 3, |inner| {
        prop_oneof![
            proptest::collection::vec(inner.clone(), 0..3).prop_map(Value::from),
            proptest::collection::btree_map("[a-z_]{1,8}", inner, 0..3).prop_map(|m| Value::Object(m.into_iter().collect()))
        ]
    })
}

fn turn_body() -> impl Strategy<Value = Value> {
    (
        proptest::option::of(prop_oneof![(0u64..4).prop_map(Value::from), json_value()]),
        proptest::option::of(prop_oneof![Just(Value::from("duck")), Just(Value::from("lego")), Just(Value::from("none")), json_value()]),
        proptest::option::of(prop_oneof![(0u64..10_000).prop_map(Value::from), json_value()]),
        proptest::option::of(json_value()),
    )
        .prop_map(|(turn, action, ms, extra)| {
            let mut m = serde_json::Map::new();
            if let Some(t) = turn {
                m.insert("turn".into(), t);
            }
            if let Some(a) = action {
                m.insert("action".into(), a);
            }
            if let Some(d) = ms {
                m.insert("decision_ms".into(), d);
            }
            if let Some(e) = extra {
                m.insert("extra".into(), e);
            }
            Value::Object(m)
        })
}

/// Random turn requests over HTTP: never a 5xx; a refusal changes nothing; an
/// accepted turn is the next turn and is stored once.
#[test]
fn random_turn_requests_never_fail_and_refusals_change_nothing() {
    let rt = tokio::runtime::Runtime::new().unwrap();
    let app = rt.block_on(spawn_app());
    let (c, _) = rt.block_on(app.enrol());
    rt.block_on(c.call(Call::StartGame(Game::Practice)));
    let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig { cases: 120, ..ProptestConfig::default() });
    runner
        .run(&turn_body(), |body| {
            rt.block_on(async {
                let before = snapshot(&app).await;
                let (_, g) = c.call(Call::Game(Game::Practice)).await;
                let (st, v) = c.post("/api/v1/practice/game/turns", body.clone()).await;
                assert!(!st.is_server_error(), "{body} -> {st} {v}");
                let after = snapshot(&app).await;
                match st {
                    StatusCode::OK => {
                        let (_, g2) = c.call(Call::Game(Game::Practice)).await;
                        let fresh = v["turn"] == g["turn"];
                        if fresh {
                            assert_eq!(g2["turn"].as_u64(), g["turn"].as_u64().map(|t| t + 1), "{body}");
                        } else {
                            assert_eq!(before, after, "a replayed turn stores nothing: {body}");
                        }
                    }
                    StatusCode::CONFLICT | StatusCode::UNPROCESSABLE_ENTITY => assert_eq!(before, after, "{body} -> {st} {v} changed rows"),
                    other => panic!("{body} -> unexpected {other} {v}"),
                }
                // Once the practice game is over, every further turn is a refusal, and the arms
                // above check that refusals change nothing.
            });
            Ok(())
        })
        .unwrap();
}

#[tokio::test]
async fn simultaneous_completions_issue_one_code() {
    let app = spawn_app().await;
    let (c, _) = app.enrol().await;
    run_to_completion_step(&c, &app.study, Play::Optimal).await;
    let tasks: Vec<_> = (0..8)
        .map(|_| {
            let c = c.clone();
            tokio::spawn(async move { c.call(Call::Complete).await })
        })
        .collect();
    let mut codes = Vec::new();
    let mut refused = 0;
    for t in tasks {
        let (st, v) = t.await.unwrap();
        match st {
            StatusCode::OK => codes.push(v["completion_code"].as_str().unwrap().to_string()),
            StatusCode::CONFLICT => refused += 1,
            other => panic!("{other} {v}"),
        }
    }
    assert_eq!((codes.len(), refused), (1, 7));
    let (_, me) = c.call(Call::Me).await;
    assert_eq!(me["completion_code"].as_str(), Some(codes[0].as_str()));
}
