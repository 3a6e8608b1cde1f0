//! Text from the study: every participant page of a study with three kinds (duck, cup,
//! plate) and a 1-5 questionnaire names those kinds and those scale points only, never the
//! shipped study's lego or a seventh point.

use crate::common::*;
use reqwest::StatusCode;
use reqwest::redirect::Policy;
use serde_json::{Value, json};
use std::collections::BTreeSet;

const KINDS: [&str; 3] = ["duck", "cup", "plate"];

fn http() -> reqwest::Client {
    reqwest::Client::builder().redirect(Policy::none()).build().unwrap()
}

async fn page(app: &TestApp, token: &str, path: &str) -> String {
    let r = http().get(format!("{}{path}", app.base)).header("cookie", format!("coteach_session={token}")).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK, "{path}");
    r.text().await.unwrap()
}

async fn post_form(app: &TestApp, token: &str, path: &str, fields: &[(&str, &str)]) -> StatusCode {
    let body = fields.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join("&");
    let r = http()
        .post(format!("{}{path}", app.base))
        .header("content-type", "application/x-www-form-urlencoded")
        .header("origin", app.base.clone())
        .header("cookie", format!("coteach_session={token}"))
        .body(body)
        .send()
        .await
        .unwrap();
    r.status()
}

/// The page without the inlined figures (the sprite holds every figure, the shipped lego's
/// too, shown only where a study's kind is drawn with it).
fn without_sprite(html: &str) -> String {
    let start = html.find("<svg class=\"sprite\"").expect("the sprite is inlined");
    let end = start + html[start..].find("</svg>").unwrap() + "</svg>".len();
    format!("{}{}", &html[..start], &html[end..])
}

fn json_block(html: &str, id: &str) -> Value {
    let open = format!("<script type=\"application/json\" id=\"{id}\">");
    let start = html.find(&open).unwrap_or_else(|| panic!("no {id}")) + open.len();
    let end = start + html[start..].find("</script>").unwrap();
    serde_json::from_str(&html[start..end]).unwrap()
}

/// No kind the study does not have, in the singular or the plural, and no scale point
/// or range of a 7-point questionnaire.
fn names_only_the_study(path: &str, html: &str) {
    let text = without_sprite(html).to_ascii_lowercase();
    for other in ["lego", "legos"] {
        assert!(!text.contains(other), "{path} names {other:?}");
    }
    for scale in ["1-7", "1–7", "1 to 7", "7-point", "seven", "8 - x", "value=\"6\"", "value=\"7\"", "<span>6</span>", "<span>7</span>"] {
        assert!(!text.contains(scale), "{path} has {scale:?}");
    }
}

/// Every data block carries the study's kinds and their words.
fn kinds_in_data(path: &str, data: &Value) {
    assert_eq!(data["kinds"], json!(KINDS), "{path}");
    let words: Vec<(String, String, String)> = data["kindWords"]
        .as_array()
        .unwrap_or_else(|| panic!("{path}: no kindWords"))
        .iter()
        .map(|w| (w["one"].as_str().unwrap().into(), w["many"].as_str().unwrap().into(), w["key"].as_str().unwrap().into()))
        .collect();
    let expected = [("duck", "ducks", "D"), ("cup", "cups", "C"), ("plate", "plates", "P")].map(|(a, b, c)| (a.to_string(), b.to_string(), c.to_string()));
    assert_eq!(words, expected, "{path}");
}

