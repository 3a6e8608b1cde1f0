//! The participant flow (CONSORT style) of a selection, from the stored participants and
//! their exclusions: what the dashboard, `GET /api/v1/admin/flow` and `flow.csv` show.

use crate::analysis::flow::{Flow, FlowParticipant, flow};
use crate::store::{Store, StoreResult, minutes_ago};
use crate::study::Study;
use crate::study::selection::Selection;

/// The flow of the selected participants.
pub async fn compute(store: &Store, study: &Study, selection: &Selection) -> StoreResult<Flow> {
    let since = minutes_ago(study.active_window_minutes);
    let exclusions = super::exclusions::Exclusions::read(store).await?;
    let people: Vec<FlowParticipant> = store
        .participants()
        .await?
        .into_iter()
        .filter(|p| selection.keeps(p.study_version.as_deref(), p.phase, p.simulated))
        .map(|p| FlowParticipant {
            exclusions: exclusions.of(&p),
            active: p.completed_at.is_none() && p.last_seen_at.as_str() >= since.as_str(),
            condition: p.condition,
            stage: p.stage,
            round: p.round.max(0) as u32,
        })
        .collect();
    let conditions: Vec<String> = study.conditions.iter().map(|c| c.name.clone()).collect();
    let rules: Vec<(String, String)> = study.exclusions.iter().map(|r| (r.id.clone(), r.reason.clone())).collect();
    Ok(flow(&conditions, study.configurations.len(), &rules, &people))
}
