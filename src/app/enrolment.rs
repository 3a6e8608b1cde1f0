//! Enrolment (consent, condition assignment, round order) and the participant's own view.

use super::tokens::{hash_token, new_token};
use super::{AppError, AppResult, Context, position};
use crate::api::{Enrolment, Me, ParticipantRound, RoundRef};
use crate::store::{NewParticipant, ParticipantRow, minutes_ago};
use crate::study::{DEMOGRAPHIC_DESCRIPTION_MAX_CHARS, DemographicKind, Phase, asks_for_description, assign_condition, description_key};
use rand::Rng;
use serde_json::{Map, Value};

fn platform_id(field: &str, v: &Option<String>) -> AppResult<Option<String>> {
    match v.as_deref().map(str::trim) {
        None | Some("") => Ok(None),
        Some(s) if s.len() <= 64 && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') => Ok(Some(s.to_string())),
        Some(_) => Err(AppError::invalid("invalid_body", format!("{field} must be at most 64 letters, digits, '_' or '-'"))),
    }
}

fn demographics(state: &Context, given: &Map<String, Value>) -> AppResult<String> {
    let mut out = Map::new();
    // Self-descriptions beside a choice that asks for one, kept only with that choice.
    let mut described = Vec::new();
    for (k, v) in given {
        if let Some(d) = state.study.demographics.iter().find(|d| !state.study.demographics.iter().any(|x| &x.id == k) && description_key(&d.id) == *k)
            && matches!(&d.kind, DemographicKind::Choice(c) if c.iter().any(|x| asks_for_description(x)))
        {
            let Some(text) = v.as_str() else {
                return Err(AppError::Invalid { code: "invalid_body", message: format!("{k}: a description is text"), field: Some(d.id.clone()) });
            };
            let text: String = text.chars().map(|c| if c.is_control() { ' ' } else { c }).collect::<String>().split_whitespace().collect::<Vec<_>>().join(" ");
            if text.chars().count() > DEMOGRAPHIC_DESCRIPTION_MAX_CHARS {
                return Err(AppError::Invalid { code: "invalid_body", message: format!("{k}: at most {DEMOGRAPHIC_DESCRIPTION_MAX_CHARS} characters"), field: Some(d.id.clone()) });
            }
            if !text.is_empty() {
                described.push((d.id.clone(), k.clone(), text));
            }
            continue;
        }
        let Some(d) = state.study.demographics.iter().find(|d| &d.id == k) else {
            return Err(AppError::invalid("invalid_body", format!("unknown demographic {k:?}")));
        };
        if v.is_null() || v.as_str() == Some("") {
            continue;
        }
        let ok = match &d.kind {
            DemographicKind::Number => v.as_i64().or_else(|| v.as_str().and_then(|s| s.trim().parse().ok())).filter(|n| (0..=150).contains(n)).map(Value::from),
            DemographicKind::Choice(c) => v.as_str().filter(|s| c.iter().any(|x| x == s)).map(Value::from),
        };
        match ok {
            Some(v) => {
                out.insert(k.clone(), v);
            }
            None => return Err(AppError::Invalid { code: "invalid_body", message: format!("{k}: not an allowed answer"), field: Some(k.clone()) }),
        }
    }
    for (id, key, text) in described {
        if out.get(&id).and_then(Value::as_str).is_some_and(asks_for_description) {
            out.insert(key, Value::from(text));
        }
    }
    Ok(Value::Object(out).to_string())
}

/// The outcome of enrolment: who, with which token, and whether they were new.
pub struct Enrolled {
    pub participant: ParticipantRow,
    pub token: String,
    pub created: bool,
}

