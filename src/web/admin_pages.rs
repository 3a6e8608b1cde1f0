//! The experimenter's pages: login, dashboard with the paper's figures, teaching sets,
//! participants with replays, analysis. Server-rendered; charts are SVG drawn here.

use super::AppState;
use super::auth::{ADMIN_COOKIE, AdminCheck, admin_check, cookie, is_admin_token};
use super::charts::{Bar, Series, bars, lines};
use super::error::{ApiError, ApiResult};
use super::limits::ClientIp;
use crate::analysis::descriptive::Descriptive;
use crate::analysis::results::{AttritionRow, Hypothesis, PartialParticipant, Results};
use crate::api::{Exclusion, LiveMonitor, TurnDetail};
use crate::app::admin::{FilterQuery, delete_participant, filtered_participants, participant_detail, set_exclusion, status, switch_phase};
use crate::app::monitor::{idle_for, live_monitor};
use crate::store::minutes_ago;
use crate::study::bundle::{DemonstrationJson, StepJson};
use askama::Template;
use askama_web::WebTemplate;
use axum::Router;
use axum::extract::{Form, Path, Query, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Redirect, Response};
use axum::routing::{get, post};
use serde::Deserialize;
use serde_json::Value;
use std::sync::Arc;

pub fn router() -> Router<Arc<AppState>> {
    Router::new()
        .route("/admin/login", get(login_page).post(login))
        .route("/admin/logout", post(logout))
        .route("/admin", get(dashboard))
        .route("/admin/teaching", get(teaching))
        .route("/admin/participants", get(participants))
        .route("/admin/participants/{code}", get(participant))
        .route("/admin/participants/{code}/exclusion", post(exclusion))
        .route("/admin/participants/{code}/delete", get(delete_page).post(delete))
        .route("/admin/phase", post(phase))
        .route("/admin/analysis", get(analysis))
}

/// The experimenter on a page for people: a stranger is sent to the login page instead of
/// answering 401; an address past its limit of wrong tokens gets 429.
pub struct AdminPage;

impl axum::extract::FromRequestParts<Arc<AppState>> for AdminPage {
    type Rejection = Response;

    async fn from_request_parts(parts: &mut axum::http::request::Parts, s: &Arc<AppState>) -> Result<Self, Self::Rejection> {
        match admin_check(parts, s).await.map_err(IntoResponse::into_response)? {
            AdminCheck::Admin => Ok(AdminPage),
            AdminCheck::Limited(wait) => Err(ApiError::too_many("too many wrong admin tokens from this address; wait for the end of the minute", wait).into_response()),
            AdminCheck::Stranger => Err(Redirect::to(&format!("/admin/login?next={}", url_escape(parts.uri.path()))).into_response()),
        }
    }
}

fn url_escape(s: &str) -> String {
    s.bytes()
        .map(|b| match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'/' | b'-' | b'_' | b'.' => (b as char).to_string(),
            _ => format!("%{b:02X}"),
        })
        .collect()
}

/// Only same-site paths are followed after login (no open redirect, no header injection):
/// one leading `/` (not `//`), no scheme, no backslash, visible ASCII only; anything else
/// goes to the dashboard.
fn safe_next(next: Option<&str>) -> String {
    match next {
        Some(n) if n.starts_with('/') && !n.starts_with("//") && !n.contains("://") && !n.contains('\\') && n.len() <= 2048 && n.bytes().all(|b| (0x21..0x7f).contains(&b)) => {
            n.to_string()
        }
        _ => "/admin".into(),
    }
}

fn fmt(x: Option<f64>, digits: usize) -> String {
    x.map(|v| format!("{v:.digits$}")).unwrap_or_else(|| "–".into())
}

#[derive(Template, WebTemplate)]
#[template(path = "admin/login.html")]
struct LoginPage {
    title: String,
    next: String,
    error: Option<String>,
}

#[derive(Deserialize)]
struct NextQuery {
    next: Option<String>,
}

async fn login_page(State(s): State<Arc<AppState>>, Query(q): Query<NextQuery>) -> LoginPage {
    LoginPage { title: s.study.title.clone(), next: safe_next(q.next.as_deref()), error: None }
}

