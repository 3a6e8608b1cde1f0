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
    let sim = ex.simulated.as_str();
    keyset(sink, 0, |after| ex.store.export_rounds(after, sim, ex.version.as_deref(), PAGE), |r| r.g.id, |r| row(ex, r)).await
}

fn row(ex: &Exporter<'_>, r: &RoundExport) -> Vec<String> {
    let g = &r.g;
    let k = ex.study.condition(&r.who.condition).and_then(|c| c.complexity());
    let practice = g.round < 0;
    let level = k.filter(|_| !practice).and_then(|k| ex.bundle.level(&g.configuration, k));
    let options = r.strategy_option_order.as_ref().map(|o| o.0.join("|"));
    let answer_ms = match (&g.finished_at, &r.strategy_answered_at) {
        (Some(a), Some(b)) => millis_between(a, b),
        _ => None,
    };
    let mut row = who(&r.who);
    row.extend([
        logical(practice),
        if practice { "NA".into() } else { g.round.to_string() },
        text(&g.configuration),
        k.filter(|_| !practice).map(|k| k.to_string()).unwrap_or_else(|| "NA".into()),
        level.map_or(0, |l| l.demonstrations.len()).to_string(),
        level.map_or(0, |l| l.demonstrated_steps).to_string(),
        num(g.score),
        num(g.optimal_score),
        opt_num(g.performance_ratio),
        r.turns.to_string(),
        opt_num(g.human_idle_share),
        opt_num(g.robot_idle_share),
        opt_num(g.concurrent_share),
        g.collisions.map(|c| c.to_string()).unwrap_or_else(|| "NA".into()),
        opt_num(g.mean_decision_ms),
        opt_text(&r.strategy_choice),
        r.strategy_correct.map(logical).unwrap_or_else(|| "NA".into()),
        opt_text(&options),
        opt_text(&r.strategy_answered_at),
        opt_num(answer_ms),
        text(&g.started_at),
        opt_text(&g.finished_at),
    ]);
    row
}
