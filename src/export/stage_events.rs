//! `stage_events.csv`: one row per stage a participant entered, with when, and the time
//! they spent there (until they entered the next).

use super::{Column, Exporter, PAGE, Sink, keyset, millis_between, opt_num, opt_text, text, who};
use crate::store::export_rows::StageExport;
use crate::study::Stage;

pub(super) const COLUMNS: &[Column] = &[
    Column("stage", "factor", "the stage entered: practice, teaching, game, strategy, survey, completion, done"),
    Column("round", "integer", "round of a round stage (teaching, game, strategy; 0-based); NA for the others"),
    Column("entered_at", "datetime", "the participant entered the stage (ISO-8601, UTC)"),
    Column("left_at", "datetime", "the participant entered the next stage (ISO-8601, UTC); NA while there, or where they stopped"),
    Column("stage_ms", "number", "left_at - entered_at in milliseconds: the time on the stage"),
];

pub(super) async fn write(ex: &Exporter<'_>, sink: &mut Sink) -> anyhow::Result<()> {
    keyset(sink, 0, |after| ex.store.export_stage_events(after, ex.people(), PAGE), |r| r.id, row).await
}

fn row(r: &StageExport) -> Vec<String> {
    let in_round = Stage::parse(&r.stage).is_some_and(Stage::has_round);
    let ms = r.left_at.as_deref().and_then(|l| millis_between(&r.entered_at, l));
    let mut row = who(&r.who);
    row.extend([text(&r.stage), if in_round { r.round.to_string() } else { "NA".into() }, text(&r.entered_at), opt_text(&r.left_at), opt_num(ms)]);
    row
}
