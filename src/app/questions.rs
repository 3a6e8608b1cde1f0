//! After each game the strategy question; at the end the questionnaire and completion.

use super::{AppError, AppResult, Context, StudyVersion, position, require_stage};
use crate::api::{Completion, StrategyChoice, StrategyOption, StrategyQuestion, Survey, SurveyAnswers, SurveyItem};
use crate::store::{ParticipantRow, StrategyRow, now};
use crate::study::plan::TeachingMethod;
use crate::study::{Position, Stage, shuffled_options};
use rand::Rng;
use serde_json::{Map, Value};
use std::collections::BTreeMap;

/// The strategy question, as the API and the page ask it.
pub const STRATEGY_QUESTION: &str = "Which strategy was the robot teaching you in this round?";

/// The strategy question in the words of the participant's condition: the score sheet alone
/// is no robot teaching, and without any teaching the robot only played.
pub fn strategy_wording(state: &Context, p: &ParticipantRow) -> &'static str {
    let method = state.of(p).study.condition(&p.condition).map_or(TeachingMethod::ScoreSheet, |c| c.method);
    match (method.shows_demonstrations(), method.shows_sheet()) {
        (true, _) => STRATEGY_QUESTION,
        (false, true) => EXPLICIT_STRATEGY_QUESTION,
        (false, false) => UNTAUGHT_STRATEGY_QUESTION,
    }
}

/// The strategy question of a condition that shows nothing before the game.
pub const UNTAUGHT_STRATEGY_QUESTION: &str = "Which strategy was the robot following in this round?";

/// The strategy question of the explicit condition.
pub const EXPLICIT_STRATEGY_QUESTION: &str = "Which strategy did the score sheet of this round reward most?";

/// A strategy option's id as participants see it: its place in the study file ("s1"), not
/// the configuration's name, which the participant's answers never show.
fn option_id(index: usize) -> String {
    format!("s{}", index + 1)
}

/// The configurations' sentences in this participant's order (same order on every reload),
/// as (option id, sentence).
pub fn strategy_options(state: &Context, p: &ParticipantRow) -> Vec<(String, String)> {
    let cfgs = &state.of(p).study.configurations;
    shuffled_options(cfgs.len(), p.option_seed as u64).into_iter().map(|i| (option_id(i), cfgs[i].strategy.clone())).collect()
}

/// The configurations in this participant's option order, by name (as stored).
fn option_configurations(state: &Context, p: &ParticipantRow) -> Vec<String> {
    let cfgs = &state.of(p).study.configurations;
    shuffled_options(cfgs.len(), p.option_seed as u64).into_iter().map(|i| cfgs[i].name.clone()).collect()
}

/// Stores the strategy answer of a round (the stage already checked) and moves on.
/// Shared by the JSON API and the participant's form. The answer is stored by the chosen
/// configuration's name, for the analysis.
pub async fn answer_strategy(s: &Context, p: &ParticipantRow, round: i64, choice: &str) -> AppResult<()> {
    let cfgs = &s.of(p).study.configurations;
    let Some(chosen) = (0..cfgs.len()).find(|&i| option_id(i) == choice).map(|i| cfgs[i].name.clone()) else {
        return Err(AppError::invalid("invalid_choice", "choice must be the id of one of the options"));
    };
    let cfg = s.round_configuration(p, round)?;
    let row = StrategyRow {
        participant_id: p.id,
        round,
        configuration: cfg.name.clone(),
        correct: chosen == cfg.name,
        choice: chosen,
        option_order: option_configurations(s, p),
        answered_at: now(),
    };
    let next = position(p).next(s.of(p).study.flow(p.rounds().len()));
    let mut tx = s.store.begin().await?;
    // The step moves on first: of two simultaneous answers, the second finds it gone.
    if !tx.move_on(p.id, position(p), next).await? {
        tx.end_read().await?;
        return Err(AppError::wrong_stage("this round's strategy question was answered already"));
    }
    tx.insert_strategy(&row).await?;
    tx.commit().await?;
    Ok(())
}

pub fn survey(s: &StudyVersion) -> Survey {
    let sv = &s.study.survey;
    Survey {
        min: sv.min,
        max: sv.max,
        min_label: sv.min_label.clone(),
        max_label: sv.max_label.clone(),
        items: sv.items.iter().map(|i| SurveyItem { id: i.id.clone(), scale: i.scale.clone(), text: i.text.clone(), reverse: i.reverse }).collect(),
    }
}

