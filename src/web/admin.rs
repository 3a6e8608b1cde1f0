//! The experimenter's JSON side: the summary of enrolment, balance and results.

use super::AppState;
use super::auth::Admin;
use super::error::ApiResult;
use crate::store::minutes_ago;
use crate::study::mean_se;
use axum::extract::State;
use axum::routing::get;
use axum::{Json, Router};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::sync::Arc;

pub fn router() -> Router<Arc<AppState>> {
    Router::new().route("/api/v1/admin/summary", get(summary))
}

fn stat(values: &[f64]) -> Value {
    match mean_se(values) {
        Some((m, se)) => json!({"n": values.len(), "mean": m, "se": se}),
        None => json!({"n": 0, "mean": null, "se": null}),
    }
}

/// Enrolment, balance and results by condition. Excluded participants are counted in
/// enrolment but left out of every statistic.
pub async fn summary_json(s: &AppState) -> ApiResult<Value> {
    let participants = s.store.participants().await?;
    let games = s.store.games().await?;
    let strategies = s.store.strategy_answers().await?;
    let since = minutes_ago(s.study.active_window_minutes);
    let mut out = Vec::new();
    let mut counted = Vec::new();
    for c in &s.study.conditions {
        let members: Vec<_> = participants.iter().filter(|p| p.condition == c.name).collect();
        let mut by_stage: BTreeMap<&str, usize> = BTreeMap::new();
        for p in &members {
            *by_stage.entry(p.stage.as_str()).or_default() += 1;
        }
        let completed = members.iter().filter(|p| p.completed_at.is_some()).count();
        let active = members.iter().filter(|p| p.completed_at.is_none() && p.last_seen_at >= since).count();
        let abandoned = members.len() - completed - active;
        counted.push(completed + active);
        let included: Vec<i64> = members.iter().filter(|p| !p.excluded).map(|p| p.id).collect();
        // Performance per participant: the mean ratio over their finished rounds.
        let mut per_participant = Vec::new();
        for id in &included {
            let ratios: Vec<f64> = games.iter().filter(|g| g.participant_id == *id && g.round >= 0).filter_map(|g| g.performance_ratio).collect();
            if !ratios.is_empty() {
                per_participant.push(ratios.iter().sum::<f64>() / ratios.len() as f64);
            }
        }
        let mut accuracy = Vec::new();
        for id in &included {
            let answers: Vec<f64> = strategies.iter().filter(|a| a.participant_id == *id).map(|a| a.correct as u8 as f64).collect();
            if !answers.is_empty() {
                accuracy.push(answers.iter().sum::<f64>() / answers.len() as f64);
            }
        }
        out.push(json!({
            "condition": c.name,
            "complexity": c.complexity,
            "total": members.len(),
            "completed": completed,
            "active": active,
            "abandoned": abandoned,
            "excluded": members.iter().filter(|p| p.excluded).count(),
            "simulated": members.iter().filter(|p| p.simulated).count(),
            "by_stage": by_stage,
            "performance_ratio": stat(&per_participant),
            "strategy_accuracy": stat(&accuracy),
        }));
    }
    let spread = counted.iter().max().unwrap_or(&0) - counted.iter().min().unwrap_or(&0);
    Ok(json!({
        "study_hash": s.study.hash,
        "participants": participants.len(),
        "conditions": out,
        "balance": {"counted": counted, "spread": spread, "active_window_minutes": s.study.active_window_minutes},
    }))
}

async fn summary(State(s): State<Arc<AppState>>, _: Admin) -> ApiResult<Json<Value>> {
    Ok(Json(summary_json(&s).await?))
}