#[derive(Deserialize)]
struct LoginForm {
    token: String,
    next: Option<String>,
}

async fn login(State(s): State<Arc<AppState>>, ClientIp(ip): ClientIp, headers: HeaderMap, Form(f): Form<LoginForm>) -> Response {
    let page =
        |error: &str, status: StatusCode| (status, LoginPage { title: s.study.title.clone(), next: safe_next(f.next.as_deref()), error: Some(error.into()) }).into_response();
    if let Err(e) = super::same_origin(&headers) {
        return e.into_response();
    }
    if let Some(Err(wait)) = ip.map(|ip| s.limits.admin_login.check(ip)) {
        return super::pages::with_retry_after(page("Too many wrong tokens from this address. Wait a minute and try again.", StatusCode::TOO_MANY_REQUESTS), wait);
    }
    if !is_admin_token(f.token.trim(), &s) {
        tracing::warn!("failed admin login");
        if let Some(ip) = ip {
            s.limits.admin_login.wrong(ip);
        }
        return page("That is not the admin token.", StatusCode::UNAUTHORIZED);
    }
    // The cookie holds a session id, never the token: logout revokes it.
    let id = match crate::app::sessions::start_admin_session(&s).await {
        Ok(id) => id,
        Err(e) => return ApiError::from(e).into_response(),
    };
    // A browser-session cookie: the server's sliding 12 h expiry decides how long it works.
    let cookie = format!("{ADMIN_COOKIE}={id}; Path=/; HttpOnly; SameSite=Strict{}", if s.secure_cookies { "; Secure" } else { "" });
    ([(header::SET_COOKIE, cookie)], Redirect::to(&safe_next(f.next.as_deref()))).into_response()
}

async fn logout(State(s): State<Arc<AppState>>, headers: HeaderMap) -> Response {
    if let Err(e) = super::same_origin(&headers) {
        return e.into_response();
    }
    if let Some(id) = cookie(&headers, ADMIN_COOKIE)
        && let Err(e) = crate::app::sessions::end_admin_session(&s, &id).await
    {
        return ApiError::from(e).into_response();
    }
    ([(header::SET_COOKIE, format!("{ADMIN_COOKIE}=; Path=/; HttpOnly; SameSite=Strict; Max-Age=0"))], Redirect::to("/admin/login")).into_response()
}

struct EnrolmentRow {
    condition: String,
    complexity: String,
    total: u64,
    active: u64,
    completed: u64,
    abandoned: u64,
    excluded: u64,
    simulated: u64,
    stages: String,
}

struct FigureRow {
    label: String,
    n: usize,
    mean: String,
    se: String,
    ci: String,
}

impl FigureRow {
    fn of(label: String, d: &Descriptive) -> Self {
        let ci = match (d.ci_low, d.ci_high) {
            (Some(l), Some(h)) => format!("[{l:.3}, {h:.3}]"),
            _ => "–".into(),
        };
        FigureRow { label, n: d.n, mean: fmt(d.mean, 3), se: fmt(d.se, 3), ci }
    }
}

struct Figure {
    svg: String,
    rows: Vec<FigureRow>,
}

struct ParetoTable {
    configuration: String,
    svg: String,
    rows: Vec<(u8, usize, usize, usize, usize, String)>,
}

#[derive(Template, WebTemplate)]
#[template(path = "admin/dashboard.html")]
struct DashboardPage {
    title: String,
    simulated: String,
    enrolment: Vec<EnrolmentRow>,
    balance_spread: u64,
    active_window: u32,
    figures: Vec<Figure>,
    scale_figures: Vec<Figure>,
    pareto: Vec<ParetoTable>,
    n: usize,
    /// The study's phase for new people (pilot or live).
    phase: String,
    /// The phase shown ("" for the default: everyone but pilots).
    phase_shown: String,
    /// The version shown ("" for the current one, "all", or a fingerprint).
    version_shown: String,
    /// Registered versions: short fingerprint, full fingerprint, registered at, participants, current.
    versions: Vec<(String, String, String, i64, bool)>,
    exports: Vec<ExportLink>,
    live: LiveMonitor,
    live_rows: Vec<LiveRow>,
}

