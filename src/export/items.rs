//! `items.csv`: the questionnaire's items as the participants read them, in the study
//! file's order, so that an analysis never needs the study file to know what was asked.

use super::{Column, Exporter, Sink, logical, opt_text, rows_to_csv, text};

pub(super) const COLUMNS: &[Column] = &[
    Column("item", "factor", "questionnaire item id, as in survey.csv"),
    Column("scale", "factor", "scale the item belongs to; NA for an attention item"),
    Column("text", "string", "the item's wording, as shown"),
    Column("reverse", "logical", "reverse-scored item (scored = min + max - raw)"),
    Column("file_position", "integer", "position of the item in the study file (1-based)"),
    Column("min", "integer", "lowest answer of the item's scale"),
    Column("max", "integer", "highest answer of the item's scale"),
    Column("attention", "logical", "an attention item (an instructed response or a statement nobody could agree with): counted in no scale"),
    Column("passing_answers", "string", "an attention item's passing answers, separated by ';'; NA for the scales' items"),
    Column(
        "study_version",
        "string",
        "fingerprint (sha256) of the study version whose questionnaire this is: each exported version lists its own items, as its participants read them",
    ),
];

pub(super) async fn write(ex: &Exporter<'_>, sink: &mut Sink) -> anyhow::Result<()> {
    let mut rows = Vec::new();
    for (version, study) in ex.selected_studies() {
        let s = &study.survey;
        rows.extend(s.items.iter().enumerate().map(|(i, it)| {
            let scale = if it.is_attention() { "NA".to_string() } else { text(&it.scale) };
            let passing = it.attention.as_ref().map(|p| p.iter().map(i64::to_string).collect::<Vec<_>>().join(";"));
            vec![
                text(&it.id),
                scale,
                text(&it.text),
                logical(it.reverse),
                (i + 1).to_string(),
                s.min.to_string(),
                s.max.to_string(),
                logical(it.is_attention()),
                opt_text(&passing),
                text(&version),
            ]
        }));
    }
    sink.send(rows_to_csv(rows)?).await
}
