//! A round's teaching, by the condition's method: the demonstrations (machine-taught or
//! drawn at random), the score sheet, both, or nothing; the plays of a demonstration as their start and end
//! events arrive, and the record of which demonstrations were watched.
//!
//! A demonstration counts as watched only through a recorded play of it: started at its
//! first step, ended at its last, at 2x or slower, and lasting, on the server's clock from
//! the start event's arrival to the end event's, at least its steps at the player's fastest
//! speed. The player plays one demonstration at a time (a new start replaces a play still
//! open), so each demonstration is timed on its own stretch of the clock.

use super::{AppError, AppResult, Context, position, require_stage};
use crate::api::{PerKind, PlayEvent, PlayEventKind, Rewards, TeachingMaterial, Viewed};
use crate::store::{ParticipantRow, PlayEnd, PlayRow, millis_between, now};
use crate::study::{Configuration, Stage, Study};

/// The score sheet's marker in `demonstration_views`.
pub const SCORE_SHEET: i64 = -1;

/// The player's step at normal speed: the step's animation, then the pause before the next
/// (static/js/player.js takes them from the teaching page's data).
pub const PLAYER_STEP_MS: i64 = 1500;
pub const PLAYER_GAP_MS: i64 = 450;
/// The fastest speed the player offers, and the fastest a play may run to count.
pub const FASTEST_SPEED: f64 = 2.0;

/// One step at the player's fastest speed.
pub fn fastest_step_ms() -> i64 {
    ((PLAYER_STEP_MS + PLAYER_GAP_MS) as f64 / FASTEST_SPEED).round() as i64
}

/// The shortest a play of `steps` steps may last, on the server's clock, to count as
/// watching: its steps at the player's fastest speed, or at the study's `min_step_ms` when
/// that is longer; 0 when the study turns the check off (`min_step_ms = 0`).
pub fn shortest_play_ms(study: &Study, steps: usize) -> i64 {
    if study.min_step_ms == 0 {
        return 0;
    }
    steps as i64 * fastest_step_ms().max(study.min_step_ms as i64)
}

fn rewards(study: &Study, cfg: &Configuration) -> (Rewards, f64) {
    let names = study.kinds.names();
    let per_agent = |f: &dyn Fn(usize) -> f64| PerKind::new(names, (0..names.len()).map(f));
    (Rewards { human: per_agent(&|i| cfg.weights.human(i)), robot: per_agent(&|i| cfg.weights.robot(i)) }, cfg.weights.step_cost())
}

pub fn score_sheet(study: &Study, cfg: &Configuration) -> TeachingMaterial {
    let (rewards, step_cost) = rewards(study, cfg);
    TeachingMaterial::ScoreSheet { rewards, step_cost }
}

/// The teaching material of a round, as the API and the pages show it.
pub fn material(state: &Context, p: &ParticipantRow, round: i64) -> AppResult<TeachingMaterial> {
    let cfg = state.round_configuration(p, round)?;
    let t = state.round_teaching(p, round, cfg);
    Ok(match (t.demonstrations, t.sheet) {
        (Some((k, d)), false) => TeachingMaterial::Demonstrations { k, demonstrations: d.into_owned() },
        (Some((k, d)), true) => {
            let (rewards, step_cost) = rewards(&state.of(p).study, cfg);
            TeachingMaterial::DemonstrationsAndSheet { k, demonstrations: d.into_owned(), rewards, step_cost }
        }
        (None, true) => score_sheet(&state.of(p).study, cfg),
        (None, false) => TeachingMaterial::None,
    })
}

