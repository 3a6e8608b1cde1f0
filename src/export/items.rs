//! `items.csv`: the questionnaire's items as the participants read them, in the study
//! file's order, so that an analysis never needs the study file to know what was asked.

use super::{Column, Exporter, Sink, logical, opt_text, rows_to_csv, text};

pub(super) const COLUMNS: &[Column] = &[
    Column("item", "factor", "questionnaire item id, as in survey.csv"),
    Column("scale", "factor", "scale the item belongs to"),
    Column("text", "string", "the item's wording, as shown"),
    Column("reverse", "logical", "reverse-scored item (scored = min + max - raw)"),
    Column("file_position", "integer", "position of the item in the study file (1-based)"),
    Column("min", "integer", "lowest answer of the item's scale"),
    Column("max", "integer", "highest answer of the item's scale"),
    Column("study_version", "string", "fingerprint of the study version whose questionnaire this is (the exported one; NA when every version is exported)"),
];

pub(super) async fn write(ex: &Exporter<'_>, sink: &mut Sink) -> anyhow::Result<()> {
    let s = &ex.study.survey;
    let rows = s
        .items
        .iter()
        .enumerate()
        .map(|(i, it)| vec![text(&it.id), text(&it.scale), text(&it.text), logical(it.reverse), (i + 1).to_string(), s.min.to_string(), s.max.to_string(), opt_text(&ex.version)])
        .collect();
    sink.send(rows_to_csv(rows)?).await
}
