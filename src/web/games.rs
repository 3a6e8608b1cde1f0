//! The interactive game, server-authoritative: the human's move comes in, the robot's reply
//! is `pi*` of the state alone, and the turn is stored in one transaction with the game.

use super::auth::{Participant, Token, hash_token};
use super::error::{ApiError, ApiResult};
use super::teaching::SCORE_SHEET;
use super::{AppState, json_body, position, require_stage, round_param};
use crate::game::{Counts, JointAction, State as GameState, check_action, step};
use crate::store::{GameEnd, GameRow, ParticipantRow, TurnRow, StoreError, WriteTx, now};
use crate::study::{Stage, TurnRecord, fluency, performance_ratio};
use axum::body::Bytes;
use axum::extract::{Path, State};
use axum::http::HeaderMap;
use axum::routing::post;
use axum::{Json, Router};
use crate::api::{GameState as GameAnswer, PerKind, TurnAnswer, TurnRequest};
use std::sync::Arc;

/// The practice game's round number in storage.
pub const PRACTICE: i64 = -1;

pub fn router() -> Router<Arc<AppState>> {
    Router::new()
        .route("/api/v1/practice/game", post(start_practice).get(get_practice))
        .route("/api/v1/practice/game/turns", post(turn_practice))
        .route("/api/v1/rounds/{round}/game", post(start_round).get(get_round))
        .route("/api/v1/rounds/{round}/game/turns", post(turn_round))
}

/// Which game a request is about, and the stage that plays it.
#[derive(Clone, Copy)]
struct Slot {
    round: i64,
}

impl Slot {
    fn stage(self) -> (Stage, Option<i64>) {
        if self.round == PRACTICE { (Stage::Practice, None) } else { (Stage::Game, Some(self.round)) }
    }
    fn require(self, p: &ParticipantRow) -> ApiResult<()> {
        let (stage, round) = self.stage();
        require_stage(p, stage, round)
    }
}

/// A stored turn's answer, as it was sent.
fn stored_answer(t: &TurnRow) -> ApiResult<TurnAnswer> {
    serde_json::from_str(&t.answer).map_err(|e| ApiError::internal("stored answer", e))
}

pub fn game_answer(state: &AppState, g: &GameRow, history: &[TurnRow]) -> ApiResult<GameAnswer> {
    Ok(GameAnswer {
        round: (g.round != PRACTICE).then_some(g.round),
        configuration: g.configuration.clone(),
        counts: PerKind::new(state.study.kinds.names(), g.counts()),
        steps_left: g.steps_left,
        turn: g.turn,
        score: g.score,
        done: g.done,
        history: history.iter().map(stored_answer).collect::<ApiResult<_>>()?,
        optimal_score: g.done.then_some(g.optimal_score),
        performance_ratio: g.done.then(|| performance_ratio(g.score, g.optimal_score)),
    })
}

async fn load_state(state: &AppState, p: &ParticipantRow, slot: Slot) -> ApiResult<Json<GameAnswer>> {
    let Some(g) = state.store.game(p.id, slot.round).await? else {
        return Err(ApiError::wrong_stage("this game has not started"));
    };
    let history = state.store.turns(g.id).await?;
    Ok(Json(game_answer(state, &g, &history)?))
}

async fn get_practice(State(s): State<Arc<AppState>>, Participant(p): Participant) -> ApiResult<Json<GameAnswer>> {
    load_state(&s, &p, Slot { round: PRACTICE }).await
}

async fn get_round(State(s): State<Arc<AppState>>, Participant(p): Participant, Path(round): Path<String>) -> ApiResult<Json<GameAnswer>> {
    let round = round_param(&round)?;
    load_state(&s, &p, Slot { round }).await
}

async fn create_game(state: &AppState, tx: &mut WriteTx, p: &ParticipantRow, round: i64) -> ApiResult<()> {
    let cfg = if round == PRACTICE { &state.study.practice } else { state.round_configuration(p, round)? };
    let optimal = state.robots[&cfg.name].value(&cfg.game.start());
    let counts = serde_json::to_string(&cfg.game.counts.0).expect("counts serialise");
    tx.insert_game(p.id, round, &cfg.name, &counts, cfg.game.horizon as i64, optimal).await?;
    Ok(())
}

async fn start_practice(State(s): State<Arc<AppState>>, Participant(p): Participant) -> ApiResult<Json<GameAnswer>> {
    require_stage(&p, Stage::Practice, None)?;
    let mut tx = s.store.begin().await?;
    if tx.game(p.id, PRACTICE).await?.is_none() {
        create_game(&s, &mut tx, &p, PRACTICE).await?;
    }
    tx.touch(p.id).await?;
    tx.commit().await?;
    load_state(&s, &p, Slot { round: PRACTICE }).await
}