/// A round's teaching as the participant reads it, during the teaching or the game.
/// Reading the score sheet at the teaching step is what opens the game.
pub async fn read_teaching(state: &Context, p: &ParticipantRow, round: i64) -> AppResult<TeachingMaterial> {
    // The score sheet stays visible during the game; demonstrations may be reviewed then too.
    if require_stage(p, Stage::Teaching, Some(round)).is_err() {
        require_stage(p, Stage::Game, Some(round))?;
    }
    let m = material(state, p, round)?;
    if m.sheet().is_some() && position(p).stage == Stage::Teaching {
        let mut tx = state.store.begin().await?;
        tx.record_view(p.id, round, SCORE_SHEET).await?;
        tx.commit().await?;
    }
    let demonstrations = m.demonstrations();
    if !demonstrations.is_empty() {
        // When each was first sent, for the exports (`served_at`).
        let steps: Vec<(i64, i64)> = demonstrations.iter().enumerate().map(|(i, d)| (i as i64, d.steps.len() as i64)).collect();
        state.store.record_serves(p.id, round, &steps).await?;
    }
    Ok(m)
}

/// The steps of demonstration `j` of the round, refused when the round shows none or has no
/// such demonstration.
fn steps_of(state: &Context, p: &ParticipantRow, round: i64, j: i64) -> AppResult<usize> {
    let cfg = state.round_configuration(p, round)?;
    let t = state.round_teaching(p, round, cfg);
    let shown = t.shown();
    if shown.is_empty() {
        return Err(AppError::invalid("no_demonstrations", "this round shows no demonstrations"));
    }
    match usize::try_from(j).ok().and_then(|j| shown.get(j)) {
        Some(d) => Ok(d.steps.len()),
        None => Err(AppError::invalid("invalid_body", format!("demonstration must be between 0 and {}", shown.len() - 1))),
    }
}

fn speed_of(s: Option<f64>) -> Option<f64> {
    s.filter(|s| s.is_finite() && *s > 0.0 && *s <= 16.0)
}

/// Seconds for a participant: "5.9 s".
fn seconds(ms: i64) -> String {
    format!("{:.1} s", ms as f64 / 1000.0)
}

/// Whether a play that ended at `ended_at` counts as watching: it reached the last step at
/// 2x or slower (as reported) and lasted long enough: on the server's clock for people, on
/// the bot's own (`watched_ms`) for a simulated participant.
fn counts(p: &ParticipantRow, play: &PlayRow, ended_at: &str, reached_end: bool, watched_ms: Option<i64>, speed: Option<f64>, need: i64) -> bool {
    if !reached_end || speed.is_some_and(|s| s > FASTEST_SPEED) {
        return false;
    }
    if need == 0 {
        return true;
    }
    if p.simulated {
        return watched_ms.is_some_and(|ms| ms >= need);
    }
    millis_between(&play.started_at, ended_at).is_some_and(|ms| ms >= need as f64)
}

/// Records a play's start, or its end (at the last step or before). Plays are recorded
/// during the round's teaching and, when a participant watches again, during its game.
pub async fn record_play(state: &Context, p: &ParticipantRow, round: i64, body: impl FnOnce() -> AppResult<PlayEvent>) -> AppResult<()> {
    if require_stage(p, Stage::Teaching, Some(round)).is_err() {
        // Rewatching during the game is recorded too.
        require_stage(p, Stage::Game, Some(round))?;
    }
    let e = body()?;
    let steps = steps_of(state, p, round, e.demonstration)?;
    let speed = speed_of(e.speed);
    let watched_ms = e.watched_ms.filter(|&ms| (0..=86_400_000).contains(&ms));
    let at = now();
    let mut tx = state.store.begin().await?;
    match e.event {
        PlayEventKind::Start => {
            tx.start_play(p.id, round, e.demonstration, speed, &at).await?;
        }
        PlayEventKind::End => {
            let plays = tx.plays(p.id, round, e.demonstration).await?;
            let Some(open) = plays.iter().find(|pl| pl.is_open()) else {
                tx.end_read().await?;
                return Err(AppError::NotWatched(format!(
                    "demonstration {} is not playing now (its start was not recorded, or another demonstration started since): play it again from the start",
                    e.demonstration + 1
                )));
            };
            let reached_end = e.reached_end.unwrap_or(false);
            let top = speed.or(open.speed).map(|s| s.max(open.speed.unwrap_or(s)));
            let complete = counts(p, open, &at, reached_end, watched_ms, top, shortest_play_ms(&state.of(p).study, steps));
            tx.end_play(open.id, PlayEnd { ended_at: &at, reached_end, watched_ms, speed: top, complete }).await?;
        }
    }
    tx.commit().await?;
    Ok(())
}

