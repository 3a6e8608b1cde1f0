//! The participant's HTML pages without a browser: rendering, the consent form (CSRF check,
//! cookie), and every page sending the participant to their current step.

use crate::common::*;
use reqwest::StatusCode;
use reqwest::redirect::Policy;
use serde_json::{Value, json};

struct Page {
    status: StatusCode,
    location: Option<String>,
    cookie: Option<String>,
    body: String,
    csp: Option<String>,
}

fn http() -> reqwest::Client {
    reqwest::Client::builder().redirect(Policy::none()).build().unwrap()
}

async fn read(r: reqwest::Response) -> Page {
    let h = |n: &str| r.headers().get(n).and_then(|v| v.to_str().ok()).map(str::to_string);
    let (status, location, cookie, csp) = (r.status(), h("location"), h("set-cookie"), h("content-security-policy"));
    Page { status, location, cookie, csp, body: r.text().await.unwrap() }
}

async fn get(app: &TestApp, token: Option<&str>, path: &str) -> Page {
    let mut rb = http().get(format!("{}{path}", app.base));
    if let Some(t) = token {
        rb = rb.header("cookie", format!("coteach_session={t}"));
    }
    read(rb.send().await.unwrap()).await
}

fn encode(s: &str) -> String {
    s.bytes()
        .map(|b| match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'_' | b'.' => (b as char).to_string(),
            b' ' => "+".into(),
            _ => format!("%{b:02X}"),
        })
        .collect()
}

/// A form post as a browser sends it: urlencoded, with the page's Origin unless `origin` is false.
async fn post_form(app: &TestApp, token: Option<&str>, path: &str, fields: &[(&str, &str)], origin: bool) -> Page {
    let body = fields.iter().map(|(k, v)| format!("{}={}", encode(k), encode(v))).collect::<Vec<_>>().join("&");
    let mut rb = http().post(format!("{}{path}", app.base)).header("content-type", "application/x-www-form-urlencoded").body(body);
    if origin {
        rb = rb.header("origin", app.base.clone());
    }
    if let Some(t) = token {
        rb = rb.header("cookie", format!("coteach_session={t}"));
    }
    read(rb.send().await.unwrap()).await
}

/// Where `/study` sends the participant now.
async fn step(app: &TestApp, token: &str) -> String {
    let p = get(app, Some(token), "/study").await;
    assert_eq!(p.status, StatusCode::SEE_OTHER, "{}", p.body);
    p.location.unwrap()
}

/// The page renders (200) and contains every `needle`.
async fn renders(app: &TestApp, token: Option<&str>, path: &str, needles: &[&str]) -> String {
    let p = get(app, token, path).await;
    assert_eq!(p.status, StatusCode::OK, "{path}: {:?} {}", p.location, p.body);
    for n in needles {
        assert!(p.body.contains(n), "{path} lacks {n:?}");
    }
    no_inline_code(path, &p.body);
    assert!(p.csp.is_some_and(|c| c.contains("script-src 'self'")), "{path}: CSP");
    p.body
}

/// The CSP forbids inline code: every script is a file or a JSON data block, no style="" or on*=.
fn no_inline_code(path: &str, html: &str) {
    for (i, _) in html.match_indices("<script") {
        let tag = &html[i..i + html[i..].find('>').unwrap()];
        assert!(tag.contains(" src=\"/static/") || tag.contains("type=\"application/json\""), "{path}: inline script {tag}");
    }
    let lower = html.to_ascii_lowercase();
    assert!(!lower.contains(" style=\""), "{path}: style attribute");
    for attr in [" onclick=", " onload=", " onchange=", " onsubmit=", " oninput="] {
        assert!(!lower.contains(attr), "{path}: inline handler {attr}");
    }
    assert!(!lower.contains("http://") || path.starts_with("/study/complete"), "{path}: external reference");
}

/// A page for another step sends the participant to `expected`.
async fn redirects(app: &TestApp, token: &str, path: &str, expected: &str) {
    let p = get(app, Some(token), path).await;
    assert_eq!(p.status, StatusCode::SEE_OTHER, "{path}");
    assert_eq!(p.location.as_deref(), Some(expected), "{path}");
}

