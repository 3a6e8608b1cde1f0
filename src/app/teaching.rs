//! A round's teaching: the demonstrations of the participant's complexity, or the score
//! sheet in the explicit condition; and the record of which demonstrations were watched.

use super::{AppError, AppResult, Context, position, require_stage};
use crate::api::{PerKind, PlayEvent, PlayEventKind, Rewards, TeachingMaterial, Viewed};
use crate::store::ParticipantRow;
use crate::study::{Configuration, Stage, Study};

/// The score sheet's marker in `demonstration_views`.
pub const SCORE_SHEET: i64 = -1;

pub fn score_sheet(study: &Study, cfg: &Configuration) -> TeachingMaterial {
    let names = study.kinds.names();
    let per_agent = |f: &dyn Fn(usize) -> f64| PerKind::new(names, (0..names.len()).map(f));
    TeachingMaterial::ScoreSheet {
        configuration: cfg.name.clone(),
        rewards: Rewards { human: per_agent(&|i| cfg.weights.human(i)), robot: per_agent(&|i| cfg.weights.robot(i)) },
        step_cost: cfg.weights.step_cost(),
    }
}

/// The teaching material of a round, as the API and the pages show it.
pub fn material(state: &Context, p: &ParticipantRow, round: i64) -> AppResult<TeachingMaterial> {
    let cfg = state.round_configuration(p, round)?;
    Ok(match state.teaching_level(p, cfg) {
        Some(level) => TeachingMaterial::Demonstrations { configuration: cfg.name.clone(), k: level.k, demonstrations: level.demonstrations.clone() },
        None => score_sheet(&state.study, cfg),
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
    if matches!(m, TeachingMaterial::ScoreSheet { .. }) && position(p).stage == Stage::Teaching {
        let mut tx = state.store.begin().await?;
        tx.record_view(p.id, round, SCORE_SHEET).await?;
        tx.commit().await?;
    }
    if let TeachingMaterial::Demonstrations { demonstrations, .. } = &m {
        // The first serve starts the clock of `min_step_ms`; later serves keep it.
        let steps: Vec<(i64, i64)> = demonstrations.iter().enumerate().map(|(i, d)| (i as i64, d.steps.len() as i64)).collect();
        state.store.record_serves(p.id, round, &steps).await?;
    }
    Ok(m)
}

/// Records that a demonstration was watched to its end; `body` is read after the stage check.
pub async fn record_viewed(state: &Context, p: &ParticipantRow, round: i64, body: impl FnOnce() -> AppResult<Viewed>) -> AppResult<()> {
    require_stage(p, Stage::Teaching, Some(round))?;
    let v = body()?;
    let cfg = state.round_configuration(p, round)?;
    let Some(level) = state.teaching_level(p, cfg) else {
        return Err(AppError::invalid("no_demonstrations", "this condition shows a score sheet, not demonstrations"));
    };
    if v.demonstration < 0 || v.demonstration as usize >= level.demonstrations.len() {
        return Err(AppError::invalid("invalid_body", format!("demonstration must be between 0 and {}", level.demonstrations.len() - 1)));
    }
    let speed = v.speed.filter(|s| s.is_finite() && *s > 0.0 && *s <= 16.0);
    let watched_ms = v.watched_ms.filter(|&ms| (0..=86_400_000).contains(&ms));
    let mut tx = state.store.begin().await?;
    if !p.simulated && state.study.min_step_ms > 0 {
        let steps = level.demonstrations[v.demonstration as usize].steps.len() as i64;
        let need = steps * state.study.min_step_ms as i64;
        let since = match tx.serve(p.id, round, v.demonstration).await? {
            Some(s) => millis_since(&s.served_at),
            None => None,
        };
        if since.is_none_or(|ms| ms < need) {
            return Err(AppError::TooFast(format!(
                "demonstration {} has {steps} steps: it cannot have been watched in less than {need} ms after the teaching was served",
                v.demonstration
            )));
        }
    }
    tx.record_view(p.id, round, v.demonstration).await?;
    tx.end_play(p.id, round, v.demonstration, watched_ms, speed, true).await?;
    tx.commit().await?;
    Ok(())
}

/// Milliseconds from a stored time to now; `None` for a time that does not parse.
fn millis_since(at: &str) -> Option<i64> {
    let t = time::OffsetDateTime::parse(at, &time::format_description::well_known::Rfc3339).ok()?;
    Some(((time::OffsetDateTime::now_utc() - t).whole_milliseconds()) as i64)
}

/// Records that a play of a demonstration started, or ended before its last step.
pub async fn record_play(state: &Context, p: &ParticipantRow, round: i64, body: impl FnOnce() -> AppResult<PlayEvent>) -> AppResult<()> {
    if require_stage(p, Stage::Teaching, Some(round)).is_err() {
        // Rewatching during the game is recorded too.
        require_stage(p, Stage::Game, Some(round))?;
    }
    let e = body()?;
    let cfg = state.round_configuration(p, round)?;
    let Some(level) = state.teaching_level(p, cfg) else {
        return Err(AppError::invalid("no_demonstrations", "this condition shows a score sheet, not demonstrations"));
    };
    if e.demonstration < 0 || e.demonstration as usize >= level.demonstrations.len() {
        return Err(AppError::invalid("invalid_body", format!("demonstration must be between 0 and {}", level.demonstrations.len() - 1)));
    }
    let speed = e.speed.filter(|s| s.is_finite() && *s > 0.0 && *s <= 16.0);
    let watched_ms = e.watched_ms.filter(|&ms| (0..=86_400_000).contains(&ms));
    let mut tx = state.store.begin().await?;
    match e.event {
        PlayEventKind::Start => {
            tx.start_play(p.id, round, e.demonstration, speed).await?;
        }
        PlayEventKind::End => tx.end_play(p.id, round, e.demonstration, watched_ms, speed, false).await?,
    }
    tx.commit().await?;
    Ok(())
}

/// The demonstrations of a round the participant watched to their end.
pub async fn watched(state: &Context, p: &ParticipantRow, round: i64) -> AppResult<Vec<i64>> {
    Ok(state.store.views(p.id, round).await?.into_iter().filter(|&v| v != SCORE_SHEET).collect())
}