/// A row of the live monitor as the page shows it.
struct LiveRow {
    code: String,
    condition: String,
    stage: String,
    round: String,
    idle_for: String,
    idle: bool,
    simulated: bool,
    excluded: bool,
}

fn live_rows(m: &LiveMonitor) -> Vec<LiveRow> {
    m.participants
        .iter()
        .map(|p| LiveRow {
            code: p.participant_id.clone(),
            condition: p.condition.clone(),
            stage: p.stage.clone(),
            round: p.round.map(|r| (r + 1).to_string()).unwrap_or_default(),
            idle_for: idle_for(p.seconds_since_last_action),
            idle: p.idle,
            simulated: p.simulated,
            excluded: p.excluded,
        })
        .collect()
}

/// A download on the dashboard, under the same filter as the page's statistics.
struct ExportLink {
    href: String,
    name: &'static str,
    note: &'static str,
}

/// The dashboard's filter as the exports take it: the participants (people, bots) and the
/// study version shown. Exports hold every phase, in their `phase` column.
fn export_query(simulated: &str, version: Option<&str>) -> String {
    match version.filter(|v| !v.is_empty() && v.chars().all(|c| c.is_ascii_alphanumeric())) {
        Some(v) => format!("simulated={simulated}&version={v}"),
        None => format!("simulated={simulated}"),
    }
}

fn export_links(query: &str) -> Vec<ExportLink> {
    use crate::export::{Table, ZIP_NAME, datapackage};
    let link = |name: &'static str, note: &'static str| ExportLink { href: format!("/admin/export/{name}?{query}"), name, note };
    let mut v: Vec<ExportLink> = Table::ANALYSIS.iter().map(|t| link(t.file_name(), "")).collect();
    v.push(link(datapackage::FILE_NAME, "the codebook as a Frictionless Data Package: every column's type and factor levels"));
    v.push(link(ZIP_NAME, "all of the above with analysis.py and analysis.R"));
    for t in Table::CONFIDENTIAL {
        v.push(link(t.file_name(), "CONFIDENTIAL: recruiting-platform ids, for paying participants only; keep apart from the data"));
    }
    v
}

fn figure(title: &str, y_label: &str, rows: Vec<(String, Descriptive)>, y_min: f64, y_max: f64) -> Figure {
    let bars_data: Vec<Bar> = rows.iter().map(|(l, d)| Bar { label: l.clone(), mean: d.mean, ci: d.ci_low.zip(d.ci_high), n: d.n }).collect();
    Figure { svg: bars(title, y_label, &bars_data, y_min, y_max), rows: rows.iter().map(|(label, d)| FigureRow::of(label.clone(), d)).collect() }
}

fn figures(s: &AppState, r: &Results) -> (Vec<Figure>, Vec<Figure>) {
    let main = vec![
        figure(
            "Fig. 4: performance ratio by condition (mean, 95% CI)",
            "team score / optimal",
            r.conditions.iter().map(|c| (c.condition.clone(), c.performance_ratio)).collect(),
            0.0,
            1.0,
        ),
        figure(
            "Fig. 5: strategy identification accuracy (mean, 95% CI)",
            "share correct",
            r.conditions.iter().map(|c| (c.condition.clone(), c.strategy_accuracy)).collect(),
            0.0,
            1.0,
        ),
    ];
    let scales = s
        .study
        .survey
        .scales()
        .iter()
        .map(|scale| {
            let rows = r
                .conditions
                .iter()
                .map(|c| (c.condition.clone(), c.scales.iter().find(|(n, _)| n == scale).map(|x| x.1).unwrap_or(crate::analysis::descriptive::describe(&[]))))
                .collect();
            figure(
                &format!("Fig. 6: {} (reverse items scored)", scale.replace('_', " ")),
                &format!("{}-{} scale", s.study.survey.min, s.study.survey.max),
                rows,
                s.study.survey.min as f64,
                s.study.survey.max as f64,
            )
        })
        .collect();
    (main, scales)
}

