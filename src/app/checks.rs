//! The comprehension check after the practice: every question of the game's rules
//! answered right within the study's attempts, or the participant is screened out: asked to
//! return the submission, kept in the data, never counted towards balance.

use super::{AppError, AppResult, Context, StudyVersion, position, require_stage};
use crate::api::{ComprehensionAnswers, ComprehensionCheck, ComprehensionQuestion, ComprehensionResult, InstructionSection};
use crate::store::{ComprehensionRow, ParticipantRow, millis_between, now};
use crate::study::plan::{Comprehension, ComprehensionItem, INSTRUCTION_SECTIONS, instruction_screen};
use crate::study::{Position, Stage};
use std::collections::{BTreeMap, BTreeSet};

fn plan(s: &StudyVersion) -> AppResult<&Comprehension> {
    s.study.comprehension.as_ref().ok_or_else(|| AppError::internal("comprehension check", "a participant at the check of a study without one"))
}

/// Where a participant stands in the check, from their stored answers.
struct Progress {
    /// The attempts answered so far.
    attempts: u32,
    /// The items answered right in some attempt.
    right: BTreeSet<String>,
}

fn progress(rows: &[ComprehensionRow]) -> Progress {
    Progress { attempts: rows.iter().map(|r| r.attempt as u32).max().unwrap_or(0), right: rows.iter().filter(|r| r.correct).map(|r| r.item_id.clone()).collect() }
}

fn section(item: &ComprehensionItem) -> Option<InstructionSection> {
    let (id, title) = INSTRUCTION_SECTIONS.iter().find(|(id, _)| *id == item.section)?;
    Some(InstructionSection { id: id.to_string(), title: title.to_string(), screen: instruction_screen(id)? as u32 })
}

/// The attempt to answer now: every question first, then only those not yet answered
/// right, each with the section of the instructions that explains it.
pub async fn check(s: &Context, p: &ParticipantRow) -> AppResult<ComprehensionCheck> {
    require_stage(p, Stage::Comprehension, None)?;
    let c = plan(s.of(p))?;
    let done = progress(&s.store.comprehension_answers_of(p.id).await?);
    Ok(attempt_of(c, &done))
}

fn attempt_of(c: &Comprehension, done: &Progress) -> ComprehensionCheck {
    let again = done.attempts > 0;
    let items = c
        .items
        .iter()
        .filter(|i| !done.right.contains(&i.id))
        .map(|i| ComprehensionQuestion { id: i.id.clone(), question: i.question.clone(), options: i.options.clone(), section: if again { section(i) } else { None } })
        .collect();
    ComprehensionCheck { attempt: done.attempts + 1, attempts_left: c.max_attempts.saturating_sub(done.attempts), items }
}

