//! The pages of the study proper: instructions, practice, each round's teaching, game and
//! strategy question, the questionnaire and the completion code.

use super::{PageMeta, cookie_participant, error_page, participant_at, points, render, script_json, step_url};
use crate::api::{Completion, TeachingMaterial};
use crate::app::games::PRACTICE;
use crate::app::questions::{answer_strategy, check_answers, finish, store_survey, strategy_options};
use crate::app::teaching::{PLAYER_GAP_MS, PLAYER_STEP_MS, material, read_teaching, shortest_play_ms};
use crate::app::{AppError, StudyVersion};
use crate::store::ParticipantRow;
use crate::study::bundle::DemonstrationJson;
use crate::study::plan::TeachingMethod;
use crate::study::words::{KindWords, kind_words, list};
use crate::study::{Position, Stage};
use crate::web::{AppState, round_param, same_origin};
use askama::Template;
use axum::extract::{Form, Path, State};
use axum::http::{HeaderMap, StatusCode};
use axum::response::{IntoResponse, Redirect, Response};
use serde::Serialize;
use serde_json::{Map, Value};
use std::sync::Arc;

/// `GET /study`: to the page of the current step (or to the consent page).
pub async fn home(State(state): State<Arc<AppState>>, headers: HeaderMap) -> Response {
    match cookie_participant(&state, &headers).await {
        Ok(Some(p)) => match step_url(&state, &p).await {
            Ok(url) => Redirect::to(&url).into_response(),
            Err(e) => error_page(&state, e),
        },
        Ok(None) => Redirect::to("/").into_response(),
        Err(e) => error_page(&state, e),
    }
}

fn in_round(stage: Stage, round: i64) -> impl Fn(Position) -> bool {
    move |pos| pos.stage == stage && pos.round as i64 == round
}

pub(super) fn kinds(v: &StudyVersion) -> Vec<String> {
    v.study.kinds.names().to_vec()
}

/// The study's kinds as the pages name and draw them (every page takes them from here).
pub(super) fn kind_views(v: &StudyVersion) -> Vec<KindView> {
    kind_words(&v.study.kinds).into_iter().enumerate().map(|(i, w)| KindView { label: w.label(), figure: figure(&w.kind, i), words: w }).collect()
}

/// A kind on a page: its words, its label and its figure.
pub struct KindView {
    pub words: KindWords,
    pub label: String,
    pub figure: String,
}

impl std::ops::Deref for KindView {
    type Target = KindWords;
    fn deref(&self) -> &KindWords {
        &self.words
    }
}

/// The figure of a kind in /static/img/figures.svg (as `CoteachTable.figureId` picks it).
fn figure(kind: &str, index: usize) -> String {
    match kind {
        "duck" | "lego" => kind.to_string(),
        _ => format!("kind{}", 2 + index % 2),
    }
}

/// A figure placed in an instruction picture.
pub struct Placed {
    pub figure: String,
    pub x: u32,
    pub y: u32,
    pub size: u32,
}

/// The instruction pictures drawn with the study's kinds: the table of screen 1 (two of each
/// kind, named under them), the two thoughts of screen 2 (the robot's of the second kind,
/// yours of the first) and the bump of screen 3 (over the first kind).
pub struct Pictures {
    pub table: Vec<Placed>,
    /// (x of the label's middle, the kind's plural)
    pub table_labels: Vec<(u32, String)>,
    pub table_label: String,
    pub robot_thinks: String,
    pub human_thinks: String,
    pub thoughts_label: String,
    pub bumped: String,
    pub bump_label: String,
}

