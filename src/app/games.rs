//! The interactive game, server-authoritative: the human's move comes in, the robot's reply
//! is `pi*` of the state alone, and the turn is stored in one transaction with the game.

use super::live::LiveGame;
use super::practice::{self, Played};
use super::teaching::{SCORE_SHEET, demonstration_list};
use super::{AppError, AppResult, Context, StudyVersion, position, require_stage};
use crate::api::{GameState as GameAnswer, PerKind, TurnAnswer, TurnRequest};
use crate::game::{Counts, State as GameState, check_action};
use crate::store::{GameEnd, GameRow, ParticipantRow, StoreError, TurnRow, WriteTx, now};
use crate::study::turn::turn as play_one;
use crate::study::{Position, Stage, TurnRecord, fluency, performance_ratio};

/// The practice game's round number in storage.
pub const PRACTICE: i64 = -1;

/// Which game a request is about, and the stage that plays it.
#[derive(Clone, Copy)]
struct Slot {
    round: i64,
}

impl Slot {
    fn stage(self) -> (Stage, Option<i64>) {
        if self.round == PRACTICE { (Stage::Practice, None) } else { (Stage::Game, Some(self.round)) }
    }
    fn require(self, p: &ParticipantRow) -> AppResult<()> {
        let (stage, round) = self.stage();
        require_stage(p, stage, round)
    }
}

/// A stored turn's answer, as it was sent.
fn stored_answer(t: &TurnRow) -> AppResult<TurnAnswer> {
    serde_json::from_str(&t.answer).map_err(|e| AppError::internal("stored answer", e))
}

/// A game's stored turns as the practice's hints read them.
fn played_of(v: &StudyVersion, history: &[TurnRow]) -> Vec<Played> {
    let kinds = &v.study.kinds;
    history.iter().filter_map(|t| Some(Played { human: kinds.parse_action(&t.human).ok()?, robot: kinds.parse_action(&t.robot).ok()?, collision: t.collision })).collect()
}

/// The practice's hint for the next move of a practice game in `now` after `played`.
fn practice_hint(v: &StudyVersion, configuration: &str, now: &GameState, played: &[Played]) -> Option<crate::api::PracticeHint> {
    practice::hint(&v.study.kinds, v.robots.get(configuration)?, now, played)
}

/// A game as the participant's answers show it (in the participant's version `state`):
/// never the configuration's name.
pub fn game_answer(state: &StudyVersion, g: &GameRow, history: &[TurnRow]) -> AppResult<GameAnswer> {
    let practice_now = (g.round == PRACTICE && !g.done).then(|| GameState { counts: Counts(g.counts.clone()), steps_left: g.steps_left as u32 });
    Ok(GameAnswer {
        round: (g.round != PRACTICE).then_some(g.round),
        counts: PerKind::new(state.study.kinds.names(), g.counts.clone()),
        steps_left: g.steps_left,
        turn: g.turn,
        score: g.score,
        done: g.done,
        history: history.iter().map(stored_answer).collect::<AppResult<_>>()?,
        robot_next: practice_now
            .as_ref()
            .and_then(|now| state.robots.get(&g.configuration).and_then(|t| crate::game::robot_reply(t, now)))
            .map(|a| state.study.kinds.action_name(a).to_string()),
        practice_hint: practice_now.as_ref().and_then(|now| practice_hint(state, &g.configuration, now, &played_of(state, history))),
        optimal_score: g.done.then_some(g.optimal_score),
        performance_ratio: g.done.then(|| performance_ratio(g.score, g.optimal_score)),
    })
}

async fn load_state(state: &Context, p: &ParticipantRow, slot: Slot) -> AppResult<GameAnswer> {
    let Some(g) = state.store.game(p.id, slot.round).await? else {
        return Err(AppError::wrong_stage("this game has not started"));
    };
    let history = state.store.turns(g.id).await?;
    game_answer(state.of(p), &g, &history)
}

/// The game of a round (or the practice, `PRACTICE`) as it stands, for the participant
/// of a token: from memory, without reading the database, while it is being played.
pub async fn game(state: &Context, token_hash: &str, round: i64) -> AppResult<GameAnswer> {
    if let Some(entry) = state.store.participant_id_by_token(token_hash).await?.and_then(|id| state.live.existing(id))
        && let Some(l) = entry.lock().await.as_ref().filter(|l| l.game.round == round)
    {
        return game_answer(state.of(&l.participant), &l.game, &l.turns);
    }
    let p = state.store.participant_by_token(token_hash).await?.ok_or(AppError::UnknownParticipant)?;
    load_state(state, &p, Slot { round }).await
}

