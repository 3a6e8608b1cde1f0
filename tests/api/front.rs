//! What each participant sees and does is what the data says (issue 11): watching takes
//! time, the completion code is the platform's, one browser never merges two people, every
//! stage and the questionnaire's order are stored, assets are cached and compressed.

use crate::common::*;
use reqwest::StatusCode;
use reqwest::redirect::Policy;
use serde_json::{Value, json};

fn http() -> reqwest::Client {
    reqwest::Client::builder().redirect(Policy::none()).build().unwrap()
}

struct Page {
    status: StatusCode,
    location: Option<String>,
    cookie: Option<String>,
    body: String,
}

async fn read(r: reqwest::Response) -> Page {
    let h = |n: &str| r.headers().get(n).and_then(|v| v.to_str().ok()).map(str::to_string);
    let (status, location, cookie) = (r.status(), h("location"), h("set-cookie"));
    Page { status, location, cookie, body: r.text().await.unwrap() }
}

async fn get(app: &TestApp, token: Option<&str>, path: &str) -> Page {
    let mut rb = http().get(format!("{}{path}", app.base));
    if let Some(t) = token {
        rb = rb.header("cookie", format!("coteach_session={t}"));
    }
    read(rb.send().await.unwrap()).await
}

async fn post_form(app: &TestApp, token: Option<&str>, path: &str, fields: &[(&str, &str)]) -> Page {
    let body = fields.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join("&");
    let mut rb = http().post(format!("{}{path}", app.base)).header("content-type", "application/x-www-form-urlencoded").header("origin", app.base.clone()).body(body);
    if let Some(t) = token {
        rb = rb.header("cookie", format!("coteach_session={t}"));
    }
    read(rb.send().await.unwrap()).await
}

/// The session token a `Set-Cookie` carries.
fn token_of(p: &Page) -> String {
    let c = p.cookie.as_deref().unwrap_or_else(|| panic!("no cookie: {:?} {}", p.status, p.body));
    c.split(';').next().unwrap().strip_prefix("coteach_session=").unwrap().to_string()
}

/// Consents in a browser with a platform id (and the cookie it already holds, if any).
async fn consent(app: &TestApp, cookie: Option<&str>, pid: &str) -> String {
    let p = post_form(app, cookie, "/consent", &[("adult", "yes"), ("read", "yes"), ("agree", "yes"), ("prolific_pid", pid)]).await;
    assert_eq!((p.status, p.location.as_deref()), (StatusCode::SEE_OTHER, Some("/study")), "{}", p.body);
    token_of(&p)
}

/// Consents as `consent` does, with the platform session of the entry link too.
async fn consent_in_session(app: &TestApp, cookie: Option<&str>, pid: &str, session: &str) -> String {
    let p = post_form(app, cookie, "/consent", &[("adult", "yes"), ("read", "yes"), ("agree", "yes"), ("prolific_pid", pid), ("session_id", session)]).await;
    assert_eq!((p.status, p.location.as_deref()), (StatusCode::SEE_OTHER, Some("/study")), "{}", p.body);
    token_of(&p)
}

async fn code_of(app: &TestApp, token: &str) -> String {
    let (st, me) = app.client(Some(token)).call(Call::Me).await;
    assert_eq!(st, StatusCode::OK, "{me}");
    me["participant_id"].as_str().unwrap().to_string()
}

async fn count(app: &TestApp, sql: &'static str) -> i64 {
    let db = app.db().await;
    let n: i64 = sqlx::query_scalar(sql).fetch_one(&db).await.unwrap();
    db.close().await;
    n
}

#[tokio::test]
async fn a_demonstration_reported_watched_sooner_than_it_plays_is_refused_too_fast() {
    // The shipped study: min_step_ms = 500.
    let (app, _dir) = app_with_study(|t| t).await;
    assert_eq!(app.study.min_step_ms, 500);
    let (c, enrolled) = app.enrol().await;
    if enrolled["condition"] == "explicit" {
        // Enrol until a demonstration condition comes up (assignment balances: at most 4).
        for _ in 0..4 {
            let (c2, e2) = app.enrol().await;
            if e2["condition"] != "explicit" {
                return too_fast_case(&app, &c2).await;
            }
        }
        panic!("no demonstration condition");
    }
    too_fast_case(&app, &c).await;
}