pub(super) fn pictures(kinds: &[KindView]) -> Pictures {
    let n = kinds.len().max(1) as u32;
    let width = 304 / n;
    let size = 48.min(width.saturating_sub(24) / 2).max(12);
    let mut table = Vec::new();
    let mut table_labels = Vec::new();
    for (i, k) in kinds.iter().enumerate() {
        let middle = 8 + i as u32 * width + width / 2;
        let y = 74 + (48 - size) / 2;
        table.push(Placed { figure: k.figure.clone(), x: middle - size - 4, y, size });
        table.push(Placed { figure: k.figure.clone(), x: middle + 4, y, size });
        table_labels.push((middle, k.many.clone()));
    }
    let many: Vec<String> = kinds.iter().map(|k| k.many.clone()).collect();
    let first = &kinds[0];
    let second = kinds.get(1).unwrap_or(first);
    Pictures {
        table,
        table_labels,
        table_label: format!("A table with {}; the robot sits at the top, you at the bottom, each with a tray.", list(&many, "and")),
        robot_thinks: second.figure.clone(),
        human_thinks: first.figure.clone(),
        thoughts_label: format!("The robot thinks of {} while you think of {}; both choices are shown together.", second.a, first.a),
        bumped: first.figure.clone(),
        bump_label: format!("You and the robot reach for the same {} and bump; nobody gets it.", first.one),
    }
}

pub(super) fn rounds(p: &ParticipantRow) -> usize {
    p.rounds().len()
}

/// How the participant's condition teaches, as the instructions describe it.
pub(super) fn method(state: &AppState, p: &ParticipantRow) -> TeachingMethod {
    state.of(p).study.condition(&p.condition).map_or(TeachingMethod::ScoreSheet, |c| c.method)
}

// ---------------------------------------------------------------- instructions

/// A screen of the instructions, 1-based, as the templates compare it (through references).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Screen(pub u32);

impl Screen {
    pub fn is(&self, n: u32) -> bool {
        self.0 == n
    }
    /// Whether this screen comes after screen `n`.
    pub fn after(&self, n: u32) -> bool {
        n < self.0
    }
}

