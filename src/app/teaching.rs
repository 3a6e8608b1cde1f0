//! A round's teaching: the demonstrations of the participant's complexity, or the score
//! sheet in the explicit condition; and the record of which demonstrations were watched.

use super::{AppError, AppResult, Context, position, require_stage};
use crate::api::{PerKind, Rewards, TeachingMaterial, Viewed};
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
    let mut tx = state.store.begin().await?;
    tx.record_view(p.id, round, v.demonstration).await?;
    tx.commit().await?;
    Ok(())
}

/// The demonstrations of a round the participant watched to their end.
pub async fn watched(state: &Context, p: &ParticipantRow, round: i64) -> AppResult<Vec<i64>> {
    Ok(state.store.views(p.id, round).await?.into_iter().filter(|&v| v != SCORE_SHEET).collect())
}