async fn too_fast_case(app: &TestApp, c: &Client) {
    finish_practice(c, &app.study).await;
    let (st, t) = c.call(Call::Teaching(0)).await;
    assert_eq!(st, StatusCode::OK);
    let demos = t["demonstrations"].as_array().unwrap().clone();
    assert!(count(app, "SELECT COUNT(*) FROM demonstration_serves").await == demos.len() as i64);
    // A play starts; the report comes at once: refused, nothing stored as watched.
    let start = |demonstration, speed| api::PlayEvent { demonstration, event: api::PlayEventKind::Start, speed, watched_ms: None };
    let (st, v) = c.call(Call::Play(0, &start(0, Some(1.0)))).await;
    assert_eq!(st, StatusCode::NO_CONTENT, "{v}");
    refused(c.call(Call::Viewed(0, &api::Viewed { demonstration: 0, watched_ms: Some(10), speed: Some(1.0) })).await, StatusCode::CONFLICT, "too_fast");
    assert_eq!(count(app, "SELECT COUNT(*) FROM demonstration_views WHERE demonstration >= 0").await, 0);
    // Bad play events keep their JSON errors.
    refused(c.call(Call::Play(0, &start(99, None))).await, StatusCode::UNPROCESSABLE_ENTITY, "invalid_body");
    refused(c.post("/api/v1/rounds/0/teaching/plays", json!({"demonstration": 0, "event": "rewind"})).await, StatusCode::UNPROCESSABLE_ENTITY, "invalid_body");
    // After steps x min_step_ms it counts, and the play is closed with its time.
    let steps = demos[0]["steps"].as_array().unwrap().len() as u64;
    tokio::time::sleep(std::time::Duration::from_millis(steps * 500 + 100)).await;
    let (st, v) = c.call(Call::Viewed(0, &api::Viewed { demonstration: 0, watched_ms: Some((steps * 1950) as i64), speed: Some(1.0) })).await;
    assert_eq!(st, StatusCode::NO_CONTENT, "{v}");
    let db = app.db().await;
    let (ended, ms, complete): (Option<String>, Option<i64>, bool) =
        sqlx::query_as("SELECT ended_at, watched_ms, complete FROM demonstration_plays WHERE demonstration = 0").fetch_one(&db).await.unwrap();
    db.close().await;
    assert!(ended.is_some() && complete);
    assert_eq!(ms, Some((steps * 1950) as i64));
    // A simulated participant is exempt.
    let anon = app.client(None);
    let (_, e) = anon.call(Call::Enrol(&api::Enrolment { simulated: true, ..consenting() })).await;
    let bot = app.client(e["token"].as_str());
    finish_practice(&bot, &app.study).await;
    let t = watch_teaching(&bot, 0).await;
    assert!(t["kind"].is_string());
}

#[tokio::test]
async fn with_a_platform_code_in_the_completion_url_that_code_is_shown_and_answered() {
    let (app, _dir) = app_with_study(|t| {
        t.replace("completion_url = \"\"", "completion_url = \"https://app.prolific.example/submissions/complete?cc=C1ABCDEF\"").replace("min_step_ms = 500", "min_step_ms = 0")
    })
    .await;
    let (c, _) = app.enrol().await;
    let token = c.token.clone().unwrap();
    run_to_completion_step(&c, &app.study, Play::Greedy).await;
    let page = get(&app, Some(&token), "/study/complete").await;
    assert_eq!(page.status, StatusCode::OK);
    assert!(page.body.contains("<output class=\"code\" id=\"completion-code\">C1ABCDEF</output>"), "{}", page.body);
    // The debrief comes before any redirect: on the page, with the way back.
    assert!(page.body.contains("id=\"debrief\"") && page.body.contains("four ways of teaching"), "{}", page.body);
    let (_, me) = c.call(Call::Me).await;
    assert_eq!(me["completion_code"], "C1ABCDEF");
    let (st, again) = c.call(Call::Complete).await;
    assert!(st == StatusCode::CONFLICT || again["completion_code"] == "C1ABCDEF", "{again}");
    // Through the API too.
    let (c2, _) = app.enrol().await;
    run_to_completion_step(&c2, &app.study, Play::Greedy).await;
    let (st, done) = c2.call(Call::Complete).await;
    assert_eq!(st, StatusCode::OK, "{done}");
    assert_eq!(done["completion_code"], "C1ABCDEF");
    assert_eq!(done["redirect_url"], "https://app.prolific.example/submissions/complete?cc=C1ABCDEF");
}