/// Opens the round's game once its teaching is done; calling it again returns the game.
async fn start_round(State(s): State<Arc<AppState>>, Participant(p): Participant, Path(round): Path<String>) -> ApiResult<Json<GameAnswer>> {
    let round = round_param(&round)?;
    if require_stage(&p, Stage::Game, Some(round)).is_ok() {
        return load_state(&s, &p, Slot { round }).await;
    }
    require_stage(&p, Stage::Teaching, Some(round))?;
    let cfg = s.round_configuration(&p, round)?;
    let mut tx = s.store.begin().await?;
    let views = tx.views(p.id, round).await?;
    match s.teaching_level(&p, cfg) {
        Some(level) => {
            let missing: Vec<String> = (0..level.demonstrations.len() as i64).filter(|d| !views.contains(d)).map(|d| d.to_string()).collect();
            if !missing.is_empty() {
                return Err(ApiError::wrong_stage(format!("watch every demonstration first; not yet watched: {}", missing.join(", "))));
            }
        }
        None if !views.contains(&SCORE_SHEET) => return Err(ApiError::wrong_stage("read the score sheet first (GET the round's teaching)")),
        None => {}
    }
    if tx.game(p.id, round).await?.is_none() {
        create_game(&s, &mut tx, &p, round).await?;
    }
    if !tx.move_on(p.id, (&p.stage, p.round), (Stage::Game.as_str(), round)).await? {
        // A simultaneous start got there first: the game it opened is the answer to both.
        let now = tx.participant(p.id).await?;
        drop(tx);
        return match require_stage(&now, Stage::Game, Some(round)) {
            Ok(()) => load_state(&s, &now, Slot { round }).await,
            Err(_) => Err(ApiError::wrong_stage("the participant moved on while the game was being opened")),
        };
    }
    tx.commit().await?;
    load_state(&s, &p, Slot { round }).await
}

async fn turn_practice(State(s): State<Arc<AppState>>, Token(token): Token, headers: HeaderMap, body: Bytes) -> ApiResult<Json<TurnAnswer>> {
    play(&s, &token, Slot { round: PRACTICE }, &headers, &body).await
}

async fn turn_round(State(s): State<Arc<AppState>>, Token(token): Token, Path(round): Path<String>, headers: HeaderMap, body: Bytes) -> ApiResult<Json<TurnAnswer>> {
    let round = round_param(&round)?;
    play(&s, &token, Slot { round }, &headers, &body).await
}

/// True when the participant has just finished this slot's game, so only a resent last turn
/// (whose answer may have been lost) can still be answered.
fn just_finished(p: &ParticipantRow, slot: Slot) -> bool {
    let here = position(p);
    if slot.round == PRACTICE {
        here.stage == Stage::Teaching && here.round == 0
    } else {
        here.stage == Stage::Strategy && here.round as i64 == slot.round
    }
}

