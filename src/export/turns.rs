//! `turns.csv`: one row per participant, round and turn, with the counts before the turn
//! (a column per kind) and the optimal human action there.

use super::{Column, Exporter, Sink, logical, millis_between, num, opt_num, stream, text, who};
use crate::game::{Counts, State};
use crate::store::export_rows::TurnExport;
use crate::study::Study;

const COLUMNS_HEAD: &[Column] = &[
    Column("practice", "logical", "TRUE for a turn of the practice game; the analysis leaves them out"),
    Column("round", "integer", "round index (0-based); NA for the practice game"),
    Column("configuration", "factor", "reward configuration of the round; the practice configuration for the practice game"),
    Column("turn", "integer", "turn index within the game (0-based)"),
];

const COLUMNS_TAIL: &[Column] = &[
    Column("steps_left_before", "integer", "steps of the horizon left before the turn"),
    Column("human", "factor", "the participant's action: none or a kind"),
    Column("robot", "factor", "the robot's action (its part of the optimal joint policy for the state)"),
    Column("optimal_human", "factor", "the human's part of the optimal joint action in the state before the turn"),
    Column("human_optimal", "logical", "human equals optimal_human"),
    Column("collision", "logical", "both chose the same kind, so nobody picked"),
    Column("reward", "number", "reward of the turn under the round's configuration"),
    Column("score", "number", "team score after the turn"),
    Column("shown_at", "datetime", "server time the state before the turn was shown (ISO-8601, UTC)"),
    Column("received_at", "datetime", "server time the action arrived (ISO-8601, UTC)"),
    Column("server_ms", "number", "received_at - shown_at in milliseconds"),
    Column("decision_ms", "number", "decision time reported by the client, milliseconds; NA when not reported"),
];

/// The fixed head, a `<kind>_before` column per kind, then the fixed tail.
pub(super) fn columns(study: &Study) -> Vec<(String, &'static str, String)> {
    let mut v = super::with_who(COLUMNS_HEAD);
    for k in study.kinds.names() {
        v.push((format!("{k}_before"), "integer", format!("{k} objects on the table before the turn")));
    }
    v.extend(super::fixed(COLUMNS_TAIL));
    v
}

pub(super) async fn write(ex: &Exporter<'_>, sink: &mut Sink) -> anyhow::Result<()> {
    stream(sink, ex.store.export_turns(ex.people()), |r| row(ex, r)).await
}

fn row(ex: &Exporter<'_>, r: &TurnExport) -> Vec<String> {
    let counts: Vec<u8> = r.counts_before.clone();
    let state = State { counts: Counts(counts.clone()), steps_left: r.steps_left_before as u32 };
    let optimal = ex.robots.get(&r.configuration).filter(|tab| tab.contains(&state)).and_then(|tab| tab.policy(&state)).map(|a| ex.study.kinds.action_name(a.human).to_string());
    let practice = r.round < 0;
    let round = if practice { "NA".into() } else { r.round.to_string() };
    let mut row = who(&r.who);
    row.extend([logical(practice), round, text(&r.configuration), r.turn.to_string()]);
    for i in 0..ex.study.kinds.len() {
        row.push(counts.get(i).map(|c| c.to_string()).unwrap_or_else(|| "NA".into()));
    }
    row.extend([
        r.steps_left_before.to_string(),
        text(&r.human),
        text(&r.robot),
        optimal.clone().unwrap_or_else(|| "NA".into()),
        optimal.map(|o| logical(o == r.human)).unwrap_or_else(|| "NA".into()),
        logical(r.collision),
        num(r.reward),
        num(r.score),
        text(&r.shown_at),
        text(&r.received_at),
        opt_num(millis_between(&r.shown_at, &r.received_at)),
        opt_num(r.decision_ms),
    ]);
    row
}
