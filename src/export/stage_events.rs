//! `stage_events.csv`: one row per stage a participant entered, with when, and the time
//! they spent there (until they entered the next).

use super::{Column, Exporter, PAGE, Sink, keyset, logical, millis_between, opt_num, opt_text, text, version_and_phase};
use crate::store::export_rows::StageExport;
use crate::study::Stage;

pub(super) const COLUMNS: &[Column] = &[
    Column("participant", "string", "random participant code"),
    Column("condition", "factor", "between-subjects condition"),
    Column("excluded", "logical", "participant excluded by the experimenter"),
    Column("simulated", "logical", "simulated participant"),
    super::STUDY_VERSION,
    super::PHASE,
    Column("stage", "factor", "the stage entered: practice, teaching, game, strategy, survey, completion, done"),
    Column("round", "integer", "round of a round stage (teaching, game, strategy; 0-based); NA for the others"),
    Column("entered_at", "datetime", "the participant entered the stage (ISO-8601, UTC)"),
    Column("left_at", "datetime", "the participant entered the next stage (ISO-8601, UTC); NA while there, or where they stopped"),
    Column("stage_ms", "number", "left_at - entered_at in milliseconds: the time on the stage"),
];

pub(super) async fn write(ex: &Exporter<'_>, sink: &mut Sink) -> anyhow::Result<()> {
    let sim = ex.simulated.as_str();
    keyset(sink, 0, |after| ex.store.export_stage_events(after, sim, ex.version.as_deref(), PAGE), |r| r.event.id, row).await
}

fn row(r: &StageExport) -> Vec<String> {
    let e = &r.event;
    let in_round = Stage::parse(&e.stage).is_some_and(Stage::has_round);
    let ms = r.left_at.as_deref().and_then(|l| millis_between(&e.entered_at, l));
    let mut row = vec![text(&r.code), text(&r.condition), logical(r.excluded), logical(r.simulated)];
    row.extend(version_and_phase(&r.study_version, &r.phase));
    row.extend([
        text(&e.stage),
        if in_round { e.round.to_string() } else { "NA".into() },
        text(&e.entered_at),
        opt_text(&r.left_at),
        opt_num(ms),
    ]);
    row
}