async fn create_game(state: &Context, tx: &mut WriteTx, p: &ParticipantRow, round: i64) -> AppResult<()> {
    let v = state.of(p);
    let cfg = if round == PRACTICE { &v.study.practice } else { v.round_configuration(p, round)? };
    let optimal = v.robots[&cfg.name].value(&cfg.game.start());
    tx.insert_game(p.id, round, &cfg.name, &cfg.game.counts.0, cfg.game.horizon as i64, optimal).await?;
    Ok(())
}

/// Opens the practice game (once; calling it again returns the game). At the instructions
/// it is their next step: the practice page opens it, and API clients that start with the
/// practice keep working.
pub async fn start_practice(s: &Context, p: &ParticipantRow) -> AppResult<GameAnswer> {
    let from_instructions = p.stage == Stage::Instructions;
    if !from_instructions {
        require_stage(p, Stage::Practice, None)?;
    }
    let entry = s.live.entry(p.id);
    let mut held = entry.lock().await;
    let mut tx = s.store.begin().await?;
    if from_instructions && !tx.move_on(p.id, position(p), Position { stage: Stage::Practice, round: 0 }).await? {
        // A simultaneous start moved the participant first: its practice is this one's too.
        let now = tx.participant(p.id).await?;
        if let Err(e) = require_stage(&now, Stage::Practice, None) {
            tx.end_read().await?;
            return Err(e);
        }
    }
    if tx.game(p.id, PRACTICE).await?.is_none() {
        create_game(s, &mut tx, p, PRACTICE).await?;
    }
    tx.touch(p.id).await?;
    let opened = opened_game(&mut tx, p.id, PRACTICE).await?;
    tx.commit().await?;
    hold_live(s, &mut held, ParticipantRow { stage: Stage::Practice, round: 0, ..p.clone() }, opened)
}

/// The game of a round and its turns as the open write transaction has them (on the
/// writer's connection, whose pages are warm: no read of a reader whose cache the last
/// commit dropped).
async fn opened_game(tx: &mut WriteTx, participant_id: i64, round: i64) -> AppResult<(GameRow, Vec<TurnRow>)> {
    let Some(g) = tx.game(participant_id, round).await? else {
        return Err(AppError::internal("game", "a game just opened is not there"));
    };
    let turns = tx.turns(g.id).await?;
    Ok((g, turns))
}

/// Keeps a game just opened in memory, under the participant's lock (taken before the
/// transaction that opened it, so that no turn of theirs ran meanwhile).
fn hold_live(s: &Context, held: &mut Option<LiveGame>, p: ParticipantRow, (g, turns): (GameRow, Vec<TurnRow>)) -> AppResult<GameAnswer> {
    let answer = game_answer(s.of(&p), &g, &turns)?;
    *held = (!g.done).then_some(LiveGame { participant: p, game: g, turns });
    Ok(answer)
}

/// The game just opened (or opened again), kept in memory for its turns; `p` is the
/// participant at the game's step.
async fn keep_live(s: &Context, p: ParticipantRow, round: i64) -> AppResult<GameAnswer> {
    let entry = s.live.entry(p.id);
    // Under the participant's lock no turn of theirs is being stored: what is read now is
    // the game as it stands.
    let mut held = entry.lock().await;
    let Some(g) = s.store.game(p.id, round).await? else {
        return Err(AppError::internal("game", "a game just opened is not there"));
    };
    let turns = s.store.turns(g.id).await?;
    hold_live(s, &mut held, p, (g, turns))
}