#[tokio::test]
async fn an_entry_link_with_another_platform_id_never_continues_the_session() {
    let app = spawn_app().await;
    let a = consent_in_session(&app, None, "PIDAAAA", "SESSA").await;
    let code_a = code_of(&app, &a).await;
    // The same id (or none) continues the session.
    for path in ["/?PROLIFIC_PID=PIDAAAA", "/"] {
        let p = get(&app, Some(&a), path).await;
        assert_eq!(p.status, StatusCode::SEE_OTHER, "{path}");
    }
    // Another id: the consent page for that person, not A's step.
    let p = get(&app, Some(&a), "/?PROLIFIC_PID=PIDBBBB").await;
    assert_eq!(p.status, StatusCode::OK);
    assert!(p.body.contains("name=\"prolific_pid\" value=\"PIDBBBB\"") && p.body.contains("name=\"agree\""), "{}", p.body);
    let b = consent(&app, Some(&a), "PIDBBBB").await;
    let code_b = code_of(&app, &b).await;
    assert_ne!(code_a, code_b);
    assert_eq!(count(&app, "SELECT COUNT(*) FROM participants").await, 2);
    // A's id alone in B's browser is no proof of being A: refused, nothing of A shown.
    let p = get(&app, Some(&b), "/?PROLIFIC_PID=PIDAAAA").await;
    assert_eq!(p.status, StatusCode::CONFLICT);
    assert!(p.body.contains("already taken part") && !p.body.contains("resuming at"), "{}", p.body);
    let p = post_form(&app, Some(&b), "/resume", &[("prolific_pid", "PIDAAAA")]).await;
    assert_eq!(p.status, StatusCode::CONFLICT);
    assert!(p.cookie.is_none());
    // Back to A's link (with A's platform session) in B's browser: A is welcomed back, B's
    // session is not continued.
    let p = get(&app, Some(&b), "/?PROLIFIC_PID=PIDAAAA&SESSION_ID=SESSA").await;
    assert_eq!(p.status, StatusCode::OK);
    assert!(p.body.contains("you are resuming at"), "{}", p.body);
    let p = post_form(&app, Some(&b), "/resume", &[("prolific_pid", "PIDAAAA"), ("session_id", "SESSA")]).await;
    assert_eq!((p.status, p.location.as_deref()), (StatusCode::SEE_OTHER, Some("/study")));
    assert_eq!(code_of(&app, &token_of(&p)).await, code_a);
    assert_eq!(count(&app, "SELECT COUNT(*) FROM participants").await, 2);
}