/// Consent, then either the returning participant of a platform id or a new one assigned
/// to the least-filled condition, inside one write transaction so that simultaneous
/// arrivals see each other.
pub async fn enrol(state: &Context, e: &Enrolment) -> AppResult<Enrolled> {
    if e.consent != Some(true) {
        return Err(AppError::invalid("consent_required", "taking part needs consent: send \"consent\": true"));
    }
    let prolific_pid = platform_id("prolific_pid", &e.prolific_pid)?;
    let study_id = platform_id("study_id", &e.study_id)?;
    let session_id = platform_id("session_id", &e.session_id)?;
    let demographics = demographics(state, &e.demographics)?;
    let token = new_token();
    let token_hash = hash_token(&token);

    let mut tx = state.store.begin().await?;
    if let Some(pid) = &prolific_pid
        && let Some(p) = tx.participant_by_platform_id(pid).await?
    {
        tx.insert_session(p.id, &token_hash).await?;
        tx.touch(p.id).await?;
        tx.commit().await?;
        return Ok(Enrolled { participant: p, token, created: false });
    }
    // Bots are balanced among bots; people within the study's phase (pilot or live).
    let phase = if e.simulated { Phase::Simulated } else { tx.phase().await? };
    let counts = tx.balance_counts(&minutes_ago(state.study.active_window_minutes), &state.version, phase).await?;
    let per_condition: Vec<u64> = state.study.conditions.iter().map(|c| counts.iter().find(|(n, _)| n == &c.name).map_or(0, |(_, k)| *k as u64)).collect();
    let (chosen, option_seed) = {
        let mut rng = state.study_rng.lock().expect("study rng");
        (assign_condition(&per_condition, &mut *rng), rng.random::<i64>())
    };
    let condition = &state.study.conditions[chosen].name;
    // Rows of the Latin square go to a condition's participants in turn.
    let latin_row = tx.assigned_to(condition, &state.version, phase).await? as usize % state.latin_square.len();
    let round_order = state.latin_square[latin_row].iter().map(|&i| state.study.configurations[i].name.clone()).collect();
    let new = NewParticipant {
        code: participant_code(),
        token_hash,
        round_order,
        option_seed,
        demographics,
        simulated: e.simulated,
        prolific_pid,
        study_id,
        session_id,
        study_version: state.version.clone(),
        phase,
    };
    let id = tx.insert_participant(&new, condition, latin_row as i64).await?;
    let participant = tx.participant(id).await?;
    tx.commit().await?;
    tracing::info!(participant = %participant.code, condition = %participant.condition, "participant enrolled");
    Ok(Enrolled { participant, token, created: true })
}

/// A random code for exports and the admin side: never the platform id.
fn participant_code() -> String {
    const ALPHABET: &[u8] = b"ABCDEFGHJKLMNPQRSTUVWXYZ23456789";
    let mut rng = rand::rng();
    let s: String = (0..10).map(|_| ALPHABET[rng.random_range(0..ALPHABET.len())] as char).collect();
    format!("P{s}")
}

/// The rounds as the participant's own answers list them: numbered; named only for a
/// simulated participant, since a name gives away the answer to the strategy question.
pub fn rounds(p: &ParticipantRow) -> Vec<ParticipantRound> {
    p.rounds().iter().enumerate().map(|(index, configuration)| ParticipantRound { index, configuration: p.simulated.then(|| configuration.clone()) }).collect()
}

/// The rounds with their configurations, for the experimenter.
pub fn rounds_named(p: &ParticipantRow) -> Vec<RoundRef> {
    p.rounds().iter().enumerate().map(|(index, configuration)| RoundRef { index, configuration: configuration.clone() }).collect()
}

pub fn me_of(state: &Context, p: &ParticipantRow) -> Me {
    let pos = position(p);
    Me {
        participant_id: p.code.clone(),
        condition: p.condition.clone(),
        stage: pos.stage.as_str().to_string(),
        round: pos.stage.has_round().then_some(pos.round),
        rounds: rounds(p),
        progress: pos.progress(state.study.flow(p.rounds().len())),
        completion_code: p.completion_code.clone(),
        redirect_url: p.completion_code.as_ref().and_then(|c| state.study.completion_url.as_ref().map(|u| u.replace("{code}", c))),
    }
}

/// The participant holding a token (given as its hash), if any.
pub async fn participant_of_token(state: &Context, token_hash: &str) -> AppResult<Option<ParticipantRow>> {
    Ok(state.store.participant_by_token(token_hash).await?)
}

/// The participant as stored now (after a use case moved them on).
pub async fn participant_now(state: &Context, p: &ParticipantRow) -> AppResult<ParticipantRow> {
    state.store.participant_by_code(&p.code).await?.ok_or_else(|| AppError::not_found("no such participant"))
}

/// A returning participant of a platform id gets a new session (a new browser); `None`
/// when no participant holds the id.
pub async fn resume(state: &Context, prolific_pid: &str) -> AppResult<Option<Enrolled>> {
    let Some(pid) = platform_id("prolific_pid", &Some(prolific_pid.to_string()))? else { return Ok(None) };
    let token = new_token();
    let mut tx = state.store.begin().await?;
    let Some(p) = tx.participant_by_platform_id(&pid).await? else { return Ok(None) };
    tx.insert_session(p.id, &hash_token(&token)).await?;
    tx.touch(p.id).await?;
    tx.commit().await?;
    Ok(Some(Enrolled { participant: p, token, created: false }))
}