fn pareto(s: &AppState) -> Vec<ParetoTable> {
    s.bundle
        .configurations
        .iter()
        .map(|c| {
            let series = vec![
                Series { label: "teaching-set length".into(), points: c.pareto.iter().map(|p| (p.k as f64, p.length as f64)).collect() },
                Series { label: "demonstrated steps".into(), points: c.pareto.iter().map(|p| (p.k as f64, p.steps as f64)).collect() },
            ];
            ParetoTable {
                configuration: c.name.clone(),
                svg: lines(&format!("Fig. 2: {}", c.name), "complexity k (objects per kind at most)", "count", &series),
                rows: c.pareto.iter().map(|p| (p.k, p.length, p.steps, p.target, p.uncovered, format!("{:.3}", p.loss_max))).collect(),
            }
        })
        .collect()
}

async fn dashboard(State(s): State<Arc<AppState>>, _: AdminPage, Query(q): Query<FilterQuery>) -> Result<Response, Response> {
    let inner = async {
        let filter = q.simulated();
        let f = crate::app::figures::figures(&s, crate::app::figures::FigureKey::of(&q)).await?;
        let (summary, r) = (&f.summary, &f.results);
        let phase = s.store.phase().await?.as_str().to_string();
        let versions = s
            .store
            .versions()
            .await?
            .into_iter()
            .map(|v| (crate::study::version::short(&v.fingerprint).to_string(), v.fingerprint.clone(), v.registered_at, v.participants, v.fingerprint == s.version))
            .collect();
        let enrolment = summary
            .conditions
            .iter()
            .map(|c| EnrolmentRow {
                condition: c.condition.clone(),
                complexity: c.complexity.map(|k| format!("k = {k}")).unwrap_or_else(|| "score sheet".into()),
                total: c.total as u64,
                active: c.active as u64,
                completed: c.completed as u64,
                abandoned: c.abandoned as u64,
                excluded: c.excluded as u64,
                simulated: c.simulated as u64,
                stages: c.by_stage.iter().map(|(k, v)| format!("{k} {v}")).collect::<Vec<_>>().join(" · "),
            })
            .collect();
        let (figures, scale_figures) = figures(&s, r);
        let live = live_monitor(&s).await?;
        ApiResult::Ok(DashboardPage {
            title: s.study.title.clone(),
            simulated: filter.as_str().into(),
            enrolment,
            balance_spread: summary.balance.spread as u64,
            active_window: s.study.active_window_minutes,
            figures,
            scale_figures,
            pareto: pareto(&s),
            n: r.n,
            phase,
            phase_shown: q.phase.clone().unwrap_or_default(),
            version_shown: q.version.clone().unwrap_or_default(),
            versions,
            exports: export_links(&export_query(filter.as_str(), q.version.as_deref())),
            live_rows: live_rows(&live),
            live,
        })
    };
    inner.await.map(IntoResponse::into_response).map_err(IntoResponse::into_response)
}

struct TeachingCell {
    configuration: String,
    condition: String,
    k: u8,
    demonstrations: usize,
    steps: usize,
    target: usize,
    uncovered: usize,
    greedy: usize,
    added: usize,
    exact: String,
    loss_mean: String,
    loss_max: String,
    game_loss_max: String,
    learner: String,
    json: String,
}

#[derive(Template, WebTemplate)]
#[template(path = "admin/teaching.html")]
struct TeachingPage {
    title: String,
    kinds_json: String,
    cells: Vec<TeachingCell>,
    sheets: Vec<(String, String, String, String)>,
    /// Teaching sets that lose reward, served only because the study file accepts it.
    loss_warnings: Vec<String>,
}