#[tokio::test]
async fn a_returning_platform_id_in_a_fresh_browser_resumes_without_consenting_again() {
    let app = spawn_app().await;
    let a = consent_in_session(&app, None, "PIDRETURN", "X1").await;
    let c = app.client(Some(&a));
    finish_practice(&c, &app.study).await;
    // A fresh browser (no cookie), with the link of the same platform session.
    let p = get(&app, None, "/?PROLIFIC_PID=PIDRETURN&STUDY_ID=S1&SESSION_ID=X1").await;
    assert_eq!(p.status, StatusCode::OK);
    assert!(p.body.contains("Welcome back") && p.body.contains("you are resuming at round 1 of 4"), "{}", p.body);
    assert!(!p.body.contains("name=\"agree\""), "no consent form again");
    assert!(p.body.contains("name=\"session_id\" value=\"X1\""), "the proof goes with the form: {}", p.body);
    let p = post_form(&app, None, "/resume", &[("prolific_pid", "PIDRETURN"), ("session_id", "X1")]).await;
    assert_eq!((p.status, p.location.as_deref()), (StatusCode::SEE_OTHER, Some("/study")));
    let t = token_of(&p);
    assert_ne!(t, a);
    let p = get(&app, Some(&t), "/study").await;
    assert_eq!(p.location.as_deref(), Some("/study/rounds/0/teaching"));
    assert_eq!(count(&app, "SELECT COUNT(*) FROM participants").await, 1);
    // The id in another case is the same person (ids are case-folded).
    let p = get(&app, None, "/?PROLIFIC_PID=pidreturn&SESSION_ID=X1").await;
    assert!(p.body.contains("Welcome back"), "{}", p.body);
    // Without the platform session, or with another one, it is no return: nothing of the
    // participant is shown, nothing is stored.
    for link in ["/?PROLIFIC_PID=PIDRETURN", "/?PROLIFIC_PID=PIDRETURN&STUDY_ID=S1&SESSION_ID=X2", "/?PROLIFIC_PID=PIDRETURN&STUDY_ID=OTHER&SESSION_ID=OTHER"] {
        let p = get(&app, None, link).await;
        assert_eq!(p.status, StatusCode::CONFLICT, "{link}");
        assert!(p.body.contains("already taken part") && !p.body.contains("round 1 of 4") && !p.body.contains("name=\"agree\""), "{link}: {}", p.body);
    }
    let sessions = count(&app, "SELECT COUNT(*) FROM sessions").await;
    for fields in [&[("prolific_pid", "PIDRETURN")][..], &[("prolific_pid", "PIDRETURN"), ("session_id", "X2")]] {
        let p = post_form(&app, None, "/resume", fields).await;
        assert_eq!(p.status, StatusCode::CONFLICT, "{fields:?}");
        assert!(p.cookie.is_none());
    }
    assert_eq!(count(&app, "SELECT COUNT(*) FROM sessions").await, sessions);
    // An unknown id is no resume: back to the consent page, nothing stored.
    let p = post_form(&app, None, "/resume", &[("prolific_pid", "NOBODY")]).await;
    assert_eq!((p.status, p.location.as_deref()), (StatusCode::SEE_OTHER, Some("/")));
    assert!(p.cookie.is_none());
    // A cross-site resume is refused.
    let r = http().post(format!("{}/resume", app.base)).header("content-type", "application/x-www-form-urlencoded").body("prolific_pid=PIDRETURN").send().await.unwrap();
    assert_eq!(r.status(), StatusCode::FORBIDDEN);
}

#[tokio::test]
async fn in_lab_mode_the_completion_page_ends_the_session_for_the_next_person() {
    let (app, _dir) = app_with_study(|t| t.replace("lab_mode = false", "lab_mode = true").replace("min_step_ms = 500", "min_step_ms = 0")).await;
    assert!(app.study.lab_mode);
    let a = consent(&app, None, "").await;
    let c = app.client(Some(&a));
    run_to_completion_step(&c, &app.study, Play::Greedy).await;
    let p = get(&app, Some(&a), "/study/complete").await;
    assert_eq!(p.status, StatusCode::OK);
    let cookie = p.cookie.clone().expect("the session cookie is cleared");
    assert!(cookie.starts_with("coteach_session=;") && cookie.contains("Max-Age=0"), "{cookie}");
    assert!(p.body.contains("http-equiv=\"refresh\" content=\"30;url=/\"") && p.body.contains("id=\"lab-next\""), "{}", p.body);
    // The browser dropped the cookie: the next person gets the consent page.
    let p = get(&app, None, "/").await;
    assert_eq!(p.status, StatusCode::OK);
    assert!(p.body.contains("name=\"agree\""));
    // Without lab mode the session stays (the completion code can be seen again).
    let plain = spawn_app().await;
    let (c, _) = plain.enrol().await;
    run_to_completion_step(&c, &plain.study, Play::Greedy).await;
    let p = get(&plain, c.token.as_deref(), "/study/complete").await;
    assert!(p.cookie.is_none());
}

#[tokio::test]
async fn every_stage_change_is_stored_with_its_time() {
    let app = spawn_app().await;
    let (c, _) = app.enrol().await;
    run_participant(&c, &app.study, Play::Optimal).await;
    let db = app.db().await;
    let rows: Vec<(String, i64, String)> = sqlx::query_as("SELECT stage, round, entered_at FROM stage_events ORDER BY id").fetch_all(&db).await.unwrap();
    db.close().await;
    let stages: Vec<String> = rows.iter().map(|(s, r, _)| format!("{s}{r}")).collect();
    let mut want = vec!["practice0".to_string(), "comprehension0".to_string()];
    for r in 0..4 {
        for s in ["teaching", "game", "strategy"] {
            want.push(format!("{s}{r}"));
        }
    }
    want.extend(["survey0".to_string(), "completion0".to_string(), "done0".to_string()]);
    assert_eq!(stages, want);
    // Times in order.
    assert!(rows.windows(2).all(|w| w[0].2 <= w[1].2), "{rows:?}");
}