impl std::fmt::Display for Screen {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

pub const INSTRUCTION_SCREENS: u32 = crate::study::plan::INSTRUCTION_SECTIONS.len() as u32;

#[derive(Template)]
#[template(path = "participant/instructions.html")]
pub struct InstructionsPage {
    pub page: PageMeta,
    pub title: &'static str,
    pub screen: Screen,
    pub screens: u32,
    pub rounds: usize,
    /// Each round shows the score sheet / demonstrations (neither: the game straight away).
    pub sheet: bool,
    pub demonstrations: bool,
    pub prev: Option<String>,
    pub next: String,
    pub next_label: String,
    pub kinds: Vec<KindView>,
    pub pictures: Pictures,
}

pub async fn instructions(State(state): State<Arc<AppState>>, headers: HeaderMap, Path(screen): Path<String>) -> Response {
    let p = match participant_at(&state, &headers, |pos| matches!(pos.stage, Stage::Instructions | Stage::Practice)).await {
        Ok(p) => p,
        Err(r) => return r,
    };
    let screen = match screen.parse::<u32>() {
        Ok(n) if (1..=INSTRUCTION_SCREENS).contains(&n) => n,
        _ => return Redirect::to("/study/instructions/1").into_response(),
    };
    if p.stage == Stage::Instructions {
        shown(&state, &p).await;
    }
    let last = screen == INSTRUCTION_SCREENS;
    let t = InstructionsPage {
        page: PageMeta::new(&state, Some(&p), format!("How the game works ({screen} of {INSTRUCTION_SCREENS})"))
            .with_progress_within((screen - 1) as f64 / (INSTRUCTION_SCREENS + 1) as f64, state.of(&p).study.flow(rounds(&p))),
        title: crate::study::plan::INSTRUCTION_SECTIONS[screen as usize - 1].1,
        screen: Screen(screen),
        screens: INSTRUCTION_SCREENS,
        rounds: rounds(&p),
        sheet: method(&state, &p).shows_sheet(),
        demonstrations: method(&state, &p).shows_demonstrations(),
        prev: (screen > 1).then(|| format!("/study/instructions/{}", screen - 1)),
        next: if last { "/study/practice".into() } else { format!("/study/instructions/{}", screen + 1) },
        next_label: if last { "Start the practice game".into() } else { "Next".into() },
        pictures: pictures(&kind_views(state.of(&p))),
        kinds: kind_views(state.of(&p)),
    };
    render(StatusCode::OK, &t)
}

// ---------------------------------------------------------------- score sheet

pub struct SheetRow {
    pub figure: String,
    pub label: String,
    pub human: String,
    pub robot: String,
}

pub struct ScoreSheet {
    pub rows: Vec<SheetRow>,
    pub step_cost: String,
    /// Worked steps: (what happens, the sum written out).
    pub examples: Vec<(String, String)>,
}

fn score_sheet(state: &StudyVersion, material: &TeachingMaterial) -> Option<ScoreSheet> {
    let (rewards, step_cost) = material.sheet()?;
    let value = |who: &str, k: &str| {
        let per_kind = if who == "human" { &rewards.human } else { &rewards.robot };
        per_kind.get(k).copied().unwrap_or(0.0)
    };
    let kinds = kind_views(state);
    let rows = kinds
        .iter()
        .map(|k| SheetRow { label: k.label.clone(), figure: k.figure.clone(), human: points(value("human", &k.kind)), robot: points(value("robot", &k.kind)) })
        .collect();
    let cost = step_cost;
    let sum = |parts: &[f64]| {
        let total: f64 = parts.iter().sum();
        let written = parts.iter().map(|&x| points(x)).collect::<Vec<_>>().join(" ");
        if parts.len() > 1 { format!("{written} = {}", points(total)) } else { points(total) }
    };
    let mut examples = Vec::new();
    if let [a, b, ..] = kinds.as_slice() {
        examples.push((format!("You pick {}, the robot picks {}", a.a, b.a), sum(&[value("human", &a.kind), value("robot", &b.kind), cost])));
        examples.push((format!("You pick {}, the robot picks {}", b.a, a.a), sum(&[value("human", &b.kind), value("robot", &a.kind), cost])));
        examples.push((format!("You wait, the robot picks {}", a.a), sum(&[value("robot", &a.kind), cost])));
    }
    if let Some(a) = kinds.first() {
        examples.push((format!("You both reach for {}: a collision", a.a), sum(&[cost])));
    }
    Some(ScoreSheet { rows, step_cost: points(cost), examples })
}

// ---------------------------------------------------------------- teaching

#[derive(Template)]
#[template(path = "participant/teaching.html")]
pub struct TeachingPage {
    pub page: PageMeta,
    pub round_number: i64,
    pub rounds: usize,
    pub sheet: Option<ScoreSheet>,
    pub demonstrations: usize,
    pub data: String,
}

/// What the teaching page's script reads from its data block.
#[derive(Serialize)]
#[serde(rename_all = "camelCase")]
struct TeachingData<'a> {
    round: i64,
    rounds: usize,
    kinds: Vec<String>,
    /// How the page's sentences name each kind.
    kind_words: Vec<KindWords>,
    kind: &'static str,
    demonstrations: &'a [DemonstrationJson],
    viewed: Vec<i64>,
    /// The player's step and the pause after it at normal speed (the server times plays by them).
    step_ms: i64,
    gap_ms: i64,
    /// Per demonstration: the shortest a play may last on the server's clock to count.
    shortest_play_ms: Vec<i64>,
    start_api: String,
    viewed_api: String,
    plays_api: String,
    /// Where the page reports its first paint (the teaching stage's time starts there).
    painted_api: String,
    game_url: String,
}

/// Records that the page of the participant's current stage was shown (the stage's time on
/// the page starts there); a failure is logged and the page shown all the same.
pub(super) async fn shown(state: &AppState, p: &ParticipantRow) {
    if let Err(e) = state.store.page_shown(p.id, p.stage, p.round).await {
        tracing::warn!(error = %e, participant = %p.code, "the page's first showing was not recorded");
    }
}

