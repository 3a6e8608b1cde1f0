//! `rounds.csv`: one row per participant and game: the round games and, flagged, the practice.

use super::{Column, Exporter, Sink, logical, millis_between, num, opt_num, opt_text, stream, text, who};
use crate::store::export_rows::RoundExport;
use crate::study::plan::TeachingMethod;
use crate::study::random_draw::DemonstrationPool;
use std::collections::HashMap;

type Pools = HashMap<(String, u8), DemonstrationPool>;

pub(super) const COLUMNS: &[Column] = &[
    Column("practice", "logical", "TRUE for the practice game, which teaches the controls before the rounds; the analysis leaves it out"),
    Column("round", "integer", "round index (0-based); NA for the practice game"),
    Column("configuration", "factor", "reward configuration of the round (within-subjects); the practice configuration for the practice game"),
    Column(
        "teaching",
        "factor",
        "the condition's teaching method: demonstrations (machine-taught), score_sheet, none, random (demonstrations drawn at random) or demonstrations_and_sheet",
    ),
    Column("complexity", "integer", "objects per kind at most in the demonstrations shown (for random, in the contexts drawn from); NA without demonstrations"),
    Column("demonstrations", "integer", "demonstrations shown before the game; 0 without demonstrations"),
    Column("demonstrated_steps", "integer", "steps in those demonstrations"),
    Column("draw_seed", "integer", "random condition: the round's seed of the draw (the same seed draws the same contexts); NA otherwise"),
    Column(
        "demonstrated_contexts",
        "string",
        "the contexts of the demonstrations shown, in the order shown, separated by |; each as kind=count pairs (duck=1 lego=0 cup=2); NA without demonstrations",
    ),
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
    let pools = crate::study::random_draw::pools(ex.study);
    stream(sink, ex.store.export_rounds(ex.people()), |r| row(ex, &pools, r)).await
}

/// A context as `demonstrated_contexts` writes it: `duck=1 lego=0 cup=2`.
fn context_cell(ex: &Exporter<'_>, counts: &[u8]) -> String {
    ex.study.kinds.names().iter().zip(counts).map(|(k, c)| format!("{k}={c}")).collect::<Vec<_>>().join(" ")
}

fn row(ex: &Exporter<'_>, pools: &Pools, r: &RoundExport) -> Vec<String> {
    let method = ex.study.condition(&r.who.condition).map(|c| c.method);
    let practice = r.round < 0;
    let k = method.and_then(|m| m.complexity()).filter(|_| !practice);
    // What the round showed: the machine-taught set, or the random draw stored at enrolment.
    let shown: Vec<(Vec<u8>, usize)> = match (method, &r.drawn_contexts) {
        _ if practice => Vec::new(),
        (Some(TeachingMethod::Random { complexity }), Some(drawn)) => {
            drawn.iter().map(|c| (c.clone(), pools.get(&(r.configuration.clone(), complexity)).and_then(|p| p.demonstration_of(c)).map_or(0, |d| d.steps.len()))).collect()
        }
        (Some(m), _) => m
            .teaching_set()
            .and_then(|k| ex.bundle.level(&r.configuration, k))
            .map(|l| {
                l.demonstrations
                    .iter()
                    .map(|d| (ex.study.kinds.names().iter().map(|n| d.counts.get(n).and_then(|v| v.as_u64()).unwrap_or(0) as u8).collect(), d.steps.len()))
                    .collect()
            })
            .unwrap_or_default(),
        (None, _) => Vec::new(),
    };
    let contexts = (!shown.is_empty()).then(|| shown.iter().map(|(c, _)| context_cell(ex, c)).collect::<Vec<_>>().join("|"));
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
        method.filter(|_| !practice).map_or_else(|| "NA".into(), |m| m.word().to_string()),
        k.map(|k| k.to_string()).unwrap_or_else(|| "NA".into()),
        shown.len().to_string(),
        shown.iter().map(|(_, steps)| steps).sum::<usize>().to_string(),
        r.draw_seed.filter(|_| !practice).map_or_else(|| "NA".into(), |s| s.to_string()),
        opt_text(&contexts),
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