/// The answers of one attempt: the stage, then the attempt number (the next one, or the last
/// one sent again with the same answers, which gets its stored result), then an option for
/// every question of the attempt. A wrong answer with attempts left asks again; with none
/// left the participant is screened out.
pub async fn answer(s: &Context, p: &ParticipantRow, body: impl FnOnce() -> AppResult<ComprehensionAnswers>) -> AppResult<ComprehensionResult> {
    // A participant screened out by the attempt just sent may send it again for its result.
    if p.stage != Stage::ScreenedOut {
        require_stage(p, Stage::Comprehension, None)?;
    }
    let c = plan(s.of(p))?;
    let a = body()?;
    let mut tx = s.store.begin().await?;
    let rows = tx.comprehension_answers_of(p.id).await?;
    let before = progress(&rows);
    if a.attempt == before.attempts && before.attempts > 0 {
        tx.end_read().await?;
        let last: BTreeMap<String, u32> = rows.iter().filter(|r| r.attempt as u32 == a.attempt).map(|r| (r.item_id.clone(), r.answer as u32)).collect();
        if last != a.answers {
            return Err(AppError::WrongAttempt(format!("attempt {} was answered already, with other answers", a.attempt)));
        }
        return Ok(result(s.of(p), c, &rows, a.attempt));
    }
    if p.stage == Stage::ScreenedOut {
        tx.end_read().await?;
        return Err(AppError::wrong_stage("the comprehension check is over: no attempt is left"));
    }
    if a.attempt != before.attempts + 1 {
        tx.end_read().await?;
        return Err(AppError::WrongAttempt(format!("the next attempt is attempt {}, not {}", before.attempts + 1, a.attempt)));
    }
    let asked = attempt_of(c, &before);
    for id in a.answers.keys() {
        if !asked.items.iter().any(|q| &q.id == id) {
            tx.end_read().await?;
            return Err(AppError::invalid("invalid_answers", format!("{id:?} is not a question of this attempt")));
        }
    }
    let at = now();
    let started = match rows.iter().map(|r| r.answered_at.clone()).max() {
        Some(t) => Some(t),
        None => tx.stage_entered_at(p.id, Stage::Comprehension).await?,
    };
    let ms = started.as_deref().and_then(|t| millis_between(t, &at)).map(|m| m.round() as i64);
    let mut new_rows = Vec::with_capacity(asked.items.len());
    for q in &asked.items {
        let item = c.items.iter().find(|i| i.id == q.id).expect("asked items are the plan's");
        let Some(&answer) = a.answers.get(&q.id) else {
            tx.end_read().await?;
            return Err(AppError::invalid("invalid_answers", format!("every question needs an answer; missing: {}", q.id)));
        };
        if answer as usize >= item.options.len() {
            tx.end_read().await?;
            return Err(AppError::invalid("invalid_answers", format!("{}: answer with an option from 0 to {}", q.id, item.options.len() - 1)));
        }
        new_rows.push(ComprehensionRow {
            participant_id: p.id,
            attempt: a.attempt as i64,
            item_id: q.id.clone(),
            answer: answer as i64,
            correct: answer as usize == item.correct,
            answered_at: at.clone(),
            ms,
        });
    }
    tx.insert_comprehension(&new_rows).await?;
    let all: Vec<ComprehensionRow> = rows.into_iter().chain(new_rows).collect();
    let after = progress(&all);
    let here = position(p);
    if after.right.len() == c.items.len() {
        tx.move_on(p.id, here, here.next(s.of(p).study.flow(p.rounds().len()))).await?;
    } else if after.attempts >= c.max_attempts {
        tx.move_on(p.id, here, Position { stage: Stage::ScreenedOut, round: 0 }).await?;
    }
    tx.commit().await?;
    Ok(result(s.of(p), c, &all, a.attempt))
}

fn result(s: &StudyVersion, c: &Comprehension, rows: &[ComprehensionRow], attempt: u32) -> ComprehensionResult {
    let upto: Vec<ComprehensionRow> = rows.iter().filter(|r| r.attempt as u32 <= attempt).cloned().collect();
    let done = progress(&upto);
    let passed = done.right.len() == c.items.len();
    let screened_out = !passed && done.attempts >= c.max_attempts;
    // In the plan's order, however the rows were read.
    let wrong = c.items.iter().filter(|i| rows.iter().any(|r| r.attempt as u32 == attempt && !r.correct && r.item_id == i.id)).map(|i| i.id.clone()).collect();
    let (completion_code, redirect_url) = if screened_out { screened_out_return(s) } else { (None, None) };
    ComprehensionResult { attempt, passed, wrong, attempts_left: c.max_attempts.saturating_sub(done.attempts), screened_out, completion_code, redirect_url }
}

/// The platform's screened-out code and the return address that carries it: the study's
/// completion URL with its code (`cc=` or `{code}`) replaced by the screened-out one.
pub fn screened_out_return(s: &StudyVersion) -> (Option<String>, Option<String>) {
    let Some(code) = s.study.comprehension.as_ref().and_then(|c| c.screened_out_code.clone()) else { return (None, None) };
    let url = s.study.completion_url.as_ref().and_then(|u| {
        if u.contains("{code}") {
            return Some(u.replace("{code}", &code));
        }
        let (base, query) = u.split_once('?')?;
        let (query, fragment) = match query.split_once('#') {
            Some((q, f)) => (q, Some(f)),
            None => (query, None),
        };
        let mut found = false;
        let parts: Vec<String> = query
            .split('&')
            .map(|kv| match kv.strip_prefix("cc=") {
                Some(_) => {
                    found = true;
                    format!("cc={code}")
                }
                None => kv.to_string(),
            })
            .collect();
        found.then(|| format!("{base}?{}{}", parts.join("&"), fragment.map(|f| format!("#{f}")).unwrap_or_default()))
    });
    (Some(code), url)
}
