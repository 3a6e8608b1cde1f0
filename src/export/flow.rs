//! `flow.csv`: the participant flow (CONSORT style) by condition, as the dashboard shows it,
//! and the function that computes it from the stored participants for every caller.

use super::{Column, Exporter, Sink, text};
use crate::analysis::flow::{Flow, FlowParticipant, FlowRow, flow};
use crate::store::{Store, StoreResult, minutes_ago};
use crate::study::Study;
use crate::study::selection::Selection;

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

/// The flow of the selected participants.
pub async fn compute(store: &Store, study: &Study, selection: &Selection) -> StoreResult<Flow> {
    let since = minutes_ago(study.active_window_minutes);
    let rules = store.rule_exclusions().await?;
    let people: Vec<FlowParticipant> = store
        .participants()
        .await?
        .into_iter()
        .filter(|p| selection.keeps(p.study_version.as_deref(), p.phase, p.simulated))
        .map(|p| {
            let mut exclusions: Vec<String> = rules.iter().filter(|r| r.participant_id == p.id).map(|r| r.rule.clone()).collect();
            if p.excluded {
                exclusions.push("manual".into());
            }
            FlowParticipant {
                active: p.completed_at.is_none() && p.last_seen_at.as_str() >= since.as_str(),
                condition: p.condition,
                stage: p.stage,
                round: p.round.max(0) as u32,
                exclusions,
            }
        })
        .collect();
    let conditions: Vec<String> = study.conditions.iter().map(|c| c.name.clone()).collect();
    let rules: Vec<(String, String)> = study.exclusions.iter().map(|r| (r.id.clone(), r.reason.clone())).collect();
    Ok(flow(&conditions, study.configurations.len(), &rules, &people))
}

pub(super) async fn write(ex: &Exporter<'_>, sink: &mut Sink) -> anyhow::Result<()> {
    let f = compute(ex.store, ex.study, &ex.selection()).await?;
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
