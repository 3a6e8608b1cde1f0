//! `rounds.csv`: one row per participant and game: the round games and, flagged, the practice.

use super::{Column, Exporter, PAGE, Sink, keyset, logical, millis_between, num, opt_num, opt_text, text, who};
use crate::store::export_rows::RoundExport;

pub(super) const COLUMNS: &[Column] = &[
    Column("practice", "logical", "TRUE for the practice game, which teaches the controls before the rounds; the analysis leaves it out"),
    Column("round", "integer", "round index (0-based); NA for the practice game"),
    Column("configuration", "factor", "reward configuration of the round (within-subjects); the practice configuration for the practice game"),
    Column("complexity", "integer", "objects per kind at most in the demonstrations shown; NA in the explicit condition"),
    Column("demonstrations", "integer", "demonstrations shown before the game; 0 in the explicit condition"),
    Column("demonstrated_steps", "integer", "steps in those demonstrations"),
    Column("team_score", "number", "sum of the rewards of the game's turns"),
    Column("optimal_score", "number", "score of the optimal joint policy on the game's context"),
    Column("performance_ratio", "number", "team_score / optimal_score; NA until the game ends"),
    Column("turns", "integer", "turns played"),
    Column("human_idle_share", "number", "share of turns the human chose none (Hoffman 2019, turn-based)"),
    Column("robot_idle_share", "number", "share of turns the robot chose none"),
    Column("concurrent_share", "number", "share of turns both agents reached for an object"),
    Column("collisions", "integer", "turns both reached for the same kind (nobody picks)"),
    Column("mean_decision_ms", "number", "mean client-reported decision time per turn, milliseconds; NA when not reported"),
    Column("strategy_choice", "factor", "configuration whose strategy sentence the participant chose; NA before answering"),
    Column("strategy_correct", "logical", "strategy_choice is the round's configuration"),
    Column("strategy_options", "string", "the configurations whose strategy sentences were offered, in the order shown, separated by |; NA before answering"),
    Column("strategy_answered_at", "datetime", "strategy answer stored (ISO-8601, UTC); NA before answering"),
    Column("strategy_answer_ms", "number", "strategy_answered_at - finished_at in milliseconds: from the end of the game to the strategy answer"),
    Column("started_at", "datetime", "game started (ISO-8601, UTC)"),
    Column("finished_at", "datetime", "game finished (ISO-8601, UTC); NA when unfinished"),
];

pub(super) async fn write(ex: &Exporter<'_>, sink: &mut Sink) -> anyhow::Result<()> {
    keyset(sink, 0, |after| ex.store.export_rounds(after, ex.people(), PAGE), |r| r.id, |r| row(ex, r)).await
}

fn row(ex: &Exporter<'_>, r: &RoundExport) -> Vec<String> {
    let k = ex.study.condition(&r.who.condition).and_then(|c| c.complexity());
    let practice = r.round < 0;
    let level = k.filter(|_| !practice).and_then(|k| ex.bundle.level(&r.configuration, k));
    let options = r.strategy_option_order.as_ref().map(|o| o.join("|"));
    let answer_ms = match (&r.finished_at, &r.strategy_answered_at) {
        (Some(a), Some(b)) => millis_between(a, b),
        _ => None,
    };
    let mut row = who(&r.who);
    row.extend([
        logical(practice),
        if practice { "NA".into() } else { r.round.to_string() },
        text(&r.configuration),
        k.filter(|_| !practice).map(|k| k.to_string()).unwrap_or_else(|| "NA".into()),
        level.map_or(0, |l| l.demonstrations.len()).to_string(),
        level.map_or(0, |l| l.demonstrated_steps).to_string(),
        num(r.score),
        num(r.optimal_score),
        opt_num(r.performance_ratio),
        r.turns.to_string(),
        opt_num(r.human_idle_share),
        opt_num(r.robot_idle_share),
        opt_num(r.concurrent_share),
        r.collisions.map(|c| c.to_string()).unwrap_or_else(|| "NA".into()),
        opt_num(r.mean_decision_ms),
        opt_text(&r.strategy_choice),
        r.strategy_correct.map(logical).unwrap_or_else(|| "NA".into()),
        opt_text(&options),
        opt_text(&r.strategy_answered_at),
        opt_num(answer_ms),
        text(&r.started_at),
        opt_text(&r.finished_at),
    ]);
    row
}