async fn teaching(State(s): State<Arc<AppState>>, _: AdminPage) -> Result<TeachingPage, Response> {
    let mut cells = Vec::new();
    for cfg in &s.study.configurations {
        for cond in s.study.conditions.iter().filter(|c| !c.is_explicit()) {
            let Some(k) = cond.complexity() else { continue };
            let Some(l) = s.bundle.level(&cfg.name, k) else { continue };
            cells.push(TeachingCell {
                configuration: cfg.name.clone(),
                condition: cond.name.clone(),
                k,
                demonstrations: l.demonstrations.len(),
                steps: l.demonstrated_steps,
                target: l.target,
                uncovered: l.uncovered,
                greedy: l.greedy,
                added: l.added,
                exact: l.exact_minimum.map(|e| e.to_string()).unwrap_or_else(|| "not searched".into()),
                loss_mean: format!("{:.4}", l.loss_mean),
                loss_max: format!("{:.4}", l.loss_max),
                game_loss_max: format!("{:.4}", l.game_loss_max),
                learner: l.learner_weights.iter().map(|w| format!("{w:.3}")).collect::<Vec<_>>().join(", ")
                    + &if l.learner_slack > 0.0 { format!(" (soft margin, slack {:.3})", l.learner_slack) } else { String::new() },
                json: serde_json::to_string(&l.demonstrations).unwrap_or_default().replace("</", "<\\/"),
            });
        }
    }
    let kinds = &s.study.kinds;
    let sheets = s
        .study
        .configurations
        .iter()
        .map(|c| {
            let per = |f: &dyn Fn(usize) -> f64| kinds.names().iter().enumerate().map(|(i, k)| format!("{k} {}", f(i))).collect::<Vec<_>>().join(", ");
            (c.name.clone(), per(&|i| c.weights.human(i)), per(&|i| c.weights.robot(i)), c.weights.step_cost().to_string())
        })
        .collect();
    // The server started, so every loss left here was accepted by the study file.
    let loss_warnings = crate::study::bundle::check_teaching_loss(&s.study, &s.bundle).unwrap_or_else(|e| e.losses).iter().map(|l| l.to_string()).collect();
    Ok(TeachingPage { title: s.study.title.clone(), kinds_json: serde_json::to_string(kinds.names()).unwrap_or_default(), cells, sheets, loss_warnings })
}

struct ListRow {
    code: String,
    condition: String,
    stage: String,
    status: String,
    excluded: bool,
    reason: String,
    simulated: bool,
    created_at: String,
}

#[derive(Template, WebTemplate)]
#[template(path = "admin/participants.html")]
struct ParticipantsPage {
    title: String,
    rows: Vec<ListRow>,
    conditions: Vec<String>,
    condition: String,
    stage: String,
    excluded: String,
    simulated: String,
}

async fn participants(State(s): State<Arc<AppState>>, _: AdminPage, Query(q): Query<FilterQuery>) -> Result<Response, Response> {
    let since = minutes_ago(s.study.active_window_minutes);
    let list = filtered_participants(&s, &q).await.map_err(|e| ApiError::from(e).into_response())?;
    let rows = list
        .iter()
        .map(|p| ListRow {
            code: p.code.clone(),
            condition: p.condition.clone(),
            stage: if p.stage.has_round() { format!("{} (round {})", p.stage.as_str(), p.round) } else { p.stage.as_str().to_string() },
            status: status(p, &since).into(),
            excluded: p.excluded,
            reason: p.exclusion_reason.clone().unwrap_or_default(),
            simulated: p.simulated,
            created_at: p.created_at.clone(),
        })
        .collect();
    Ok(ParticipantsPage {
        title: s.study.title.clone(),
        rows,
        conditions: s.study.conditions.iter().map(|c| c.name.clone()).collect(),
        condition: q.condition.clone().unwrap_or_default(),
        stage: q.stage.clone().unwrap_or_default(),
        excluded: q.excluded.clone().unwrap_or_default(),
        simulated: q.simulated.clone().unwrap_or_else(|| "include".into()),
    }
    .into_response())
}

struct TurnView {
    turn: i64,
    counts: String,
    steps_left: i64,
    human: String,
    robot: String,
    optimal: String,
    human_ok: bool,
    collision: bool,
    reward: String,
    score: String,
    decision: String,
}

struct GameView {
    title: String,
    score: String,
    optimal: String,
    ratio: String,
    fluency: String,
    turns: Vec<TurnView>,
    replay_json: String,
}

#[derive(Template, WebTemplate)]
#[template(path = "admin/participant.html")]
struct ParticipantPage {
    title: String,
    kinds_json: String,
    code: String,
    condition: String,
    stage: String,
    status: String,
    simulated: bool,
    excluded: bool,
    reason: String,
    created_at: String,
    completed_at: String,
    demographics: String,
    rounds: String,
    games: Vec<GameView>,
    strategy: Vec<(i64, String, String, bool)>,
    survey: Vec<(String, String, String, i64, i64, bool)>,
}