pub async fn teaching(State(state): State<Arc<AppState>>, headers: HeaderMap, Path(round): Path<String>) -> Response {
    let Ok(round) = round_param(&round) else { return Redirect::to("/study").into_response() };
    let p = match participant_at(&state, &headers, in_round(Stage::Teaching, round)).await {
        Ok(p) => p,
        Err(r) => return r,
    };
    // Showing the score sheet is reading it, as the API's GET teaching records.
    let m = match read_teaching(&state, &p, round).await {
        Ok(m) => m,
        Err(e) => return error_page(&state, e),
    };
    let sheet = score_sheet(state.of(&p), &m);
    let viewed = match crate::app::teaching::watched(&state, &p, round).await {
        Ok(v) => v,
        Err(e) => return error_page(&state, e),
    };
    shown(&state, &p).await;
    let demonstrations = m.demonstrations().len();
    // Simulated participants go by their own clock; a person's plays by the server's.
    let shortest = |d: &DemonstrationJson| if p.simulated { 0 } else { shortest_play_ms(&state.of(&p).study, d.steps.len()) };
    let data = TeachingData {
        round,
        rounds: rounds(&p),
        kinds: kinds(state.of(&p)),
        kind_words: kind_views(state.of(&p)).into_iter().map(|k| k.words).collect(),
        kind: m.kind(),
        demonstrations: m.demonstrations(),
        viewed,
        step_ms: PLAYER_STEP_MS,
        gap_ms: PLAYER_GAP_MS,
        shortest_play_ms: m.demonstrations().iter().map(shortest).collect(),
        start_api: format!("/api/v1/rounds/{round}/game"),
        viewed_api: format!("/api/v1/rounds/{round}/teaching/viewed"),
        plays_api: format!("/api/v1/rounds/{round}/teaching/plays"),
        painted_api: format!("/api/v1/rounds/{round}/teaching/painted"),
        game_url: format!("/study/rounds/{round}/game"),
    };
    let title = match (sheet.is_some(), demonstrations > 0) {
        (_, true) => "Watch the robot",
        (true, false) => "The score sheet",
        (false, false) => "Ready to play",
    };
    let t = TeachingPage {
        page: PageMeta::new(&state, Some(&p), format!("Round {}: {title}", round + 1)),
        round_number: round + 1,
        rounds: rounds(&p),
        sheet,
        demonstrations,
        data: script_json(&data),
    };
    render(StatusCode::OK, &t)
}

// ---------------------------------------------------------------- games

#[derive(Template)]
#[template(path = "participant/game.html")]
pub struct GamePage {
    pub page: PageMeta,
    pub practice: bool,
    pub round_number: i64,
    pub rounds: usize,
    pub sheet: Option<ScoreSheet>,
    pub kinds: Vec<KindView>,
    pub data: String,
}

/// What the game page's script reads from its data block.
#[derive(Serialize)]
#[serde(rename_all = "camelCase")]
struct GameData {
    /// The practice's step cost, for the sentence that explains its score.
    step_cost: Option<f64>,
    practice: bool,
    round: Option<i64>,
    rounds: usize,
    kinds: Vec<String>,
    /// How the page's sentences name each kind.
    kind_words: Vec<KindWords>,
    api: String,
    next: &'static str,
}

fn game_page(state: &AppState, p: &ParticipantRow, round: i64) -> Response {
    let practice = round == PRACTICE;
    let sheet = if practice {
        None
    } else {
        match material(state, p, round) {
            Ok(m) => score_sheet(state.of(p), &m),
            Err(e) => return error_page(state, e),
        }
    };
    let api = if practice { "/api/v1/practice/game".to_string() } else { format!("/api/v1/rounds/{round}/game") };
    let data = GameData {
        step_cost: practice.then(|| state.of(p).study.practice.weights.step_cost()),
        practice,
        round: (!practice).then_some(round),
        rounds: rounds(p),
        kinds: kinds(state.of(p)),
        kind_words: kind_views(state.of(p)).into_iter().map(|k| k.words).collect(),
        api,
        next: "/study",
    };
    let kinds = kind_views(state.of(p));
    let title = if practice { "Practice game".to_string() } else { format!("Round {}: the game", round + 1) };
    let mut page = PageMeta::new(state, Some(p), title);
    if practice {
        page = page.with_progress_within(INSTRUCTION_SCREENS as f64 / (INSTRUCTION_SCREENS + 1) as f64, state.of(p).study.flow(rounds(p)));
    }
    let t = GamePage { page, practice, round_number: round + 1, rounds: rounds(p), sheet, kinds, data: script_json(&data) };
    render(StatusCode::OK, &t)
}

