//! `flow.csv`: the participant flow (CONSORT style) by condition, as the dashboard shows it.

use super::{Column, Exporter, Sink, text};
use crate::analysis::flow::FlowRow;
use crate::app::flow::compute;

pub(super) const COLUMNS: &[Column] = &[
    Column("table", "factor", "flow: each participant counted once, under the first exclusion rule they broke; broken: every rule each finished participant broke"),
    Column(
        "step",
        "string",
        "consented, screened_out, assigned, started_round_<n>, in_progress, left_before_check, dropped_out, finished, excluded_<rule>, excluded_manual, analysed; broke_<rule>",
    ),
    Column("label", "string", "the step in words, as the dashboard's figure shows it"),
    Column("condition", "factor", "a condition, or all for the total"),
    Column("n", "integer", "participants"),
];

pub(super) async fn write(ex: &Exporter<'_>, sink: &mut Sink) -> anyhow::Result<()> {
    let f = compute(ex.store, ex.study, &ex.selection).await?;
    let mut rows = Vec::new();
    let mut add = |table: &str, r: &FlowRow| {
        for (c, n) in f.conditions.iter().zip(&r.by_condition) {
            rows.push(vec![table.to_string(), text(&r.step), text(&r.label), text(c), n.to_string()]);
        }
        rows.push(vec![table.to_string(), text(&r.step), text(&r.label), "all".into(), r.total.to_string()]);
    };
    for r in &f.rows {
        add("flow", r);
    }
    for r in &f.broken {
        add("broken", r);
    }
    sink.send(super::rows_to_csv(rows)?).await
}