async fn participant(State(s): State<Arc<AppState>>, _: AdminPage, Path(code): Path<String>) -> Result<Response, Response> {
    let d = participant_detail(&s, &code).await.map_err(|e| ApiError::from(e).into_response())?;
    let num = |v: Option<f64>| v.map(|x| format!("{}", (x * 1000.0).round() / 1000.0)).unwrap_or_else(|| "–".into());
    let games = d
        .games
        .iter()
        .map(|g| {
            let f = &g.fluency;
            let counts_of = |t: &TurnDetail| t.counts.iter().map(|(k, v)| format!("{k} {v}")).collect::<Vec<_>>().join(", ");
            let turns: Vec<TurnView> = g
                .turns
                .iter()
                .map(|t| TurnView {
                    turn: t.turn,
                    counts: counts_of(t),
                    steps_left: t.steps_left,
                    human: t.human.clone(),
                    robot: t.robot.clone(),
                    optimal: format!("{} / {}", t.optimal_human.as_deref().unwrap_or(""), t.optimal_robot.as_deref().unwrap_or("")),
                    human_ok: Some(&t.human) == t.optimal_human.as_ref(),
                    collision: t.collision,
                    reward: num(Some(t.reward)),
                    score: num(Some(t.score)),
                    decision: t.decision_ms.map(|m| format!("{:.0} ms", m)).unwrap_or_else(|| "–".into()),
                })
                .collect();
            // The replay uses the demonstration player: a game is a demonstration of what happened.
            let per_kind = |t: &TurnDetail| t.counts.iter().map(|(k, v)| (k.to_string(), Value::from(*v))).collect();
            let replay = g.turns.first().map(|first| {
                vec![DemonstrationJson {
                    counts: per_kind(first),
                    horizon: first.steps_left as u32,
                    steps: g
                        .turns
                        .iter()
                        .map(|t| StepJson {
                            counts: per_kind(t),
                            steps_left: t.steps_left as u32,
                            human: t.human.clone(),
                            robot: t.robot.clone(),
                            collision: t.collision,
                            reward: t.reward,
                            score: t.score,
                        })
                        .collect(),
                }]
            });
            GameView {
                title: if g.practice { "Practice game".into() } else { format!("Round {}: {}", g.round.unwrap_or(0), g.configuration) },
                score: num(Some(g.score)),
                optimal: num(Some(g.optimal_score)),
                ratio: num(g.performance_ratio),
                fluency: format!(
                    "human idle {} · robot idle {} · concurrent {} · collisions {} · mean decision {}",
                    num(f.human_idle_share),
                    num(f.robot_idle_share),
                    num(f.concurrent_share),
                    f.collisions.map(|c| c.to_string()).unwrap_or_else(|| "–".into()),
                    f.mean_decision_ms.map(|m| format!("{m:.0} ms")).unwrap_or_else(|| "–".into())
                ),
                turns,
                replay_json: replay.map(|r| serde_json::to_string(&r).unwrap_or_default().replace("</", "<\\/")).unwrap_or_default(),
            }
        })
        .collect();
    let strategy = d.strategy.iter().map(|a| (a.round, a.configuration.clone(), a.choice.clone(), a.correct)).collect();
    let survey = d
        .survey
        .iter()
        .map(|a| (a.item.clone(), a.scale.clone().unwrap_or_default(), a.text.clone().unwrap_or_default(), a.raw, a.scored.unwrap_or(0), a.reverse == Some(true)))
        .collect();
    Ok(ParticipantPage {
        title: s.study.title.clone(),
        kinds_json: serde_json::to_string(s.study.kinds.names()).unwrap_or_default(),
        code: d.participant_id.clone(),
        condition: d.condition.clone(),
        stage: d.stage.clone(),
        status: d.status.clone(),
        simulated: d.simulated,
        excluded: d.excluded,
        reason: d.exclusion_reason.clone().unwrap_or_default(),
        created_at: d.created_at.clone(),
        completed_at: d.completed_at.clone().unwrap_or_default(),
        demographics: d.demographics.as_object().map(|m| m.iter().map(|(k, v)| format!("{k}: {v}")).collect::<Vec<_>>().join(", ")).unwrap_or_default(),
        rounds: d.rounds.iter().map(|r| r.configuration.clone()).collect::<Vec<_>>().join(" → "),
        games,
        strategy,
        survey,
    }
    .into_response())
}

