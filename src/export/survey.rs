//! `survey.csv`: one row per participant and questionnaire item, raw and scored.

use super::{Column, Exporter, Sink, logical, stream, text, who};
use crate::store::export_rows::SurveyExport;

pub(super) const COLUMNS: &[Column] = &[
    Column("item", "factor", "questionnaire item id (study file)"),
    Column("scale", "factor", "scale the item belongs to; NA for an attention item"),
    Column("reverse", "logical", "reverse-scored item"),
    Column("raw", "integer", "answer as given, on the study file's scale (default 1-7)"),
    Column("scored", "integer", "answer scored so that higher means more of the scale (min + max - raw for reverse items)"),
    Column("attention", "logical", "an attention item (an instructed response or a statement nobody could agree with): counted in no scale"),
    Column("attention_passed", "logical", "an attention item answered with one of its passing answers; NA for the scales' items"),
    Column("answered_at", "datetime", "answer stored (ISO-8601, UTC)"),
    Column(
        "shown_position",
        "integer",
        "position (1-based) at which the item was shown to this participant: items come in a seeded random order per participant; NA when not recorded",
    ),
];

pub(super) async fn write(ex: &Exporter<'_>, sink: &mut Sink) -> anyhow::Result<()> {
    stream(sink, ex.store.export_survey(ex.people()), |a| row(ex, a)).await
}

fn row(ex: &Exporter<'_>, a: &SurveyExport) -> Vec<String> {
    let survey = &ex.study_of(a.who.study_version.as_deref()).survey;
    let item = survey.items.iter().find(|i| i.id == a.item_id);
    let mut row = who(&a.who);
    row.extend([
        text(&a.item_id),
        item.filter(|i| !i.is_attention()).map(|i| text(&i.scale)).unwrap_or_else(|| "NA".into()),
        item.map(|i| logical(i.reverse)).unwrap_or_else(|| "NA".into()),
        a.value.to_string(),
        item.filter(|i| !i.is_attention()).map(|i| survey.scored(i, a.value).to_string()).unwrap_or_else(|| "NA".into()),
        item.map(|i| logical(i.is_attention())).unwrap_or_else(|| "NA".into()),
        item.filter(|i| i.is_attention()).map(|i| logical(i.passes(a.value))).unwrap_or_else(|| "NA".into()),
        text(&a.answered_at),
        a.shown_position.map(|p| (p + 1).to_string()).unwrap_or_else(|| "NA".into()),
    ]);
    row
}
