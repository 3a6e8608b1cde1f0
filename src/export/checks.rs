//! `checks.csv`: every answer to a check, one row each: the comprehension check's items by
//! attempt, then the questionnaire's attention items, each with whether it passed.

use super::{Column, Exporter, Sink, logical, stream, text, who};
use crate::store::export_rows::{ComprehensionExport, SurveyExport};

pub(super) const COLUMNS: &[Column] = &[
    Column("check", "factor", "the check's item id (study file: checks.comprehension or an attention item of the survey)"),
    Column("kind", "factor", "comprehension (after the practice, with attempts) or attention (an item of the questionnaire)"),
    Column("attempt", "integer", "the attempt of the comprehension check (1 = first); 1 for an attention item"),
    Column("answer", "string", "the option chosen (comprehension, its text) or the answer given on the survey's scale (attention)"),
    Column("correct", "logical", "the correct option (comprehension) or a passing answer (attention)"),
    Column("answered_at", "datetime", "answer stored (ISO-8601, UTC)"),
    Column("ms", "integer", "comprehension: milliseconds from the attempt's start (the check's first page or the attempt before) to the answer; NA for attention items"),
];

pub(super) async fn write(ex: &Exporter<'_>, sink: &mut Sink) -> anyhow::Result<()> {
    stream(sink, ex.store.export_comprehension(ex.people()), |a| comprehension(ex, a)).await?;
    let attention = |id: &str| ex.study.survey.items.iter().find(|i| i.id == id && i.is_attention());
    if !ex.study.survey.items.iter().any(|i| i.is_attention()) {
        return Ok(());
    }
    stream(sink, ex.store.export_survey(ex.people()), |a: &SurveyExport| match attention(&a.item_id) {
        Some(item) => {
            let mut row = who(&a.who);
            row.extend([text(&a.item_id), "attention".into(), "1".into(), a.value.to_string(), logical(item.passes(a.value)), text(&a.answered_at), "NA".into()]);
            row
        }
        None => Vec::new(),
    })
    .await
}

fn comprehension(ex: &Exporter<'_>, a: &ComprehensionExport) -> Vec<String> {
    let option = ex.study.comprehension.as_ref().and_then(|c| c.items.iter().find(|i| i.id == a.item_id)).and_then(|i| i.options.get(a.answer as usize));
    let mut row = who(&a.who);
    row.extend([
        text(&a.item_id),
        "comprehension".into(),
        a.attempt.to_string(),
        option.map(|o| text(o)).unwrap_or_else(|| a.answer.to_string()),
        logical(a.correct),
        text(&a.answered_at),
        a.ms.map(|m| m.to_string()).unwrap_or_else(|| "NA".into()),
    ]);
    row
}