/// Opens the round's game once its teaching is done; calling it again returns the game.
pub async fn start_round(s: &Context, p: &ParticipantRow, round: i64) -> AppResult<GameAnswer> {
    if require_stage(p, Stage::Game, Some(round)).is_ok() {
        return keep_live(s, p.clone(), round).await;
    }
    require_stage(p, Stage::Teaching, Some(round))?;
    let cfg = s.round_configuration(p, round)?;
    // The views acknowledged so far, read before taking the writer: a view only counts once
    // its request was answered, and views are never taken back.
    let views = s.store.views(p.id, round).await?;
    let teaching = s.round_teaching(p, round, cfg);
    let missing: Vec<i64> = (0..teaching.shown().len() as i64).filter(|d| !views.contains(d)).collect();
    if !missing.is_empty() {
        let verb = if missing.len() == 1 { "is" } else { "are" };
        return Err(AppError::wrong_stage(format!("please watch every demonstration to its end first: {} {verb} not watched yet", demonstration_list(&missing))));
    }
    // Without demonstrations, the sheet is read when the round's teaching is fetched; a
    // round that shows nothing (the `none` control) opens its game at once.
    if teaching.sheet && teaching.shown().is_empty() && !views.contains(&SCORE_SHEET) {
        return Err(AppError::wrong_stage("please read the score sheet first (the API: GET the round's teaching)"));
    }
    // The participant's turns wait until the game is in memory.
    let entry = s.live.entry(p.id);
    let mut held = entry.lock().await;
    let mut tx = s.store.begin().await?;
    if tx.game(p.id, round).await?.is_none() {
        create_game(s, &mut tx, p, round).await?;
    }
    // At the round's teaching (checked above): its game is the next step.
    let from = position(p);
    if !tx.move_on(p.id, from, Position { stage: Stage::Game, round: from.round }).await? {
        // A simultaneous start got there first: the game it opened is the answer to both.
        let now = tx.participant(p.id).await?;
        tx.end_read().await?;
        drop(held);
        return match require_stage(&now, Stage::Game, Some(round)) {
            Ok(()) => keep_live(s, now, round).await,
            Err(_) => Err(AppError::wrong_stage("the participant moved on while the game was being opened")),
        };
    }
    let opened = opened_game(&mut tx, p.id, round).await?;
    tx.commit().await?;
    hold_live(s, &mut held, ParticipantRow { stage: Stage::Game, round, ..p.clone() }, opened)
}

/// True when the participant has just finished this slot's game, so only a resent last turn
/// (whose answer may have been lost) can still be answered.
fn just_finished(p: &ParticipantRow, slot: Slot) -> bool {
    let here = position(p);
    if slot.round == PRACTICE {
        matches!(here.stage, Stage::Comprehension | Stage::ScreenedOut) || (here.stage == Stage::Teaching && here.round == 0)
    } else {
        here.stage == Stage::Strategy && here.round as i64 == slot.round
    }
}

/// The action of a turn request, refused when it is not one at all.
fn parse_request(v: &StudyVersion, req: &TurnRequest) -> AppResult<crate::game::Action> {
    let kinds = &v.study.kinds;
    let human = kinds.parse_action(&req.action).map_err(|_| AppError::invalid("invalid_action", format!("action must be \"none\" or one of {}", kinds.names().join(", "))))?;
    if let Some(ms) = req.decision_ms
        && !(ms.is_finite() && (0.0..=3_600_000.0).contains(&ms))
    {
        return Err(AppError::invalid("invalid_body", "decision_ms must be a number of milliseconds between 0 and 3600000"));
    }
    Ok(human)
}