fn json_block(html: &str, id: &str) -> Value {
    let open = format!("<script type=\"application/json\" id=\"{id}\">");
    let start = html.find(&open).unwrap_or_else(|| panic!("no {id}")) + open.len();
    let end = start + html[start..].find("</script>").unwrap();
    serde_json::from_str(&html[start..end]).unwrap()
}

async fn participants(app: &TestApp) -> i64 {
    let db = app.db().await;
    let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM participants").fetch_one(&db).await.unwrap();
    db.close().await;
    n
}

const AGREE: [(&str, &str); 3] = [("adult", "yes"), ("read", "yes"), ("agree", "yes")];

#[tokio::test]
async fn consent_page_renders_the_study_text_and_keeps_platform_ids() {
    let app = spawn_app().await;
    let body = renders(
        &app,
        None,
        "/?PROLIFIC_PID=abc123&STUDY_ID=s1&SESSION_ID=x9",
        &["Information for participants", "how people learn to work with a robot", "name=\"adult\"", "name=\"read\"", "name=\"agree\"", "/declined", "/static/js/consent.js"],
    )
    .await;
    assert!(body.contains("name=\"prolific_pid\" value=\"abc123\""));
    assert!(body.contains("name=\"study_id\" value=\"s1\""));
    assert!(body.contains("name=\"session_id\" value=\"x9\""));
    // Demographics from the study file, optional.
    assert!(body.contains("name=\"demo_age\"") && body.contains("name=\"demo_gender\"") && body.contains("Prefer not to say"));
    // Text from the study file is escaped.
    assert!(!body.contains("<script>"));
    renders(&app, None, "/consent", &["Your consent"]).await;
    renders(&app, None, "/declined", &["No problem"]).await;
    // No session: the study sends to the consent page.
    let p = get(&app, None, "/study/survey").await;
    assert_eq!((p.status, p.location.as_deref()), (StatusCode::SEE_OTHER, Some("/")));
    let p = get(&app, Some("not-a-token"), "/study").await;
    assert_eq!(p.location.as_deref(), Some("/"));
}

