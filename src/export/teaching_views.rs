//! `teaching_views.csv`: one row per participant, round and teaching material marked as
//! watched (a demonstration, or the score sheet of the explicit condition).

use super::{Column, Exporter, PAGE, Sink, keyset, logical, text, version_and_phase};
use crate::store::export_rows::ViewExport;

pub(super) const COLUMNS: &[Column] = &[
    Column("participant", "string", "random participant code"),
    Column("condition", "factor", "between-subjects condition"),
    Column("excluded", "logical", "participant excluded by the experimenter"),
    Column("simulated", "logical", "simulated participant"),
    super::STUDY_VERSION,
    super::PHASE,
    Column("round", "integer", "round index (0-based) the material taught"),
    Column("configuration", "factor", "reward configuration of the round"),
    Column("material", "factor", "demonstration, or score_sheet in the explicit condition"),
    Column("demonstration", "integer", "index of the demonstration in the round's teaching set (0-based); NA for the score sheet"),
    Column("viewed_at", "datetime", "the material was marked as watched (ISO-8601, UTC)"),
];

pub(super) async fn write(ex: &Exporter<'_>, sink: &mut Sink) -> anyhow::Result<()> {
    let sim = ex.simulated.as_str();
    keyset(
        sink,
        (0, -1, -2),
        |after| ex.store.export_views(after, sim, ex.version.as_deref(), PAGE),
        |v| (v.participant_id, v.round, v.demonstration),
        row,
    )
    .await
}

fn row(v: &ViewExport) -> Vec<String> {
    let rounds = &v.round_order.0;
    let score_sheet = v.demonstration < 0;
    let mut row = vec![text(&v.code), text(&v.condition), logical(v.excluded), logical(v.simulated)];
    row.extend(version_and_phase(&v.study_version, &v.phase));
    row.extend([
        v.round.to_string(),
        rounds.get(v.round as usize).map(|c| text(c)).unwrap_or_else(|| "NA".into()),
        if score_sheet { "score_sheet" } else { "demonstration" }.into(),
        if score_sheet { "NA".into() } else { v.demonstration.to_string() },
        text(&v.viewed_at),
    ]);
    row
}