#[derive(Deserialize)]
struct ExclusionForm {
    excluded: Option<String>,
    reason: Option<String>,
}

async fn exclusion(State(s): State<Arc<AppState>>, _: super::auth::Admin, headers: HeaderMap, Path(code): Path<String>, Form(f): Form<ExclusionForm>) -> Response {
    if let Err(e) = super::same_origin(&headers) {
        return e.into_response();
    }
    let e = Exclusion { excluded: f.excluded.as_deref() == Some("1"), reason: f.reason };
    match set_exclusion(&s, &code, &e).await {
        Ok(()) => Redirect::to(&format!("/admin/participants/{}", url_escape(&code))).into_response(),
        Err(e) => ApiError::from(e).into_response(),
    }
}

#[derive(Template, WebTemplate)]
#[template(path = "admin/delete.html")]
struct DeletePage {
    title: String,
    code: String,
    condition: String,
    stage: String,
    wrong: bool,
}

/// The confirmation step before a participant's data is deleted.
async fn delete_page(State(s): State<Arc<AppState>>, _: AdminPage, Path(code): Path<String>) -> Result<Response, Response> {
    let d = participant_detail(&s, &code).await.map_err(|e| ApiError::from(e).into_response())?;
    Ok(DeletePage { title: s.study.title.clone(), code: d.participant_id, condition: d.condition, stage: d.stage, wrong: false }.into_response())
}

#[derive(Deserialize)]
struct DeleteForm {
    /// The participant code typed again: the confirmation.
    confirm: Option<String>,
    reason: Option<String>,
}

async fn delete(State(s): State<Arc<AppState>>, _: super::auth::Admin, headers: HeaderMap, Path(code): Path<String>, Form(f): Form<DeleteForm>) -> Response {
    if let Err(e) = super::same_origin(&headers) {
        return e.into_response();
    }
    if f.confirm.as_deref().map(str::trim) != Some(code.as_str()) {
        return match participant_detail(&s, &code).await {
            Ok(d) => (StatusCode::UNPROCESSABLE_ENTITY, DeletePage { title: s.study.title.clone(), code: d.participant_id, condition: d.condition, stage: d.stage, wrong: true })
                .into_response(),
            Err(e) => ApiError::from(e).into_response(),
        };
    }
    match delete_participant(&s, &code, f.reason.as_deref()).await {
        Ok(_) => Redirect::to("/admin/participants").into_response(),
        Err(e) => ApiError::from(e).into_response(),
    }
}

#[derive(Deserialize)]
struct PhaseForm {
    phase: String,
}

/// Switches the study between pilot and live (the dashboard's form).
async fn phase(State(s): State<Arc<AppState>>, _: super::auth::Admin, headers: HeaderMap, Form(f): Form<PhaseForm>) -> Response {
    if let Err(e) = super::same_origin(&headers) {
        return e.into_response();
    }
    match switch_phase(&s, &f.phase).await {
        Ok(_) => Redirect::to("/admin").into_response(),
        Err(e) => ApiError::from(e).into_response(),
    }
}

struct TestRow {
    name: String,
    statistic: String,
    p: String,
    effect: String,
}

struct HypothesisView {
    id: String,
    claim: String,
    measure: String,
    groups: Vec<FigureRow>,
    /// The one-sided test in the hypothesis's direction, then the robustness checks.
    primary: Option<PrimaryRow>,
    tests: Vec<TestRow>,
    exploratory: bool,
}

struct PrimaryRow {
    test: String,
    estimate: String,
    statistic: String,
    p: String,
    p_holm: String,
    verdict: String,
    as_predicted: bool,
}

struct ModelView {
    formula: String,
    observations: usize,
    participants: usize,
    fixed: Vec<(String, String, String, String, String, String)>,
    tau2: String,
    sigma2: String,
    icc: String,
    reml: String,
}

