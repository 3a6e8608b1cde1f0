//! `GET /admin/participants`: the participants under the list's filters, newest first, or the
//! one who enrolled with a recruiting-platform id (a withdrawal arrives as one).

use super::AdminPage;
use crate::app::admin::{FilterQuery, filtered_participants, status};
use crate::store::minutes_ago;
use crate::web::AppState;
use crate::web::error::ApiError;
use askama::Template;
use askama_web::WebTemplate;
use axum::extract::{Query, State};
use axum::response::{IntoResponse, Response};
use std::sync::Arc;

struct ListRow {
    code: String,
    phase: &'static str,
    condition: String,
    stage: String,
    status: String,
    excluded: bool,
    reason: String,
    simulated: bool,
    created_at: String,
}

#[derive(Template, WebTemplate)]
#[template(path = "admin/participants.html")]
struct ParticipantsPage {
    title: String,
    rows: Vec<ListRow>,
    conditions: Vec<String>,
    condition: String,
    stage: String,
    excluded: String,
    simulated: String,
    /// The phase shown (`FilterQuery::keeps_phase`): the list shows every phase by default.
    phase: String,
    /// The platform id searched for, as the experimenter typed it (the only id the page shows).
    platform_id: String,
}

pub(super) async fn participants(State(s): State<Arc<AppState>>, _: AdminPage, Query(q): Query<FilterQuery>) -> Result<Response, ApiError> {
    let since = minutes_ago(s.study.active_window_minutes);
    let list = filtered_participants(&s, &q).await?;
    let exclusions = crate::app::exclusions::Exclusions::read(&s.store).await?;
    let rows = list
        .iter()
        .map(|p| {
            let broken: Vec<String> = exclusions.rules_of(p.id).iter().map(|r| format!("rule {r}")).collect();
            ListRow {
                code: p.code.clone(),
                phase: p.phase.as_str(),
                condition: p.condition.clone(),
                stage: if p.stage.has_round() { format!("{} (round {})", p.stage.as_str(), p.round) } else { p.stage.as_str().to_string() },
                status: status(p, &since).into(),
                excluded: p.excluded || !broken.is_empty(),
                // The rules first, then the experimenter's own reason.
                reason: broken.into_iter().chain(p.exclusion_reason.clone().filter(|_| p.excluded)).collect::<Vec<_>>().join("; "),
                simulated: p.simulated,
                created_at: p.created_at.clone(),
            }
        })
        .collect();
    Ok(ParticipantsPage {
        title: s.study.title.clone(),
        rows,
        conditions: s.study.conditions.iter().map(|c| c.name.clone()).collect(),
        condition: q.condition.clone().unwrap_or_default(),
        stage: q.stage.clone().unwrap_or_default(),
        excluded: q.excluded.clone().unwrap_or_default(),
        simulated: q.simulated.clone().unwrap_or_else(|| "include".into()),
        phase: q.phase.clone().filter(|p| !p.trim().is_empty()).unwrap_or_else(|| "all".into()),
        platform_id: q.platform_id.clone().unwrap_or_default().trim().to_string(),
    }
    .into_response())
}
