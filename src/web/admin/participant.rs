//! `GET /admin/participants/{code}`: one participant, their games turn by turn beside the
//! optimal joint action with a replay of each, their answers and the exclusion form.

use super::AdminPage;
use crate::api::TurnDetail;
use crate::app::admin::participant_detail;
use crate::study::bundle::{DemonstrationJson, StepJson};
use crate::web::AppState;
use crate::web::error::ApiError;
use askama::Template;
use askama_web::WebTemplate;
use axum::extract::{Path, State};
use axum::response::{IntoResponse, Response};
use serde_json::Value;
use std::sync::Arc;

struct TurnView {
    turn: i64,
    counts: String,
    steps_left: i64,
    human: String,
    robot: String,
    optimal: String,
    human_ok: bool,
    collision: bool,
    reward: String,
    score: String,
    decision: String,
}

struct GameView {
    title: String,
    score: String,
    optimal: String,
    ratio: String,
    fluency: String,
    turns: Vec<TurnView>,
    replay_json: String,
}

#[derive(Template, WebTemplate)]
#[template(path = "admin/participant.html")]
struct ParticipantPage {
    title: String,
    kinds_json: String,
    code: String,
    phase: String,
    condition: String,
    stage: String,
    status: String,
    simulated: bool,
    excluded: bool,
    reason: String,
    /// The declared rules broken: rule, reason, measured value, bound.
    rules: Vec<(String, String, String, String)>,
    created_at: String,
    completed_at: String,
    demographics: String,
    rounds: String,
    games: Vec<GameView>,
    strategy: Vec<(i64, String, String, bool)>,
    survey: Vec<(String, String, String, i64, i64, bool)>,
}

pub(super) async fn participant(State(s): State<Arc<AppState>>, _: AdminPage, Path(code): Path<String>) -> Result<Response, ApiError> {
    let d = participant_detail(&s, &code).await?;
    let num = |v: Option<f64>| v.map(|x| format!("{}", (x * 1000.0).round() / 1000.0)).unwrap_or_else(|| "–".into());
    let games = d
        .games
        .iter()
        .map(|g| {
            let f = &g.fluency;
            let counts_of = |t: &TurnDetail| t.counts.iter().map(|(k, v)| format!("{k} {v}")).collect::<Vec<_>>().join(", ");
            let turns: Vec<TurnView> = g
                .turns
                .iter()
                .map(|t| TurnView {
                    turn: t.turn,
                    counts: counts_of(t),
                    steps_left: t.steps_left,
                    human: t.human.clone(),
                    robot: t.robot.clone(),
                    optimal: format!("{} / {}", t.optimal_human.as_deref().unwrap_or(""), t.optimal_robot.as_deref().unwrap_or("")),
                    human_ok: Some(&t.human) == t.optimal_human.as_ref(),
                    collision: t.collision,
                    reward: num(Some(t.reward)),
                    score: num(Some(t.score)),
                    decision: t.decision_ms.map(|m| format!("{:.0} ms", m)).unwrap_or_else(|| "–".into()),
                })
                .collect();
            // The replay uses the demonstration player: a game is a demonstration of what happened.
            let per_kind = |t: &TurnDetail| t.counts.iter().map(|(k, v)| (k.to_string(), Value::from(*v))).collect();
            let replay = g.turns.first().map(|first| {
                vec![DemonstrationJson {
                    counts: per_kind(first),
                    horizon: first.steps_left as u32,
                    steps: g
                        .turns
                        .iter()
                        .map(|t| StepJson {
                            counts: per_kind(t),
                            steps_left: t.steps_left as u32,
                            human: t.human.clone(),
                            robot: t.robot.clone(),
                            collision: t.collision,
                            reward: t.reward,
                            score: t.score,
                        })
                        .collect(),
                }]
            });
            GameView {
                title: if g.practice { "Practice game".into() } else { format!("Round {}: {}", g.round.unwrap_or(0), g.configuration) },
                score: num(Some(g.score)),
                optimal: num(Some(g.optimal_score)),
                ratio: num(g.performance_ratio),
                fluency: format!(
                    "human idle {} · robot idle {} · concurrent {} · collisions {} · mean decision {}",
                    num(f.human_idle_share),
                    num(f.robot_idle_share),
                    num(f.concurrent_share),
                    f.collisions.map(|c| c.to_string()).unwrap_or_else(|| "–".into()),
                    f.mean_decision_ms.map(|m| format!("{m:.0} ms")).unwrap_or_else(|| "–".into())
                ),
                turns,
                replay_json: replay.map(|r| serde_json::to_string(&r).unwrap_or_default().replace("</", "<\\/")).unwrap_or_default(),
            }
        })
        .collect();
    let strategy = d.strategy.iter().map(|a| (a.round, a.configuration.clone(), a.choice.clone(), a.correct)).collect();
    let survey = d
        .survey
        .iter()
        .map(|a| (a.item.clone(), a.scale.clone().unwrap_or_default(), a.text.clone().unwrap_or_default(), a.raw, a.scored.unwrap_or(0), a.reverse == Some(true)))
        .collect();
    Ok(ParticipantPage {
        title: s.study.title.clone(),
        kinds_json: serde_json::to_string(s.study.kinds.names()).unwrap_or_default(),
        code: d.participant_id.clone(),
        phase: d.phase.clone(),
        condition: d.condition.clone(),
        stage: d.stage.clone(),
        status: d.status.clone(),
        simulated: d.simulated,
        excluded: d.excluded,
        reason: d.exclusion_reason.clone().unwrap_or_default(),
        rules: d.rule_exclusions.iter().map(|b| (b.rule.clone(), b.reason.clone(), format!("{}", (b.value * 1000.0).round() / 1000.0), b.bound.clone())).collect(),
        created_at: d.created_at.clone(),
        completed_at: d.completed_at.clone().unwrap_or_default(),
        demographics: d.demographics.as_object().map(|m| m.iter().map(|(k, v)| format!("{k}: {v}")).collect::<Vec<_>>().join(", ")).unwrap_or_default(),
        rounds: d.rounds.iter().map(|r| r.configuration.clone()).collect::<Vec<_>>().join(" → "),
        games,
        strategy,
        survey,
    }
    .into_response())
}
