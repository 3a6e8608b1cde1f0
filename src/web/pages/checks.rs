//! The comprehension check's pages: the questions of the attempt (after a wrong answer with
//! the section of the instructions that explains it), and the page of a participant screened
//! out, who is asked to return the submission.

use super::study::{KindView, Pictures, Screen, kind_views, method, pictures, rounds};
use super::{PageMeta, error_page, participant_at, render};
use crate::api::{ComprehensionAnswers, ComprehensionCheck};
use crate::app::{AppError, checks};
use crate::store::ParticipantRow;
use crate::study::Stage;
use crate::web::{AppState, same_origin};
use askama::Template;
use axum::extract::{Form, State};
use axum::http::{HeaderMap, StatusCode};
use axum::response::{IntoResponse, Redirect, Response};
use std::collections::BTreeMap;
use std::sync::Arc;

pub struct CheckQuestion {
    pub id: String,
    pub number: usize,
    pub question: String,
    /// (index, text, chosen)
    pub options: Vec<(usize, String, bool)>,
    /// The section of the instructions shown again above the question.
    pub section: Option<(Screen, String)>,
}

#[derive(Template)]
#[template(path = "participant/comprehension.html")]
pub struct ComprehensionPage {
    pub page: PageMeta,
    pub attempt: u32,
    pub attempts_left: u32,
    pub again: bool,
    pub questions: Vec<CheckQuestion>,
    pub error: Option<String>,
    // What the instructions' sections shown again need.
    pub rounds: usize,
    pub sheet: bool,
    pub demonstrations: bool,
    pub kinds: Vec<KindView>,
    pub pictures: Pictures,
}

fn page(state: &AppState, p: &ParticipantRow, check: ComprehensionCheck, chosen: &BTreeMap<String, u32>, error: Option<String>) -> ComprehensionPage {
    let again = check.attempt > 1;
    ComprehensionPage {
        page: PageMeta::new(state, Some(p), "A few questions about the rules"),
        attempt: check.attempt,
        attempts_left: check.attempts_left,
        again,
        questions: check
            .items
            .into_iter()
            .enumerate()
            .map(|(i, q)| CheckQuestion {
                number: i + 1,
                options: q.options.into_iter().enumerate().map(|(i, text)| (i, text, chosen.get(&q.id) == Some(&(i as u32)))).collect(),
                section: q.section.map(|s| (Screen(s.screen), s.title)),
                question: q.question,
                id: q.id,
            })
            .collect(),
        error,
        rounds: rounds(p),
        sheet: method(state, p).shows_sheet(),
        demonstrations: method(state, p).shows_demonstrations(),
        pictures: pictures(&kind_views(state.of(p))),
        kinds: kind_views(state.of(p)),
    }
}

pub async fn comprehension(State(state): State<Arc<AppState>>, headers: HeaderMap) -> Response {
    let p = match participant_at(&state, &headers, |pos| pos.stage == Stage::Comprehension).await {
        Ok(p) => p,
        Err(r) => return r,
    };
    super::study::shown(&state, &p).await;
    match checks::check(&state, &p).await {
        Ok(c) => render(StatusCode::OK, &page(&state, &p, c, &BTreeMap::new(), None)),
        Err(e) => error_page(&state, e),
    }
}

pub async fn comprehension_submit(State(state): State<Arc<AppState>>, headers: HeaderMap, Form(f): Form<Vec<(String, String)>>) -> Response {
    let p = match participant_at(&state, &headers, |pos| pos.stage == Stage::Comprehension).await {
        Ok(p) => p,
        Err(r) => return r,
    };
    if let Err(e) = same_origin(&headers) {
        return error_page(&state, e);
    }
    let check = match checks::check(&state, &p).await {
        Ok(c) => c,
        Err(e) => return error_page(&state, e),
    };
    // The attempt the page showed: a stale tab's answers do not count for a later attempt.
    let attempt = f.iter().find(|(k, _)| k == "attempt").and_then(|(_, v)| v.parse().ok()).unwrap_or(check.attempt);
    let answers: BTreeMap<String, u32> = f.iter().filter(|(k, _)| check.items.iter().any(|q| &q.id == k)).filter_map(|(k, v)| Some((k.clone(), v.parse().ok()?))).collect();
    if answers.len() < check.items.len() {
        let missing = check.items.len() - answers.len();
        let msg = format!("Please answer every question: {missing} still without an answer.");
        return render(StatusCode::UNPROCESSABLE_ENTITY, &page(&state, &p, check, &answers, Some(msg)));
    }
    match checks::answer(&state, &p, || Ok(ComprehensionAnswers { attempt, answers })).await {
        // Passed, screened out or asked again: the participant's step says which page.
        Ok(_) => Redirect::to("/study").into_response(),
        Err(AppError::WrongAttempt(_)) => Redirect::to("/study").into_response(),
        Err(e) => error_page(&state, e),
    }
}

#[derive(Template)]
#[template(path = "participant/screened_out.html")]
pub struct ScreenedOutPage {
    pub page: PageMeta,
    pub code: Option<String>,
    pub redirect_url: Option<String>,
}

pub async fn screened_out(State(state): State<Arc<AppState>>, headers: HeaderMap) -> Response {
    let p = match participant_at(&state, &headers, |pos| pos.stage == Stage::ScreenedOut).await {
        Ok(p) => p,
        Err(r) => return r,
    };
    let (code, redirect_url) = checks::screened_out_return(state.of(&p));
    render(StatusCode::OK, &ScreenedOutPage { page: PageMeta::new(&state, Some(&p), "Thank you"), code, redirect_url })
}