/// One participant through every page; returns their condition.
async fn walk(app: &TestApp) -> String {
    let (c, v) = app.enrol().await;
    let token = v["token"].as_str().unwrap().to_string();
    let condition = v["condition"].as_str().unwrap().to_string();
    let study = &app.study;
    let configurations = configurations(&c).await;
    let rounds = configurations.len();
    for s in 1..=5 {
        let path = format!("/study/instructions/{s}");
        let html = page(app, &token, &path).await;
        names_only_the_study(&path, &html);
        match s {
            1 => {
                assert!(html.contains("<strong>ducks</strong>") && html.contains("<strong>cups</strong>") && html.contains("<strong>plates</strong>"), "{html}");
                assert!(html.contains("A table with ducks, cups and plates"), "the picture's label names the study's kinds");
                assert!(html.contains(" and <strong>plates</strong>"), "the last kind after 'and'");
            }
            2 => assert!(html.contains("pick <strong>a duck</strong>, pick <strong>a cup</strong>, pick <strong>a plate</strong>, or <strong>wait</strong>"), "{html}"),
            5 => {
                assert!(html.contains(&format!("{rounds} rounds.")), "{html}");
                assert!(html.contains("<kbd>D</kbd>, <kbd>C</kbd>, <kbd>P</kbd>, or <kbd>W</kbd>"), "{html}");
            }
            _ => {}
        }
    }
    let html = page(app, &token, "/study/practice").await;
    names_only_the_study("/study/practice", &html);
    kinds_in_data("/study/practice", &json_block(&html, "game-data"));
    for (kind, key) in [("duck", "D"), ("cup", "C"), ("plate", "P")] {
        assert!(html.contains(&format!("data-action=\"{kind}\" data-key=\"{key}\"")), "{kind}");
    }
    // The practice's hints name the study's kinds with their keys.
    let (st, g) = c.call(Call::StartGame(Game::Practice)).await;
    assert_eq!(st, StatusCode::OK, "{g}");
    let hint = g["practice_hint"]["text"].as_str().unwrap_or_default().to_string();
    assert!(!hint.to_ascii_lowercase().contains("lego") && (hint.contains("(D)") || hint.contains("(C)") || hint.contains("(P)") || hint.contains("(W)")), "{hint}");
    play_game(&c, study, Game::Practice, "practice", Play::Optimal).await;

    // A wrong answer shows the instructions' section on collisions again.
    let html = page(app, &token, "/study/comprehension").await;
    names_only_the_study("/study/comprehension", &html);
    assert_eq!(post_form(app, &token, "/study/comprehension", &[("collision", "0"), ("attempt", "1")]).await, StatusCode::SEE_OTHER);
    let html = page(app, &token, "/study/comprehension").await;
    assert!(html.contains("From the instructions") && html.contains("reach for the same duck"), "{html}");
    names_only_the_study("/study/comprehension (again)", &html);
    pass_comprehension(&c, study).await;

    for (i, cfg) in configurations.iter().enumerate() {
        let path = format!("/study/rounds/{i}/teaching");
        let html = page(app, &token, &path).await;
        names_only_the_study(&path, &html);
        kinds_in_data(&path, &json_block(&html, "teaching-data"));
        assert!(html.contains(&format!("Round {} of {rounds}", i + 1)));
        if html.contains("id=\"score-sheet\"") {
            for label in ["Duck", "Cup", "Plate"] {
                assert!(html.contains(&format!("</span>{label}</th>")), "{label} on the score sheet");
            }
            assert!(html.contains("You pick a duck, the robot picks a cup") && html.contains("You both reach for a duck"), "{html}");
        }
        watch_teaching(&c, i).await;
        let (st, g) = c.call(Call::StartGame(Game::Round(i))).await;
        assert_eq!(st, StatusCode::OK, "{g}");
        let path = format!("/study/rounds/{i}/game");
        let html = page(app, &token, &path).await;
        names_only_the_study(&path, &html);
        kinds_in_data(&path, &json_block(&html, "game-data"));
        play_game(&c, study, Game::Round(i), cfg, Play::Optimal).await;
        let path = format!("/study/rounds/{i}/strategy");
        let html = page(app, &token, &path).await;
        names_only_the_study(&path, &html);
        let option = option_for(&c, study, i, cfg).await;
        assert_eq!(post_form(app, &token, &path, &[("choice", &option)]).await, StatusCode::SEE_OTHER);
    }

    let html = page(app, &token, "/study/survey").await;
    names_only_the_study("/study/survey", &html);
    for item in &study.survey.items {
        let points: BTreeSet<i64> = (1..=9).filter(|v| html.contains(&format!("name=\"{}\" value=\"{v}\"", item.id))).collect();
        assert_eq!(points, (1..=5).collect(), "{}: the study's five points", item.id);
    }
    assert!(html.contains("Not at all") && html.contains("Completely"));
    let answers: Vec<(String, String)> = study.survey.items.iter().map(|i| (i.id.clone(), "3".to_string())).collect();
    let fields: Vec<(&str, &str)> = answers.iter().map(|(k, v)| (k.as_str(), v.as_str())).collect();
    assert_eq!(post_form(app, &token, "/study/survey", &fields).await, StatusCode::SEE_OTHER);
    let html = page(app, &token, "/study/complete").await;
    names_only_the_study("/study/complete", &html);
    condition
}

#[tokio::test]
async fn every_page_of_a_three_kind_study_names_its_kinds_and_scale_only() {
    let path = repo_file("tests/fixtures/three_kinds.toml");
    let app = spawn_app_with(|a| a.study = path).await;
    let consent = http().get(format!("{}/", app.base)).send().await.unwrap().text().await.unwrap();
    names_only_the_study("/", &consent);
    let mut seen: Vec<String> = Vec::new();
    for _ in 0..app.study.conditions.len() {
        seen.push(walk(&app).await);
    }
    seen.sort();
    assert_eq!(seen, ["both", "drawn", "sheet", "shown", "untaught"], "every teaching method's pages");
}

/// The scripts' words: kinds are named from the page's data block, never in a script.
#[tokio::test]
async fn the_participant_scripts_name_no_kind() {
    let app = spawn_app().await;
    for js in ["game.js", "player.js", "table.js", "teaching.js", "words.js"] {
        let body = http().get(format!("{}/static/js/{js}", app.base)).send().await.unwrap().text().await.unwrap();
        // Code only: the comments may give examples.
        let code: String = body.lines().filter(|l| !l.trim_start().starts_with("//") && !l.trim_start().starts_with('*') && !l.trim_start().starts_with("/*")).collect();
        for word in ["ducks", "legos", "a duck", "a lego", "\"s left"] {
            assert!(!code.contains(word), "{js} says {word:?}");
        }
    }
}