/// Plays a turn of the game of `round` (or the practice) for the participant of a token.
/// SPEC's order of checks: stage, body (read only then), turn number, legality.
///
/// The hot path reads nothing from the database: the game is in memory (`live`), held
/// locked across the commit of the turn, and changed only once the turn has committed.
pub async fn play(s: &Context, token_hash: &str, round: i64, body: impl FnOnce() -> AppResult<TurnRequest>) -> AppResult<TurnAnswer> {
    let slot = Slot { round };
    // One budget for every wait of the request: for this participant's other turn, and
    // for the writer (as every state change has).
    let started = std::time::Instant::now();
    let participant_id = s.store.participant_id_by_token(token_hash).await?.ok_or(AppError::UnknownParticipant)?;
    let entry = s.live.entry(participant_id);
    let wait = s.store.busy_timeout().saturating_sub(started.elapsed());
    let mut held = tokio::time::timeout(wait, entry.lock()).await.map_err(|_| StoreError::timed_out())?;
    if !held.as_ref().is_some_and(|l| l.game.round == round && !l.game.done) {
        *held = None;
        // The participant and the game in one read, then the game's turns.
        let (p, game) = s.store.turn_context(token_hash, slot.round).await?.ok_or(AppError::UnknownParticipant)?;
        match game {
            Some(g) if slot.require(&p).is_ok() && !g.done => {
                let turns = s.store.turns(g.id).await?;
                *held = Some(LiveGame { participant: p, game: g, turns });
            }
            game => return refuse_or_replay(s, &p, game, slot, body).await,
        }
    }
    let live = held.as_mut().expect("loaded above");
    let req = body()?;
    let v = s.of(&live.participant);
    let human = parse_request(v, &req)?;
    let received_at = now();
    let kinds = &v.study.kinds;
    let (p, g) = (&live.participant, &live.game);
    let turn = req.turn as i64;
    if turn + 1 == g.turn {
        // The last turn sent again (its answer was lost on the way): answered from memory.
        let last = live.turns.last().ok_or_else(|| AppError::internal("live game", "a turn number past no turn"))?;
        if last.human == req.action {
            return stored_answer(last);
        }
        return Err(AppError::wrong_turn(format!("turn {turn} was already played with {:?}; the next turn is {}", last.human, turn + 1)));
    }
    if turn != g.turn {
        return Err(AppError::wrong_turn(format!("turn {turn} cannot be played: the next turn is {}", g.turn)));
    }
    let before = GameState { counts: Counts(g.counts.clone()), steps_left: g.steps_left as u32 };
    check_action(kinds, &before, "you", human).map_err(|e| AppError::invalid("illegal_action", e.to_string()))?;
    let out = play_one(&before, human, &v.robots[&g.configuration]).ok_or_else(|| AppError::internal("robot", "no robot action in a live state"))?;
    let (robot, reward, done) = (out.robot, out.reward, out.done);
    let score = g.score + reward;
    // The practice's next hint comes with the answer, so that it shows with the buttons.
    let hint = if g.round == PRACTICE && !done {
        let mut played = played_of(v, &live.turns);
        played.push(Played { human, robot, collision: out.collision });
        practice_hint(v, &g.configuration, &out.next, &played)
    } else {
        None
    };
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
        practice_hint: hint,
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
        answer: serde_json::to_string(&answer).map_err(|e| AppError::internal("turn answer", e))?,
        counts_after: out.next.counts.0.clone(),
        steps_left_after: out.next.steps_left as i64,
        done_after: done,
    };
    if !done {
        // Most turns: stored with the game's move in the open batch.
        if !s.store.record_turn(&new_turn, p.id, started).await? {
            // The database holds a turn the memory does not: read it again next time.
            let game_id = g.id;
            *held = None;
            return replay(s, game_id, turn, &req.action, None).await;
        }
        live.played(new_turn);
        return Ok(answer);
    }
    // The last turn also stores the game's measures and moves the participant on.
    let records: Vec<TurnRecord> = live
        .turns
        .iter()
        .chain(std::iter::once(&new_turn))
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
    let next = position(p).next(v.study.flow(p.rounds().len()));
    if !s.store.record_last_turn(&new_turn, &end, p.id, position(p), next, started).await? {
        let game_id = g.id;
        *held = None;
        return replay(s, game_id, turn, &req.action, None).await;
    }
    // The game is over and the participant has moved on: nothing live is left to keep.
    *held = None;
    Ok(answer)
}

/// A turn for a participant with no game being played in that slot: refused, or the last
/// turn of a finished game sent again (whose answer may have been lost), answered as stored.
async fn refuse_or_replay(s: &Context, p: &ParticipantRow, game: Option<GameRow>, slot: Slot, body: impl FnOnce() -> AppResult<TurnRequest>) -> AppResult<TurnAnswer> {
    // After the last turn the stage has moved on; only that turn resent is still answered.
    let stage_error = match slot.require(p) {
        Ok(()) => None,
        Err(e) if !just_finished(p, slot) => return Err(e),
        Err(e) => Some(e),
    };
    let req = body()?;
    parse_request(s.of(p), &req)?;
    let Some(g) = game else {
        return Err(AppError::wrong_stage("start the game first (POST the game)"));
    };
    let turn = req.turn as i64;
    if turn + 1 == g.turn {
        return replay(s, g.id, turn, &req.action, stage_error).await;
    }
    if let Some(e) = stage_error {
        return Err(e);
    }
    let expect = if g.done { "the game is over".to_string() } else { format!("the next turn is {}", g.turn) };
    Err(AppError::wrong_turn(format!("turn {turn} cannot be played: {expect}")))
}

/// A turn sent again: the stored answer when it is the same move, else a refusal.
async fn replay(s: &Context, game_id: i64, turn: i64, action: &str, stage_error: Option<AppError>) -> AppResult<TurnAnswer> {
    let Some(last) = s.store.turn(game_id, turn).await? else {
        return Err(AppError::wrong_turn(format!("turn {turn} is not the next turn")));
    };
    if last.human == action {
        return stored_answer(&last);
    }
    if let Some(e) = stage_error {
        return Err(e);
    }
    Err(AppError::wrong_turn(format!("turn {turn} was already played with {:?}; the next turn is {}", last.human, turn + 1)))
}

/// Whether the participant has opened the practice game (the instructions come before it).
pub async fn practice_started(s: &Context, p: &ParticipantRow) -> AppResult<bool> {
    Ok(s.store.game(p.id, PRACTICE).await?.is_some())
}