/// Records that a demonstration was watched, when a complete play of it was recorded;
/// `body` is read after the stage check. Otherwise 409 `not_watched`, or `too_fast` for a
/// play that reached (or is still short of) the end in less time than it takes at 2x.
pub async fn record_viewed(state: &Context, p: &ParticipantRow, round: i64, body: impl FnOnce() -> AppResult<Viewed>) -> AppResult<()> {
    require_stage(p, Stage::Teaching, Some(round))?;
    let v = body()?;
    let steps = steps_of(state, p, round, v.demonstration)?;
    let need = shortest_play_ms(&state.of(p).study, steps);
    let number = v.demonstration + 1;
    let mut tx = state.store.begin().await?;
    let plays = tx.plays(p.id, round, v.demonstration).await?;
    if plays.iter().any(|pl| pl.complete) {
        tx.record_view(p.id, round, v.demonstration).await?;
        tx.commit().await?;
        return Ok(());
    }
    tx.end_read().await?;
    let at = now();
    let refusal = match plays.first() {
        Some(pl) if pl.is_open() => match millis_between(&pl.started_at, &at) {
            Some(ms) if (ms as i64) < need => {
                AppError::TooFast(format!("demonstration {number} has played for {} of the {} it takes even at 2x: let it play to its end", seconds(ms as i64), seconds(need)))
            }
            _ => AppError::NotWatched(format!("demonstration {number} is still playing: let it play to its end")),
        },
        Some(pl) if pl.reached_end == Some(true) && pl.speed.is_some_and(|s| s > FASTEST_SPEED) => {
            AppError::NotWatched(format!("demonstration {number} played faster than 2x: play it again at 2x or slower"))
        }
        Some(pl) if pl.reached_end == Some(true) && !p.simulated => {
            let ms = pl.ended_at.as_deref().and_then(|e| millis_between(&pl.started_at, e)).unwrap_or(0.0) as i64;
            AppError::TooFast(format!("demonstration {number} reached its end after {}, sooner than it can play even at 2x ({}): play it again", seconds(ms), seconds(need)))
        }
        _ => AppError::NotWatched(format!("demonstration {number} is not watched yet: play it from its start to its end with \u{25b6} Play")),
    };
    Err(refusal)
}

/// The teaching page's report of its first paint: the teaching stage's time starts there.
/// Only while the participant is at that round's teaching (a late report changes nothing).
pub async fn painted(state: &Context, p: &ParticipantRow, round: i64) -> AppResult<()> {
    require_stage(p, Stage::Teaching, Some(round))?;
    state.store.page_painted(p.id, Stage::Teaching, round).await?;
    Ok(())
}

/// The demonstrations of a round the participant watched to their end.
pub async fn watched(state: &Context, p: &ParticipantRow, round: i64) -> AppResult<Vec<i64>> {
    Ok(state.store.views(p.id, round).await?.into_iter().filter(|&v| v != SCORE_SHEET).collect())
}

/// "demonstration 2" or "demonstrations 1, 2 and 4", numbered from 1 as the page numbers them.
pub fn demonstration_list(missing: &[i64]) -> String {
    let n: Vec<String> = missing.iter().map(|d| (d + 1).to_string()).collect();
    match n.as_slice() {
        [] => String::new(),
        [one] => format!("demonstration {one}"),
        [rest @ .., last] => format!("demonstrations {} and {last}", rest.join(", ")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fastest_step_is_the_players_step_and_pause_at_2x() {
        assert_eq!(fastest_step_ms(), 975);
        assert_eq!(demonstration_list(&[0]), "demonstration 1");
        assert_eq!(demonstration_list(&[0, 1, 3]), "demonstrations 1, 2 and 4");
    }
}