#[tokio::test]
async fn consent_form_refuses_cross_site_posts_and_missing_boxes() {
    let app = spawn_app().await;
    let p = post_form(&app, None, "/consent", &AGREE, false).await;
    assert_eq!(p.status, StatusCode::FORBIDDEN);
    assert!(p.cookie.is_none());
    let mut evil = http()
        .post(format!("{}/consent", app.base))
        .header("content-type", "application/x-www-form-urlencoded")
        .header("origin", "https://evil.example")
        .body("adult=yes&read=yes&agree=yes")
        .send()
        .await
        .unwrap();
    assert_eq!(evil.status(), StatusCode::FORBIDDEN);
    evil = http().get(format!("{}/", app.base)).send().await.unwrap();
    assert_eq!(evil.status(), StatusCode::OK);

    let p = post_form(&app, None, "/consent", &[("adult", "yes"), ("agree", "yes")], true).await;
    assert_eq!(p.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(p.body.contains("tick all three boxes"));
    assert!(p.body.contains("name=\"adult\" value=\"yes\" required checked"), "ticked boxes stay ticked");
    assert!(p.cookie.is_none());
    // An impossible age is refused with the page, not an API error.
    let p = post_form(&app, None, "/consent", &[AGREE[0], AGREE[1], AGREE[2], ("demo_age", "400")], true).await;
    assert_eq!(p.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(p.body.contains("Your age"), "{}", p.body);
    assert_eq!(participants(&app).await, 0, "refused forms enrol nobody");
}

#[tokio::test]
async fn consent_form_enrols_sets_the_cookie_and_resumes_a_returning_prolific_id() {
    let app = spawn_app().await;
    let fields = [AGREE[0], AGREE[1], AGREE[2], ("prolific_pid", "PIDabc"), ("study_id", "S1"), ("session_id", "X1"), ("demo_age", "29"), ("demo_gender", "Man")];
    let p = post_form(&app, None, "/consent", &fields, true).await;
    assert_eq!(p.status, StatusCode::SEE_OTHER, "{}", p.body);
    assert_eq!(p.location.as_deref(), Some("/study"));
    let cookie = p.cookie.unwrap();
    assert!(cookie.starts_with("coteach_session=") && cookie.contains("HttpOnly") && cookie.contains("SameSite=Lax"), "{cookie}");
    let token = cookie.trim_start_matches("coteach_session=").split(';').next().unwrap().to_string();
    assert_eq!(step(&app, &token).await, "/study/instructions/1");
    // The consent page, with a session, goes to the current step.
    let p = get(&app, Some(&token), "/").await;
    assert_eq!(p.location.as_deref(), Some("/study/instructions/1"));
    // The cookie is a session for the JSON API too.
    let me: Value = app.client(None).api.request(Call::Me).header("cookie", format!("coteach_session={token}")).send().await.unwrap().json().await.unwrap();
    // Everyone starts at the instructions (issue 30: a stage of their own).
    assert_eq!(me["stage"], "instructions");

    // Same Prolific id and platform session on another device: the same participant, a new session.
    let again = post_form(&app, None, "/consent", &fields, true).await;
    assert_eq!(again.status, StatusCode::SEE_OTHER);
    let token2 = again.cookie.unwrap().trim_start_matches("coteach_session=").split(';').next().unwrap().to_string();
    assert_ne!(token, token2);
    let me2: Value = app.client(None).api.request(Call::Me).header("cookie", format!("coteach_session={token2}")).send().await.unwrap().json().await.unwrap();
    assert_eq!(me2["participant_id"], me["participant_id"]);
    assert_eq!(participants(&app).await, 1);

    let db = app.db().await;
    let (demo,): (String,) = sqlx::query_as("SELECT demographics FROM participants").fetch_one(&db).await.unwrap();
    assert_eq!(serde_json::from_str::<Value>(&demo).unwrap(), json!({"age": 29, "gender": "Man"}));
    // The platform id as normalised (case-folded); the platform session only as its hash.
    let (pid, sid, sess, hash): (String, String, Option<String>, String) =
        sqlx::query_as("SELECT prolific_pid, study_id, session_id, session_hash FROM platform_ids").fetch_one(&db).await.unwrap();
    assert_eq!((pid.as_str(), sid.as_str(), sess, hash), ("pidabc", "S1", None, sha256_hex("X1")));
}

/// One participant through every page, checking that each step's page renders and that
/// `/study` and the other pages send them to it.
async fn walk(app: &TestApp) -> String {
    let (c, v) = app.enrol().await;
    let token = v["token"].as_str().unwrap().to_string();
    let t = Some(token.as_str());
    let condition = v["condition"].as_str().unwrap().to_string();
    let explicit = condition == "explicit";

    // Practice stage: instructions, then the practice game.
    assert_eq!(step(app, &token).await, "/study/instructions/1");
    for s in 1..=5 {
        let body = renders(app, t, &format!("/study/instructions/{s}"), &[&format!("{s} of 5"), "progress"]).await;
        if s == 5 {
            assert!(body.contains("/study/practice") && body.contains("Start the practice game"));
            assert!(body.contains(if explicit { "score sheet" } else { "shows you" }));
        }
    }
    redirects(app, &token, "/study/instructions/9", "/study/instructions/1").await;
    redirects(app, &token, "/study/rounds/0/teaching", "/study/instructions/1").await;
    redirects(app, &token, "/study/survey", "/study/instructions/1").await;
    let body =
        renders(app, t, "/study/practice", &["Practice game", "data-action=\"duck\"", "data-action=\"none\"", "<noscript>", "aria-live=\"polite\"", "/static/js/game.js"]).await;
    let data = json_block(&body, "game-data");
    assert_eq!(data["api"], "/api/v1/practice/game");
    assert_eq!(data["kinds"], json!(["duck", "lego"]));
    let (st, _) = c.call(Call::StartGame(Game::Practice)).await;
    assert_eq!(st, StatusCode::OK);
    assert_eq!(step(app, &token).await, "/study/practice", "a started practice game is where one resumes");
    let last = play_game(&c, &app.study, Game::Practice, "practice", Play::Optimal).await;
    assert_eq!(last["done"], true);

    // The comprehension check: a wrong first attempt shows the section that explains the
    // question again, with the attempts left; the second attempt passes.
    let plan = app.study.comprehension.as_ref().expect("the shipped study has a comprehension check");
    assert_eq!(step(app, &token).await, "/study/comprehension");
    redirects(app, &token, "/study/rounds/0/teaching", "/study/comprehension").await;
    // As the page escapes them.
    let html = |s: &str| s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;").replace('\'', "&#39;");
    let questions: Vec<String> = plan.items.iter().map(|i| html(&i.question)).collect();
    let mut needles = vec!["attempt 1", "You have 2 attempts.", "name=\"attempt\" value=\"1\""];
    needles.extend(questions.iter().map(String::as_str));
    renders(app, t, "/study/comprehension", &needles).await;
    let wrong = |i: &coteach::study::plan::ComprehensionItem| ((i.correct + 1) % i.options.len()).to_string();
    let first: Vec<(String, String)> = plan.items.iter().enumerate().map(|(n, i)| (i.id.clone(), if n == 0 { wrong(i) } else { i.correct.to_string() })).collect();
    let mut fields: Vec<(&str, &str)> = first.iter().map(|(k, v)| (k.as_str(), v.as_str())).collect();
    fields.push(("attempt", "1"));
    let p = post_form(app, t, "/study/comprehension", &fields[1..], true).await;
    assert_eq!(p.status, StatusCode::UNPROCESSABLE_ENTITY, "an unanswered question is asked again: {}", p.body);
    let p = post_form(app, t, "/study/comprehension", &fields, true).await;
    assert_eq!(p.location.as_deref(), Some("/study"));
    assert_eq!(step(app, &token).await, "/study/comprehension");
    let item = &plan.items[0];
    let section = coteach::study::plan::INSTRUCTION_SECTIONS.iter().find(|(id, _)| *id == item.section).unwrap().1;
    let body = renders(app, t, "/study/comprehension", &["attempt 2", "This is your last attempt.", "From the instructions", &html(section), &html(&item.question)]).await;
    for other in &plan.items[1..] {
        assert!(!body.contains(&html(&other.question)), "a question answered right is not asked again: {}", other.question);
    }
    let right = item.correct.to_string();
    let p = post_form(app, t, "/study/comprehension", &[(item.id.as_str(), right.as_str()), ("attempt", "2")], true).await;
    assert_eq!(p.location.as_deref(), Some("/study"));

    let (_, me) = c.call(Call::Me).await;
    let rounds = me["rounds"].as_array().unwrap().len();
    let configurations = configurations(&c).await;
    for r in me["rounds"].as_array().unwrap() {
        let i = r["index"].as_u64().unwrap() as usize;
        let cfg = configurations[i].as_str();
        let teaching = format!("/study/rounds/{i}/teaching");
        assert_eq!(step(app, &token).await, teaching);
        redirects(app, &token, "/study/practice", &teaching).await;
        redirects(app, &token, &format!("/study/rounds/{i}/game"), &teaching).await;
        let body = renders(app, t, &teaching, &[&format!("Round {} of {rounds}", i + 1), "teaching-data"]).await;
        let data = json_block(&body, "teaching-data");
        if explicit {
            assert!(body.contains("Score sheet") && body.contains("You pick it") && body.contains("Every step"));
            assert_eq!(data["kind"], "score_sheet");
            // Showing the page was reading the sheet: the game opens.
        } else {
            assert!(body.contains("id=\"player\"") && body.contains("/static/js/player.js") && body.contains("<noscript>"));
            assert_eq!(data["viewed"], json!([]));
            let n = data["demonstrations"].as_array().unwrap().len();
            assert!(n >= 1);
            let (st, _) = c.call(Call::StartGame(Game::Round(i))).await;
            assert_eq!(st, StatusCode::CONFLICT, "the game waits for the demonstrations");
            watch_teaching(&c, i).await;
            // On reload the watched demonstrations are known to the page.
            let body = renders(app, t, &teaching, &[]).await;
            assert_eq!(json_block(&body, "teaching-data")["viewed"], json!((0..n).collect::<Vec<_>>()));
        }
        let (st, g) = c.call(Call::StartGame(Game::Round(i))).await;
        assert_eq!(st, StatusCode::OK, "{g}");
        let game = format!("/study/rounds/{i}/game");
        assert_eq!(step(app, &token).await, game);
        redirects(app, &token, &teaching, &game).await;
        let body = renders(app, t, &game, &["Play with the robot", "id=\"retry-button\""]).await;
        assert_eq!(body.contains("id=\"score-sheet\""), explicit, "the score sheet stays beside the game in the explicit condition");
        assert_eq!(json_block(&body, "game-data")["api"], format!("/api/v1/rounds/{i}/game"));
        play_game(&c, &app.study, Game::Round(i), cfg, Play::Optimal).await;

        let strategy = format!("/study/rounds/{i}/strategy");
        assert_eq!(step(app, &token).await, strategy);
        // Issue 11: the explicit condition saw a score sheet, not a robot teaching.
        let question = if explicit { "Which strategy did the score sheet of this round reward" } else { "Which strategy was the robot teaching you" };
        let body = renders(app, t, &strategy, &[question, "name=\"choice\""]).await;
        for c in &app.study.configurations {
            assert!(body.contains(&c.strategy.replace('\'', "&#39;")) || body.contains(&c.strategy), "{}", c.strategy);
        }
        let option = option_for(&c, &app.study, i, cfg).await;
        assert!(body.contains(&format!("value=\"{option}\"")), "{option}");
        let p = post_form(app, t, &strategy, &[("choice", &option)], false).await;
        assert_eq!(p.status, StatusCode::FORBIDDEN, "no Origin, no answer");
        let p = post_form(app, t, &strategy, &[], true).await;
        assert_eq!(p.status, StatusCode::UNPROCESSABLE_ENTITY);
        assert!(p.body.contains("Please choose one of the answers"));
        let p = post_form(app, t, &strategy, &[("choice", "no_such_strategy")], true).await;
        assert_eq!(p.status, StatusCode::UNPROCESSABLE_ENTITY);
        let p = post_form(app, t, &strategy, &[("choice", &option)], true).await;
        assert_eq!((p.status, p.location.as_deref()), (StatusCode::SEE_OTHER, Some("/study")));
    }

    // The questionnaire: every item, grouped by scale.
    assert_eq!(step(app, &token).await, "/study/survey");
    let body = renders(app, t, "/study/survey", &["Part 1 of 8", "Strongly disagree", "Strongly agree", "/static/js/survey.js"]).await;
    for item in &app.study.survey.items {
        assert!(body.contains(&format!("name=\"{}\" value=\"7\"", item.id)), "{}", item.id);
    }
    let mut answers: Vec<(String, String)> = app.study.survey.items.iter().map(|i| (i.id.clone(), "4".to_string())).collect();
    let missing = answers.pop().unwrap();
    let fields: Vec<(&str, &str)> = answers.iter().map(|(k, v)| (k.as_str(), v.as_str())).collect();
    let p = post_form(app, t, "/study/survey", &fields, true).await;
    assert_eq!(p.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(p.body.contains("1 still without an answer"), "{}", p.body);
    assert!(p.body.contains(&format!("name=\"{}\" value=\"4\" required checked", answers[0].0)), "given answers are kept");
    answers.push(missing);
    let fields: Vec<(&str, &str)> = answers.iter().map(|(k, v)| (k.as_str(), v.as_str())).collect();
    let p = post_form(app, t, "/study/survey", &fields, false).await;
    assert_eq!(p.status, StatusCode::FORBIDDEN);
    let p = post_form(app, t, "/study/survey", &fields, true).await;
    assert_eq!((p.status, p.location.as_deref()), (StatusCode::SEE_OTHER, Some("/study")));

    // Completion: the code, the same on every visit.
    assert_eq!(step(app, &token).await, "/study/complete");
    let body = renders(app, t, "/study/complete", &["you are done", "id=\"copy-code\"", "100% done"]).await;
    let (_, me) = c.call(Call::Me).await;
    assert_eq!(me["stage"], "done");
    let code = me["completion_code"].as_str().unwrap().to_string();
    assert!(body.contains(&code));
    let again = renders(app, t, "/study/complete", &[&code]).await;
    assert!(!again.contains("redirect-link"), "no completion URL in the shipped study");
    redirects(app, &token, "/study/survey", "/study/complete").await;
    redirects(app, &token, "/study/rounds/0/game", "/study/complete").await;
    condition
}

#[tokio::test]
async fn every_page_of_the_study_renders_at_its_step_and_only_there() {
    let app = spawn_app().await;
    let mut seen = Vec::new();
    for _ in 0..4 {
        seen.push(walk(&app).await);
    }
    seen.sort();
    assert_eq!(seen, ["easy", "explicit", "hard", "medium"]);
    let db = app.db().await;
    let (done, survey): (i64, i64) =
        sqlx::query_as("SELECT (SELECT COUNT(*) FROM participants WHERE stage = 'done'), (SELECT COUNT(*) FROM survey_answers)").fetch_one(&db).await.unwrap();
    assert_eq!(done, 4);
    assert_eq!(survey as usize, 4 * app.study.survey.items.len());
}

#[tokio::test]
async fn static_files_are_served() {
    let app = spawn_app().await;
    for (path, kind) in [("/static/js/player.js", "javascript"), ("/static/css/site.css", "css"), ("/static/img/figures.svg", "svg")] {
        let r = http().get(format!("{}{path}", app.base)).send().await.unwrap();
        assert_eq!(r.status(), StatusCode::OK, "{path}");
        let ct = r.headers()["content-type"].to_str().unwrap().to_string();
        assert!(ct.contains(kind), "{path}: {ct}");
    }
    let body = http().get(format!("{}/static/js/player.js", app.base)).send().await.unwrap().text().await.unwrap();
    assert!(body.contains("mountPlayer") && body.contains("createTable"));
}

#[tokio::test]
async fn completion_sends_back_to_the_platform_when_a_url_is_configured() {
    // The shipped study with a completion URL: the same server, another study file.
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(repo_file("study.toml")).unwrap();
    assert!(text.contains("completion_url = \"\""));
    let text = text.replace("completion_url = \"\"", "completion_url = \"https://app.prolific.example/submissions/complete?cc={code}\"");
    let study_path = dir.path().join("study.toml");
    std::fs::write(&study_path, text).unwrap();
    let app = spawn_app_with(|a| a.study = study_path).await;
    let (study, base) = (app.study.clone(), app.base.clone());
    let (c, _) = app.enrol().await;
    let token = c.token.clone().unwrap();
    // Through the API up to the completion step.
    run_to_completion_step(&c, &study, Play::Greedy).await;
    let page = http().get(format!("{base}/study/complete")).header("cookie", format!("coteach_session={token}")).send().await.unwrap();
    assert_eq!(page.status(), StatusCode::OK);
    let body = page.text().await.unwrap();
    let (_, me) = c.call(Call::Me).await;
    let code = me["completion_code"].as_str().unwrap();
    let url = format!("https://app.prolific.example/submissions/complete?cc={code}");
    assert!(body.contains(&format!("href=\"{url}\"")), "{body}");
    assert!(body.contains("id=\"redirect-link\"") && body.contains("/static/js/complete.js"));
    assert!(body.contains(code));
    // The page waits for the participant to leave: no countdown, no automatic redirect.
    assert!(body.contains("This page waits for you") && !body.contains("data-seconds") && !body.contains("http-equiv=\"refresh\""), "{body}");
    let js = http().get(format!("{base}/static/js/complete.js")).send().await.unwrap().text().await.unwrap();
    assert!(!js.contains("location.href = link") && !js.contains("data-redirect"), "complete.js leaves the page by itself");
}

#[tokio::test]
async fn prefer_to_self_describe_has_a_text_box_whose_words_are_kept_with_that_choice_only() {
    let app = spawn_app().await;
    let page = get(&app, None, "/").await;
    assert!(page.body.contains("name=\"demo_gender_description\""), "the consent page has the text box");
    let fields = [AGREE[0], AGREE[1], AGREE[2], ("demo_gender", "Prefer to self-describe"), ("demo_gender_description", "agender")];
    let p = post_form(&app, None, "/consent", &fields, true).await;
    assert_eq!(p.status, StatusCode::SEE_OTHER, "{}", p.body);
    // With another choice, the words are not kept.
    let fields = [AGREE[0], AGREE[1], AGREE[2], ("demo_gender", "Woman"), ("demo_gender_description", "left over")];
    let p = post_form(&app, None, "/consent", &fields, true).await;
    assert_eq!(p.status, StatusCode::SEE_OTHER, "{}", p.body);
    let db = app.db().await;
    let demo: Vec<String> = sqlx::query_scalar("SELECT demographics FROM participants ORDER BY id").fetch_all(&db).await.unwrap();
    let demo: Vec<Value> = demo.iter().map(|d| serde_json::from_str(d).unwrap()).collect();
    assert_eq!(demo, [json!({"gender": "Prefer to self-describe", "gender_description": "agender"}), json!({"gender": "Woman"})]);
}

#[tokio::test]
async fn a_strategy_answer_sent_again_from_another_tab_says_the_first_was_kept() {
    let app = spawn_app().await;
    let (c, _) = app.enrol().await;
    let token = c.token.clone().unwrap();
    finish_practice(&c, &app.study).await;
    watch_teaching(&c, 0).await;
    c.call(Call::StartGame(Game::Round(0))).await;
    let cfg = configurations(&c).await[0].clone();
    play_game(&c, &app.study, Game::Round(0), &cfg, Play::Optimal).await;
    let option = option_for(&c, &app.study, 0, &cfg).await;
    let p = post_form(&app, Some(&token), "/study/rounds/0/strategy", &[("choice", &option)], true).await;
    assert_eq!((p.status, p.location.as_deref()), (StatusCode::SEE_OTHER, Some("/study")));
    // The same form, left open in a second tab, sent again.
    let p = post_form(&app, Some(&token), "/study/rounds/0/strategy", &[("choice", &option)], true).await;
    assert_eq!(p.status, StatusCode::CONFLICT, "{}", p.body);
    assert!(p.body.contains("Round 1: you had answered this question already") && p.body.contains("is the one kept"), "{}", p.body);
}

/// The teaching stage starts at the teaching page's first paint, as the page reports it:
/// `stage_events.csv` gives that time as the stage's `entered_at`; a report from another
/// stage is refused and changes nothing.
#[tokio::test]
async fn the_teaching_stage_starts_at_the_pages_first_paint() {
    let app = spawn_app().await;
    let (c, v) = app.enrol().await;
    let token = v["token"].as_str().unwrap().to_string();
    refused(c.post("/api/v1/rounds/0/teaching/painted", json!({})).await, StatusCode::CONFLICT, "wrong_stage");
    finish_practice(&c, &app.study).await;
    let page = get(&app, Some(&token), "/study/rounds/0/teaching").await;
    assert_eq!(page.status, StatusCode::OK);
    assert!(page.body.contains("/api/v1/rounds/0/teaching/painted"), "the page knows where to report its paint");
    tokio::time::sleep(std::time::Duration::from_millis(30)).await;
    let (st, b) = c.post("/api/v1/rounds/0/teaching/painted", json!({})).await;
    assert_eq!(st, StatusCode::NO_CONTENT, "{b}");
    // A second report (a reload) keeps the first paint.
    tokio::time::sleep(std::time::Duration::from_millis(30)).await;
    let (st, _) = c.post("/api/v1/rounds/0/teaching/painted", json!({})).await;
    assert_eq!(st, StatusCode::NO_CONTENT);
    let db = app.db().await;
    let (shown, painted): (String, String) = sqlx::query_as("SELECT shown_at, painted_at FROM stage_pages WHERE stage = 'teaching' AND round = 0").fetch_one(&db).await.unwrap();
    assert!(painted > shown, "painted {painted} after sent {shown}");
    let csv = reqwest::Client::new().get(format!("{}/admin/export/stage_events.csv", app.base)).bearer_auth(ADMIN_TOKEN).send().await.unwrap().text().await.unwrap();
    let mut rd = csv::Reader::from_reader(csv.as_bytes());
    let header = rd.headers().unwrap().clone();
    let col = |n: &str| header.iter().position(|h| h == n).unwrap();
    let teaching = rd.records().map(|r| r.unwrap()).find(|r| &r[col("stage")] == "teaching").expect("a teaching row");
    assert_eq!(&teaching[col("entered_at")], painted.as_str());
}
