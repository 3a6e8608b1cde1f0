//! `teaching_views.csv`: one row per participant, round and teaching material: each
//! demonstration served (with when, its plays and the time they ran) and the score sheet of
//! the explicit condition.

use super::{Column, Exporter, Sink, opt_text, stream, text, who};
use crate::store::export_rows::ViewExport;

pub(super) const COLUMNS: &[Column] = &[
    Column("round", "integer", "round index (0-based) the material taught"),
    Column("configuration", "factor", "reward configuration of the round"),
    Column("material", "factor", "demonstration, or score_sheet in the explicit condition"),
    Column("demonstration", "integer", "index of the demonstration in the round's teaching set (0-based); NA for the score sheet"),
    Column("steps", "integer", "steps of the demonstration; NA for the score sheet"),
    Column("served_at", "datetime", "the demonstration was first sent to the participant (ISO-8601, UTC); NA for the score sheet"),
    Column("plays", "integer", "plays started (teaching_plays.csv has each one)"),
    Column("complete_plays", "integer", "plays that ran from the first step to the last at 2x speed or slower"),
    Column("watched_ms", "number", "milliseconds the demonstration played, pauses not counted, summed over its plays; NA when none reported"),
    Column("viewed_at", "datetime", "the material counted as watched (ISO-8601, UTC); NA when it never did; the score sheet counts when shown"),
    Column("served_to_viewed_ms", "number", "viewed_at - served_at in milliseconds"),
];

pub(super) async fn write(ex: &Exporter<'_>, sink: &mut Sink) -> anyhow::Result<()> {
    stream(sink, ex.store.export_views(ex.people()), row).await
}

fn row(v: &ViewExport) -> Vec<String> {
    let score_sheet = v.demonstration < 0;
    let na = || "NA".to_string();
    let gap = match (&v.served_at, &v.viewed_at) {
        (Some(a), Some(b)) => crate::store::millis_between(a, b),
        _ => None,
    };
    let mut row = who(&v.who);
    row.extend([
        v.round.to_string(),
        v.round_order.get(v.round as usize).map(|c| text(c)).unwrap_or_else(na),
        if score_sheet { "score_sheet" } else { "demonstration" }.into(),
        if score_sheet { na() } else { v.demonstration.to_string() },
        v.steps.map(|s| s.to_string()).unwrap_or_else(na),
        opt_text(&v.served_at),
        v.plays.to_string(),
        v.complete_plays.to_string(),
        v.watched_ms.map(|m| m.to_string()).unwrap_or_else(na),
        opt_text(&v.viewed_at),
        super::opt_num(gap),
    ]);
    row
}