#[derive(Template, WebTemplate)]
#[template(path = "admin/analysis.html")]
struct AnalysisPage {
    title: String,
    simulated: String,
    n: usize,
    hypotheses: Vec<HypothesisView>,
    model: Option<ModelView>,
    stopping_stages: Vec<String>,
    attrition: Vec<AttritionRow>,
    partial: Vec<PartialParticipant>,
}

fn p_value(p: f64) -> String {
    if p < 0.001 { "< .001".into() } else { format!("{p:.3}") }
}

fn hypothesis_view(h: &Hypothesis) -> HypothesisView {
    let mut tests = Vec::new();
    if let Some(t) = &h.two_groups {
        tests.push(TestRow {
            name: "Welch's t (two-sided)".into(),
            statistic: format!("t({:.1}) = {:.3}", t.welch_df, t.welch_t),
            p: p_value(t.welch_p),
            effect: format!("Hedges' g = {:.3}", t.hedges_g),
        });
        tests.push(TestRow {
            name: "Mann-Whitney U".into(),
            statistic: format!("U = {:.1}", t.mann_whitney_u),
            p: p_value(t.mann_whitney_p),
            effect: format!("rank-biserial r = {:.3}", t.rank_biserial),
        });
    }
    if let Some(m) = &h.many_groups {
        tests.push(TestRow {
            name: "one-way ANOVA".into(),
            statistic: format!("F({:.0}, {:.0}) = {:.3}", m.anova_df_between, m.anova_df_within, m.anova_f),
            p: p_value(m.anova_p),
            effect: format!("η² = {:.3}", m.eta_squared),
        });
        tests.push(TestRow {
            name: "Kruskal-Wallis".into(),
            statistic: format!("H({:.0}) = {:.3}", m.kruskal_df, m.kruskal_h),
            p: p_value(m.kruskal_p),
            effect: format!("ε² = {:.3}", m.epsilon_squared),
        });
    }
    let primary = h.primary.map(|t| PrimaryRow {
        test: h.test.into(),
        estimate: format!("{:.3} [{:.3}, {:.3}]", t.estimate, t.ci_low, t.ci_high),
        statistic: format!("t({:.1}) = {:.3}", t.df, t.t),
        p: p_value(t.p_one_sided),
        p_holm: t.p_holm.map(p_value).unwrap_or_else(|| "–".into()),
        verdict: h.verdict().into(),
        as_predicted: t.as_predicted,
    });
    HypothesisView {
        id: h.id.into(),
        claim: h.claim.into(),
        measure: h.measure.into(),
        groups: h.groups.iter().map(|(l, d)| FigureRow::of(l.clone(), d)).collect(),
        primary,
        tests,
        exploratory: h.exploratory,
    }
}

async fn analysis(State(s): State<Arc<AppState>>, _: AdminPage, Query(q): Query<FilterQuery>) -> Result<Response, Response> {
    let filter = q.simulated();
    let f = crate::app::figures::figures(&s, crate::app::figures::FigureKey::of(&q)).await.map_err(|e| ApiError::from(e).into_response())?;
    let r = &f.results;
    let model = r.model.as_ref().map(|m| ModelView {
        formula: m.formula.clone(),
        observations: m.n_observations,
        participants: m.n_groups,
        fixed: m
            .fixed
            .iter()
            .map(|f| (f.term.clone(), format!("{:.4}", f.estimate), format!("{:.4}", f.se), format!("{:.3}", f.z), p_value(f.p), format!("[{:.4}, {:.4}]", f.ci_low, f.ci_high)))
            .collect(),
        tau2: format!("{:.5}", m.tau2),
        sigma2: format!("{:.5}", m.sigma2),
        icc: format!("{:.3}", m.icc),
        reml: format!("{:.3}", m.reml_criterion),
    });
    let stopping_stages = r.attrition.first().map(|a| a.stopped.iter().map(|(s, _)| s.clone()).collect()).unwrap_or_default();
    Ok(AnalysisPage {
        title: s.study.title.clone(),
        simulated: filter.as_str().into(),
        n: r.n,
        hypotheses: r.hypotheses.iter().map(hypothesis_view).collect(),
        model,
        stopping_stages,
        attrition: r.attrition.clone(),
        partial: r.partial.clone(),
    }
    .into_response())
}