pub async fn practice(State(state): State<Arc<AppState>>, headers: HeaderMap) -> Response {
    // At the instructions too: the page's start of the practice game moves the participant on.
    match participant_at(&state, &headers, |pos| matches!(pos.stage, Stage::Instructions | Stage::Practice)).await {
        Ok(p) => game_page(&state, &p, PRACTICE),
        Err(r) => r,
    }
}

pub async fn game(State(state): State<Arc<AppState>>, headers: HeaderMap, Path(round): Path<String>) -> Response {
    let Ok(round) = round_param(&round) else { return Redirect::to("/study").into_response() };
    match participant_at(&state, &headers, in_round(Stage::Game, round)).await {
        Ok(p) => {
            shown(&state, &p).await;
            game_page(&state, &p, round)
        }
        Err(r) => r,
    }
}

// ---------------------------------------------------------------- strategy

#[derive(Template)]
#[template(path = "participant/strategy.html")]
pub struct StrategyPage {
    pub page: PageMeta,
    pub round: i64,
    pub round_number: i64,
    pub rounds: usize,
    pub question: &'static str,
    pub options: Vec<(String, String)>,
    pub error: Option<String>,
}

fn strategy_page(state: &AppState, p: &ParticipantRow, round: i64, error: Option<String>) -> StrategyPage {
    StrategyPage {
        page: PageMeta::new(state, Some(p), format!("Round {}: your impression", round + 1)),
        round,
        round_number: round + 1,
        rounds: rounds(p),
        question: crate::app::questions::strategy_wording(state, p),
        options: strategy_options(state, p),
        error,
    }
}

pub async fn strategy(State(state): State<Arc<AppState>>, headers: HeaderMap, Path(round): Path<String>) -> Response {
    let Ok(round) = round_param(&round) else { return Redirect::to("/study").into_response() };
    match participant_at(&state, &headers, in_round(Stage::Strategy, round)).await {
        Ok(p) => {
            shown(&state, &p).await;
            render(StatusCode::OK, &strategy_page(&state, &p, round, None))
        }
        Err(r) => r,
    }
}

/// A second answer to a strategy question already answered (a page left open in another
/// tab, or sent twice): the participant is told that the first one was kept.
async fn answered_already(state: &AppState, headers: &HeaderMap, round: i64) -> Option<Response> {
    let p = cookie_participant(state, headers).await.ok()??;
    let answers = state.store.strategy_answers_of(p.id).await.ok()?;
    answers.iter().any(|a| a.round == round).then(|| {
        let heading = format!("Round {}: you had answered this question already", round + 1);
        let t = super::ErrorPage {
            page: PageMeta::new(state, Some(&p), heading.clone()),
            heading,
            message: "Your first answer to this question (perhaps in another tab or window) is the one kept; this second answer was not saved. The study goes on where you are."
                .into(),
        };
        render(StatusCode::CONFLICT, &t)
    })
}

pub async fn strategy_submit(State(state): State<Arc<AppState>>, headers: HeaderMap, Path(round): Path<String>, Form(f): Form<Vec<(String, String)>>) -> Response {
    let Ok(round) = round_param(&round) else { return Redirect::to("/study").into_response() };
    let p = match participant_at(&state, &headers, in_round(Stage::Strategy, round)).await {
        Ok(p) => p,
        Err(r) => return answered_already(&state, &headers, round).await.unwrap_or(r),
    };
    if let Err(e) = same_origin(&headers) {
        return error_page(&state, e);
    }
    let Some(choice) = f.iter().find(|(k, _)| k == "choice").map(|(_, v)| v.clone()) else {
        return render(StatusCode::UNPROCESSABLE_ENTITY, &strategy_page(&state, &p, round, Some("Please choose one of the answers.".into())));
    };
    match answer_strategy(&state, &p, round, &choice).await {
        Ok(()) => Redirect::to("/study").into_response(),
        Err(AppError::Invalid { .. }) => render(StatusCode::UNPROCESSABLE_ENTITY, &strategy_page(&state, &p, round, Some("Please choose one of the answers.".into()))),
        Err(e @ AppError::WrongStage(_)) => match answered_already(&state, &headers, round).await {
            Some(r) => r,
            None => error_page(&state, e),
        },
        Err(e) => error_page(&state, e),
    }
}

