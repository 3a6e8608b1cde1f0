//! `codebook.csv`: one row per column of every other table, from the tables' own columns.

use super::{Column, Exporter, Sink, Table, opt_text, rows_to_csv, text};

pub(super) const COLUMNS: &[Column] = &[
    Column("file", "string", "export file"),
    Column("column", "string", "column name"),
    Column("type", "factor", "string, factor, integer, number, logical (TRUE/FALSE) or datetime (ISO-8601 UTC); NA marks a missing value"),
    Column("description", "string", "what the column holds"),
    Column("levels", "string", "a factor's levels separated by |; NA for other types"),
];

pub(super) async fn write(ex: &Exporter<'_>, sink: &mut Sink) -> anyhow::Result<()> {
    let mut rows = Vec::new();
    for t in Table::documented() {
        for (name, ty, description) in ex.columns(t) {
            let levels = if ty == "factor" { ex.levels(t, &name).map(|l| l.join("|")) } else { None };
            rows.push(vec![t.file_name().to_string(), name, ty.to_string(), text(&description), opt_text(&levels)]);
        }
    }
    sink.send(rows_to_csv(rows)?).await
}