#[tokio::test]
async fn questionnaire_items_come_in_a_stored_seeded_order_per_participant() {
    let app = spawn_app().await;
    let mut orders = Vec::new();
    for _ in 0..3 {
        let (c, _) = app.enrol().await;
        let token = c.token.clone().unwrap();
        // Up to the questionnaire.
        finish_practice(&c, &app.study).await;
        let (_, me) = c.call(Call::Me).await;
        for r in me["rounds"].as_array().unwrap() {
            let i = r["index"].as_u64().unwrap() as usize;
            watch_teaching(&c, i).await;
            c.call(Call::StartGame(Game::Round(i))).await;
            play_game(&c, &app.study, Game::Round(i), r["configuration"].as_str().unwrap(), Play::Greedy).await;
            c.call(Call::ChooseStrategy(i, &choosing(r["configuration"].as_str().unwrap()))).await;
        }
        let shown = |body: &str| -> Vec<String> { body.match_indices("id=\"item-").map(|(i, _)| body[i + 9..].split('"').next().unwrap().to_string()).collect() };
        let first = get(&app, Some(&token), "/study/survey").await;
        assert_eq!(first.status, StatusCode::OK);
        let again = get(&app, Some(&token), "/study/survey").await;
        assert_eq!(shown(&first.body), shown(&again.body), "the same order on every reload");
        let db = app.db().await;
        let code = code_of(&app, &token).await;
        let stored: Vec<String> =
            sqlx::query_scalar("SELECT o.item_id FROM survey_item_orders o JOIN participants p ON p.id = o.participant_id WHERE p.code = ? ORDER BY o.position")
                .bind(&code)
                .fetch_all(&db)
                .await
                .unwrap();
        db.close().await;
        assert_eq!(shown(&first.body), stored);
        assert_eq!(stored.len(), app.study.survey.items.len());
        orders.push(stored);
    }
    let study_order: Vec<String> = app.study.survey.items.iter().map(|i| i.id.clone()).collect();
    assert!(orders.iter().any(|o| *o != study_order), "not in the study file's order");
    assert!(orders[0] != orders[1] || orders[1] != orders[2], "orders differ between participants");
}

#[tokio::test]
async fn static_files_are_versioned_cached_for_good_and_compressed() {
    let app = spawn_app().await;
    let page = get(&app, None, "/").await;
    let at = page.body.find("/static/css/site.css?v=").expect("a versioned stylesheet");
    let url = page.body[at..].split('"').next().unwrap().to_string();
    let r = http().get(format!("{}{url}", app.base)).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.headers()["cache-control"], "public, max-age=31536000, immutable");
    // Unversioned: revalidated; pages: never stored.
    let r = http().get(format!("{}/static/css/site.css", app.base)).send().await.unwrap();
    assert_eq!(r.headers()["cache-control"], "no-cache");
    let r = http().get(format!("{}/", app.base)).send().await.unwrap();
    assert_eq!(r.headers()["cache-control"], "no-store");
    // A versioned module's imports are versioned too: the graph is fetched once.
    let v = url.split("?v=").nth(1).unwrap();
    let js = http().get(format!("{}/static/js/player.js?v={v}", app.base)).send().await.unwrap();
    assert_eq!(js.headers()["cache-control"], "public, max-age=31536000, immutable");
    let js = js.text().await.unwrap();
    assert!(js.contains(&format!("from \"./table.js?v={v}\"")), "{js}");
    // The figures are in the page: no figure file is referenced by a participant page.
    assert!(page.body.contains("<symbol id=\"duck\""));
    // Compressed as the client accepts; sizes for the record.
    let plain = http().get(format!("{}/static/js/player.js", app.base)).send().await.unwrap().bytes().await.unwrap().len();
    for enc in ["br", "gzip"] {
        let r = http().get(format!("{}/static/js/player.js", app.base)).header("accept-encoding", enc).send().await.unwrap();
        assert_eq!(r.headers()["content-encoding"], enc);
        let n = r.bytes().await.unwrap().len();
        println!("player.js: {plain} bytes, {enc} {n} bytes");
        assert!(n * 2 < plain, "{enc}: {n} of {plain}");
    }
    let raw = http().get(format!("{}/", app.base)).send().await.unwrap().bytes().await.unwrap().len();
    let br = http().get(format!("{}/", app.base)).header("accept-encoding", "br").send().await.unwrap().bytes().await.unwrap().len();
    println!("consent page: {raw} bytes, br {br} bytes");
    assert!(br < raw);
    // A participant's game answers are a few hundred bytes, sent at every turn: not worth
    // compressing. Their teaching sets are.
    let (c, _) = app.enrol().await;
    let game = c.api.request(Call::StartGame(Game::Practice)).header("accept-encoding", "gzip, br").send().await.unwrap();
    assert_eq!(game.status(), 200);
    assert!(game.headers().get("content-encoding").is_none(), "{:?}", game.headers());
    let admin = http().get(format!("{}/api/v1/admin/summary", app.base)).bearer_auth(ADMIN_TOKEN).header("accept-encoding", "gzip").send().await.unwrap();
    assert_eq!(admin.status(), 200);
    assert_eq!(admin.headers()["content-encoding"], "gzip");
}