// ---------------------------------------------------------------- questionnaire

pub struct SurveyChoice {
    pub value: i64,
    pub checked: bool,
}

pub struct SurveyQuestion {
    pub id: String,
    pub number: usize,
    pub text: String,
    pub choices: Vec<SurveyChoice>,
    pub missing: bool,
}

pub struct SurveyGroup {
    pub number: usize,
    pub questions: Vec<SurveyQuestion>,
}

#[derive(Template)]
#[template(path = "participant/survey.html")]
pub struct SurveyPage {
    pub page: PageMeta,
    pub groups: Vec<SurveyGroup>,
    pub group_count: usize,
    pub item_count: usize,
    pub min_label: String,
    pub max_label: String,
    pub storage_key: String,
    pub error: Option<String>,
}

fn survey_page(state: &AppState, p: &ParticipantRow, order: &[String], given: Option<&Map<String, Value>>, error: Option<String>) -> SurveyPage {
    let sv = &state.of(p).study.survey;
    // The items in this participant's order, in parts as large as the scales (so the page
    // keeps its rhythm) but not grouped by scale; the attention items, which belong to no
    // scale, make the last part longer.
    let mut items: Vec<&crate::study::SurveyItem> = order.iter().filter_map(|id| sv.items.iter().find(|i| &i.id == id)).collect();
    for i in &sv.items {
        if !items.iter().any(|x| x.id == i.id) {
            items.push(i);
        }
    }
    let mut sizes: Vec<usize> = sv.scales().iter().map(|s| sv.items.iter().filter(|i| !i.is_attention() && &i.scale == s).count()).collect();
    if let Some(last) = sizes.last_mut() {
        *last += sv.items.iter().filter(|i| i.is_attention()).count();
    }
    let mut groups: Vec<SurveyGroup> = Vec::new();
    let mut number = 0;
    let mut rest = items.into_iter();
    for size in sizes {
        let questions = rest
            .by_ref()
            .take(size)
            .map(|i| {
                number += 1;
                let value = given.and_then(|g| g.get(&i.id)).and_then(Value::as_i64);
                SurveyQuestion {
                    id: i.id.clone(),
                    number,
                    text: i.text.clone(),
                    choices: (sv.min..=sv.max).map(|v| SurveyChoice { value: v, checked: value == Some(v) }).collect(),
                    missing: given.is_some() && value.is_none(),
                }
            })
            .collect();
        groups.push(SurveyGroup { number: groups.len() + 1, questions });
    }
    SurveyPage {
        page: PageMeta::new(state, Some(p), "Questionnaire"),
        group_count: groups.len(),
        groups,
        item_count: sv.items.len(),
        min_label: sv.min_label.clone(),
        max_label: sv.max_label.clone(),
        storage_key: format!("coteach-survey-{}", p.code),
        error,
    }
}

pub async fn survey(State(state): State<Arc<AppState>>, headers: HeaderMap) -> Response {
    let p = match participant_at(&state, &headers, |pos| pos.stage == Stage::Survey).await {
        Ok(p) => p,
        Err(r) => return r,
    };
    shown(&state, &p).await;
    match crate::app::questions::item_order(&state, &p).await {
        Ok(order) => render(StatusCode::OK, &survey_page(&state, &p, &order, None, None)),
        Err(e) => error_page(&state, e),
    }
}