/// Every item answered once with an integer in range, and nothing else.
pub fn check_answers(s: &StudyVersion, a: &Map<String, Value>) -> AppResult<BTreeMap<String, i64>> {
    let sv = &s.study.survey;
    let mut out = BTreeMap::new();
    for (k, v) in a {
        if !sv.items.iter().any(|i| &i.id == k) {
            return Err(AppError::invalid("invalid_answers", format!("unknown item {k:?}")));
        }
        match v.as_i64() {
            Some(x) if (sv.min..=sv.max).contains(&x) => {
                out.insert(k.clone(), x);
            }
            _ => return Err(AppError::invalid("invalid_answers", format!("{k}: answer with a whole number from {} to {}", sv.min, sv.max))),
        }
    }
    let missing: Vec<&str> = sv.items.iter().filter(|i| !out.contains_key(&i.id)).map(|i| i.id.as_str()).collect();
    if !missing.is_empty() {
        return Err(AppError::invalid("invalid_answers", format!("every item needs an answer; missing: {}", missing.join(", "))));
    }
    Ok(out)
}

pub async fn store_survey(s: &Context, p: &ParticipantRow, answers: &BTreeMap<String, i64>) -> AppResult<()> {
    let mut tx = s.store.begin().await?;
    if !tx.move_on(p.id, position(p), Position { stage: Stage::Completion, round: 0 }).await? {
        tx.end_read().await?;
        return Err(AppError::wrong_stage("the questionnaire was answered already"));
    }
    tx.insert_survey_answers(p.id, answers).await?;
    tx.commit().await?;
    Ok(())
}

fn completion_code() -> String {
    const ALPHABET: &[u8] = b"ABCDEFGHJKLMNPQRSTUVWXYZ23456789";
    let mut rng = rand::rng();
    (0..8).map(|_| ALPHABET[rng.random_range(0..ALPHABET.len())] as char).collect()
}

pub async fn finish(s: &Context, p: &ParticipantRow) -> AppResult<Completion> {
    require_stage(p, Stage::Completion, None)?;
    // With a platform's completion URL the code is the platform's, so that what the page
    // shows is what the platform accepts.
    let code = s.of(p).study.platform_completion_code().unwrap_or_else(completion_code);
    let mut tx = s.store.begin().await?;
    if !tx.complete(p.id, &code).await? {
        tx.end_read().await?;
        return Err(AppError::wrong_stage("the study is already complete"));
    }
    // The declared rules, with the completion: applied to everyone alike, never later by hand.
    super::exclusions::apply(&mut tx, &s.of(p).study, p.id).await?;
    tx.commit().await?;
    let redirect_url = s.of(p).study.completion_url.as_ref().map(|u| u.replace("{code}", &code));
    Ok(Completion { completion_code: code, redirect_url })
}

/// The strategy question of the round the participant just played.
pub async fn strategy_question(s: &Context, p: &ParticipantRow, round: i64) -> AppResult<StrategyQuestion> {
    require_stage(p, Stage::Strategy, Some(round))?;
    let options = strategy_options(s, p).into_iter().map(|(id, text)| StrategyOption { id, text }).collect();
    Ok(StrategyQuestion { round, question: strategy_wording(s, p).into(), options })
}

/// The JSON API's strategy answer: the stage, then the body.
pub async fn post_strategy(s: &Context, p: &ParticipantRow, round: i64, body: impl FnOnce() -> AppResult<StrategyChoice>) -> AppResult<()> {
    require_stage(p, Stage::Strategy, Some(round))?;
    let c = body()?;
    answer_strategy(s, p, round, &c.choice).await
}

/// The questionnaire, at its step.
/// The JSON API's questionnaire: the items in the participant's order (as the page shows
/// them), fixed and stored the first time, so an API client's order is exported too.
pub async fn questionnaire(s: &Context, p: &ParticipantRow) -> AppResult<Survey> {
    require_stage(p, Stage::Survey, None)?;
    let order = item_order(s, p).await?;
    let mut q = survey(s.of(p));
    q.items.sort_by_key(|i| order.iter().position(|o| *o == i.id).unwrap_or(usize::MAX));
    Ok(q)
}

/// The JSON API's questionnaire answers: the stage, then the body, then every item.
pub async fn post_survey(s: &Context, p: &ParticipantRow, body: impl FnOnce() -> AppResult<SurveyAnswers>) -> AppResult<()> {
    require_stage(p, Stage::Survey, None)?;
    let a = body()?;
    let answers = check_answers(s.of(p), &a.answers)?;
    store_survey(s, p, &answers).await
}

/// The questionnaire's items in this participant's order: a shuffle seeded by the
/// participant, fixed (stored) the first time it is asked for, the stored one afterwards.
pub async fn item_order(s: &Context, p: &ParticipantRow) -> AppResult<Vec<String>> {
    use rand::seq::SliceRandom;
    use rand_chacha::rand_core::SeedableRng;
    let stored = s.store.item_order(p.id).await?;
    if !stored.is_empty() {
        return Ok(stored);
    }
    let mut order: Vec<String> = s.of(p).study.survey.items.iter().map(|i| i.id.clone()).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64((p.option_seed as u64) ^ 0x5155_5256_4559_u64);
    order.shuffle(&mut rng);
    let mut tx = s.store.begin().await?;
    let order = tx.fix_item_order(p.id, &order).await?;
    tx.commit().await?;
    Ok(order)
}