/// SPEC's order of checks: stage, body, turn number, legality.
async fn play(s: &AppState, token: &str, slot: Slot, headers: &HeaderMap, body: &[u8]) -> ApiResult<Json<TurnAnswer>> {
    // The participant and the game in one read: this is the hot path.
    let (p, game) = s.store.turn_context(&hash_token(token), slot.round).await?.ok_or_else(|| ApiError::unauthorized("unknown participant token"))?;
    let p = &p;
    // After the last turn the stage has moved on; only that turn resent is still answered.
    let stage_error = match slot.require(p) {
        Ok(()) => None,
        Err(e) if !just_finished(p, slot) => return Err(e),
        Err(e) => Some(e),
    };
    let req: TurnRequest = json_body(headers, body)?;
    let kinds = &s.study.kinds;
    let human = kinds
        .parse_action(&req.action)
        .map_err(|_| ApiError::invalid("invalid_action", format!("action must be \"none\" or one of {}", kinds.names().join(", "))))?;
    if let Some(ms) = req.decision_ms {
        if !(ms.is_finite() && (0.0..=3_600_000.0).contains(&ms)) {
            return Err(ApiError::invalid("invalid_body", "decision_ms must be a number of milliseconds between 0 and 3600000"));
        }
    }
    let received_at = now();
    let Some(g) = game else {
        return Err(ApiError::wrong_stage("start the game first (POST the game)"));
    };
    let turn = req.turn as i64;
    if turn + 1 == g.turn {
        return replay(s, &g, turn, &req.action, stage_error).await;
    }
    if let Some(e) = stage_error {
        return Err(e);
    }
    if g.done || turn != g.turn {
        let expect = if g.done { "the game is over".to_string() } else { format!("the next turn is {}", g.turn) };
        return Err(ApiError::wrong_turn(format!("turn {turn} cannot be played: {expect}")));
    }
    let before = GameState { counts: Counts(g.counts()), steps_left: g.steps_left as u32 };
    check_action(kinds, &before, "you", human).map_err(|e| ApiError::invalid("illegal_action", e.to_string()))?;
    let robot_table = &s.robots[&g.configuration];
    let robot = robot_table.policy(&before).ok_or_else(|| ApiError::internal("robot", "no robot action in a live state"))?.robot;
    let a = JointAction { human, robot };
    let out = step(&before, a);
    let reward = robot_table.reward(&before, a);
    let score = g.score + reward;
    let done = out.next.is_terminal();
    let answer = TurnAnswer {
        turn,
        human: kinds.action_name(human).to_string(),
        robot: kinds.action_name(robot).to_string(),
        collision: out.collision,
        reward,
        score,
        counts: PerKind::new(kinds.names(), out.next.counts.0.iter().copied()),
        steps_left: out.next.steps_left,
        done,
        optimal_score: done.then_some(g.optimal_score),
        performance_ratio: done.then(|| performance_ratio(score, g.optimal_score)),
    };
    let new_turn = TurnRow {
        game_id: g.id,
        turn,
        counts_before: g.counts.clone(),
        steps_left_before: g.steps_left,
        human: req.action.clone(),
        robot: kinds.action_name(robot).to_string(),
        collision: out.collision,
        reward,
        score,
        shown_at: g.state_shown_at.clone(),
        received_at,
        decision_ms: req.decision_ms,
        answer: serde_json::to_string(&answer).map_err(|e| ApiError::internal("turn answer", e))?,
        counts_after: serde_json::to_string(&out.next.counts.0).expect("counts serialise"),
        steps_left_after: out.next.steps_left as i64,
        done_after: done,
    };
    if !done {
        // Most turns: one statement, its triggers advance the game, committed on its own.
        if !s.store.record_turn(&new_turn).await? {
            return replay(s, &g, turn, &req.action, None).await;
        }
        return Ok(Json(answer));
    }
    // The last turn also stores the game's measures and moves the participant on.
    let mut tx = s.store.begin().await?;
    match tx.insert_turn(&new_turn).await {
        Ok(()) => {}
        Err(StoreError::StaleTurn) => {
            drop(tx);
            return replay(s, &g, turn, &req.action, None).await;
        }
        Err(e) => return Err(e.into()),
    }
    let turns = tx.turns(g.id).await?;
    let records: Vec<TurnRecord> = turns
        .iter()
        .map(|t| TurnRecord { human_idle: t.human == "none", robot_idle: t.robot == "none", collision: t.collision, decision_ms: t.decision_ms })
        .collect();
    let f = fluency(&records);
    let end = GameEnd {
        performance_ratio: performance_ratio(score, g.optimal_score),
        human_idle_share: f.human_idle_share,
        robot_idle_share: f.robot_idle_share,
        concurrent_share: f.concurrent_share,
        collisions: f.collisions as i64,
        mean_decision_ms: f.mean_decision_ms,
    };
    tx.finish_game(g.id, &end).await?;
    let next = position(p).next(p.rounds().len() as u32);
    if !tx.move_on(p.id, (&p.stage, p.round), (next.stage.as_str(), next.round as i64)).await? {
        return Err(ApiError::wrong_stage("the participant moved on while the last turn was being stored"));
    }
    tx.commit().await?;
    Ok(Json(answer))
}

/// A turn sent again: the stored answer when it is the same move, else a refusal.
async fn replay(s: &AppState, g: &GameRow, turn: i64, action: &str, stage_error: Option<ApiError>) -> ApiResult<Json<TurnAnswer>> {
    let Some(last) = s.store.turn(g.id, turn).await? else {
        return Err(ApiError::wrong_turn(format!("turn {turn} is not the next turn")));
    };
    if last.human == action {
        return Ok(Json(stored_answer(&last)?));
    }
    if let Some(e) = stage_error {
        return Err(e);
    }
    Err(ApiError::wrong_turn(format!("turn {turn} was already played with {:?}; the next turn is {}", last.human, turn + 1)))
}