#[tokio::test]
async fn an_unknown_page_is_a_404_in_the_site_s_style() {
    let app = spawn_app().await;
    let p = get(&app, None, "/no/such/page").await;
    assert_eq!(p.status, StatusCode::NOT_FOUND);
    assert!(p.body.contains("class=\"topbar\"") && p.body.contains("/static/css/site.css") && p.body.contains("This page does not exist"), "{}", p.body);
    let (st, v): (StatusCode, Value) = app.client(None).get("/api/v1/nothing").await;
    assert_eq!(st, StatusCode::NOT_FOUND);
    assert_eq!(v["error"]["code"], "not_found");
}

#[tokio::test]
async fn the_explicit_condition_is_asked_about_the_score_sheet_not_the_robot_s_teaching() {
    let app = spawn_app().await;
    for _ in 0..4 {
        let (c, e) = app.enrol().await;
        finish_practice(&c, &app.study).await;
        watch_teaching(&c, 0).await;
        c.call(Call::StartGame(Game::Round(0))).await;
        let (_, me) = c.call(Call::Me).await;
        play_game(&c, &app.study, Game::Round(0), me["rounds"][0]["configuration"].as_str().unwrap(), Play::Greedy).await;
        let (st, q) = c.call(Call::Strategy(0)).await;
        assert_eq!(st, StatusCode::OK, "{q}");
        let asks_robot = q["question"].as_str().unwrap().contains("the robot teaching");
        assert_eq!(asks_robot, e["condition"] != "explicit", "{q}");
    }
}

#[tokio::test]
async fn the_practice_game_says_what_the_robot_goes_for_so_it_can_show_a_bump_a_wait_and_a_pick() {
    let app = spawn_app().await;
    let (c, _) = app.enrol().await;
    let (st, g) = c.call(Call::StartGame(Game::Practice)).await;
    assert_eq!(st, StatusCode::OK, "{g}");
    let next = g["robot_next"].as_str().expect("the robot's next move in the practice").to_string();
    // Following the practice's hints: the same kind (a bump), a wait, then another kind.
    if next != "none" {
        let (_, a) = c.call(Call::Turn(Game::Practice, &a_turn_ms(0, next, 500.0))).await;
        assert_eq!(a["collision"], true, "{a}");
    } else {
        c.call(Call::Turn(Game::Practice, &a_turn_ms(0, "none", 500.0))).await;
    }
    let (_, a) = c.call(Call::Turn(Game::Practice, &a_turn_ms(1, "none", 500.0))).await;
    assert_eq!(a["human"], "none");
    let (_, g) = c.call(Call::Game(Game::Practice)).await;
    if g["done"] == false {
        assert!(g["robot_next"].is_string(), "{g}");
    }
    // A round's game never tells.
    let (c2, _) = app.enrol().await;
    finish_practice(&c2, &app.study).await;
    watch_teaching(&c2, 0).await;
    let (_, g) = c2.call(Call::StartGame(Game::Round(0))).await;
    assert!(g.get("robot_next").is_none(), "{g}");
}