pub async fn survey_submit(State(state): State<Arc<AppState>>, headers: HeaderMap, Form(f): Form<Vec<(String, String)>>) -> Response {
    let p = match participant_at(&state, &headers, |pos| pos.stage == Stage::Survey).await {
        Ok(p) => p,
        Err(r) => return r,
    };
    if let Err(e) = same_origin(&headers) {
        return error_page(&state, e);
    }
    let items = &state.of(&p).study.survey.items;
    let answers: Map<String, Value> =
        f.into_iter().filter(|(k, _)| items.iter().any(|i| &i.id == k)).filter_map(|(k, v)| v.trim().parse::<i64>().ok().map(|n| (k, Value::from(n)))).collect();
    match check_answers(state.of(&p), &answers) {
        Ok(checked) => match store_survey(&state, &p, &checked).await {
            Ok(()) => Redirect::to("/study").into_response(),
            Err(e) => error_page(&state, e),
        },
        Err(_) => {
            let missing = items
                .iter()
                .filter(|i| !answers.get(&i.id).and_then(Value::as_i64).is_some_and(|v| (state.of(&p).study.survey.min..=state.of(&p).study.survey.max).contains(&v)))
                .count();
            let msg = format!("Please answer every statement: {missing} still without an answer (marked below).");
            let valid: Map<String, Value> =
                answers.into_iter().filter(|(_, v)| v.as_i64().is_some_and(|v| (state.of(&p).study.survey.min..=state.of(&p).study.survey.max).contains(&v))).collect();
            let order = match crate::app::questions::item_order(&state, &p).await {
                Ok(o) => o,
                Err(e) => return error_page(&state, e),
            };
            render(StatusCode::UNPROCESSABLE_ENTITY, &survey_page(&state, &p, &order, Some(&valid), Some(msg)))
        }
    }
}

// ---------------------------------------------------------------- completion

#[derive(Template)]
#[template(path = "participant/complete.html")]
pub struct CompletePage {
    pub page: PageMeta,
    pub code: String,
    pub redirect_url: Option<String>,
    pub debrief: Vec<String>,
    /// Seconds before the next person's consent page, on a lab computer.
    pub lab_countdown: Option<u32>,
}

/// Seconds a lab computer shows the completion page before the next person's consent page.
pub const LAB_COUNTDOWN_SECONDS: u32 = 30;

/// Arriving here at the completion step completes the study; afterwards it shows the code.
/// The page waits for the participant to leave (no automatic return to the platform: the
/// debrief takes longer to read than any countdown a page could guess).
pub async fn complete(State(state): State<Arc<AppState>>, headers: HeaderMap) -> Response {
    let p = match participant_at(&state, &headers, |pos| matches!(pos.stage, Stage::Completion | Stage::Done)).await {
        Ok(p) => p,
        Err(r) => return r,
    };
    let (code, redirect_url) = match (&p.completion_code, Some(p.stage)) {
        (Some(c), Some(Stage::Done)) => (c.clone(), state.of(&p).study.completion_url.as_ref().map(|u| u.replace("{code}", c))),
        _ => match finish(&state, &p).await {
            Ok(Completion { completion_code, redirect_url }) => (completion_code, redirect_url),
            Err(e) => return error_page(&state, e),
        },
    };
    let p = match crate::app::enrolment::participant_now(&state, &p).await {
        Ok(p) => p,
        _ => p,
    };
    let debrief = super::consent::paragraphs(&state.of(&p).study.debrief);
    let t = CompletePage {
        page: PageMeta::new(&state, Some(&p), "Thank you!"),
        code,
        redirect_url,
        debrief,
        lab_countdown: state.of(&p).study.lab_mode.then_some(LAB_COUNTDOWN_SECONDS),
    };
    let r = render(StatusCode::OK, &t);
    if state.of(&p).study.lab_mode {
        // The next person at this computer starts afresh: the session ends with this page.
        let clear = crate::web::auth::set_cookie(crate::web::auth::PARTICIPANT_COOKIE, "", state.secure_cookies, 0);
        return ([(axum::http::header::SET_COOKIE, clear)], r).into_response();
    }
    r
}
