//! `GET /admin/teaching`: every teaching set the conditions show, with its player, the
//! learner's answer and losses, and the score sheets of the explicit condition.

use super::AdminPage;
use crate::study::plan::TeachingMethod;
use crate::web::AppState;
use askama::Template;
use askama_web::WebTemplate;
use axum::extract::State;
use axum::response::{IntoResponse, Response};
use std::sync::Arc;

struct TeachingCell {
    configuration: String,
    condition: String,
    k: u8,
    demonstrations: usize,
    steps: usize,
    target: usize,
    uncovered: usize,
    greedy: usize,
    added: usize,
    exact: String,
    loss_mean: String,
    loss_max: String,
    game_loss_max: String,
    learner: String,
    json: String,
}

#[derive(Template, WebTemplate)]
#[template(path = "admin/teaching.html")]
struct TeachingPage {
    title: String,
    kinds_json: String,
    cells: Vec<TeachingCell>,
    sheets: Vec<(String, String, String, String)>,
    /// Teaching sets that lose reward, served only because the study file accepts it.
    loss_warnings: Vec<String>,
    /// Each condition: its name and what its rounds show.
    conditions: Vec<(String, String)>,
}

pub(super) async fn teaching(State(s): State<Arc<AppState>>, _: AdminPage) -> Response {
    let mut cells = Vec::new();
    for cfg in &s.study.configurations {
        for cond in &s.study.conditions {
            let Some(k) = cond.complexity() else { continue };
            let Some(l) = s.bundle.level(&cfg.name, k) else { continue };
            cells.push(TeachingCell {
                configuration: cfg.name.clone(),
                condition: cond.name.clone(),
                k,
                demonstrations: l.demonstrations.len(),
                steps: l.demonstrated_steps,
                target: l.target,
                uncovered: l.uncovered,
                greedy: l.greedy,
                added: l.added,
                exact: l.exact_minimum.map(|e| e.to_string()).unwrap_or_else(|| "not searched".into()),
                loss_mean: format!("{:.4}", l.loss_mean),
                loss_max: format!("{:.4}", l.loss_max),
                game_loss_max: format!("{:.4}", l.game_loss_max),
                learner: l.learner_weights.iter().map(|w| format!("{w:.3}")).collect::<Vec<_>>().join(", ")
                    + &if l.learner_slack > 0.0 { format!(" (soft margin, slack {:.3})", l.learner_slack) } else { String::new() },
                json: serde_json::to_string(&l.demonstrations).unwrap_or_default().replace("</", "<\\/"),
            });
        }
    }
    let kinds = &s.study.kinds;
    let sheets = s
        .study
        .configurations
        .iter()
        .map(|c| {
            let per = |f: &dyn Fn(usize) -> f64| kinds.names().iter().enumerate().map(|(i, k)| format!("{k} {}", f(i))).collect::<Vec<_>>().join(", ");
            (c.name.clone(), per(&|i| c.weights.human(i)), per(&|i| c.weights.robot(i)), c.weights.step_cost().to_string())
        })
        .collect();
    // The server started, so every loss left here was accepted by the study file.
    let loss_warnings = crate::study::bundle::check_teaching_loss(&s.study, &s.bundle).unwrap_or_else(|e| e.losses).iter().map(|l| l.to_string()).collect();
    let conditions = s.study.conditions.iter().map(|c| (c.name.clone(), condition_line(&s, c.method))).collect();
    TeachingPage { title: s.study.title.clone(), kinds_json: serde_json::to_string(kinds.names()).unwrap_or_default(), cells, sheets, loss_warnings, conditions }.into_response()
}

/// What a condition's rounds show, for the experimenter: the random control's draw is named
/// with the size of the set it matches and of the pool it draws from.
fn condition_line(s: &AppState, m: TeachingMethod) -> String {
    match m {
        TeachingMethod::Random { complexity: k } => {
            let per: Vec<String> = s
                .study
                .configurations
                .iter()
                .map(|c| {
                    let n = s.bundle.level(&c.name, k).map_or(0, |l| l.demonstrations.len());
                    let pool = s.pools.get(&(c.name.clone(), k)).map_or(0, |p| p.contexts.len());
                    format!("{}: {n} of {pool}", c.name)
                })
                .collect();
            format!(
                "{}: as many demonstrations as the machine-taught set of k = {k}, drawn per participant and round from every context of that complexity ({})",
                m.describe(),
                per.join(", ")
            )
        }
        TeachingMethod::None => "no teaching: each round goes from its page straight to the game".into(),
        _ => m.describe(),
    }
}
